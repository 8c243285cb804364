"""The real-vehicle path, measured: tests/mavros_driver.py (ENU/FLU, best
effort, 50 Hz, noise, wall-clock stamps, the project's Plant) against
``rov-bringup vehicle --arm``, in a claimed ROS domain.

Prints per run: time from the arm to the first non-zero command, command
rate while armed, largest |tau| as a share of the envelope, the tracking
error (|e_pos| of /rov/controller/state) over the last 4 s armed, and the
time from the driver's silence to the first zero wrench (timeout 0.5 s).

    python benchmarks/bench_vehicle.py [--runs N] [--armed S]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from rov_bringup.graph.domains import claim_domain, graph_env
from rov_description import frames
from rov_description.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _errors(bag, window=4.0):
    """The largest ||e_xyz|| of the controller state over the bag's last ``window`` s."""
    from rov_bringup.analysis.load import load_run
    run = load_run(bag)
    e = np.linalg.norm([run.state[f"e.{d}"] for d in "xyz"], axis=0)
    return float(e[run.t_state > run.t_state[-1] - window].max())


def run_once(armed_s: float):
    env_tau = load_vehicle("bluerov2_heavy").tau_max
    with claim_domain() as claim, tempfile.TemporaryDirectory() as tmp:
        env = graph_env(claim.domain_id)
        log, out = Path(tmp) / "driver.jsonl", Path(tmp) / "run"
        silent_after = armed_s + 4.0   # ~4 s of start-up and discovery
        drv = subprocess.Popen([sys.executable, str(ROOT / "tests" / "mavros_driver.py"),
                                "--log", str(log), "--silent-after", str(silent_after),
                                "--run-for", str(silent_after + 3)], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        veh = subprocess.run([str(BIN / "rov-bringup"), "vehicle", "--arm", "--out", str(out),
                              "--silence", "1.5"], env=env, capture_output=True, text=True,
                             timeout=120)
        drv.wait(timeout=30)
        if veh.returncode != 0 or "armed: armed at" not in veh.stdout:
            raise RuntimeError(veh.stdout + veh.stderr)
        t_arm = float(veh.stdout.split("armed: armed at ")[1].split(" s")[0])
        ev = [json.loads(line) for line in log.read_text().splitlines()]
        cmds = [e for e in ev if e["ev"] == "cmd"]
        silent = next(e["t"] for e in ev if e["ev"] == "silent")
        nz = [e for e in cmds if any(e["tau"])]
        armed = [e for e in cmds if t_arm <= e["t"] <= silent]
        tau = np.array([frames.wrench_to_frd(np.array(e["tau"]), "flu") for e in cmds])
        zero = next(e["t"] for e in cmds if e["t"] > silent and not any(e["tau"]))
        return {"arm_to_first_cmd_s": nz[0]["t"] - t_arm,
                "cmd_rate_hz": len(armed) / (silent - t_arm),
                "max_tau_share_of_envelope": float(np.max(np.abs(tau) / env_tau)),
                "max_e_pos_last_4s_m": _errors(out / "bag"),
                "silence_to_zero_s": zero - silent,
                "all_finite": bool(np.all(np.isfinite(tau)))}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--armed", type=float, default=12.0, help="s the driver talks after arming (about)")
    a = ap.parse_args(argv)
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    for k in range(a.runs):
        r = run_once(a.armed)
        print(f"run {k + 1}: arm -> first command {r['arm_to_first_cmd_s'] * 1e3:.0f} ms, "
              f"{r['cmd_rate_hz']:.1f} commands/s armed, max |tau|/envelope "
              f"{r['max_tau_share_of_envelope']:.2f}, max |e_pos| last 4 s "
              f"{r['max_e_pos_last_4s_m']:.3f} m, silence -> zero "
              f"{r['silence_to_zero_s'] * 1e3:.0f} ms (timeout 500 ms), finite "
              f"{r['all_finite']}", flush=True)


if __name__ == "__main__":
    main()
