"""One compiled step: the batch engine's step loop in Python against
the compiled loop (rov_bringup.step.compiled), and both against the lockstep graph.

    python benchmarks/bench_compiled_loop.py [--runs N] [--jobs J] [--no-graph] [--no-compile]

Prints, in one script:
  1. the compiled loop's first-call cost: in a fresh process with an empty
     numba cache (every other kernel compiled first, so the figure is the
     loop's own compilation), and in a fresh process with the cache filled;
  2. per control step, ``simulate`` with the Python loop and with the compiled
     one (paper_base 10 s at 1 kHz, and realistic 60 s, ptnftsmc, at 50 Hz with
     1 kHz RK4, thrusters and sensing: its control step is 20 plant steps),
     make_cores included, and the ratio; the digests of the two are compared;
  3. one run against the lockstep ROS graph measured here (a 3 s paper_base
     run through rov_bringup.graph.run.run_graph, recorder on, steps/s between the
     first /clock and the simulator's end), the ratio per control step;
  4. a 60 s paper_base and a 60 s realistic run: wall time of the run and of its
     metrics (the same code as rov-analyze);
  5. N runs x 60 s of paper_base with random draws on J local worker processes,
     metrics only (the Monte Carlo case): wall time, steps/s, max RSS per
     worker, and the 1,000 runs x 60 s (60 M steps) that rate gives
     (an extrapolation, printed as one).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_FIRST_CALL = r"""
import os, sys, time
t0 = time.perf_counter()
from rov_bringup.step.memory import MemoryRows
from rov_bringup.step.loop import simulate
from rov_bringup.experiment.spec import load_experiment, with_overrides
exp = with_overrides(load_experiment("smoke"), {"duration": 0.01})
if sys.argv[1] == "1":   # every other kernel first: the loop's own compilation is what is left
    simulate(exp, memory=MemoryRows(11), step="python")
t1 = time.perf_counter()
simulate(exp, memory=MemoryRows(11), step="compiled")
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def first_call(fresh: bool) -> tuple[float, float]:
    env = dict(os.environ)
    tmp = None
    if fresh:
        tmp = tempfile.mkdtemp(prefix="bench_compiled_loop_numba_")
        env["NUMBA_CACHE_DIR"] = tmp
    r = subprocess.run([sys.executable, "-c", _FIRST_CALL, "1" if fresh else "0"], env=env,
                       capture_output=True, text=True, timeout=300)
    if r.returncode:
        raise RuntimeError(r.stderr)
    a, b = map(float, r.stdout.split())
    if tmp:
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)
    return a, b


_GRAPH = r"""
import json, sys, tempfile
from pathlib import Path
from rov_bringup.experiment.spec import load_experiment, with_overrides
from rov_bringup.graph.run import run_graph
exp = with_overrides(load_experiment("paper_base"), {"duration": float(sys.argv[1])})
res = run_graph(exp, Path(tempfile.mkdtemp(prefix="bench_compiled_loop_graph_")) / "run", "bench")
print(json.dumps({"ok": res.ok, "message": res.message, "phases": res.phases}))
"""


def graph_rate(duration: float) -> dict:
    """A lockstep graph run (rov_bringup.graph.run.run_graph, as rov-bringup run starts it,
    in its own process): control steps per second of wall time between its first
    /clock and the simulator's end (start-up and shut-down not counted)."""
    import json
    r = subprocess.run([sys.executable, "-c", _GRAPH, str(duration)], capture_output=True,
                       text=True, timeout=300)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    if not out["ok"]:
        raise RuntimeError(f"graph run failed: {out['message']}")
    ph = out["phases"]
    steps = int(round(duration / 0.001))
    return {"steps_per_s": steps / (ph["sim_done"] - ph["first_clock"])}


def timed(exp, step, repeat=3):
    from rov_bringup.step.memory import MemoryRows
    from rov_bringup.step.loop import simulate
    best, digest = float("inf"), None
    for _ in range(repeat):
        m = MemoryRows(int(round(exp["duration"] / exp["control_period"])) + 1)
        t0 = time.perf_counter()
        simulate(exp, memory=m, step=step)
        best = min(best, time.perf_counter() - t0)
        digest = m.digest()
    return best, digest, m


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40, help="runs of 60 s for the sweep figure")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-graph", action="store_true")
    ap.add_argument("--no-compile", action="store_true", help="skip the empty-cache compile")
    args = ap.parse_args(argv)

    from rov_bringup.batch.driver import run_batch
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.experiment.record import resolved_gains

    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    # ---- 1. first-call cost --------------------------------------------------------
    if not args.no_compile:
        _, c = first_call(fresh=True)
        print(f"first call, empty numba cache: the compiled loop compiles in {c:.1f} s "
              "(once per machine and source digest)")
    imp, c = first_call(fresh=False)
    print(f"first call, cache filled: {c:.2f} s (loading the loop; imports {imp:.2f} s before)")

    # ---- 2. per step: Python loop vs compiled loop ----------------------------------
    timed(with_overrides(load_experiment("paper_base"), {"duration": 0.01}), "compiled", 1)
    rows = {}
    for name, exp in (
            ("paper_base 10 s, 1 kHz", with_overrides(load_experiment("paper_base"),
                                                      {"duration": 10.0})),
            ("realistic 60 s, ptnftsmc, 50 Hz control, 1 kHz RK4",
             with_overrides(load_experiment("realistic"), {"controller": "ptnftsmc",
                                                           "tc": 2.5}))):
        steps = int(round(exp["duration"] / exp["control_period"]))
        t_py, d_py, _ = timed(exp, "python", 2)
        t_c, d_c, m = timed(exp, "compiled", 3)
        rows[name] = (t_py / steps * 1e6, t_c / steps * 1e6)
        print(f"{name}: simulate per control step {t_py / steps * 1e6:.1f} us (Python loop) vs "
              f"{t_c / steps * 1e6:.2f} us (compiled loop), {t_py / t_c:.0f}x; make_cores "
              f"included (best of 2/3); digests {'identical' if d_py == d_c else 'DIFFERENT'}")

    # ---- 3. against the lockstep graph ------------------------------------------------
    if not args.no_graph:
        g = graph_rate(3.0)
        us_graph = 1e6 / g["steps_per_s"]
        us_c = rows["paper_base 10 s, 1 kHz"][1]
        us_py = rows["paper_base 10 s, 1 kHz"][0]
        print(f"lockstep graph (paper_base, 3 s, 1 kHz, recorder on; run_graph, steps between "
              f"the first /clock and the simulator done): {g['steps_per_s']:.0f} steps/s = "
              f"{us_graph:.0f} us per step; one batch run: Python loop {us_graph / us_py:.0f}x "
              f"the graph, compiled loop {us_graph / us_c:.0f}x the graph (target >= 100x)")

    # ---- 4. 60 s runs with their metrics ---------------------------------------------
    from rov_bringup.batch.run import _run_one
    for name, exp in (("paper_base", load_experiment("paper_base")),
                      ("realistic (ptnftsmc, tc 2.5)",
                       with_overrides(load_experiment("realistic"), {"controller": "ptnftsmc",
                                                                     "tc": 2.5}))):
        with tempfile.TemporaryDirectory() as tmp:
            r = _run_one("b", exp, resolved_gains(exp), Path(tmp) / "r", "", bag=False)
        print(f"60 s {name}, metrics only: run {r.info['run_wall_s']:.2f} s "
              f"({r.info['step']} loop) + metrics {r.info['metrics_wall_s']:.2f} s, ok={r.ok}")

    # ---- 5. N runs x 60 s on J workers ---------------------------------------------------
    import numpy as np
    rng = np.random.default_rng(1)
    base = load_experiment("paper_base")
    runs = []
    for i in range(args.runs):
        runs.append((f"mc/{i}", with_overrides(base, {
            "uncertainty": {"dM": float(rng.uniform(-0.2, 0.2)),
                            "dD": float(rng.uniform(-0.2, 0.2))},
            "disturbance": {"amplitude": rng.uniform(0, 5, 6).tolist(),
                            "frequency_hz": rng.uniform(0.05, 0.5, 6).tolist(),
                            "phase": rng.uniform(0, 2 * np.pi, 6).tolist()},
            "initial_state": [float(rng.normal(20.0, 2.0))] + base["initial_state"][1:]})))
    steps_total = sum(int(round(e["duration"] / e["control_period"])) + 1 for _, e in runs)
    with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as quiet:
        t0 = time.perf_counter()
        res = run_batch(runs, Path(tmp) / "mc", jobs=args.jobs, bags="none", stream=quiet)
        wall = time.perf_counter() - t0
    per_pid: dict = {}
    for r in res:
        per_pid[r.info["pid"]] = max(per_pid.get(r.info["pid"], 0), r.info["maxrss_kb"])
    sim = statistics.median(r.info["run_wall_s"] for r in res)
    met = statistics.median(r.info["metrics_wall_s"] for r in res)
    loops = sorted({r.info.get("step") for r in res})
    print(f"{len(res)} runs x 60 s paper_base with draws, {args.jobs} local workers, metrics only"
          f" ({'/'.join(loops)} loop): {wall:.1f} s wall (worker spawn included), "
          f"{steps_total / wall:,.0f} steps/s; per run: simulation {sim:.2f} s, metrics "
          f"{met:.2f} s (medians); all ok: {all(r.ok for r in res)}")
    print("  max RSS per worker process: "
          + ", ".join(f"{v / 1024:.0f} MB" for v in sorted(per_pid.values())) + " (target <= 300 MB)")
    rate = len(res) / wall
    steady = 1000 * (sim + met) / args.jobs
    print(f"extrapolation: 1,000 runs x 60 s (60 M steps) at this sweep's {rate:.2f} runs/s -> "
          f"{1000 / rate / 60:.1f} min on {args.jobs} workers; at the per-run medians "
          f"(simulation + metrics, spawn and first-call cost left out) -> {steady / 60:.1f} min, "
          f"of which the metrics {1000 * met / args.jobs / 60:.1f} min (target < 5 min); "
          f"not measured")
    return 0


if __name__ == "__main__":
    sys.exit(main())
