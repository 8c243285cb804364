"""robust_ptnftsmc on the loop a real vehicle gives, beside the paper's four laws.

    python benchmarks/bench_robust_loop.py [--runs N] [--jobs 2]
        [--controllers robust_ptnftsmc,ptnftsmc,nftsmc,ftsmc,ptsmc]
        [--parts grid,current,speed] [--rates 10,20,50] [--latencies 0.02,0.08,0.15]

A Monte Carlo on the ``realistic`` experiment (eight T200 at 16 V with their
0.1 s lag and dead band, noisy odometry, waves, a current; the batch engine,
metrics only, no bags) with, per draw (the same N draws for every controller
and condition: ``rov_bringup.experiment.draws`` seeds, master seed 2027):

* every model term off by up to +-30 %: uncertainty dM, dC, dD, dg uniform in
  [-0.3, 0.3];
* the initial pose off the helix's start by up to 8 m and 1 rad: each position
  axis uniform in +-4.6 m (norm <= 7.97 m), each Euler angle in +-0.577 rad;
* the current's two horizontal components uniform in +-0.1414 m/s (realistic's
  0.2 m/s), the wave phases uniform, the sensor's noise seed.

Parts (``--parts``):

grid     odometry at 10, 20 and 50 Hz x 20, 80 and 150 ms of latency (the
         control period follows the odometry rate: the controller steps once
         per sample)
current  50 Hz / 20 ms and 10 Hz / 150 ms with currents up to 0.5 m/s (each
         horizontal component uniform in +-0.3536 m/s) and twice the waves
tcmin    50 Hz / 20 ms and 10 Hz / 150 ms with Tc = 0.1 s, below every
         smallest feasible Tc, so the law plans at tc_min (150 s runs): the
         peak thruster force there as a share of the limit (target 0.8-1.0)
thousand realistic as shipped (50 Hz / 20 ms), robust_ptnftsmc only, --runs
         draws (1000 for the target): the batch's wall time on --jobs local
         worker processes, their start, the runs and their metrics included,
         with the load average before and after (the per-run wall of the run
         and of its metrics, medians, beside)
speed    one robust run's CPU time by the compiled loop and by the Python
         step loop (the same compiled law), beside a paper law's compiled run;
         the compiled robust run against the lockstep graph running the same
         experiment (control steps per second, one script); the 1,000 x 60 s
         wall time at the measured rate on --jobs processes (extrapolated,
         printed as such)

Printed per condition and controller: success (||e_xyz|| <= 0.05 m and the
geodesic attitude error <= 0.05 rad from T_conv to the end, for >= 10 s:
analysis.montecarlo.success), the share of runs with T_conv/Tc in [0.8, 1.0]
(Tc: the one the run planned with, robust_ptnftsmc's plan.tc; the configured
one for the paper's laws), the steady RMS from convergence (median, on the
ball criterion), the peak thruster force as a share of its forward limit
(median, max), the time at a thruster limit (median) and the runs that ended
in an error (e.g. the law's non-finite guard). Targets (printed beside):
success >= 99 %, T_conv/Tc share >= 95 %, steady RMS <= 2 cm / 0.015 rad at
50 Hz and <= 4 cm / 0.03 rad at 10 Hz / 150 ms.
"""
from __future__ import annotations

import argparse
import collections
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CONTROLLERS = ("robust_ptnftsmc", "ptnftsmc", "nftsmc", "ftsmc", "ptsmc")
MASTER_SEED = 2027
E0_POS, E0_ATT = 4.6, 0.577


def _base():
    from rov_bringup.experiment.spec import load_experiment
    from rov_control.reference import make_trajectory

    exp = load_experiment("realistic")
    start = make_trajectory(exp["trajectory"], exp["trajectory_params"]).sample(0.0).eta_d
    return exp, np.asarray(start, float)


def draws_spec(start, current=0.1414, waves=1.0, amplitude=None):
    """The sweep-file ``draws`` mapping of the benchmark (module docstring)."""
    d = {f"uncertainty.{k}": {"uniform": [-0.3, 0.3]} for k in ("dM", "dC", "dD", "dg")}
    for i in range(3):
        d[f"initial_state[{i}]"] = {"uniform": [start[i] - E0_POS, start[i] + E0_POS]}
    for i in range(3, 6):
        d[f"initial_state[{i}]"] = {"uniform": [start[i] - E0_ATT, start[i] + E0_ATT]}
    d["disturbance.current_ned[0]"] = {"uniform": [-current, current]}
    d["disturbance.current_ned[1]"] = {"uniform": [-current, current]}
    d["disturbance.phase"] = {"uniform": [0.0, 2.0 * math.pi]}
    d["sensing.seed"] = {"integers": [1, 1_000_000]}
    return d


def runs_of(n, controllers, conditions):
    """[(label, experiment)] and their meta for ``conditions`` [(name, overrides,
    draws kwargs)] x controllers x n draws, through the sweep's own draws; in
    draw-major order (draw 0 of every condition first), so a study cut short
    has every condition at the same number of draws (``--report-partial``)."""
    from rov_bringup.experiment import draws as montecarlo
    from rov_bringup.experiment.spec import with_overrides
    from rov_bringup.experiment.sweep import couple_rate

    base, start = _base()
    specs = [montecarlo.parse_draws(draws_spec(start, **dkw), "<bench>") for _c, _o, dkw in conditions]
    runs, metas = [], []
    for i in range(n):
        seed = montecarlo.run_seed(MASTER_SEED, i)
        for (cname, ov, _dkw), spec in zip(conditions, specs):
            values = montecarlo.draw_values(spec, seed, base, "<bench>")
            for ctrl in controllers:
                run_ov = montecarlo.overrides_of(values, base, "<bench>", dict(ov))
                run_ov["controller"] = ctrl
                run_ov = couple_rate(run_ov, base)
                label = f"{cname}/{ctrl}/draw={i:04d}"
                exp = with_overrides(base, run_ov, "<bench>", f"run {label}: ")
                exp["name"] = label
                runs.append((label, exp))
                metas.append({"draw": i, "seed": seed, "draws": values, "condition": cname})
    return runs, metas


def conditions_for(parts, rates, latencies, base):
    out = []
    amp2 = [2.0 * a for a in base["disturbance"]["amplitude"]]
    if "grid" in parts:
        for r in rates:
            for lat in latencies:
                sens = dict(base["sensing"], rate_hz=r, latency=lat)
                out.append((f"{r:g}Hz_{lat * 1e3:g}ms", {"sensing": sens}, {}))
    if "current" in parts:
        for r, lat in ((50.0, 0.02), (10.0, 0.15)):
            sens = dict(base["sensing"], rate_hz=r, latency=lat)
            dist = dict(base["disturbance"], amplitude=amp2)
            out.append((f"current0.5_waves2x_{r:g}Hz_{lat * 1e3:g}ms",
                        {"sensing": sens, "disturbance": dist}, {"current": 0.3536}))
    if "thousand" in parts:   # the 1,000-run timing: realistic as shipped (50 Hz, 20 ms)
        out.append(("realistic_50Hz_20ms", {}, {}))
    if "tcmin" in parts:   # planned at the smallest feasible Tc (Tc 0.1 s is below every tc_min)
        for r, lat in ((50.0, 0.02), (10.0, 0.15)):
            sens = dict(base["sensing"], rate_hz=r, latency=lat)
            out.append((f"tc_min_{r:g}Hz_{lat * 1e3:g}ms",
                        {"sensing": sens, "tc": 0.1, "duration": 150.0}, {}))
    return out


def _q(v, f=np.median):
    v = [x for x in v if x is not None and math.isfinite(x)]
    return f(v) if v else None


def report(results, metas, exps, f_max, verbose=False):
    from rov_bringup.analysis.montecarlo import (after_conv, peak_thrust, saturation_s, success,
                                                 t_conv_rel)
    rows = {}
    for res, meta in zip(results, metas):
        ctrl = res.label.split("/")[1]
        rows.setdefault((meta["condition"], ctrl), []).append(res)
    print("| condition | controller | runs | success | T_conv/Tc in [0.8, 1.0] | "
          "steady RMS pos (median) | steady RMS att (median) | peak thrust / limit "
          "(median, max) | at a limit (median s) | errors |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (cond, ctrl), rs in rows.items():
        rr = [{"ok": r.ok, "metrics": r.metrics, "tc": exps[r.label].get("tc")} for r in rs]
        n = len(rr)
        k = sum(success(r) for r in rr)
        rel = [t_conv_rel(r) for r in rr]
        inside = sum(1 for x in rel if x is not None and 0.8 <= x <= 1.0)
        has_tc = any(x is not None for x in rel)
        pos = _q([after_conv(r, "position_norm") for r in rr if success(r)])
        att = _q([after_conv(r, "attitude") for r in rr if success(r)])
        pk = [peak_thrust(r) for r in rr]
        pk = [x / f_max for x in pk if x is not None]
        sat = _q([saturation_s(r) for r in rr])
        err = sum(1 for r in rs if not r.ok)
        if verbose:
            for r, d, x in zip(rs, rr, rel):
                m = r.metrics or {}
                c = m.get("convergence_s", {})
                lt = m.get("last_third", {}).get("max", {})
                print(f"  {r.label}: {r.message[:60]}; pose_ball {c.get('pose_ball')}, "
                      f"T_conv/Tc {x}, last third max |e| {lt.get('position_norm')}, "
                      f"att {lt.get('attitude')}", file=sys.stderr)
        print(f"| {cond} | {ctrl} | {n} | {k}/{n} = {k / n:.0%} | "
              + (f"{inside}/{n} = {inside / n:.0%}" if has_tc else "— (no Tc)") + " | "
              + (f"{pos * 100:.2f} cm" if pos is not None else "—") + " | "
              + (f"{att:.4f} rad" if att is not None else "—") + " | "
              + (f"{np.median(pk):.2f}, {max(pk):.2f}" if pk else "—") + " | "
              + (f"{sat:.1f}" if sat is not None else "—") + f" | {err} |")
    sys.stdout.flush()


_GRAPH = r"""
import json, sys, tempfile
from pathlib import Path
from rov_bringup.experiment.spec import load_experiment, with_overrides
from rov_bringup.graph.run import run_graph
exp = with_overrides(load_experiment("realistic"), {"duration": float(sys.argv[1]),
                                                    "controller": "robust_ptnftsmc"})
res = run_graph(exp, Path(tempfile.mkdtemp(prefix="bench_robust_graph_")) / "run", "bench")
print(json.dumps({"ok": res.ok, "message": res.message, "phases": res.phases,
                  "control_period": exp["control_period"]}))
"""


def graph_rate(duration):
    """The lockstep graph running realistic with robust_ptnftsmc (rov_bringup.graph.run,
    as ``rov-bringup run`` starts it, in its own process) -> (control steps per second
    of wall time between its first /clock and the simulator's end, CPU seconds of
    that process and every node it waited for, start and end included, per control
    step: an upper bound of the graph's CPU per step)."""
    import json
    import resource
    import subprocess
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = subprocess.run([sys.executable, "-c", _GRAPH, str(duration)], capture_output=True,
                       text=True, timeout=600)
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    ph = out["phases"] or {}
    if "sim_done" not in ph or "first_clock" not in ph:
        raise RuntimeError(f"graph run failed: {out['message']}")
    if not out["ok"]:   # e.g. the recorder lost messages on a loaded machine: the nodes ran
        print(f"note: the graph run reported: {out['message'][:160]}")
    steps = int(round(duration / out["control_period"]))
    cpu = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
    return steps / (ph["sim_done"] - ph["first_clock"]), cpu / steps


def speed(jobs, graph=True, repeat=3, graph_s=10.0):
    """One 60 s robust run of realistic: CPU by the compiled loop and by the Python
    step loop (the same compiled law in both; digests compared), beside a paper
    law's compiled run; the lockstep graph's control steps per second against the
    compiled run's, on wall clock and on CPU, with the load average.

    Every compiled figure is after a warm-up run in this process (numba's on-disk
    cache loaded, the kernels dispatched once), which is excluded and said so: it
    is paid once per process (a batch worker pays it once for all its runs), and
    the graph's own start-up is excluded the same way (its rate is counted from
    its first /clock). The compiled run is timed ``repeat`` times (median)."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import with_overrides
    from rov_bringup.step import loop
    from rov_bringup.step.memory import MemoryRows

    base, _ = _base()
    out = {}
    for ctrl, step, n in (("robust_ptnftsmc", "compiled", repeat), ("robust_ptnftsmc", "python", 1),
                          ("ptnftsmc", "compiled", repeat)):
        exp = with_overrides(base, {"controller": ctrl})
        g = resolved_gains(exp)
        w0 = time.perf_counter()
        loop.simulate(with_overrides(exp, {"duration": 1.0}), g, step=step)   # warm
        warm = time.perf_counter() - w0
        cpu, wall = [], []
        for _ in range(n):
            mem = MemoryRows(int(exp["duration"] / exp["control_period"]) + 2)
            t0, w0 = time.process_time(), time.perf_counter()
            loop.simulate(exp, g, memory=mem, step=step)
            cpu.append(time.process_time() - t0)
            wall.append(time.perf_counter() - w0)
        out[ctrl, step] = (statistics.median(cpu), statistics.median(wall), mem.digest(),
                           int(round(exp["duration"] / exp["control_period"])), warm)
    rc, rp, pc = (out["robust_ptnftsmc", "compiled"], out["robust_ptnftsmc", "python"],
                  out["ptnftsmc", "compiled"])
    print(f"one 60 s run of realistic, CPU: robust_ptnftsmc {rc[0]:.3f} s (compiled loop, "
          f"median of {repeat}; {rc[1]:.3f} s wall), {rp[0]:.2f} s (Python step loop; digests "
          f"{'identical' if rc[2] == rp[2] else 'DIFFERENT'}); ptnftsmc {pc[0]:.3f} s "
          f"(compiled loop): robust / ptnftsmc {rc[0] / pc[0]:.1f}x; warm-up excluded "
          f"(the first 1 s run in this process: {rc[4]:.2f} s wall, the JIT cache load)")
    if graph:
        load0 = os.getloadavg()[0]
        g_sps, g_cpu = graph_rate(graph_s)
        load1 = os.getloadavg()[0]
        us_graph = 1e6 / g_sps
        us_c, us_cc = rc[1] / rc[3] * 1e6, rc[0] / rc[3] * 1e6
        print(f"lockstep graph (realistic, robust_ptnftsmc, {graph_s:g} s, run_graph, control "
              f"steps between the first /clock and the simulator done): {g_sps:.0f} steps/s = "
              f"{us_graph:.0f} us per control step of wall time, {g_cpu * 1e6:.0f} us of CPU "
              f"(all its processes, start-up included: an upper bound); the compiled robust "
              f"run: {us_c:.1f} us per step of wall time, {us_cc:.1f} us of CPU")
        print(f"compiled robust run / lockstep graph: {us_graph / us_c:.0f}x on wall clock "
              f"(target >= 100x); the graph's wall per step / the compiled run's CPU per step "
              f"{us_graph / us_cc:.0f}x; the graph's CPU per step with its start-up / the "
              f"compiled CPU {g_cpu * 1e6 / us_cc:.0f}x (an overstatement: the start-up of its "
              f"processes over {graph_s:g} s of steps); load average "
              f"{load0:.1f} before the graph run, {load1:.1f} after (1 min, 2 cores; the graph "
              f"is several processes, so on a loaded machine it gets more of the cores than "
              f"the one compiled process: the wall ratio is the quiet-machine one only at "
              f"load < 2)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=10, help="draws per condition (the issue asks >= 200)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--parts", default="grid,current,speed")
    ap.add_argument("--rates", default="10,20,50")
    ap.add_argument("--latencies", default="0.02,0.08,0.15")
    ap.add_argument("--verbose", action="store_true", help="one line per run on stderr")
    ap.add_argument("--no-graph", action="store_true", help="speed: skip the lockstep graph run")
    ap.add_argument("--out", help="keep the runs' results here (default: a temporary folder)")
    ap.add_argument("--report-partial", metavar="DIR",
                    help="report the runs already in DIR/results.jsonl (a study cut short) "
                         "with the same arguments, and run nothing")
    a = ap.parse_args(argv)
    if a.runs < 1 or a.jobs < 1:
        ap.error("--runs and --jobs must be >= 1")
    from rov_bringup.batch.driver import run_batch
    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    parts = set(a.parts.split(","))
    base, _ = _base()
    f_max = float(ThrusterModel(load_vehicle(base["vehicle"]),
                                voltage=base["actuators"]["voltage"] or None).f_max[0])
    conds = conditions_for(parts, [float(x) for x in a.rates.split(",")],
                           [float(x) for x in a.latencies.split(",")], base)
    if conds:
        runs, metas = runs_of(a.runs, a.controllers.split(","), conds)
        if a.report_partial:
            from types import SimpleNamespace

            from rov_bringup.batch.results import read_results
            res = [SimpleNamespace(**d) for d in read_results(Path(a.report_partial))]
            keep = {r.label for r in res}
            pairs = [(r, m) for r, m in zip(runs, metas) if r[0] in keep]
            by = {r.label: r for r in res}
            res = [by[r[0]] for r, _m in pairs]
            print(f"partial report: {len(res)} of {len(runs)} runs in {a.report_partial}")
            report(res, [m for _r, m in pairs], dict(runs), f_max, a.verbose)
            return
        print(f"{len(runs)} runs ({len(conds)} conditions x {a.controllers} x {a.runs} draws), "
              f"{a.jobs} processes; the machine is shared", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(a.out) if a.out else Path(tmp) / "out"
            import resource
            load0 = os.getloadavg()
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.monotonic()
            res = run_batch(runs, out, jobs=a.jobs, bags="none",
                            stream=open("/dev/null", "w"))
            wall = time.monotonic() - t0
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)   # the workers, joined
            cpu = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
        order = {lab: i for i, (lab, _e) in enumerate(runs)}
        res = sorted(res, key=lambda r: order[r.label])
        print(f"wall {wall:.0f} s ({wall / len(runs) * 1000 / 60:.1f} min per 1,000 runs, "
              f"metrics included); the workers' CPU {cpu:.0f} s = {cpu / a.jobs / 60:.1f} min "
              f"on {a.jobs} free cores; load average before {load0[0]:.1f}, after "
              f"{os.getloadavg()[0]:.1f} (1 min); per run (median, wall): the run "
              f"{_q([r.info.get('run_wall_s') for r in res]):.3f} s, its metrics "
              f"{_q([r.info.get('metrics_wall_s') for r in res]):.3f} s; loops: "
              + ", ".join(f"{k} {v}" for k, v in sorted(
                  collections.Counter(r.info.get('step') for r in res).items())))
        report(res, metas, dict(runs), f_max, a.verbose)
    if "speed" in parts:
        speed(a.jobs, graph=not a.no_graph)


if __name__ == "__main__":
    main()
