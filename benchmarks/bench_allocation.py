"""Thruster allocation: cost per call and agreement, compiled vs scipy.

Random wrenches: ``--n`` feasible ones (tau = B f, f uniform within the
limits) and ``--n`` infeasible ones (tau = B f * 1.5-3 with the LP confirming
max_scale < 1). For each: the compiled allocation (``alloc_kernel``, the one
the simulator runs; and through ``ThrusterModel.alloc`` / ``Actuators``) and
the library one (scipy.optimize.lsq_linear 'bvls' + numpy polish,
``alloc_reference``). Prints us/call, max |B f - tau| on the feasible set,
max differences compiled vs library, and the thrust envelope.

    python benchmarks/bench_allocation.py [--n 5000] [--voltage 16.0]
"""
from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from rov_description import load_vehicle
from rov_description.thrusters import ThrusterModel, alloc_kernel, alloc_scratch
from rov_sim.actuators import ActuatorConfig, Actuators
from rov_sim.sensing import OdometrySensor, SensingConfig

AXES = ("X", "Y", "Z", "K", "M", "N")


def per_call(fn, items, repeat=3):
    """Best-of-repeat mean cost per call of fn(item) over items, us."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for it in items:
            fn(it)
        best = min(best, (time.perf_counter() - t0) / len(items))
    return best * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5000, help="wrenches of each kind")
    ap.add_argument("--voltage", type=float, default=16.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    veh = load_vehicle()
    tm = ThrusterModel(veh, voltage=a.voltage)
    B, lo, hi = tm.B, tm.f_min, tm.f_max
    rng = np.random.default_rng(a.seed)
    feas = (B @ rng.uniform(lo, hi, (a.n, tm.n)).T).T
    infeas = []
    while len(infeas) < a.n:
        tau = B @ rng.uniform(lo, hi, tm.n) * rng.uniform(1.5, 3.0)
        if tm.max_scale(tau) < 1.0 - 1e-9:
            infeas.append(tau)
    infeas = np.array(infeas)
    print(f"allocation onto {tm.n} thrusters at {tm.voltage} V, limits [{lo[0]:.4g}, {hi[0]:.4g}] N; "
          f"{a.n} feasible + {a.n} infeasible random wrenches")

    al = tm.allocator
    x = np.empty(tm.n)
    st = np.empty(tm.n, np.int64)
    b = np.empty(6 + tm.n)
    kern = (lambda t: alloc_kernel(al.A, B, al.weights, t, lo, hi, x, st, b, al.tol, al.maxit))
    kern(feas[0])  # compile / load
    bc = alloc_scratch(tm.n)   # with room for the factorisations' cache
    kern_c = (lambda t: alloc_kernel(al.A, B, al.weights, t, lo, hi, x, st, bc, al.tol, al.maxit))
    act = Actuators(veh, ActuatorConfig(kind="thrusters", voltage=a.voltage, time_constant=0.1))
    for name, taus in (("feasible", feas), ("infeasible", infeas)):
        its = np.array([kern(t) for t in taus])
        fc = np.array([tm.alloc(t) for t in taus])
        t0 = time.perf_counter()
        fl = np.array([tm.alloc_reference(t) for t in taus])
        t_lib = (time.perf_counter() - t0) / len(taus) * 1e6
        t_k = per_call(kern, taus)
        t_kc = per_call(kern_c, taus)
        t_w = per_call(tm.alloc, taus)
        t_a = per_call(lambda t: act.step(t, 0.001), taus)
        inside = bool(np.all(fc >= lo) and np.all(fc <= hi) and np.all(fl >= lo) and np.all(fl <= hi))
        rc = np.abs(fc @ B.T - taus).max(axis=1)
        rl = np.abs(fl @ B.T - taus).max(axis=1)
        dtau = np.abs((fc - fl) @ B.T).max()
        df = np.abs(fc - fl).max()
        print(f"\n[{name}]")
        print(f"  compiled kernel (alloc_kernel)      {t_k:8.2f} us/call   iterations mean {its.mean():.2f}, max {its.max()}")
        print(f"  the same with its cache (alloc_scratch){t_kc:6.2f} us/call   (the call from Python "
              f"included)")
        print(f"  ThrusterModel.alloc (Python + kernel){t_w:7.2f} us/call")
        print(f"  Actuators.step (alloc, dead band, lag, B f){t_a:6.2f} us/call")
        print(f"  scipy lsq_linear bvls + polish      {t_lib:8.1f} us/call   ({t_lib / t_k:.0f}x the kernel)")
        print(f"  all forces within the limits: {inside}")
        print(f"  max |B f - tau|: compiled {rc.max():.2e}, library {rl.max():.2e}"
              + ("   (feasible: exact)" if name == "feasible" else
                 f"   (median compiled {np.median(rc):.3g})"))
        print(f"  compiled vs library: max |B f_c - B f_lib| {dtau:.2e}, max |f_c - f_lib| {df:.2e} N")

    t_adv = per_call(lambda _: act.advance(0.001), range(20000))
    print(f"\nActuators.advance (lag + B f, per RK4 step): {t_adv:.2f} us/call")
    t_as = per_call(lambda _: act.advance_steps(0.001, 20), range(5000))
    print(f"Actuators.advance_steps(0.001, 20) (one 20 ms control period): {t_as:.2f} us/call")
    sens = OdometrySensor(SensingConfig(), plant_dt=0.001)
    sens.reset(0)
    xs = np.zeros(13)
    xs[3] = 1.0
    k = iter(range(10**9))
    t_s = per_call(lambda _: sens.sample(next(k) * 1_000_000, xs), range(20000), repeat=1)
    print(f"OdometrySensor.sample per plant step (50 Hz of 1 kHz, noisy): {t_s:.2f} us/call")

    print("\nthrust envelope (LP, scipy HiGHS):")
    lim = tm.axis_limits()
    tmax = veh.tau_max
    box = tm.inscribed_box()
    print(f"  {'axis':4} {'min alone':>10} {'max alone':>10} {'Vehicle.tau_max':>16} {'alone/tau_max':>14} {'inscribed box':>14}")
    for k_, ax in enumerate(AXES):
        print(f"  {ax:4} {lim[k_, 0]:10.2f} {lim[k_, 1]:10.2f} {tmax[k_]:16.2f} {lim[k_, 1] / tmax[k_]:14.3f} {box[k_]:14.2f}")
    print(f"  surge and sway together at tau_max: {tm.max_scale(np.r_[tmax[:2], 0, 0, 0, 0]):.3f} of it")
    print(f"  inscribed box = {box[0] / min(-lim[0, 0], lim[0, 1]):.3f} of each axis' reach alone (all 64 vertices feasible)")
    n_bad = sum(not tm.feasible(np.array(sg) * tmax) for sg in itertools.product((-1.0, 1.0), repeat=6))
    worst = min(tm.max_scale(np.array(sg) * tmax) for sg in itertools.product((-1.0, 1.0), repeat=6))
    print(f"  Vehicle.tau_max box: {n_bad}/64 vertices infeasible; the worst reaches {worst:.3f} of its vertex")


if __name__ == "__main__":
    main()
