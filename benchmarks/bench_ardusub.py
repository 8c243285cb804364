"""The ArduSub path, measured through the double (tests/ardusub_double.py) at 50 Hz.

Prints:
  1. realised vs commanded wrench of both methods (rov_ardusub.mixer: the pilot-axes
     inverse with ArduSub's mixer, pulse truncation and the T200 curve; pass-through),
     as a share of each axis' reach (the envelope, rov_description.thrusters
     axis_limits): over the commands a flight sent and over random wrenches inside
     the envelope's inscribed box and inside the mixer's reachable box (the output
     bound the vehicle command gives the controller); the inverse's time per command;
  2. a flight of vehicle_helix with robust_ptnftsmc through
     ``rov-bringup vehicle --driver ardusub --connect ... --arm``: the odometry age at
     command time (the driver's: an override's send time minus the stamp of the odometry
     its wrench answers; from its /diagnostics in the bag), the truth's RMS position
     error after Tc;
  3. kill -9 of every project process (rov-bringup, trajectory, controller, driver) while
     the thrusters run -> all motors at 1500 on the double's truth (default method).

    python benchmarks/bench_ardusub.py [--flight-s 30] [--kills 2] [--random 300]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
BIN = Path(sys.executable).parent


def wrench_errors(taus, tm):
    from rov_ardusub import mixer

    inv = mixer.PilotInverse(tm)
    reach = inv.axis_reach()
    pairs = inv.pairs
    out = {"pilot": [], "passthrough": []}
    inv.solve(np.ones(6))   # the compiled kernels loaded before the timing
    t0 = time.perf_counter()
    for tau in taus:
        _, _, real = inv.solve(tau)
        out["pilot"].append(np.max(np.abs(real - tau) / reach))
    per = (time.perf_counter() - t0) / max(1, len(taus))
    for tau in taus:
        pwm = mixer.passthrough_pwm(tm, tau, pairs)
        real = mixer.passthrough_realised(tm, pwm, pairs)
        out["passthrough"].append(np.max(np.abs(real - tau) / reach))
    return out, per


def show(label, errs):
    for k, v in errs.items():
        if not len(v):
            print(f"  {label:<28} {k:<12} (no commands)")
            continue
        v = np.asarray(v) * 100
        print(f"  {label:<28} {k:<12} median {np.median(v):6.3f} %  p95 {np.percentile(v, 95):6.3f} %"
              f"  max {v.max():6.3f} % of the axis reach")


#: the driver's /diagnostics medians of the odometry's age (ROS clock minus its stamp):
#: when it hands the sample to ROS, when the command answering it arrives, when the
#: override carrying that command is sent (the target's figure)
AGE_KEYS = ("odometry.age_at_publish_median_ms", "command.age_at_arrival_median_ms",
            "command.odom_age_median_ms")


def bag_commands_and_ages(bag):
    """The armed commands' wrenches, and the driver's odometry age at command time (the
    'command.odom_age_median_ms' of its /diagnostics while armed: each override's send
    time minus the stamp of the odometry its wrench answers, over the last 500)."""
    import json as _json

    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Header

    from rov_bringup.bag.reader import BagReader
    odom, cmds, armed, ages = [], [], None, {k: [] for k in AGE_KEYS}
    with BagReader(bag) as r:
        for topic, _l, _p, data in r.messages(["/rov/odom", "/rov/cmd_wrench", "/rov/armed",
                                               "/diagnostics"]):
            if topic == "/diagnostics":
                m = deserialize_message(data, DiagnosticArray)
                kv = {k.key: k.value for k in m.status[0].values}
                if kv.get("state") == "armed":
                    for k in AGE_KEYS:
                        if kv.get(k) not in (None, "None"):
                            ages[k].append(float(kv[k]) * 1e-3)
            elif topic == "/rov/odom":
                m = deserialize_message(data, Odometry)
                odom.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            elif topic == "/rov/cmd_wrench":
                m = deserialize_message(data, WrenchStamped)
                f, q = m.wrench.force, m.wrench.torque
                cmds.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                             [f.x, f.y, f.z, q.x, q.y, q.z]))
            else:
                m = deserialize_message(data, Header)
                if m.frame_id == "armed" and armed is None:
                    armed = m.stamp.sec + m.stamp.nanosec * 1e-9
    taus = [tau for t, tau in cmds if armed is not None and t >= armed and any(tau)]
    return {k: np.array(v) for k, v in ages.items()}, np.array(taus)


def start(args, env, log):
    return subprocess.Popen(args, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def flight(env, tmp, seconds, kill=False):
    from test_ardusub_link import free_udp_port

    port = free_udp_port()
    truth = tmp / f"truth-{port}.jsonl"
    # the kill starts 2 m and 90 deg off the helix's start, so the thrusters run when
    # it comes (at the start itself the wrench can sit in the T200's dead band: all 1500)
    eta = ["0.0", "0.0", "1.0", "0.0", "0.0", "0.0"] if kill else \
        ["2.0", "0.0", "1.0", "0.0", "0.0", "1.5707963267948966"]
    dbl = start([sys.executable, str(ROOT / "tests" / "ardusub_double.py"), "--connect",
                 f"udpout:127.0.0.1:{port}", "--truth", str(truth), "--initial-eta", *eta],
                env, tmp / "d.log")
    out = tmp / f"run-{port}"
    args = [str(BIN / "rov-bringup"), "vehicle", "--driver", "ardusub", "--connect",
            f"udpin:127.0.0.1:{port}", "--controller", "robust_ptnftsmc", "--arm", "--out",
            str(out), "--silence", "5"]   # a loaded machine stalls the odometry for seconds
    if not kill:
        args += ["--duration", str(seconds)]
    log = tmp / f"vehicle-{port}.log"
    veh = start(args, env, log)
    try:
        if not kill:
            veh.wait(timeout=seconds + 90)
            return out, truth
        end = time.time() + 60
        while "armed: armed at" not in log.read_text() and time.time() < end:
            time.sleep(0.1)
        time.sleep(1.0)

        def running():   # some motor off 1500 in the double's newest row
            rows = truth.read_text().splitlines()
            return rows and any(p != 1500 for p in json.loads(rows[-1])["pwm"])
        end = time.time() + 10.0
        while not running() and time.time() < end:
            time.sleep(0.05)
        if not running():
            return None, 0
        kids = subprocess.run(["pgrep", "-P", str(veh.pid)], capture_output=True,
                              text=True).stdout.split()
        # every process frozen first, then killed: killing rov-bringup first lets its
        # children's parent-death signal (SIGTERM) reach a driver still alive, which
        # then stops the thrusters itself (one run measured 0.01 s that way)
        t_kill = time.time()
        pids = [int(k) for k in kids] + [veh.pid]
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        end = t_kill + 8.0
        while time.time() < end:
            time.sleep(0.2)
            for line in truth.read_text().splitlines():
                r = json.loads(line)
                if r["t"] > t_kill and all(p == 1500 for p in r["pwm"]):
                    return r["t"] - t_kill, len(kids) + 1
        return None, len(kids) + 1
    finally:
        for p in (veh, dbl):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flight-s", type=float, default=30.0)
    ap.add_argument("--kills", type=int, default=2)
    ap.add_argument("--random", type=int, default=300)
    ap.add_argument("--keep", help="keep the runs' folders (bags, logs, truth) under this folder")
    a = ap.parse_args(argv)

    from rov_bringup.graph.domains import claim_domain, graph_env
    from rov_description.thrusters import ThrusterModel
    from rov_description.vehicle import load_vehicle
    from test_ardusub_flight import truth_errors, truth_rms_after_tc

    from rov_ardusub.mixer import DRIVER_VOLTAGE, output_bound

    tm = ThrusterModel(load_vehicle("bluerov2_heavy"), voltage=DRIVER_VOLTAGE)
    rng = np.random.default_rng(0)
    box = tm.inscribed_box()
    random_taus = rng.uniform(-1.0, 1.0, (a.random, 6)) * box
    print("1. realised vs commanded wrench (model of the vehicle, in process)")
    errs, per = wrench_errors(random_taus, tm)
    show("random, envelope's box", errs)
    print(f"  pilot-axes inverse: {per * 1e3:.2f} ms per command")
    mbox = output_bound("bluerov2_heavy")
    print(f"  the mixer's reachable box (the controller's output bound): "
          f"{' '.join(f'{x:.2f}' for x in mbox)} N, N m ({mbox[0] / box[0]:.3f} x the "
          f"envelope's inscribed box)")
    errs, _ = wrench_errors(rng.uniform(-1.0, 1.0, (a.random, 6)) * mbox, tm)
    show("random, mixer's box", errs)
    with claim_domain() as claim, tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(a.keep or tmpd)
        tmp.mkdir(parents=True, exist_ok=True)
        env = graph_env(claim.domain_id)
        out, truth = flight(env, tmp, a.flight_s)
        ages, taus = bag_commands_and_ages(out / "bag")
        errs, _ = wrench_errors(taus, tm)
        show("the flight's commands", errs)
        print(f"2. vehicle_helix, robust_ptnftsmc, {a.flight_s:g} s through the double at 50 Hz")
        if len(ages["command.odom_age_median_ms"]) == 0:
            log = sorted(tmp.glob("vehicle-*.log"))[-1].read_text().strip().splitlines()
            print("  odometry age at command time: no report from the driver while armed; "
                  "the run said:\n    " + "\n    ".join(log[-3:]))
        else:
            age = ages["command.odom_age_median_ms"]
            print(f"  odometry age at command time (the driver's median over its last 500 "
                  f"overrides, per 1 s diagnostics while armed): {np.median(age) * 1e3:.1f} "
                  f"ms (range {age.min() * 1e3:.1f}-{age.max() * 1e3:.1f} ms over "
                  f"{len(age)} reports)")
            pub, arr = (ages[k] for k in AGE_KEYS[:2])
            if len(pub) and len(arr):
                print(f"    where it accrues (medians): stamp -> published by the driver "
                      f"{np.median(pub) * 1e3:.1f} ms; -> the controller's answer back at "
                      f"the driver {np.median(arr) * 1e3:.1f} ms; -> override sent "
                      f"{np.median(age) * 1e3:.1f} ms")
        print(f"  load average at the end of the flight: "
              f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}")
        rms, n, tc = truth_rms_after_tc(truth, out / "bag")
        e, _ = truth_errors(truth, out / "bag")
        if n:
            last = e[e[:, 0] > e[-1, 0] - 8.0, 1]
            print(f"  truth RMS |p - p_d| after Tc = {tc:.1f} s: {rms * 100:.2f} cm ({n} samples)")
            print(f"  truth RMS over the last 8 s commanded: "
                  f"{np.sqrt(np.mean(last ** 2)) * 100:.2f} cm; largest |p - p_d| after Tc: "
                  f"{e[e[:, 0] > tc, 1].max() * 100:.1f} cm")
        else:
            print("  truth: no commanded flight after Tc to measure")
        print("3. kill -9 of every project process -> all motors 1500 (pilot method)")
        for k in range(a.kills):
            dt, n = flight(env, tmp, 0, kill=True)
            if n == 0:
                print(f"  run {k + 1}: the thrusters never ran within 10 s of arming: no kill")
                continue
            print(f"  run {k + 1}: {n} processes killed while the thrusters ran, all motors "
                  f"1500 after " + (f"{dt:.2f} s" if dt is not None else "NEVER (8 s)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
