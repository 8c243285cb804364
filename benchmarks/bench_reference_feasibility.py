"""Is the reference itself within the thrusters' reach? (docs/sim.md)

For a reference eta_d(t) the wrench that makes the nominal vehicle follow it
exactly is tau_ref = M nu_dot_d + C(nu_d) nu_d + D(nu_d) nu_d + g(eta_d)
(eq. 2, ``rov_description.model.reference_wrench``, analytic nu_dot_d from the
trajectory's eta_d_ddot; still water). Each sample is checked against the
eight T200's envelope at the given voltage (``ThrusterModel.feasible``: the
allocation realises it to 1e-6 N / N m), and a tenth of the samples also by
the exact linear program (``max_scale(tau_ref) >= 1``, scipy HiGHS) to show
the two agree. Prints, per reference:

* the peak |tau_ref| per axis X Y Z (N) K M N (N m), next to the thrusters'
  reach of that axis alone (``axis_limits``);
* the share of time tau_ref is beyond the envelope (samples on a uniform
  grid, so a share of samples is a share of time);
* for eq. (36) on a slower clock (``spiral36_slowed``, time_scale s): the
  same for a few s, and the largest s at which the reference is feasible
  100 % of the time (bisection on s over the grid below, to 1e-4), with the
  least LP margin min_k max_scale(tau_ref,k) there.

Horizon: eq. (36)'s own clock t' over [0, T'] (default T' = 60 s, the
paper's run: the whole path the paper flies, a run of 60/s s at time_scale
s), sampled every dt' = 0.01 s of t'. The helix at speed factor k:
angular_rate and depth_rate k times those of eq. (36)'s x, y, z
(0.05 pi rad/s, -0.25 m/s; radius 5 m), over 60 s at 0.01 s.

    python benchmarks/bench_reference_feasibility.py [--voltage 16] [--horizon 60]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from rov_control.reference import make_trajectory
from rov_description import load_vehicle
from rov_description.model import reference_wrench
from rov_description.thrusters import ThrusterModel

AXES = ("X", "Y", "Z", "K", "M", "N")


def sampled(traj, t):
    S = [traj.sample(x) for x in t]
    return (np.array([s.eta_d for s in S]), np.array([s.eta_d_dot for s in S]),
            np.array([s.eta_d_ddot for s in S]))


def tau_ref(veh, name, params, t):
    return reference_wrench(veh, *sampled(make_trajectory(name, params), t))


def beyond(tm, tau) -> np.ndarray:
    """Per row: True where no thruster forces within the limits give tau."""
    return np.array([not tm.feasible(x) for x in tau])


class Envelope:
    """The envelope as half-spaces, for many samples at once: the convex hull
    (scipy.spatial.ConvexHull, Qhull) of the 2^n corner wrenches B f,
    f_i in {f_min, f_max}; tau is reachable iff n_j . tau <= h_j for every
    facet (tol 1e-9). Used for the all-phases sweep (160 000 samples per
    time_scale), where the per-sample allocation would take ~30 s; checked
    against ``ThrusterModel.feasible`` on every sample of eq. (36) below."""

    def __init__(self, tm):
        import itertools

        from scipy.spatial import ConvexHull

        F = np.array(list(itertools.product(*zip(tm.f_min, tm.f_max))))
        eq = ConvexHull(F @ tm.B.T).equations          # n . x + c <= 0 inside
        self.eq = np.unique(np.round(eq, 12), axis=0)

    def beyond(self, tau) -> np.ndarray:
        return (tau @ self.eq[:, :6].T + self.eq[:, 6] > 1e-9).any(axis=1)


def eq36_phases(s, n=400):
    """eq. (36) at time_scale s on the torus of its two phases: the demand
    depends on t' only through alpha = 0.05 pi t' (the circle) and
    beta = t' mod 2 pi (phi_d = theta_d = t'); w / 1 is irrational, so a long
    enough run comes arbitrarily close to every (alpha, beta). Positions do
    not enter tau_ref. -> (eta_d, eta_d_dot, eta_d_ddot) on an n x n grid."""
    w = 0.05 * math.pi
    al, be = np.meshgrid(np.linspace(0, 2 * math.pi, n, endpoint=False),
                         np.linspace(0, 2 * math.pi, n, endpoint=False))
    al, be = al.ravel(), be.ravel()
    z, o = np.zeros_like(al), np.ones_like(al)
    eta = np.stack([5 * np.cos(al) + 5, 5 * np.sin(al) + 5, z, be, be, -0.25 * o], axis=1)
    deta = s * np.stack([-5 * w * np.sin(al), 5 * w * np.cos(al), -0.25 * o, o, o, z], axis=1)
    dd = s * s * np.stack([-5 * w * w * np.cos(al), -5 * w * w * np.sin(al), z, z, z, z], axis=1)
    return eta, deta, dd


def bisect(infeasible, lo=0.05, hi=1.0, tol=1e-4):
    """The largest s in [lo, hi] with infeasible(s) False (the demand grows with s)."""
    assert not infeasible(lo), f"even time_scale {lo} is infeasible"
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if infeasible(mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


def row(label, tau, out, extra=""):
    pk = np.abs(tau).max(axis=0)
    return (f"{label:<34}" + "".join(f"{v:8.1f}" for v in pk)
            + f"  {100 * out.mean():6.2f} %{extra}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voltage", type=float, default=16.0)
    ap.add_argument("--vehicle", default="bluerov2_heavy")
    ap.add_argument("--horizon", type=float, default=60.0, help="T' of eq. (36)'s clock, s")
    ap.add_argument("--dt", type=float, default=0.01, help="grid step of t', s")
    a = ap.parse_args(argv)
    t_start = time.perf_counter()
    veh = load_vehicle(a.vehicle)
    tm = ThrusterModel(veh, voltage=a.voltage)
    lim = tm.axis_limits()
    print(f"{veh.name}, 8 T200 at {tm.voltage:g} V: f in [{tm.f_min[0]:.4g}, {tm.f_max[0]:.4g}] N")
    print("reach of each axis alone (axis_limits), X Y Z [N] K M N [N m]: "
          + ", ".join(f"{AXES[k]} +-{min(-lim[k, 0], lim[k, 1]):.1f}" for k in range(6)))
    hdr = (f"{'reference':<34}" + "".join(f"{'|' + ax + '|':>8}" for ax in AXES)
           + "  beyond envelope")
    tg = np.arange(0.0, a.horizon + 0.5 * a.dt, a.dt)        # eq. (36)'s clock t'

    print(f"\npeak required wrench |tau_ref| (N, N m) and share of time beyond the envelope; "
          f"t' in [0, {a.horizon:g}] s every {a.dt:g} s")
    print(hdr)
    tau36 = tau_ref(veh, "spiral36", None, tg)
    out36 = beyond(tm, tau36)
    sub = slice(None, None, 10)
    lp = np.array([tm.max_scale(x) < 1.0 - 1e-9 for x in tau36[sub]])
    print(row("spiral36 (eq. 36)", tau36, out36,
              f"   (LP on every 10th sample: {100 * lp.mean():.2f} %, "
              f"agrees on {int((lp == out36[sub]).sum())}/{lp.size})"))

    w0, vz0 = 0.05 * math.pi, -0.25
    for k in (0.25, 0.5, 0.75, 1.0, 1.25):
        tau = tau_ref(veh, "helix", {"angular_rate": k * w0, "depth_rate": k * vz0}, tg)
        print(row(f"helix x{k:g} ({5 * k * w0:.3g} m/s, {abs(k * vz0):.3g} m/s)", tau,
                  beyond(tm, tau)))

    def slowed(s):
        # the same t' grid: t = t'/s, so the share of samples is the share of time
        tau = tau_ref(veh, "spiral36_slowed", {"time_scale": s}, tg / s)
        return tau, beyond(tm, tau)

    for s in (1.0, 0.75, 0.5, 0.4, 0.3, 0.25, 0.2):
        tau, out = slowed(s)
        print(row(f"spiral36_slowed s={s:g} ({a.horizon / s:g} s)", tau, out))

    # the largest s with no sample beyond, over the paper's 60 s path
    lo, hi = bisect(lambda s: slowed(s)[1].any())
    tau_lo, _ = slowed(lo)
    margin = min(tm.max_scale(x) for x in tau_lo[::5])
    _, out_hi = slowed(hi)
    print(f"\nlargest time_scale with eq. (36) feasible 100 % of the time over t' in "
          f"[0, {a.horizon:g}] s: s = {lo:.5f} "
          f"(least LP margin there, every 5th sample: {margin:.4f}; at s = {hi:.5f}: "
          f"{100 * out_hi.mean():.3f} % beyond)")
    env = Envelope(tm)
    agree = int((env.beyond(tau36) == out36).sum())
    print(f"half-space envelope ({env.eq.shape[0]} facets) vs ThrusterModel.feasible on the "
          f"{out36.size} samples of eq. (36): agree on {agree}")
    tg4 = np.arange(0.0, 4 * a.horizon + 0.5 * a.dt, a.dt)
    tau4 = tau_ref(veh, "spiral36_slowed", {"time_scale": lo}, tg4 / lo)
    print(f"the same s over t' in [0, {4 * a.horizon:g}] s: "
          f"{100 * env.beyond(tau4).mean():.3f} % beyond (the 60 s answer is the horizon's)")
    # every phase: a run of any length
    lo2, hi2 = bisect(lambda s: env.beyond(reference_wrench(veh, *eq36_phases(s))).any())
    tau_ph = reference_wrench(veh, *eq36_phases(lo2))
    margin2 = min(tm.max_scale(x) for x in tau_ph[np.argsort(
        (tau_ph @ env.eq[:, :6].T + env.eq[:, 6]).max(axis=1))[-20:]])
    print(f"largest time_scale feasible at every phase of eq. (36) (400 x 400 grid of "
          f"(0.05 pi t', t' mod 2 pi), i.e. a run of any length): s = {lo2:.5f} "
          f"(least LP margin of the 20 tightest samples: {margin2:.4f}; "
          f"at s = {hi2:.5f}: {100 * env.beyond(reference_wrench(veh, *eq36_phases(hi2))).mean():.4f} % "
          f"of the phases beyond)")
    for s_ in (0.5, 0.25):
        tau_s = reference_wrench(veh, *eq36_phases(s_))
        marg = min(tm.max_scale(x) for x in tau_s[np.argsort(
            (tau_s @ env.eq[:, :6].T + env.eq[:, 6]).max(axis=1))[-20:]])
        print(f"  time_scale {s_:g}: every phase feasible: {not env.beyond(tau_s).any()}, "
              f"least LP margin {marg:.3f} (the thrusters could give {marg:.2f}x the demand)")
    print(f"\n({time.perf_counter() - t_start:.1f} s)")


if __name__ == "__main__":
    main()
