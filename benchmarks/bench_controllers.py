"""Controller benchmarks, and the documented gain search for the baselines.

    python benchmarks/bench_controllers.py                 # cost of one step per controller
    python benchmarks/bench_controllers.py --gain-search   # the search recorded in
                                                           # rov_control/config/controllers.yaml

Step cost: ``Controller.compute`` (law + model terms of eq. 4 + bound) on states
taken from a closed-loop run of the paper's spiral (x0 of experiment B), so the
inputs are realistic. Printed in us/step and steps/s, with two baselines
measured in the same process: ``model.tau_earth`` alone (the model terms every
controller pays) and a straightforward numpy-vectorised PTNFTSMC (the
controller's own array path ``_law`` + tau_earth, i.e. without its float
fast path). Target: >= 20,000 steps/s for PTNFTSMC.

Gain search (Table 5 of the paper, the baselines' gains, was lost): each
candidate runs experiment C (spiral of eq. 36 from x0 = [20 10 -10 -10 10 10],
1 ms control period, plant = nominal model, 40 s = one turn of the spiral) and
is scored by ITAE = int t (|e_pos| + geodesic attitude error) dt. Candidates
whose peak |tau| exceeds PTNFTSMC's peak in the same experiment (the same
effort budget), or that do not converge (|e_pos| < 0.05 m and attitude < 0.05
rad by the end), are out. The grids and the fixed gains are in GRIDS below.
"""
from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

from rov_description import load_vehicle
from rov_description.frames import euler_to_quat, quat_angle_between
from rov_description.model import VehicleModel
from rov_control.controllers import default_params, load_controller
from rov_control.measurement import AttitudeUnwrapper, measurement_from_state
from rov_control.reference import make_trajectory
from rov_sim.plant import Plant, PlantDiverged

X0 = (20.0, 10.0, -10.0, -10.0, 10.0, 10.0)


def closed_loop(ctrl, vehicle, T=40.0, dt=1e-3, eta0=X0, record_states=False):
    """Spiral (eq. 36) from eta0; returns per-step time, position error norm,
    geodesic attitude error, |tau|_inf, and optionally the (meas, ref) pairs."""
    traj = make_trajectory("spiral36")
    plant = Plant(vehicle, dt=dt)
    plant.reset(np.array(eta0, dtype=float))
    unw = AttitudeUnwrapper(seed=eta0[3:])
    n = int(round(T / dt))
    ep = np.empty(n + 1)
    ea = np.empty(n + 1)
    tau_inf = np.empty(n + 1)
    states = []
    for k in range(n + 1):
        t = k * dt
        meas = measurement_from_state(plant.position, plant.quaternion, plant.nu, unw)
        ref = traj.sample(t)
        out = ctrl.compute(meas, ref)
        ep[k] = math.sqrt(float(out.e[:3] @ out.e[:3]))
        ea[k] = quat_angle_between(plant.quaternion, euler_to_quat(*ref.eta_d[3:]))
        tau_inf[k] = np.abs(out.tau).max()
        if record_states:
            states.append((meas, ref))
        if k < n:
            plant.step(out.tau)
    return np.arange(n + 1) * dt, ep, ea, tau_inf, states


def bench_steps(vehicle, n=20000):
    model = VehicleModel(vehicle)
    ref_ctrl = load_controller("ptnftsmc")(model, default_params("ptnftsmc"))
    _, _, _, _, states = closed_loop(ref_ctrl, vehicle, T=2.0, record_states=True)
    states = (states * (n // len(states) + 1))[:n]

    def timed(fn):
        fn(*states[0])
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for meas, ref in states:
                fn(meas, ref)
            best = min(best, (time.perf_counter() - t0) / n)
        return best

    rows = [("model.tau_earth only (baseline)",
             timed(lambda m, r: model.tau_earth(m.eta, m.eta_dot, r.eta_d_ddot)))]
    plain = load_controller("ptnftsmc")(model, default_params("ptnftsmc"))
    # the straightforward numpy-vectorised law: the tests' oracle, run as an outside
    # plugin's _law would be
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from law_oracles import oracle

    plain._law = oracle(plain)
    plain._kernel = None
    rows.append(("ptnftsmc, numpy-vectorised law (baseline)", timed(plain.compute)))
    for name in ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc"):
        c = load_controller(name)(model, default_params(name))
        rows.append((name, timed(c.compute)))
    base = rows[0][1]
    print(f"controller step cost, {n} steps from a closed-loop spiral run, best of 3")
    print(f"{'':44s} {'us/step':>8s} {'steps/s':>9s} {'x tau_earth':>11s}")
    for label, sec in rows:
        print(f"{label:44s} {sec * 1e6:8.1f} {1.0 / sec:9.0f} {sec / base:11.2f}")
    pt = dict(rows)["ptnftsmc"]
    print(f"PTNFTSMC: {1.0 / pt:.0f} steps/s (target >= 20000: {'met' if 1.0 / pt >= 20000 else 'NOT met'}); "
          f"speed-up over the numpy-vectorised law: {rows[1][1] / pt:.2f}x")


GRIDS = {
    # same sliding surface as PTNFTSMC (alpha, beta, p, q = 76, 11.5, 3, 0.5): the
    # comparison then isolates the reaching law; search the reaching gains
    "nftsmc": {"k1": [0.1, 0.3, 1.0, 3.0], "k2": [0.01, 0.05, 0.2, 0.5]},
    # p = 1.5, q = 0.5 fixed by the paper's 8 s estimate (eq. 38); search c
    "ftsmc": {"c": [0.5, 1.0, 2.0, 4.0, 8.0]},
    # same reaching law as PTNFTSMC (alpha, beta, p, q = k1, k2, p2, q2 = 0.4, 0.1,
    # 1.5, 0.5; Tc = 10 s as PTNFTSMC in experiment C; Cv as printed); search c
    "ptsmc": {"c": [0.5, 1.0, 2.0, 4.0, 8.0]},
}
FIXED = {
    "nftsmc": {"alpha": 76.0, "beta": 11.5, "p": 3.0, "q": 0.5},
    "ftsmc": {"p": 1.5, "q": 0.5},
    "ptsmc": {"Tc": 10.0, "alpha": 0.4, "beta": 0.1, "p": 1.5, "q": 0.5, "cv_mode": "paper"},
}


def score(ctrl, vehicle, T):
    try:
        t, ep, ea, tau_inf, _ = closed_loop(ctrl, vehicle, T=T)
    except PlantDiverged as exc:
        return None, str(exc)[:80]
    dt = t[1] - t[0]
    itae = float(np.sum(t * (ep + ea)) * dt)
    bad = np.nonzero((ep >= 0.05) | (ea >= 0.05))[0]
    t_conv = 0.0 if len(bad) == 0 else (math.inf if bad[-1] == len(t) - 1 else t[bad[-1] + 1])
    late = t > T - 10.0
    return dict(itae=itae, t_conv=t_conv, peak=float(tau_inf.max()),
                late_pos=float(ep[late].max()), late_att=float(ea[late].max())), ""


def gain_search(vehicle, T=40.0):
    model = VehicleModel(vehicle)
    ref, _ = score(load_controller("ptnftsmc")(model, default_params("ptnftsmc")), vehicle, T)
    budget = ref["peak"]
    print(f"ptnftsmc (paper gains): ITAE {ref['itae']:.2f}, converged at {ref['t_conv']:.2f} s, "
          f"peak |tau| {budget:.4g}, last 10 s: |e_pos| <= {ref['late_pos']:.2e} m, "
          f"attitude <= {ref['late_att']:.2e} rad")
    for name, grid in GRIDS.items():
        print(f"\n{name}: fixed {FIXED[name]}, effort budget peak |tau| <= {budget:.4g}")
        keys = list(grid)
        best = None
        for values in itertools.product(*(grid[k] for k in keys)):
            gains = {**FIXED[name], **dict(zip(keys, values))}
            ctrl = load_controller(name)(model, gains)
            r, err = score(ctrl, vehicle, T)
            label = ", ".join(f"{k}={v:g}" for k, v in zip(keys, values))
            if r is None:
                print(f"  {label:24s} diverged: {err}")
                continue
            ok = r["peak"] <= budget and math.isfinite(r["t_conv"])
            print(f"  {label:24s} ITAE {r['itae']:8.2f}  conv {r['t_conv']:6.2f} s  peak {r['peak']:9.4g}"
                  f"  late pos {r['late_pos']:.1e} att {r['late_att']:.1e}  {'' if ok else '(out)'}")
            if ok and (best is None or r["itae"] < best[1]["itae"]):
                best = (label, r)
        print(f"  -> chosen: {best[0] if best else 'none'}")
        sys.stdout.flush()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gain-search", action="store_true", help="run the baselines' gain search")
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args(argv)
    vehicle = load_vehicle("bluerov2_heavy")
    if args.gain_search:
        gain_search(vehicle)
    else:
        bench_steps(vehicle, args.steps)


if __name__ == "__main__":
    main()
