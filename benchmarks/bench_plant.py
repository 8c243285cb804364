"""Cost of one RK4 step of the plant (target: >= 20,000 steps/s).

One step is four evaluations of the model (eqs. 1-2). Prints the fast
``Plant`` next to ``ReferencePlant`` (textbook 6x6 matrices, numpy) in the
same run, for the nominal plant and for one with uncertainty, a sinusoidal
disturbance and a water current.

    python benchmarks/bench_plant.py [--seconds S]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from rov_description import load_vehicle
from rov_description.model import Rzyx, VehicleModel
from rov_sim.plant import Disturbance, Plant, ReferencePlant, Uncertainty

TARGET = 20_000.0


def rate(plant_cls, seconds, **kw):
    """RK4 steps per second (best of a few repeats, each ~seconds/3)."""
    veh = load_vehicle()
    p = plant_cls(veh, dt=0.001, **kw)
    tau = np.array([20.0, 5.0, -3.0, 0.5, -0.4, 0.3])
    best = 0.0
    n = 200
    for _ in range(3):
        p.reset([0, 0, 0, 0.1, 0.2, 0.3], [0.3, 0.1, -0.1, 0.2, -0.2, 0.1])
        # grow n until one batch takes ~seconds/3
        while True:
            t0 = time.perf_counter()
            p.step(tau, n)
            dt = time.perf_counter() - t0
            if dt > seconds / 3 or n > 10_000_000:
                break
            n *= 2
            p.reset([0, 0, 0, 0.1, 0.2, 0.3], [0.3, 0.1, -0.1, 0.2, -0.2, 0.1])
        best = max(best, n / dt)
    return best


def eval_rate(fn, seconds):
    n = 1000
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > seconds / 3:
            return n / dt
        n *= 2


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.5, help="time per measurement")
    a = ap.parse_args(argv)
    full = dict(uncertainty=Uncertainty(dM=0.2, dC=0.2, dD=-0.2, dg=0.1),
                disturbance=Disturbance(constant=[1, 1, 1, 0, 0, 0], amplitude=[2] * 6,
                                        frequency_hz=[0.5] * 6, current_ned=[0.3, 0.1, 0]),
                saturate=True)
    print("RK4 steps per second (one step = 4 model evaluations), BlueROV2 Heavy set A")
    print(f"{'case':<40}{'Plant':>12}{'Reference':>12}{'ratio':>8}{'us/step':>10}")
    for name, kw in (("nominal", {}), ("uncertainty + disturbance + current", full)):
        fast = rate(Plant, a.seconds, **kw)
        ref = rate(ReferencePlant, a.seconds / 2, **kw)
        print(f"{name:<40}{fast:>12.0f}{ref:>12.0f}{fast / ref:>7.1f}x{1e6 / fast:>10.1f}"
              f"   target {TARGET:.0f}: {'met' if fast >= TARGET else 'NOT met'}")
    veh = load_vehicle()
    vm = VehicleModel(veh)
    R = Rzyx(0.1, 0.2, 0.3)
    nu = np.array([0.3, 0.1, -0.1, 0.2, -0.2, 0.1])
    tau = np.array([20.0, 5.0, -3.0, 0.5, -0.4, 0.3])
    args = (*R[2].tolist(), *nu.tolist(), *tau.tolist())
    f = eval_rate(lambda: vm.nu_dot_f(*args), a.seconds / 2)
    n = eval_rate(lambda: vm.nu_dot(R, nu, tau), a.seconds / 2)
    print(f"eq. (2) evaluations per second: VehicleModel.nu_dot_f {f:.0f}, "
          f"VehicleModel.nu_dot (numpy) {n:.0f} ({f / n:.1f}x)")


if __name__ == "__main__":
    main()
