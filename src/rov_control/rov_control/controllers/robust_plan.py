"""robust_ptnftsmc's planner, compiled: the smallest feasible Tc of the error
profile on the thrust envelope (``tc_min``) and the share of the envelope a
profile asks for (``peak_share``). robust_loop.robust_step calls ``tc_min`` once,
at the planning step; RobustPTNFTSMC.min_feasible_tc calls it from Python.

What the planner assumes and why is in docs/controllers.md ("robust_ptnftsmc",
the feasibility test); it reads its gains from ``kv`` (robust_kernel's ``K_*``
slots: K_CUR the current it plans against, K_RESERVE the share of each
thruster's limit it keeps free, K_THR / the thrusters' arrays the envelope).
tests/test_robust_plan.py holds the plan's peak within the reserve.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import P_M, njit

from .robust_kernel import (K_BLEND, K_CUR, K_DW, K_GMAX, K_MD, K_NTHR, K_RESERVE, K_THR, K_TLIM,
                            K_TV, PA_AD, PA_R, PA_VD, PA_WD, PA_WDD, _arr_slots, _mT3,
                            _n_of, _restoring, profile)

#: the planning grid of the smallest feasible Tc (s), log-spaced, then bisection to 1 %
TC_GRID_LO, TC_GRID_HI, TC_GRID_N = 0.05, 2000.0, 48
#: samples of the profile per horizon in the feasibility test
PROFILE_SAMPLES = 129


@njit
def peak_share(T, xi, xi_dot, pa, P, kv, stop):
    """The largest share of the envelope the profile of duration T asks for: the
    largest thruster force over the profile as a share of that thruster's limit
    (forward or reverse) for envelope 'thrusters': the minimum-norm allocation
    B^+ of the signed body wrench M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(q)
    of eq. (2) along the profile (nu the reference's body velocity plus the
    profile's, the attitude held at the current one, nu_r the linear part with
    current_bound added along the motion), plus each thruster's worst-case room
    |B^+| plan_wrench_bound for the external wrench, on the side it pulls. For
    'box' the largest per-axis demand M|nu_dot| + D(|nu|)|nu| + |g|max +
    plan_wrench_bound (current_bound added on each linear axis) over tau_limit.
    An estimate, not a bound (docs/controllers.md). Returns as soon as it
    exceeds ``stop``."""
    Tv = min(T, kv[K_TV])
    w = kv[K_BLEND]
    cur = kv[K_CUR]
    R = pa[PA_R:PA_R + 9].reshape((3, 3))
    thr = kv[K_THR] != 0.0
    n = int(kv[K_NTHR])
    _a, _b, _w, lo_o, hi_o, bp_o = _arr_slots(n)
    peak = 0.0
    # room for the external wrench (the run's waves and constant force, K_DW, per
    # body axis): each thruster's worst case |B^+| K_DW, added on the side it pulls
    dw = np.empty(max(n, 1))
    if thr:
        for i in range(n):
            s = 0.0
            for j in range(6):
                s += abs(kv[bp_o + 6 * i + j]) * kv[K_DW + j]
            dw[i] = s
    g = np.empty(6)
    _restoring(P, R, g)
    xd, xdd = np.empty(6), np.empty(6)
    vel, acc, need, nv = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    tmp = np.empty(3)
    m = PROFILE_SAMPLES - 1
    for half in range(2):
        hor = T if half == 0 else Tv
        for k in range(PROFILE_SAMPLES):
            t = hor * (k / m)
            for j in range(6):
                _x, xd[j], xdd[j] = profile(xi[j], xi_dot[j], T, Tv, t, w)
            for j in range(3):
                tmp[j] = pa[PA_VD + j] + xd[j]
            _mT3(R, tmp, vel)
            for j in range(3):
                tmp[j] = pa[PA_AD + j] + xdd[j]
            _mT3(R, tmp, acc)
            for j in range(3):
                vel[3 + j] = pa[PA_WD + j] + 2.0 * xd[3 + j]
                acc[3 + j] = pa[PA_WDD + j] + 2.0 * xdd[3 + j]
            if thr:
                sp = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
                sc = cur / max(sp, 1e-9)
                for j in range(3):
                    vel[j] = vel[j] + sc * vel[j]
                # n(nu_r) = C(nu_r) nu_r + D(nu_r) nu_r + g(q) of eq. (2), the law's own
                # nominal terms (robust_kernel._n_of)
                _n_of(P, vel, R, nv)
                for i in range(6):
                    s = 0.0
                    for j in range(6):
                        s += P[P_M + 6 * i + j] * acc[j]
                    need[i] = s + nv[i]
                for i in range(n):
                    f = 0.0
                    for j in range(6):
                        f += kv[bp_o + 6 * i + j] * need[j]
                    share = (f + dw[i]) / kv[hi_o + i] if f >= 0.0 else (f - dw[i]) / kv[lo_o + i]
                    if not share <= peak:
                        peak = share
                        if not peak <= stop:
                            return peak
            else:
                for j in range(6):
                    vel[j] = abs(vel[j]) + (cur if j < 3 else 0.0)
                    acc[j] = abs(acc[j])
                for i in range(6):
                    d = (kv[K_MD + i] * acc[i] + P[99 + i] * vel[i] + P[105 + i] * vel[i] ** 2
                         + kv[K_GMAX + i] + kv[K_DW + i])
                    share = d / kv[K_TLIM + i]
                    if not share <= peak:
                        peak = share
                        if not peak <= stop:
                            return peak
    return peak


@njit
def _fits(T, xi, xi_dot, pa, P, kv, cap):
    """Whether the profile of duration T fits within ``cap`` of the envelope:
    ``peak_share`` <= cap."""
    return peak_share(T, xi, xi_dot, pa, P, kv, cap) <= cap


@njit
def _tc_min_at(xi, xi_dot, pa, P, kv, cap):
    """The smallest T (s) whose profile fits within ``cap`` (``_fits``): on a log
    grid of TC_GRID_N points from TC_GRID_LO to TC_GRID_HI, refined by bisection
    to 1 %; inf if the reference alone (T -> inf) does not fit."""
    lg0, lg1 = math.log(TC_GRID_LO), math.log(TC_GRID_HI)
    m = TC_GRID_N - 1
    if not _fits(TC_GRID_HI, xi, xi_dot, pa, P, kv, cap):
        return math.inf
    last_bad = -1
    for i in range(m - 1, -1, -1):   # the largest infeasible grid point
        if not _fits(math.exp(lg0 + (lg1 - lg0) * (i / m)), xi, xi_dot, pa, P, kv, cap):
            last_bad = i
            break
    if last_bad < 0:
        return TC_GRID_LO
    lo = math.exp(lg0 + (lg1 - lg0) * (last_bad / m))
    hi = TC_GRID_HI if last_bad + 1 == m else math.exp(lg0 + (lg1 - lg0) * ((last_bad + 1) / m))
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        if _fits(mid, xi, xi_dot, pa, P, kv, cap):
            hi = mid
        else:
            lo = mid
    return hi


@njit
def tc_min(xi, xi_dot, pa, P, kv):
    """The smallest T (s) whose profile keeps every thruster within (1 -
    feasibility_reserve) of its limit (``_tc_min_at``). When the run's current
    and external wrench alone take more than that (the reference held, T ->
    inf, asks a share ``hold`` above 1 - feasibility_reserve), the disturbance
    has taken the reserve: the profile gets half of what is left, T the
    smallest within (1 + hold) / 2 of the limits. inf when the reference alone
    asks more than the envelope (hold > 1): the current or wrench is beyond
    what the thrusters can give (the run is flagged: metrics
    tc_planned.envelope_exceeded)."""
    T = _tc_min_at(xi, xi_dot, pa, P, kv, 1.0 - kv[K_RESERVE])
    if T == math.inf:
        hold = peak_share(TC_GRID_HI, xi, xi_dot, pa, P, kv, math.inf)
        if hold <= 1.0:
            T = _tc_min_at(xi, xi_dot, pa, P, kv, 0.5 * (1.0 + hold))
    return T
