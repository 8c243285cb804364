"""robust_ptnftsmc on the loop a real vehicle gives, beside the paper's four laws.

    python benchmarks/bench_robust_loop.py [--runs N] [--first-draw K] [--jobs 2]
        [--controllers robust_ptnftsmc,ptnftsmc,nftsmc,ftsmc,ptsmc]
        [--parts grid,current,speed] [--rates 10,20,50] [--latencies 0.02,0.08,0.15]
        [--only CONDITIONS] [--draws K,K,...] [--set PATH=VALUE ...] [--gains NAME=VALUE,...]

A Monte Carlo on the ``realistic`` experiment (eight T200 at 16 V with their
0.1 s lag and dead band, noisy odometry, waves, a current; the batch engine,
metrics only, no bags) with, per draw (the same N draws for every controller
and condition: ``rov_bringup.experiment.draws`` seeds, master seed 2027; the
draws K .. K + N - 1 with ``--first-draw K``, 0 by default, so a block the
design was never measured on can check it):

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
tcmin    50 Hz / 20 ms and 10 Hz / 150 ms, and both with the current part's
         0.5 m/s current and 2x waves, with Tc = 0.1 s, below every smallest
         feasible Tc, so the law plans at tc_min (150 s runs): the peak
         thruster force there as a share of the limit (target 0.8-1.0) and the
         time at a limit (target 0); --plan-reserve sets the plan's
         feasibility_reserve. A plan table follows the main one: the peak
         share's median and range, the runs at a limit and their time there,
         and the realised peak over the plan's prediction at the planned T
         (robust_plan.peak_share from the draw's initial state), the ratio
         feasibility_reserve is sized for
corners  the stated ranges at their edges, where uniform draws seldom go: each model
         term's error one of -30 % and +30 % (choice), each initial position
         axis and Euler angle at +-4.6 m / +-0.577 rad (choice: 7.97 m,
         1 rad), each horizontal current component +-0.3536 m/s (0.5 m/s in
         one of the four diagonal directions), twice the waves; at every
         loop of the grid (--rates x --latencies; at 10 Hz, 20 and 80 ms are
         the same loop: the sample's age is rounded up to a period);
         --corners model,initial,current names the groups drawn at their ends
         (the others uniform, as in current)
thousand realistic as shipped (50 Hz / 20 ms), robust_ptnftsmc only, --runs
         draws (1000 for the target): the batch's wall time on --jobs local
         worker processes, their start, the runs and their metrics included,
         with the load average before and after (the per-run wall of the run
         and of its metrics, medians, beside)
speed    one robust run's CPU time by the compiled loop and by the Python
         step loop (the same compiled law), beside a paper law's compiled run;
         the compiled robust run against the lockstep graph running the same
         experiment (60 s, robust_ptnftsmc) in one script: CPU to CPU (the
         graph's: every process of it, the launcher/recorder, the fork server
         and the three nodes, from /proc/<pid>/stat over its steady state, sim
         time 5 s to 55 s; start-up and shutdown excluded) and wall to wall per
         control step, with the load average; the compiled run's CPU both as
         the whole ``simulate`` and as its compiled loop alone (the graph's
         steady state has no start-up either); then where the compiled step's
         time goes (benchmarks/step_split.py: the reference, the controller
         and the law's parts, the recording, the actuators, the RK4
         sub-steps, the sensing) and the bound: the ratio with the law at
         zero cost

Printed per condition and controller: success (||e_xyz|| <= 0.05 m and the
geodesic attitude error <= 0.05 rad from T_conv to the end, for >= 10 s:
analysis.montecarlo.success), the share of runs with T_conv/Tc in [0.8, 1.0]
(Tc: the one the run planned with, robust_ptnftsmc's plan.tc; the configured
one for the paper's laws), the steady RMS from convergence (median, on the
ball criterion), the peak thruster force as a share of its limit on the same
side (median, max), the time at a thruster limit (median, and the runs with
any), the runs that ended
in an error (e.g. the law's non-finite guard) and the runs re-run longer.

Runs long enough to test their own promise: a run whose Tc (the one it
planned; the configured one for a paper law with a Tc) plus the 10 s staying
window is longer than its duration cannot succeed whatever the law does, so it
is run again from the same experiment and seed (the same draws, the same
plan) for ceil(Tc + 10 s + 2 s) and judged on that run: its success, T_conv/Tc,
RMS, peaks. Every part that judges success, any condition, any controller. The
table's last column gives how many runs of the row needed it, their longer
duration, and the row's success as first run (e.g. at 60 s) beside, so the
rule hides nothing; the longer runs' results are kept in OUT/longer.

One cause at a time (``--draws``, ``--set``): the draws a report named, run
again with one experiment field changed in every run (e.g. ``--set
uncertainty.dM=0``: the plant's mass as the law's model, the rest of each
draw as drawn), the field paths and checks a sweep file's. docs/controllers.md,
"The corners across the grid", is made this way. ``--set sensing.timing=arrival``
runs every part on the controller node's loop on a vehicle, each sample used
latency old; the default (grid) rounds a latency of part of a period up to
whole periods (rov_sim.sensing; docs/controllers.md, "The sample's timing").

Targets (printed beside):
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



def _pct(k, n):
    """k of n as a share, to one decimal where a whole percent would round 199/200
    up to 100 % (or 1/200 down to 0 %)."""
    return f"{k / n:.0%}" if (100 * k) % n == 0 else f"{k / n:.1%}"

def _base():
    from rov_bringup.experiment.spec import load_experiment
    from rov_control.reference import make_trajectory

    exp = load_experiment("realistic")
    start = make_trajectory(exp["trajectory"], exp["trajectory_params"]).sample(0.0).eta_d
    return exp, np.asarray(start, float)


CORNERS = ("model", "initial", "current")


def draws_spec(start, current=0.1414, waves=1.0, amplitude=None, corners=()):
    """The sweep-file ``draws`` mapping of the benchmark (module docstring); the
    groups named in ``corners`` (of CORNERS: the model terms, the initial pose, the
    current) drawn at one of their two ends (``choice``) instead of between."""
    def dist(group):
        return "choice" if group in corners else "uniform"
    d = {f"uncertainty.{k}": {dist("model"): [-0.3, 0.3]} for k in ("dM", "dC", "dD", "dg")}
    for i in range(3):
        d[f"initial_state[{i}]"] = {dist("initial"): [start[i] - E0_POS, start[i] + E0_POS]}
    for i in range(3, 6):
        d[f"initial_state[{i}]"] = {dist("initial"): [start[i] - E0_ATT, start[i] + E0_ATT]}
    d["disturbance.current_ned[0]"] = {dist("current"): [-current, current]}
    d["disturbance.current_ned[1]"] = {dist("current"): [-current, current]}
    d["disturbance.phase"] = {"uniform": [0.0, 2.0 * math.pi]}
    d["sensing.seed"] = {"integers": [1, 1_000_000]}
    return d


def runs_of(n, controllers, conditions, first=0, only=None, sets=None):
    """[(label, experiment)] and their meta for ``conditions`` [(name, overrides,
    draws kwargs)] x controllers x n draws (draws ``first`` .. ``first`` + n - 1:
    a later block is draws nobody tuned on; ``only``, draw indices, in place of
    that block), through the sweep's own draws; in
    draw-major order (draw 0 of every condition first), so a study cut short
    has every condition at the same number of draws (``--report-partial``).
    ``sets`` {field path: value} (``--set``: a sweep file's paths, e.g.
    ``uncertainty.dM``, ``sensing.latency``) replaces the drawn or the
    condition's value in every run, checked by the schema like any field: one
    cause at a time on the same draws."""
    from rov_bringup.experiment import draws as montecarlo
    from rov_bringup.experiment.spec import with_overrides
    from rov_bringup.experiment.sweep import couple_rate

    base, start = _base()
    specs = [montecarlo.parse_draws(draws_spec(start, **dkw), "<bench>") for _c, _o, dkw in conditions]
    runs, metas = [], []
    for i in (sorted(only) if only is not None else range(first, first + n)):
        seed = montecarlo.run_seed(MASTER_SEED, i)
        for (cname, ov, _dkw), spec in zip(conditions, specs):
            values = montecarlo.draw_values(spec, seed, base, "<bench>")
            for ctrl in controllers:
                run_ov = montecarlo.overrides_of(values, base, "<bench>", dict(ov))
                if sets:
                    run_ov = montecarlo.overrides_of(sets, base, "<bench> --set", run_ov)
                run_ov["controller"] = ctrl
                run_ov = couple_rate(run_ov, base)
                label = f"{cname}/{ctrl}/draw={i:04d}"
                exp = with_overrides(base, run_ov, "<bench>", f"run {label}: ")
                exp["name"] = label
                runs.append((label, exp))
                metas.append({"draw": i, "seed": seed, "draws": values, "condition": cname})
    return runs, metas


def conditions_for(parts, rates, latencies, base, plan_reserve=None, gains=None,
                   corners=CORNERS):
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
    if "corners" in parts:    # the stated ranges' edges (module docstring), at every loop
        for r, lat in ((r, lat) for r in rates for lat in latencies):
            sens = dict(base["sensing"], rate_hz=r, latency=lat)
            dist = dict(base["disturbance"], amplitude=amp2)
            out.append((f"corners_{r:g}Hz_{lat * 1e3:g}ms",
                        {"sensing": sens, "disturbance": dist},
                        {"current": 0.3536, "corners": tuple(corners)}))
    if "thousand" in parts:   # the 1,000-run timing: realistic as shipped (50 Hz, 20 ms)
        out.append(("realistic_50Hz_20ms", {}, {}))
    if "tcmin" in parts:   # planned at the smallest feasible Tc (Tc 0.1 s is below every tc_min)
        for r, lat in ((50.0, 0.02), (10.0, 0.15)):
            sens = dict(base["sensing"], rate_hz=r, latency=lat)
            out.append((f"tc_min_{r:g}Hz_{lat * 1e3:g}ms",
                        {"sensing": sens, "tc": 0.1, "duration": 150.0}, {}))
        for r, lat in ((50.0, 0.02), (10.0, 0.15)):   # and with the strong current
            sens = dict(base["sensing"], rate_hz=r, latency=lat)
            dist = dict(base["disturbance"], amplitude=amp2)
            out.append((f"tc_min_current0.5_waves2x_{r:g}Hz_{lat * 1e3:g}ms",
                        {"sensing": sens, "disturbance": dist, "tc": 0.1, "duration": 150.0},
                        {"current": 0.3536}))
        if plan_reserve is not None:   # the plan's reserve other than the shipped one
            for _name, ov, _d in out[-4:]:
                ov["gains"] = {"feasibility_reserve": plan_reserve,
                               "time_scaling_reserve": plan_reserve}
    if gains:   # robust_ptnftsmc's gains other than the shipped ones, in every condition
        for _name, ov, _d in out:
            ov["gains"] = dict(ov.get("gains", {}), **gains)
    return out


def warm(runs):
    """One 0.5 s run of each controller's first run in ``runs``, as a batch worker runs
    it (``batch.run._run_one``: the compiled loop and the metrics' kernels)."""
    from rov_bringup.batch.run import _run_one
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import with_overrides

    seen = set()
    for label, exp in runs:
        if exp["controller"] not in seen:
            seen.add(exp["controller"])
            short = with_overrides(exp, {"duration": 0.5})
            _run_one(label, short, resolved_gains(short), None, "", bag=False)


#: s beyond the planned Tc and the staying window (STAY_S) in a re-run's duration: the
#: plan starts at the first sample and convergence is judged on the sampled error, so
#: a run that enters the ball exactly at its Tc still has its full staying window
RERUN_MARGIN_S = 2.0


def _tc_planned(r):
    """The Tc a result's run promised: robust_ptnftsmc's planned one (metrics
    tc_planned), else the configured one of a law with a Tc (the run's 'tc');
    None for a law without one or a run without metrics
    (analysis.montecarlo.tc_of)."""
    from rov_bringup.analysis.montecarlo import tc_of
    info = r.info if hasattr(r, "info") else vars(r)
    tc, _src = tc_of({"metrics": r.metrics, "tc": info.get("tc")})
    return tc


def fitting_duration(r, duration):
    """The duration (s) a run must have to test its own promise, when the one it
    ran (``duration``) is too short for it, else None: a run whose Tc (planned or
    configured, ``_tc_planned``) plus the staying window STAY_S is longer than
    ``duration`` cannot succeed however the law does, so it is run again for
    ceil(Tc + STAY_S + RERUN_MARGIN_S). Any condition, any controller."""
    from rov_bringup.analysis.montecarlo import STAY_S
    tc = _tc_planned(r)
    if tc is None or not math.isfinite(tc) or tc + STAY_S <= duration:
        return None
    return float(math.ceil(tc + STAY_S + RERUN_MARGIN_S))


def rerun_long(runs, res, out, jobs=1, stream=None):
    """The runs of ``res`` (results of ``runs`` [(label, experiment)], in the same
    order) whose Tc plus the staying window does not fit their duration
    (``fitting_duration``) run again from the same experiment and seed with a
    duration that fits (the same draws, so the same plan: the plan is made at
    the first step and does not read the duration), into ``out``. -> (the results
    to judge: each such run's longer result in its place, the others as they
    were; {label: (the first result, its duration, the longer duration)})."""
    from rov_bringup.batch.driver import run_batch
    from rov_bringup.experiment.spec import with_overrides

    again, first = [], {}
    for (label, exp), r in zip(runs, res):
        d = fitting_duration(r, float(exp["duration"]))
        if d is not None:
            again.append((label, with_overrides(exp, {"duration": d})))
            first[label] = (r, float(exp["duration"]), d)
    if not again:
        return list(res), {}
    longer = {r.label: r for r in run_batch(again, out, jobs=jobs, bags="none",
                                            stream=stream or open(os.devnull, "w"))}
    for label, (r0, _d0, _d) in first.items():
        t0, t1 = _tc_planned(r0), _tc_planned(longer[label])
        if t1 is None or abs(t1 - t0) > 1e-9 * max(1.0, abs(t0)):
            print(f"warning: {label}: the longer run planned Tc {t1} s, the first {t0} s",
                  file=sys.stderr)
    return [longer.get(r.label, r) for r in res], first


def _q(v, f=np.median):
    v = [x for x in v if x is not None and math.isfinite(x)]
    return f(v) if v else None


def report(results, metas, exps, f_max, verbose=False, first=None):
    """The tables of the study: ``results`` are the runs as judged (a run re-run
    longer, ``rerun_long``, by its longer run), ``first`` {label: (the first
    result, its duration, the longer one)} the runs re-run: their count and the
    success of the runs as first run are printed beside."""
    first = first or {}
    from rov_bringup.analysis.montecarlo import (after_conv, peak_share, peak_thrust,
                                                 saturation_s, success, t_conv_rel)
    rows, side = {}, {}
    for res, meta in zip(results, metas):
        ctrl = res.label.split("/")[1]
        rows.setdefault((meta["condition"], ctrl), []).append(res)
    print("| condition | controller | runs | success | T_conv/Tc in [0.8, 1.0] | "
          "steady RMS pos (median) | steady RMS att (median) | peak thrust / limit "
          "(median, max) | at a limit (median s) | errors | re-run longer (success as "
          "first run) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (cond, ctrl), rs in rows.items():
        # the Tc of the run's gains (run_task's "tc"; None for NFTSMC and FTSMC, which
        # have none), not the experiment's field, which every experiment carries
        rr = [{"ok": r.ok, "metrics": r.metrics,
               "tc": (r.info if hasattr(r, "info") else vars(r)).get("tc")} for r in rs]
        n = len(rr)
        k = sum(success(r) for r in rr)
        rel = [t_conv_rel(r) for r in rr]
        inside = sum(1 for x in rel if x is not None and 0.8 <= x <= 1.0)
        has_tc = any(x is not None for x in rel)
        pos = _q([after_conv(r, "position_norm") for r in rr if success(r)])
        att = _q([after_conv(r, "attitude") for r in rr if success(r)])
        # the peak as a share of the limit on its own side (reverse 40 N, forward 50 N)
        pk = [peak_share(r) for r in rr]
        pk = [x for x in pk if x is not None] or [x / f_max for x in map(peak_thrust, rr)
                                                   if x is not None]
        sats = [saturation_s(r) for r in rr]
        sat = _q(sats)
        nsat = sum(1 for x in sats if x is not None and x > 0.0)
        satmax = _q(sats, max)
        err = sum(1 for r in rs if not r.ok)
        rer = [first[r.label] for r in rs if r.label in first]
        k0 = sum(success({"ok": (first[r.label][0] if r.label in first else r).ok,
                          "metrics": (first[r.label][0] if r.label in first else r).metrics})
                 for r in rs)
        if rer:
            d0 = sorted({f"{x[1]:g}" for x in rer})
            longer = (f"{len(rer)}/{n} to {min(x[2] for x in rer):g}-{max(x[2] for x in rer):g} s "
                      f"({k0}/{n} = {_pct(k0, n)} at {', '.join(d0)} s)")
        else:
            longer = "0"
        if verbose:
            for r, d, x in zip(rs, rr, rel):
                m = r.metrics or {}
                c = m.get("convergence_s", {})
                lt = m.get("last_third", {}).get("max", {})
                print(f"  {r.label}: {r.message[:60]}; {m.get('duration_s', 0):.0f} s run, Tc "
                      f"{_tc_planned(r)}, pose_ball {c.get('pose_ball')}, "
                      f"T_conv/Tc {x}, last third max |e| {lt.get('position_norm')}, "
                      f"att {lt.get('attitude')}", file=sys.stderr)
        print(f"| {cond} | {ctrl} | {n} | {k}/{n} = {_pct(k, n)} | "
              + (f"{inside}/{n} = {_pct(inside, n)}" if has_tc else "— (no Tc)") + " | "
              + (f"{pos * 100:.2f} cm" if pos is not None else "—") + " | "
              + (f"{att:.4f} rad" if att is not None else "—") + " | "
              + (f"{np.median(pk):.2f}, {max(pk):.2f}" if pk else "—") + " | "
              + (f"{sat:.1f} ({nsat}/{n} runs > 0, max {satmax:.2f} s)" if sat is not None else "—")
              + f" | {err} | {longer} |")
        side[cond, ctrl] = (f"{k}/{n}" + (f" ({k0}/{n} as first run)" if rer else "") + (f", in [0.8, 1] {inside}/{n}" if has_tc else "")
                            + (f", {pos * 100:.2f} cm / {att:.4f} rad" if pos is not None
                               else "")
                            + (f", at a limit {sat:.1f} s" if sat is not None else ""))
    plan_table(rows, exps)
    ctrls = list(dict.fromkeys(c for _k, c in rows))
    if len(ctrls) > 1:   # the same draws side by side: success, T_conv/Tc, steady RMS, limit
        print()
        print("| condition | " + " | ".join(ctrls) + " |")
        print("|---|" + "---|" * len(ctrls))
        for cond in dict.fromkeys(k for k, _c in rows):
            print(f"| {cond} | " + " | ".join(side.get((cond, c), "—") for c in ctrls) + " |")
    sys.stdout.flush()


def _predicted_peak(exp, T):
    """The plan's predicted peak share for a run planned at T (robust_plan.peak_share),
    from the draw's initial state and the reference at 0 (without the first
    sample's noise and latency), at the profile's own duration: T / (1 + b) with
    the profile's clock on (time_scaling 'envelope', b = time_scaling_budget;
    robust_clock._profile_duration, the run's Tc below it), T without it. Before,
    it was taken at the promise T, which with the clock on is 1.1 x the profile:
    its prediction was low by about 1.1^2 and the ratio high by as much."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_control.controllers import Measurement, Reference, load_controller
    from rov_control.controllers import robust_plan as rp
    from rov_control.reference import make_trajectory
    from rov_description import model as M
    from rov_description.model import VehicleModel
    from rov_description.vehicle import load_vehicle_cached

    model = VehicleModel(load_vehicle_cached(exp.get("controller_vehicle") or exp["vehicle"]))
    ctrl = load_controller(exp["controller"])(model, resolved_gains(exp))
    s = make_trajectory(exp["trajectory"], exp["trajectory_params"]).sample(0.0)
    ref = Reference(np.asarray(s.eta_d, float), np.asarray(s.eta_d_dot, float),
                    np.asarray(s.eta_d_ddot, float))
    eta = np.asarray(exp["initial_state"], float)
    nu = np.asarray(exp["initial_velocity"], float)
    xi, xi_dot, pa = ctrl._errors(Measurement(eta, nu, M.J(eta) @ nu), ref)
    if ctrl.params["time_scaling"] == "envelope":
        from rov_control.controllers.robust_clock import _profile_duration
        T = _profile_duration(float(exp["tc"]), T, T / (1.0 + ctrl.params["time_scaling_budget"]))
    return float(rp.peak_share(T, xi, xi_dot, pa, model.P, ctrl._kv, math.inf))


def plan_table(rows, exps):
    """For the runs planned at the smallest feasible Tc (the tcmin part,
    robust_ptnftsmc): the realised peak thruster share (median and range), the
    runs that touch a limit and their time there, and the realised peak over
    the plan's prediction at the planned T (``_predicted_peak``; what
    feasibility_reserve must cover)."""
    from rov_bringup.analysis.montecarlo import peak_share, saturation_s
    keys = [(c, k) for c, k in rows if c.startswith("tc_min") and k == "robust_ptnftsmc"]
    if not keys:
        return
    print()
    print("| condition (planned at tc_min) | peak share median (range) | runs at a limit | "
          "time at a limit (median of those, max s) | realised / predicted peak median "
          "(range; > 1.43) |")
    print("|---|---|---|---|---|")
    for key in keys:
        pk, sat, ratio = [], [], []
        for r in rows[key]:
            p = peak_share({"metrics": r.metrics})
            if p is None:
                continue
            pk.append(p)
            sat.append(saturation_s({"metrics": r.metrics}) or 0.0)
            T = ((r.metrics or {}).get("tc_planned") or {}).get("value")
            if T and r.label in exps:
                pred = _predicted_peak(exps[r.label], T)
                if pred > 0.0:
                    ratio.append(p / pred)
        on = [x for x in sat if x > 0.0]
        print(f"| {key[0]} | " + (f"{np.median(pk):.2f} ({min(pk):.2f}-{max(pk):.2f})" if pk else "—")
              + f" | {len(on)}/{len(pk)} | "
              + (f"{np.median(on):.2f}, {max(on):.2f}" if on else "0") + " | "
              + (f"{np.median(ratio):.2f} ({min(ratio):.2f}-{max(ratio):.2f}; "
                 f"{sum(1 for x in ratio if x > 1.43)}/{len(ratio)})" if ratio else "—") + " |")


_GRAPH = r"""
import json, os, shutil, sys, tempfile, time
from pathlib import Path
from rov_bringup.experiment.spec import load_experiment, with_overrides
from rov_bringup.graph.run import run_graph

TICK = os.sysconf("SC_CLK_TCK")


def tree_cpu():
    # {pid: (comm, CPU s)} of this process (the launcher and recorder) and every process
    # below it (the fork server and the nodes it forked): /proc/<pid>/stat's utime + stime
    kids, stat = {}, {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            raw = open(f"/proc/{d}/stat").read()
        except OSError:
            continue
        comm = raw[raw.index("(") + 1:raw.rindex(")")]
        f = raw[raw.rindex(")") + 2:].split()
        kids.setdefault(int(f[1]), []).append(int(d))   # f[1]: ppid
        stat[int(d)] = (comm, (int(f[11]) + int(f[12])) / TICK)   # utime, stime
    out, todo = {}, [os.getpid()]
    while todo:
        p = todo.pop()
        if p in stat:
            out[p] = (name(p, stat[p][0]), stat[p][1])
        todo.extend(kids.get(p, ()))
    return out


def name(pid, comm):
    # a node's module (``python -m rov_sim.sim_node ...``: the fork server's title for it)
    if pid == os.getpid():
        return "launcher+recorder"
    try:
        argv = open(f"/proc/{pid}/cmdline").read().replace("\0", " ").split()
    except OSError:
        return comm
    if "-m" in argv[:-1]:
        return argv[argv.index("-m") + 1].rsplit(".", 1)[-1]
    return "fork_server" if any("forkserver" in a for a in argv) else comm


class Window:
    # run_graph's progress object: update(sim_t) every 0.05 s of the run's polling loop
    # with the latest recorded /clock. The CPU of the graph's processes is sampled once
    # sim time passes ``start`` and again at the last update before ``end``: the
    # steady state, start-up (imports, discovery, the kernels' cache load) and shutdown
    # excluded.
    def __init__(self, start, end):
        self.start, self.end, self.a, self.b = start, end, None, None

    def update(self, sim_t):
        if self.a is None and sim_t >= self.start:
            self.a = (time.monotonic(), sim_t, tree_cpu())
        elif self.a is not None and sim_t <= self.end:
            self.b = (time.monotonic(), sim_t, tree_cpu())

    def done(self):
        pass


duration = float(sys.argv[1])
exp = with_overrides(load_experiment("realistic"), {"duration": duration,
                                                    "controller": "robust_ptnftsmc"})
win = Window(float(sys.argv[2]), duration - float(sys.argv[2]))
tmp = tempfile.mkdtemp(prefix="bench_robust_graph_")
try:
    res = run_graph(exp, Path(tmp) / "run", "bench", progress=win)
finally:
    shutil.rmtree(tmp, ignore_errors=True)   # the run's bag and logs: not kept
w = None
if win.a is not None and win.b is not None:
    (wa, sa, ca), (wb, sb, cb) = win.a, win.b
    both = sorted(set(ca) & set(cb))
    w = {"wall_s": wb - wa, "sim_s": sb - sa,
         "cpu_s": {f"{cb[p][0]}[{p}]": cb[p][1] - ca[p][1] for p in both},
         "left_out": sorted(f"{c[p][0]}[{p}]" for c in (ca, cb) for p in set(c) - set(both))}
print(json.dumps({"ok": res.ok, "message": res.message, "phases": res.phases,
                  "control_period": exp["control_period"], "window": w}))
"""


def graph_rate(duration, skip):
    """The lockstep graph running realistic with robust_ptnftsmc (rov_bringup.graph.run,
    as ``rov-bringup run`` starts it, in its own process) -> dict: its control steps
    per second of wall time between its first /clock and the simulator's end
    (``sps``), and over the steady-state window from ``skip`` s of sim time to
    ``skip`` s before the end: wall and CPU per control step (``wall_us``,
    ``cpu_us``: the CPU of the launcher/recorder process and every process below
    it, the fork server and the three nodes, from /proc/<pid>/stat), per process
    (``cpu_by``); start-up and shutdown are outside the window. Also the
    start-to-end CPU of that process tree per step (``cpu_all_us``, from
    getrusage: start-up included, an upper bound)."""
    import json
    import resource
    import subprocess
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = subprocess.run([sys.executable, "-c", _GRAPH, str(duration), str(skip)],
                       capture_output=True, text=True, timeout=900)
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        out = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        raise RuntimeError(f"graph run failed (exit {r.returncode}): {r.stderr[-800:]}") from None
    ph = out["phases"] or {}
    if "sim_done" not in ph or "first_clock" not in ph or out["window"] is None:
        raise RuntimeError(f"graph run failed: {out['message']}")
    if not out["ok"]:   # e.g. the recorder lost messages on a loaded machine: the nodes ran
        print(f"note: the graph run reported: {out['message'][:160]}")
    cp = out["control_period"]
    steps = int(round(duration / cp))
    w = out["window"]
    w_steps = w["sim_s"] / cp
    cpu = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
    return {"sps": steps / (ph["sim_done"] - ph["first_clock"]),
            "wall_us": w["wall_s"] / w_steps * 1e6,
            "cpu_us": sum(w["cpu_s"].values()) / w_steps * 1e6,
            "cpu_by": {k: v / w_steps * 1e6 for k, v in w["cpu_s"].items()},
            "window": (w["sim_s"], w_steps, w["wall_s"]), "left_out": w["left_out"],
            "cpu_all_us": cpu / steps * 1e6}


def speed(jobs, graph=True, repeat=3, graph_s=60.0, graph_skip=5.0):
    """One 60 s robust run of realistic: CPU by the compiled loop and by the Python
    step loop (the same compiled law in both; digests compared), beside a paper
    law's compiled run; the lockstep graph's control steps per second against the
    compiled run's, on wall clock and on CPU, with the load average.

    Every compiled figure is after a warm-up run in this process (numba's on-disk
    cache loaded, the kernels dispatched once), which is excluded and said so: it
    is paid once per process (a batch worker pays it once for all its runs), and
    the graph's own start-up is excluded the same way (its CPU and wall per step
    are counted over sim time ``graph_skip`` to ``graph_s - graph_skip``:
    ``graph_rate``). The compiled run is timed ``repeat`` times (median)."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import with_overrides
    from rov_bringup.step import compiled, loop
    from rov_bringup.step.memory import MemoryRows

    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import step_split

    base, _ = _base()
    shipped = compiled._run_steps
    out = {}
    for ctrl, step, n in (("robust_ptnftsmc", "compiled", repeat), ("robust_ptnftsmc", "python", 1),
                          ("ptnftsmc", "compiled", repeat)):
        exp = with_overrides(base, {"controller": ctrl})
        g = resolved_gains(exp)
        w0 = time.perf_counter()
        loop.simulate(with_overrides(exp, {"duration": 1.0}), g, step=step)   # warm
        warm = time.perf_counter() - w0
        cpu, wall, lcpu = [], [], []
        for _ in range(n):
            mem = MemoryRows(int(exp["duration"] / exp["control_period"]) + 2)
            box = [0.0]   # the CPU inside the compiled loop's calls (step_split.loop_cpu)
            compiled._run_steps = step_split.loop_cpu(shipped, box)
            try:
                t0, w0 = time.process_time(), time.perf_counter()
                loop.simulate(exp, g, memory=mem, step=step)
                cpu.append(time.process_time() - t0)
                wall.append(time.perf_counter() - w0)
            finally:
                compiled._run_steps = shipped
            lcpu.append(box[0])
        out[ctrl, step] = (statistics.median(cpu), statistics.median(wall), mem.digest(),
                           int(round(exp["duration"] / exp["control_period"])), warm,
                           statistics.median(lcpu))
    rc, rp, pc = (out["robust_ptnftsmc", "compiled"], out["robust_ptnftsmc", "python"],
                  out["ptnftsmc", "compiled"])
    print(f"one 60 s run of realistic, CPU: robust_ptnftsmc {rc[0]:.3f} s (compiled loop, "
          f"median of {repeat}; {rc[1]:.3f} s wall), {rp[0]:.2f} s (Python step loop; digests "
          f"{'identical' if rc[2] == rp[2] else 'DIFFERENT'}); ptnftsmc {pc[0]:.3f} s "
          f"(compiled loop): robust / ptnftsmc {rc[0] / pc[0]:.1f}x; warm-up excluded "
          f"(the first 1 s run in this process: {rc[4]:.2f} s wall, the JIT cache load)")
    if graph:
        load0 = os.getloadavg()[0]
        g = graph_rate(graph_s, graph_skip)
        load1 = os.getloadavg()[0]
        us_c, us_cc = rc[1] / rc[3] * 1e6, rc[0] / rc[3] * 1e6
        sim_w, n_w, wall_w = g["window"]
        print(f"lockstep graph (realistic, robust_ptnftsmc, a {graph_s:g} s run by run_graph in "
              f"its own process): {g['sps']:.0f} control steps/s from its first /clock to the "
              f"simulator's end; steady state, sim time {graph_skip:g} s to "
              f"{graph_s - graph_skip:g} s ({n_w:.0f} steps in {wall_w:.1f} s of wall time; "
              f"start-up and shutdown excluded): {g['wall_us']:.0f} us of wall time and "
              f"{g['cpu_us']:.0f} us of CPU per control step, all its processes ("
              + ", ".join(f"{k} {v:.0f}" for k, v in sorted(g["cpu_by"].items(),
                                                          key=lambda kv: -kv[1]))
              + " us)" + (f"; not in both samples, left out: {', '.join(g['left_out'])}"
                          if g["left_out"] else "")
              + f"; start to end, start-up included: {g['cpu_all_us']:.0f} us of CPU per step")
        us_cl = rc[5] / rc[3] * 1e6
        print(f"the compiled robust run (this process, warm-up excluded): {us_cc:.1f} us of CPU "
              f"and {us_c:.1f} us of wall time per control step, the whole simulate "
              f"(make_cores, the plan, the loop, the rows kept); the loop alone (its calls, "
              f"the plan in the first step included) {us_cl:.1f} us of CPU")
        print(f"compiled robust run / lockstep graph, steady state: {g['cpu_us'] / us_cc:.0f}x "
              f"CPU to CPU ({g['cpu_us'] / us_cl:.0f}x with the compiled loop alone, its "
              f"steady state as the graph's), {g['wall_us'] / us_c:.0f}x on wall clock "
              f"(target >= 100x); load average {load0:.1f} before the graph run, {load1:.1f} "
              f"after (1 min, 2 cores, shared)")
    # where the compiled step's time goes (benchmarks/step_split.py), and the bound
    sp = step_split.split("realistic", "robust_ptnftsmc", repeat=repeat, quiet=True)
    step_split.report(sp, "realistic", "robust_ptnftsmc")
    if graph:
        tot = sum(sp["top"].values())
        zero = tot - sp["top"]["law"]
        print(f"the bound: with the law at zero cost the compiled loop would take "
              f"{zero / tot:.0%} of its time, {zero / tot * us_cl:.1f} us of CPU per step: "
              f"{g['cpu_us'] / (zero / tot * us_cl):.0f}x the lockstep graph CPU to CPU "
              f"(against {g['cpu_us'] / us_cl:.0f}x with the law); the paper law's compiled "
              f"run, the whole simulate: {g['cpu_us'] / (pc[0] / pc[3] * 1e6):.0f}x")


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog="Runs long enough to test their own promise: a run whose Tc (planned, or a "
               "paper law's configured one) plus the 10 s staying window does not fit its "
               "duration is run again from the same seed (the same plan) for ceil(Tc + 10 s + "
               "2 s) and judged on that; the table's last column counts those runs and gives "
               "the success as first run beside.")
    ap.add_argument("--runs", type=int, default=10, help="draws per condition (the issue asks >= 200)")
    ap.add_argument("--first-draw", type=int, default=0, metavar="K",
                    help="the draws K .. K + RUNS - 1 of the master seed (default 0): a block "
                         "of draws the design was not measured on, for an independent check")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--parts", default="grid,current,speed")
    ap.add_argument("--rates", default="10,20,50")
    ap.add_argument("--latencies", default="0.02,0.08,0.15")
    ap.add_argument("--only", metavar="NAMES",
                    help="run only these conditions of --parts (comma-separated names as "
                         "printed, e.g. 50Hz_20ms,10Hz_150ms)")
    ap.add_argument("--plan-reserve", type=float, default=None,
                    help="tcmin: the plan's reserve, feasibility_reserve and "
                         "time_scaling_reserve (default: the shipped gains)")
    ap.add_argument("--gains", metavar="NAME=VALUE,...",
                    help="robust_ptnftsmc's gains other than the shipped ones, in every "
                         "condition (with --controllers robust_ptnftsmc; values as YAML, "
                         "e.g. time_scaling=none,time_scaling_share=0.8)")
    ap.add_argument("--draws", metavar="K,K,...",
                    help="only these draws (indices of the master seed's draws, e.g. the "
                         "failing ones a report named), in place of --runs / --first-draw")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="an experiment field set in every run after the draws (a sweep "
                         "file's path, the value as YAML, e.g. uncertainty.dM=0, "
                         "sensing.latency=0.05, 'disturbance.amplitude=[0,0,0,0.6,1.2,0.4]'); "
                         "repeatable: one cause at a time on the same draws")
    ap.add_argument("--corners", default=",".join(CORNERS), metavar="GROUPS",
                    help="corners: the groups drawn at their ends, of "
                         f"{','.join(CORNERS)} (default: all; the others uniform between)")
    ap.add_argument("--verbose", action="store_true", help="one line per run on stderr")
    ap.add_argument("--no-graph", action="store_true", help="speed: skip the lockstep graph run")
    ap.add_argument("--out", help="keep the runs' results here (default: a temporary folder)")
    ap.add_argument("--report-partial", metavar="DIR",
                    help="report the runs already in DIR/results.jsonl (a study cut short) "
                         "with the same arguments, and run nothing; DIR,DIR,...: the runs of "
                         "several studies together (e.g. robust_ptnftsmc's and the paper "
                         "laws', run apart on the same draws)")
    a = ap.parse_args(argv)
    if a.first_draw < 0:
        ap.error(f"--first-draw = {a.first_draw}: must be >= 0")
    if a.runs < 1 or a.jobs < 1:
        ap.error("--runs and --jobs must be >= 1")
    if a.plan_reserve is not None and not 0.0 <= a.plan_reserve < 1.0:
        ap.error(f"--plan-reserve = {a.plan_reserve}: must be in [0, 1)")
    gains = {}
    for item in (a.gains.split(",") if a.gains else []):
        k, eq, v = item.partition("=")
        if not eq or not k:
            ap.error(f"--gains: '{item}' must be NAME=VALUE")
        import yaml
        gains[k.strip()] = yaml.safe_load(v)
    only = None
    if a.draws:
        try:
            only = sorted({int(x) for x in a.draws.split(",") if x.strip()})
        except ValueError:
            ap.error(f"--draws {a.draws}: draw indices >= 0, comma-separated")
        if not only or only[0] < 0:
            ap.error(f"--draws {a.draws}: draw indices >= 0, comma-separated")
    sets = {}
    for item in a.set:
        k, eq, v = item.partition("=")
        if not eq or not k.strip():
            ap.error(f"--set: '{item}' must be PATH=VALUE")
        import yaml
        sets[k.strip()] = yaml.safe_load(v)
    if gains and set(a.controllers.split(",")) != {"robust_ptnftsmc"}:
        ap.error("--gains: robust_ptnftsmc's gains: use it with --controllers robust_ptnftsmc")
    from rov_bringup.analysis.montecarlo import STAY_S
    from rov_bringup.batch.driver import run_batch
    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    parts = set(a.parts.split(","))
    base, _ = _base()
    f_max = float(ThrusterModel(load_vehicle(base["vehicle"]),
                                voltage=base["actuators"]["voltage"] or None).f_max[0])
    corners = tuple(g for g in a.corners.split(",") if g)
    if set(corners) - set(CORNERS):
        ap.error(f"--corners {a.corners}: groups of {','.join(CORNERS)} (comma-separated)")
    conds = conditions_for(parts, [float(x) for x in a.rates.split(",")],
                           [float(x) for x in a.latencies.split(",")], base, a.plan_reserve,
                           gains, corners)
    if a.only:
        names = a.only.split(",")
        unknown = sorted(set(names) - {c[0] for c in conds})
        if unknown:
            ap.error(f"--only {','.join(unknown)}: not a condition of --parts {a.parts} "
                     f"(these are: {', '.join(c[0] for c in conds)})")
        conds = [c for c in conds if c[0] in names]
    if conds:
        from rov_bringup.experiment.spec import ExperimentError
        try:
            runs, metas = runs_of(a.runs, a.controllers.split(","), conds, a.first_draw,
                                  only, sets)
        except ExperimentError as exc:   # a --set path or value the schema refuses
            ap.error(f"--set: {exc}")
        if only is not None:
            print(f"draws {','.join(map(str, only))} only" + (
                f"; set in every run: {', '.join(f'{k}={v}' for k, v in sets.items())}"
                if sets else ""))
        elif sets:
            print(f"set in every run: {', '.join(f'{k}={v}' for k, v in sets.items())}")
        if a.report_partial:
            from types import SimpleNamespace

            from rov_bringup.batch.results import read_results
            res = [SimpleNamespace(**d) for d in read_results(Path(a.report_partial))
                   ] if "," not in a.report_partial else [
                SimpleNamespace(**d) for part in a.report_partial.split(",")
                for d in read_results(Path(part))]
            keep = {r.label for r in res}
            # whole draws only: draws 0..k-1, each run of every condition and controller
            # present (the runs go in draw-major order, so a study cut short has them)
            k = next((m["draw"] for r, m in zip(runs, metas) if r[0] not in keep),
                     a.first_draw + a.runs)
            pairs = [(r, m) for r, m in zip(runs, metas) if r[0] in keep and m["draw"] < k]
            by = {r.label: r for r in res}
            res = [by[r[0]] for r, _m in pairs]
            print(f"partial report: draws {a.first_draw}-{k - 1} of every condition and controller, "
                  f"{len(res)} of {len(runs)} runs ({len(keep) - len(res)} runs of later "
                  f"draws in {a.report_partial} left out)")
            first = {}
            for part in a.report_partial.split(","):   # the runs re-run longer (rerun_long)
                if (Path(part) / "longer" / "results.jsonl").exists():
                    by_l = {d["label"]: SimpleNamespace(**d)
                            for d in read_results(Path(part) / "longer")}
                    exp_of = dict(runs)
                    for i, r in enumerate(res):
                        if r.label in by_l:
                            first[r.label] = (r, float(exp_of[r.label]["duration"]),
                                              float(by_l[r.label].metrics["duration_s"]))
                            res[i] = by_l[r.label]
            report(res, [m for _r, m in pairs], dict(runs), f_max, a.verbose, first)
            return
        print(f"{len(runs)} runs ({len(conds)} conditions x {a.controllers} x {a.runs} draws), "
              f"{a.jobs} processes; the machine is shared", flush=True)
        if a.jobs > 1:
            # numba's on-disk cache is keyed by the sources: after a change, each of the
            # workers would compile the same kernels at once (minutes of CPU each). One
            # short run per controller here compiles or loads them once; the workers then
            # load the cache. Printed apart, not in the batch's wall time.
            w0 = time.monotonic()
            warm(runs)
            print(f"kernels compiled or loaded in this process first (one 0.5 s run per "
                  f"controller, so the {a.jobs} workers load numba's cache instead of each "
                  f"compiling): {time.monotonic() - w0:.1f} s, not in the figures below",
                  flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(a.out) if a.out else Path(tmp) / "out"
            import resource
            load0 = os.getloadavg()
            def cpu_now():   # this process and its workers, joined (--jobs 1: in here)
                return sum(r.ru_utime + r.ru_stime for r in (
                    resource.getrusage(resource.RUSAGE_SELF),
                    resource.getrusage(resource.RUSAGE_CHILDREN)))
            c0 = cpu_now()
            t0 = time.monotonic()
            res = run_batch(runs, out, jobs=a.jobs, bags="none",
                            stream=open("/dev/null", "w"))
            wall = time.monotonic() - t0
            cpu = cpu_now() - c0
            order = {lab: i for i, (lab, _e) in enumerate(runs)}
            res = sorted(res, key=lambda r: order[r.label])
            t1 = time.monotonic()
            judged, first = rerun_long(runs, res, out / "longer", jobs=a.jobs)
            wall_l = time.monotonic() - t1
        print(f"wall {wall:.0f} s ({wall / len(runs) * 1000 / 60:.1f} min per 1,000 runs, "
              f"metrics included); the CPU of this process and its workers {cpu:.0f} s = "
              f"{cpu / a.jobs / 60:.1f} min on {a.jobs} free core(s); load average before {load0[0]:.1f}, after "
              f"{os.getloadavg()[0]:.1f} (1 min); per run (median, wall): the run "
              f"{_q([r.info.get('run_wall_s') for r in res]):.3f} s, its metrics "
              f"{_q([r.info.get('metrics_wall_s') for r in res]):.3f} s; loops: "
              + ", ".join(f"{k} {v}" for k, v in sorted(
                  collections.Counter(r.info.get('step') for r in res).items())))
        print(f"re-run longer (Tc + {STAY_S:g} s of staying did not fit the run): {len(first)} "
              f"of {len(runs)} runs, {wall_l:.0f} s of wall time, not in the figure above")
        report(judged, metas, dict(runs), f_max, a.verbose, first)
    if "speed" in parts:
        speed(a.jobs, graph=not a.no_graph)


if __name__ == "__main__":
    main()
