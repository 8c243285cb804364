"""robust_ptnftsmc's planner, compiled: the smallest feasible Tc of the error
profile on the thrust envelope (``tc_min``) and the share of the envelope a
profile asks for (``peak_share``). robust_loop.robust_step calls ``tc_min`` once,
at the planning step; RobustPTNFTSMC.min_feasible_tc calls it from Python.

What the planner assumes and why is in docs/controllers.md ("robust_ptnftsmc",
the feasibility test); it reads its gains from ``kv`` (robust_kernel's ``K_*``
slots: K_VC the water current of the model, a vector in NED, K_CUR the speed of
a current of unknown direction taken along the motion, K_DC the run's constant
wrench, the waves' amplitude at each thruster after the thrusters' arrays, K_DW a
wrench of unknown sign per axis, K_RESERVE the share of each thruster's limit it
keeps free, K_THR / the thrusters' arrays the envelope). The plugin fills them
(RobustPTNFTSMC._configure_kv, ``wave_amplitudes``). tests/test_robust_plan.py
holds the plan's peak within the reserve and the hold to the run's current and
waves.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.contract import TC_MIN_ENVELOPE, TC_MIN_NO_START
from rov_description.kernels import P_M, njit

from .robust_kernel import (K_BLEND, K_CUR, K_DC, K_DW, K_GMAX, K_HAS_VC, K_MD, K_NTHR,
                            K_RESERVE, K_THR, K_TLIM, K_TV, K_VC, PA_AD, PA_R, PA_VD, PA_WD,
                            PA_RE, PA_WDB, PA_WDD, _arr_slots, _mT3, _n_of, _quat_R, profile)

#: the planning grid of the smallest feasible Tc (s), log-spaced, then bisection to 1 %
TC_GRID_LO, TC_GRID_HI, TC_GRID_N = 0.05, 2000.0, 48
#: samples of the profile per horizon in the feasibility test
PROFILE_SAMPLES = 129


def wave_amplitudes(Bp, amplitude, frequency_hz, phase):
    """The waves' force at each thruster at its worst phase (N), for the wave model
    tau_w,j(t) = a_j sin(2 pi f_j t + phi_j) per body axis j (rov_sim.plant's
    disturbance): the thrusters' share of it is B^+ tau_w, and on each thruster
    the axes of one frequency add as phasors, |sum_j B^+_ij a_j e^(i phi_j)|, the
    exact amplitude of their sum; the groups of different frequencies add their
    amplitudes (their worst phases meet, for incommensurate frequencies, at
    some time). An axis of frequency 0 is the constant a_j sin phi_j: returned
    apart, as a wrench (``(amplitudes (n), constant (6))``). Never more than the
    per-axis worst case sum_j |B^+_ij| a_j (equal when the phases line up with
    B^+'s signs)."""
    Bp = np.asarray(Bp, float)
    a = np.asarray(amplitude, float)
    f = np.asarray(frequency_hz, float)
    ph = np.asarray(phase, float)
    const = np.where(f == 0.0, a * np.sin(ph), 0.0)
    amp = np.zeros(Bp.shape[0])
    for fk in sorted(set(float(x) for x, ak in zip(f, a) if x != 0.0 and ak != 0.0)):
        sel = (f == fk) & (a != 0.0)
        amp += np.abs(Bp[:, sel] @ (a[sel] * np.exp(1j * ph[sel])))
    return amp, const


@njit
def _rotate(k, ang, c, out):
    """out = c rotated by ang (rad) about the unit axis k (Rodrigues)."""
    ca, sa = math.cos(ang), math.sin(ang)
    kc = k[0] * c[0] + k[1] * c[1] + k[2] * c[2]
    x0 = k[1] * c[2] - k[2] * c[1]
    x1 = k[2] * c[0] - k[0] * c[2]
    x2 = k[0] * c[1] - k[1] * c[0]
    out[0] = c[0] * ca + x0 * sa + k[0] * kc * (1.0 - ca)
    out[1] = c[1] * ca + x1 * sa + k[1] * kc * (1.0 - ca)
    out[2] = c[2] * ca + x2 * sa + k[2] * kc * (1.0 - ca)


@njit
def _side(f, lim, sgn):
    """The share f / lim of a thruster's limit lim on one side (sgn +1: forward,
    lim > 0; -1: reverse, lim < 0) for the force f: 0 when f does not pull that
    way, inf when that side has no thrust."""
    if sgn * f <= 0.0:
        return 0.0
    if lim == 0.0:
        return math.inf
    return f / lim


@njit
def _frame(pa, kv):
    """The plan's fixed parts: each thruster's room beside its share of the wrench
    (``dw``: the waves at their worst phase, per thruster, and |B^+| K_DW, a
    wrench of unknown sign), the model's water current (``vc``, NED), the unit
    axis the reference turns about (``ax``, NED: R_d omega_d = R PA_WDB), the
    reference's turning rate (``om``, rad/s, |omega_d|); returns them with
    ``_share``'s scratch (5 x 6; att: 4 x 3 x 3, its first the reference's
    attitude at the plan's start, R_d0 = R R_e^T, from R = R_d R_e of q_e = q_d^*
    (x) q) and a zero profile (6): (dw, vc, ax, om, buf, att, zero)."""
    n = int(kv[K_NTHR])
    dw = np.zeros(max(n, 1))
    vc, ax = np.empty(3), np.empty(3)
    _a, _b, _w, _lo, _hi, bp_o = _arr_slots(n)
    if kv[K_THR] != 0.0:
        for i in range(n):
            s = kv[bp_o + 6 * n + i]
            for j in range(6):
                s += abs(kv[bp_o + 6 * i + j]) * kv[K_DW + j]
            dw[i] = s
    R = pa[PA_R:PA_R + 9].reshape((3, 3))
    for j in range(3):
        vc[j] = kv[K_VC + j] if kv[K_HAS_VC] != 0.0 else 0.0
        ax[j] = 0.0
    att = np.empty((4, 3, 3))
    Re = pa[PA_RE:PA_RE + 9].reshape((3, 3))
    for i in range(3):
        for k in range(3):
            att[0, i, k] = R[i, 0] * Re[k, 0] + R[i, 1] * Re[k, 1] + R[i, 2] * Re[k, 2]
    om = math.sqrt(pa[PA_WDB] ** 2 + pa[PA_WDB + 1] ** 2 + pa[PA_WDB + 2] ** 2)
    if om > 1e-9:
        for j in range(3):
            ax[j] = (R[j, 0] * pa[PA_WDB] + R[j, 1] * pa[PA_WDB + 1]
                     + R[j, 2] * pa[PA_WDB + 2]) / om
    else:
        om = 0.0
    return dw, vc, ax, om, np.empty((5, 6)), att, np.zeros(6)


@njit
def _attitude(t, eps, ax, om, att):
    """The vehicle's attitude at time t of the profile whose attitude error is
    eps (the vector part of q_e, 3): att[1] = R_d0 R(q_e), q_e = (sqrt(1 -
    |eps|^2), eps), what takes body vectors into the frame that turns with the
    reference; att[2]: the same in NED, Rot(ax, |omega_d| t) att[1] (its third
    row gives g(q)). att[0]: R_d0 (``_frame``), att[3] scratch."""
    e2 = eps[0] * eps[0] + eps[1] * eps[1] + eps[2] * eps[2]
    qe = np.empty(4)
    if e2 >= 1.0:   # |eps| <= 1 on the profile from a unit q_e; a half turn past it
        s = 1.0 / math.sqrt(e2)
        qe[0], qe[1], qe[2], qe[3] = 0.0, eps[0] * s, eps[1] * s, eps[2] * s
    else:
        qe[0], qe[1], qe[2], qe[3] = math.sqrt(1.0 - e2), eps[0], eps[1], eps[2]
    Rq = att[3]
    _quat_R(qe, Rq)
    Rd0, Rt, Rn = att[0], att[1], att[2]
    for i in range(3):
        for k in range(3):
            Rt[i, k] = Rd0[i, 0] * Rq[0, k] + Rd0[i, 1] * Rq[1, k] + Rd0[i, 2] * Rq[2, k]
    for i in range(3):
        for k in range(3):
            Rn[i, k] = Rt[i, k]
    if om > 0.0:
        col, out = np.empty(3), np.empty(3)
        for k in range(3):
            for i in range(3):
                col[i] = Rt[i, k]
            _rotate(ax, om * t, col, out)
            for i in range(3):
                Rn[i, k] = out[i]


@njit
def _share(t, x, xd, xdd, pa, P, kv, dw, vc, ax, om, buf, att):
    """The largest share of the envelope asked at time t of the profile, whose
    errors are x and rates xd, xdd (6 each; zeros: the reference alone),
    ``peak_share``'s model; buf, att: scratch (``_frame``)."""
    _attitude(t, x[3:], ax, om, att)
    R, Rn = att[1], att[2]
    vel, acc, need, nv, tmp = buf[0], buf[1], buf[2], buf[3], buf[4]
    cur = kv[K_CUR]
    n = int(kv[K_NTHR])
    _a, _b, _w, lo_o, hi_o, bp_o = _arr_slots(n)
    # in the frame that turns with the reference (the plan holds the reference's
    # velocity and rates), what is fixed in NED turns the other way: the profile's
    # NED rates and the current, by -|omega_d| t about the reference's axis; then
    # the body at the profile's attitude, the reference's start attitude turned by
    # the profile's attitude error (``_attitude``).
    # nu_r = nu - nu_c; the current of unknown direction is added along nu_r below
    for j in range(3):
        tmp[j] = xd[j] - vc[j]
        tmp[3 + j] = xdd[j]
    if om > 0.0:
        _rotate(ax, -om * t, tmp[:3], need[:3])
        _rotate(ax, -om * t, tmp[3:], need[3:])
        for j in range(6):
            tmp[j] = need[j]
    for j in range(3):
        tmp[j] += pa[PA_VD + j]
        tmp[3 + j] += pa[PA_AD + j]
    _mT3(R, tmp[:3], vel[:3])
    _mT3(R, tmp[3:], acc[:3])
    for j in range(3):
        vel[3 + j] = pa[PA_WD + j] + 2.0 * xd[3 + j]
        acc[3 + j] = pa[PA_WDD + j] + 2.0 * xdd[3 + j]
    peak = 0.0
    if kv[K_THR] != 0.0:
        sp = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
        sc = cur / max(sp, 1e-9)
        for j in range(3):
            vel[j] = vel[j] + sc * vel[j]
        # n(nu_r) = C(nu_r) nu_r + D(nu_r) nu_r + g(q) of eq. (2), the law's own
        # nominal terms (robust_kernel._n_of)
        _n_of(P, vel, Rn, nv)
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += P[P_M + 6 * i + j] * acc[j]
            need[i] = s + nv[i] - kv[K_DC + i]
        for i in range(n):
            f = 0.0
            for j in range(6):
                f += kv[bp_o + 6 * i + j] * need[j]
            share = max(_side(f + dw[i], kv[hi_o + i], 1.0), _side(f - dw[i], kv[lo_o + i], -1.0))
            if not share <= peak:
                peak = share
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
    return peak


@njit
def _scan(T, xi, xi_dot, pa, P, kv, cap, stop):
    """Over the profile of duration T (PROFILE_SAMPLES over T and over min(T, Tv)):
    with cap = inf the largest share asked (``peak_share``; returns as soon as it
    exceeds ``stop``); with a finite cap, 1.0 if every sample asks at most the
    larger of cap and (1 + hold) / 2, hold the share the reference alone asks at
    that time (the transient gets at least half of what the hold leaves), else
    2.0 at the first sample that asks more."""
    Tv = min(T, kv[K_TV])
    w = kv[K_BLEND]
    dw, vc, ax, om, buf, att, zero = _frame(pa, kv)
    x, xd, xdd = np.empty(6), np.empty(6), np.empty(6)
    peak = 0.0
    m = PROFILE_SAMPLES - 1
    for half in range(2):
        hor = T if half == 0 else Tv
        for k in range(PROFILE_SAMPLES):
            t = hor * (k / m)
            for j in range(6):
                x[j], xd[j], xdd[j] = profile(xi[j], xi_dot[j], T, Tv, t, w)
            share = _share(t, x, xd, xdd, pa, P, kv, dw, vc, ax, om, buf, att)
            if cap == math.inf:
                if not share <= peak:
                    peak = share
                    if not peak <= stop:
                        return peak
            elif not share <= cap:
                hold = _share(t, zero, zero, zero, pa, P, kv, dw, vc, ax, om, buf, att)
                if not share <= 0.5 * (1.0 + hold):
                    return 2.0
    return peak if cap == math.inf else 1.0


@njit
def peak_share(T, xi, xi_dot, pa, P, kv, stop):
    """The largest share of the envelope the profile of duration T asks for.

    For envelope 'thrusters': the largest thruster force over the profile as a
    share of that thruster's limit on the side it pulls (forward or reverse):
    the minimum-norm allocation B^+ of the body wrench the thrusters must give,
    M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(q) - tau_c of eq. (2), plus the
    waves' force at that thruster at its worst phase and |B^+| of the wrench of
    unknown sign, on whichever side is worse. nu is the reference's body
    velocity plus the profile's, in the body at the profile's attitude (the
    reference's at the plan's start turned by the profile's attitude error,
    ``_attitude``; g(q) at it too); nu_r = nu - nu_c, the water current in its
    own direction (the model's water_current, NED), then current_bound (a
    current of unknown direction) added along nu_r. The plan holds the
    reference's velocity, acceleration and rates; in that frame, which turns
    with the reference,
    what is fixed in NED turns the other way: the current and the profile's
    NED rates are turned by -|omega_d| t about the reference's axis before
    they go into the body (on a helix the current meets every heading; on a
    straight line it keeps its direction). tau_c is the run's constant
    wrench, signed.
    For 'box' the largest per-axis demand M|nu_dot| + D(|nu_r|)|nu_r| + |g|max
    + K_DW (everything external at its worst on each axis) over tau_limit.
    An estimate, not a bound (docs/controllers.md). Returns as soon as it
    exceeds ``stop``."""
    return _scan(T, xi, xi_dot, pa, P, kv, math.inf, stop)


#: headings per turn at which the hold (the reference alone) is judged
HOLD_HEADINGS = 64


@njit
def hold_share(pa, P, kv):
    """The largest share of the envelope the reference alone asks (no transient:
    the reference held, as after Tc), at every heading the current takes
    relative to a turning reference (HOLD_HEADINGS over one turn; the plan's
    time 0 alone when the reference does not turn)."""
    dw, vc, ax, om, buf, att, zero = _frame(pa, kv)
    peak = 0.0
    for k in range(HOLD_HEADINGS if om > 0.0 else 1):
        t = 2.0 * math.pi / om * (k / HOLD_HEADINGS) if om > 0.0 else 0.0
        share = _share(t, zero, zero, zero, pa, P, kv, dw, vc, ax, om, buf, att)
        if not share <= peak:
            peak = share
    return peak


@njit
def _fits(T, xi, xi_dot, pa, P, kv, cap):
    """Whether the profile of duration T fits: every sample asks at most the larger
    of ``cap`` and (1 + hold) / 2 of the envelope (``_scan``)."""
    return _scan(T, xi, xi_dot, pa, P, kv, cap, math.inf) <= 1.0


@njit
def _tc_min_at(xi, xi_dot, pa, P, kv, cap):
    """The smallest T (s) whose profile fits within ``cap`` (``_fits``): on a log
    grid of TC_GRID_N points from TC_GRID_LO to TC_GRID_HI, refined by bisection
    to 1 %: above the largest grid point that does not fit when TC_GRID_HI fits
    (every grid point above it fits); else the smallest grid point that fits
    (``_first_fit``); inf if none does.

    Fitting is not monotonic in T: a long profile holds a large initial roll or
    pitch error against the restoring moment g(q) while the turning reference
    brings the current to every heading, where a short one is past it in a few
    seconds. Before, TC_GRID_HI not fitting gave inf ("the reference cannot be
    held at any Tc"; 27 of the 200 corner draws 1200-1399, while 25 of them
    converged at 50 Hz on the configured Tc): a false envelope_exceeded."""
    m = TC_GRID_N - 1
    if not _fits(TC_GRID_HI, xi, xi_dot, pa, P, kv, cap):
        return _first_fit(xi, xi_dot, pa, P, kv, cap)
    last_bad = -1
    for i in range(m - 1, -1, -1):   # the largest infeasible grid point
        if not _fits(_grid_t(i), xi, xi_dot, pa, P, kv, cap):
            last_bad = i
            break
    if last_bad < 0:
        return TC_GRID_LO
    hi = TC_GRID_HI if last_bad + 1 == m else _grid_t(last_bad + 1)
    return _bisect(_grid_t(last_bad), hi, xi, xi_dot, pa, P, kv, cap)


@njit
def _first_fit(xi, xi_dot, pa, P, kv, cap):
    """The smallest grid point of ``_tc_min_at``'s grid whose profile fits, refined
    by bisection to 1 % against the grid point below it; inf if none fits."""
    for i in range(TC_GRID_N - 1):
        hi = _grid_t(i)
        if _fits(hi, xi, xi_dot, pa, P, kv, cap):
            if i == 0:
                return TC_GRID_LO
            return _bisect(_grid_t(i - 1), hi, xi, xi_dot, pa, P, kv, cap)
    return math.inf


@njit
def _grid_t(i):
    """Point i of the log grid of T: TC_GRID_N points from TC_GRID_LO to TC_GRID_HI."""
    lg0, lg1 = math.log(TC_GRID_LO), math.log(TC_GRID_HI)
    return math.exp(lg0 + (lg1 - lg0) * (i / (TC_GRID_N - 1)))


@njit
def _bisect(lo, hi, xi, xi_dot, pa, P, kv, cap):
    """The T in (lo, hi] whose profile fits, lo not fitting and hi fitting, to 1 %
    (geometric bisection)."""
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        if _fits(mid, xi, xi_dot, pa, P, kv, cap):
            hi = mid
        else:
            lo = mid
    return hi


#: how much more of the envelope than the least one the plan of a start no profile
#: fits may ask (``least_demanding_t``): 0.02, the shortest T within it
LEAST_TOL = 0.02


@njit
def least_demanding_t(xi, xi_dot, pa, P, kv):
    """The shortest grid T (``_grid_t``) whose profile asks at most LEAST_TOL more of
    the envelope than the least any grid T asks (the peak share, ``_scan`` with
    cap inf). Where the hold fits but no profile fits within the reserve at any T
    (tc_min inf, no_feasible_start) the law plans at it, not at the configured
    Tc, which the thrusters cannot give from that start (docs/controllers.md,
    "The corners across the grid")."""
    # one pass: each scan stops above the least so far + LEAST_TOL, so a share kept
    # is exact wherever it can be within LEAST_TOL of the final least (which only falls)
    best = math.inf
    shares = np.empty(TC_GRID_N)
    for i in range(TC_GRID_N):
        shares[i] = _scan(_grid_t(i), xi, xi_dot, pa, P, kv, math.inf, best + LEAST_TOL)
        if shares[i] < best:
            best = shares[i]
    for i in range(TC_GRID_N):   # the shortest within LEAST_TOL of it: the share is flat
        if shares[i] <= best + LEAST_TOL:   # over long T, where the least alone picks
            return _grid_t(i)               # the longest
    return TC_GRID_HI


@njit
def plan_tc(xi, xi_dot, pa, P, kv):
    """(``tc_min``, ``hold_share``) of one plan: the smallest feasible T and the
    share of the envelope the reference alone asks, which tells apart the two
    reasons tc_min is inf (``reported_tc_min``). robust_loop plans with it."""
    hold = hold_share(pa, P, kv)
    if not hold <= 1.0:
        return math.inf, hold
    return _tc_min_at(xi, xi_dot, pa, P, kv, 1.0 - kv[K_RESERVE]), hold


@njit
def tc_min(xi, xi_dot, pa, P, kv):
    """The smallest T (s) whose profile keeps every thruster within (1 -
    feasibility_reserve) of its limit (``_tc_min_at``), except where the run's
    current and external wrench alone (the reference held, ``hold_share`` at
    that time) take more than that: there the profile gets half of what the
    hold leaves, (1 + hold) / 2 of the limits. inf in two cases, which the run
    reports apart (``reported_tc_min``): the reference alone asks more than the
    envelope at some heading (hold > 1): the current or wrench is beyond what
    the thrusters can give (metrics tc_planned.envelope_exceeded); or the hold
    fits but no profile from this start fits within the reserve at any T of the
    grid (``_tc_min_at``; metrics tc_planned.no_feasible_start;
    docs/controllers.md, "Where the loop stops: rates and ages between and
    beyond the grid"). In the first case the law plans at the configured Tc, in
    the second at the profile that asks the least of the thrusters
    (``least_demanding_t``)."""
    return plan_tc(xi, xi_dot, pa, P, kv)[0]


@njit
def reported_tc_min(tcm, hold):
    """plan.tc_min of the state row: tcm (s) when finite, else (contract's codes)
    TC_MIN_NO_START when the hold fits (hold <= 1: the start, not the reference,
    is beyond the reserve), else TC_MIN_ENVELOPE (hold > 1, or not known: nan)."""
    if math.isfinite(tcm):
        return tcm
    return TC_MIN_NO_START if hold <= 1.0 else TC_MIN_ENVELOPE
