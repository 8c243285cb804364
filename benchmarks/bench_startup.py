"""Where the wall time of a short graph run goes (a 0.1 s
``rov-bringup run`` through the graph in <= 3 s of wall time on 2 cores).

    python benchmarks/bench_startup.py [--duration 0.1] [--repeat 3] [--no-fork]

Runs ``rov-bringup run paper_base --duration D --out DIR`` as a process
(``--no-fork``: the same run with each node started as ``python -m``, the
launcher's ``fork=False``, through ``run_graph`` in a process of its own) and
prints, per repetition and as the median, on one time line from the process's
start: the launcher's phases (``<run>/logs/phases.json``: recorder ready, the
nodes forked, every publisher matched, the first /clock, the simulator done,
the final answers in, nodes stopped, bag closed), the nodes' own log lines
(constructed, lockstep started, duration reached), the fork server's imports
and kernel loading (``<run>/logs/forkserver.log``), and the process's exit.
Before that, each process's main module imported in a fresh interpreter.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NO_FORK = r"""
import sys
from rov_bringup.experiment.spec import load_experiment, with_overrides
from rov_bringup.graph.run import run_graph
exp = with_overrides(load_experiment("paper_base"), {"duration": float(sys.argv[2])})
res = run_graph(exp, sys.argv[1], "paper_base", fork=False)
sys.exit(0 if res.ok else 1)
"""

#: node log lines -> event names
EVENTS = (("trajectory_node", "trajectory '", "trajectory_node up"),
          ("controller_node", "controller '", "controller_node up"),
          ("sim_node", "sim_node: vehicle", "sim_node up"),
          ("sim_node", "graph ready", "lockstep started"),
          ("sim_node", "duration reached", "sim duration reached"))


def _import_s(module: str) -> float:
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", f"import {module}"], check=True)
    return time.monotonic() - t0


def _rov_bringup() -> list[str]:
    exe = shutil.which("rov-bringup") or str(Path(sys.executable).with_name("rov-bringup"))
    return [exe]


def one_run(duration: float, fork: bool) -> dict:
    """One run as a process -> {event: wall s since the process started}."""
    with tempfile.TemporaryDirectory(prefix="rov_startup_") as tmp:
        out = Path(tmp) / "run"
        if fork:
            cmd = _rov_bringup() + ["run", "paper_base", "--duration", str(duration),
                                    "--out", str(out)]
        else:
            cmd = [sys.executable, "-c", NO_FORK, str(out), str(duration)]
        t_unix, t0 = time.time(), time.monotonic()
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        wall = time.monotonic() - t0
        if r.returncode != 0:
            raise RuntimeError(f"the run failed (exit {r.returncode}):\n{r.stdout}{r.stderr}")
        run = out
        d = json.loads((run / "logs" / "phases.json").read_text())
        ev = {"run_graph called": d["t0_unix"] - t_unix}
        ev.update({k: v + ev["run_graph called"] for k, v in d["phases"].items()})
        for node, text, name in EVENTS:
            try:
                for ln in (run / "logs" / f"{node}.log").read_text().splitlines():
                    m = re.match(r"\[\w+\] \[(\d+\.\d+)\] \[\w+\]: (.*)", ln)
                    if m and text in m.group(2) and name not in ev:
                        ev[name] = float(m.group(1)) - t_unix
            except OSError:
                pass
        extra = {}
        z = run / "logs" / "forkserver.log"
        if z.is_file():
            m = re.search(r"imports ([\d.]+) s, kernels ([\d.]+) s", z.read_text())
            if m:
                extra = {"fork server imports (s)": float(m.group(1)),
                         "fork server kernels (s)": float(m.group(2))}
        ev["process exit"] = wall
        return {"events": ev, "extra": extra}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-fork", action="store_true",
                    help="start each node as python -m (run_graph(fork=False)), for comparison")
    args = ap.parse_args(argv)
    imports = {m: _import_s(m) for m in ("rclpy", "numba", "rov_control.trajectory_node",
                                         "rov_control.controller_node", "rov_sim.sim_node",
                                         "rov_bringup.commands.main", "rov_bringup.graph.forkserver")}
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    print("import of each process's main module, fresh interpreter (s):")
    for m, s in imports.items():
        print(f"  {m:32s} {s:6.2f}")
    mode = "python -m per node (fork=False)" if args.no_fork else "rov-bringup run (fork server)"
    rows = []
    for i in range(args.repeat):
        r = one_run(args.duration, not args.no_fork)
        rows.append(r)
        ev = sorted(r["events"].items(), key=lambda kv: kv[1])
        print(f"run {i + 1}: {r['events']['process exit']:5.2f} s; "
              + ", ".join(f"{k} {v:.2f}" for k, v in ev[:-1])
              + "".join(f"; {k} {v:.2f}" for k, v in r["extra"].items()))
    keys = [k for k in rows[0]["events"] if all(k in r["events"] for r in rows)]
    med = {k: statistics.median(r["events"][k] for r in rows) for k in keys}
    wall = med["process exit"]
    print(f"\nmedian of {len(rows)} ({mode}): {wall:.2f} s of wall time for a "
          f"{args.duration:g} s run (target <= 3 s: {'met' if wall <= 3.0 else 'NOT met'}); "
          f"load average {os.getloadavg()[0]:.2f} at the end")
    prev = 0.0
    for k, v in sorted(med.items(), key=lambda kv: kv[1]):
        print(f"  {k:24s} at {v:6.2f} s  (+{v - prev:5.2f})")
        prev = v
    for k in rows[0]["extra"]:
        print(f"  ({k}: {statistics.median(r['extra'].get(k, float('nan')) for r in rows):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
