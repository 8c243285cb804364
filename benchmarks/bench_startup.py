"""Where the wall time of a short graph run goes (issue 17: a 0.1 s run through
the graph in <= 3 s of wall time on 2 cores).

    python benchmarks/bench_startup.py [--duration 0.1] [--repeat 3]

Prints, per repetition and as the median: the whole ``rov-bringup run`` as a
process (interpreter, imports, validation, the run, the bag), and inside it
the phases ``run_graph`` marks (``RunResult.phases``: recorder ready, the
trajectory and controller nodes' publishers matched, the first /clock, the
simulator done, quiet, nodes stopped, bag closed), plus each node's import
time (python -X importtime of its module, in a fresh interpreter).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CODE = r"""
import json, sys, time
t0 = time.monotonic()
from rov_bringup.experiment import load_experiment, with_overrides
from rov_bringup.graph import run_graph
t_import = time.monotonic() - t0
exp = with_overrides(load_experiment("paper_base"), {"duration": float(sys.argv[2])})
res = run_graph(exp, sys.argv[1], "startup")
print(json.dumps({"ok": res.ok, "import_s": t_import, "phases": res.phases,
                  "total_in_process_s": time.monotonic() - t0}))
"""


def _import_s(module: str) -> float:
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", f"import {module}"], check=True)
    return time.monotonic() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    imports = {m: _import_s(m) for m in ("rclpy", "numba", "rov_control.trajectory_node",
                                         "rov_control.controller_node", "rov_sim.sim_node",
                                         "rov_bringup.launcher")}
    print("import of each process's main module, fresh interpreter (s):")
    for m, s in imports.items():
        print(f"  {m:32s} {s:6.2f}")
    rows = []
    for i in range(args.repeat):
        with tempfile.TemporaryDirectory(prefix="rov_startup_") as tmp:
            t0 = time.monotonic()
            r = subprocess.run([sys.executable, "-c", CODE, str(Path(tmp) / "run"),
                                str(args.duration)], capture_output=True, text=True, timeout=300)
            wall = time.monotonic() - t0
        if r.returncode != 0:
            print(r.stdout + r.stderr)
            return 1
        d = json.loads(r.stdout.strip().splitlines()[-1])
        d["process_wall_s"] = wall
        rows.append(d)
        ph = d["phases"]
        print(f"run {i + 1}: {wall:5.2f} s as a process (ok={d['ok']}); imports "
              f"{d['import_s']:.2f} s; then " + ", ".join(f"{k} {v:.2f}" for k, v in ph.items()))
    med = {k: statistics.median(r["phases"][k] for r in rows) for k in rows[0]["phases"]}
    wall = statistics.median(r["process_wall_s"] for r in rows)
    print(f"\nmedian of {len(rows)}: {wall:.2f} s of wall time for a {args.duration:g} s run "
          f"(target <= 3 s: {'met' if wall <= 3.0 else 'NOT met'})")
    prev = 0.0
    for k, v in med.items():
        print(f"  {k:20s} at {v:6.2f} s  (+{v - prev:5.2f})")
        prev = v
    return 0


if __name__ == "__main__":
    sys.exit(main())
