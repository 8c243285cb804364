"""robust_ptnftsmc's state predictor, compiled: the commands already sent (kept
in the law state with their times), the thrusters' first-order lag they pass
through, and ``_predict``, which carries the Kalman filter's estimate over a
horizon by the nominal model of eq. (2) with the disturbance estimate, its wave
oscillators and the water current (robust_loop.robust_step calls it between
samples and over the delay; the sources: docs/controllers.md, "The loop a
real vehicle gives")."""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import (P_MINV, njit, nu_dot as _nu_dot, nu_dot_current, scratch,
                                     scratch_zeros)

from .robust_kernel import (H_W, K_GP, K_HAS_VC, K_LAT, K_LEAD, K_VC, S_APREV, S_HIST, S_HN, _M6,
                            _m3, _mT3, _quat_mul, _quat_R, _rotvec_quat, errors)

#: s, the predictor's longest sub-step (semi-implicit Euler on the nominal model)
PREDICT_STEP = 0.01


# ---- the commands already sent: the thrusters' lag, the filter's wrench, the predictor -----
@njit(refcounts=False)
def _command_at(ls, t, c):
    """c = the wrench commanded at time t (the last step issued at or before t; zero
    before the first) -> the time of the next command after t (inf if none)."""
    for j in range(6):
        c[j] = 0.0
    nh = int(ls[S_HN])
    for i in range(nh):
        o = S_HIST + H_W * i
        if ls[o] <= t + 1e-12:
            for j in range(6):
                c[j] = ls[o + 1 + j]
        else:
            return ls[o]
    return math.inf


@njit(refcounts=False)
def _lag(a, c, dt, Ta, mean):
    """The thrusters' first-order lag (T_a) from wrench a towards the command c over
    dt: a becomes its value at the end (in place), mean its mean over dt."""
    if Ta <= 0.0:
        for j in range(6):
            a[j] = c[j]
            mean[j] = c[j]
        return
    if dt <= 0.0:
        for j in range(6):
            mean[j] = a[j]
        return
    r = math.exp(-dt / Ta)
    k = (Ta / dt) * (1.0 - r)
    for j in range(6):
        d = a[j] - c[j]
        mean[j] = c[j] + d * k
        a[j] = c[j] + d * r


@njit(refcounts=False)
def _applied_mean(ls, a, t0, t1, Ta, mean):
    """The wrench the thrusters gave over [t0, t1] as the lag model has it, from lag
    state a at t0 (updated in place to t1) through the commands sent -> mean."""
    if t1 <= t0:
        for j in range(6):
            mean[j] = a[j]
        return
    total = scratch_zeros(6)
    c, m = scratch(6), scratch(6)
    t = t0
    while t < t1 - 1e-12:
        nxt = _command_at(ls, t, c)
        te = min(t1, nxt)
        _lag(a, c, te - t, Ta, m)
        for j in range(6):
            total[j] += (te - t) * m[j]
        t = te
    for j in range(6):
        mean[j] = total[j] / (t1 - t0)


@njit(refcounts=False)
def _predict(ls, P, kv, p, q, nu, a0, t0, t1, d_hat, gam, osc, om, Ta, po, qo, vo, wo, u):
    """The state predictor (docs): the nominal model of eq. (2) with the Kalman
    filter's d_hat (its constant part), its wave oscillators carried over the
    horizon (osc: (c1, c2) per DOF at t0, frequency om (rad/s); the acceleration
    c1(t) = c1 cos(om (t - t0)) + c2 sin(om (t - t0)), NED for the translation,
    body for the rotation) and control effectiveness (gam (6), robust_kalman: per
    NED axis the thrust's acceleration R [M^-1 tau]_lin scaled by 1 + gam_j, per
    body axis the rotation's M^-1 (tau - n) by 1 + gam_j), driven by the commands
    already sent through the thrusters' lag, from the sample's time t0 to t1
    (semi-implicit Euler, sub-steps of at most PREDICT_STEP s, split at each
    command change) -> (po, qo, vo NED, wo); u (6) <- the mean over [t0, t1] of
    what gam scales per DOF, R [M^-1 tau]_lin (NED) and [M^-1 (tau - n)]_rot
    (body) (the filter's Jacobian in gamma).
    With a water current in kv (K_HAS_VC) the model is the relative-velocity one
    (kernels.nu_dot_current, Fossen 2011 sec. 10.3)."""
    a, qq, n = scratch(6), scratch(4), scratch(6)   # copies of a0, q, nu
    for j in range(6):
        a[j] = a0[j]
        n[j] = nu[j]
    for j in range(4):
        qq[j] = q[j]
    for j in range(3):
        po[j] = p[j]
    R = scratch(9).reshape((3, 3))
    _quat_R(qq, R)
    vw = scratch(3)
    _m3(R, n[0:3], vw)
    c, m = scratch(6), scratch(6)
    nn = scratch(6)
    dq, qn = scratch(4), scratch(4)
    vn = scratch(3)
    dacc = scratch(6)
    _M6(P, P_MINV, d_hat, dacc)
    wav, wb = scratch(6), scratch(3)
    has_vc = kv[K_HAS_VC] != 0.0
    gp = kv[K_GP] != 0.0
    vcb = scratch(3)
    an, ab, mt = scratch(3), scratch(3), scratch(6)
    for j in range(6):
        u[j] = 0.0
    t = t0
    while t < t1 - 1e-12:
        nxt = _command_at(ls, t, c)
        te = min(t1, nxt, t + PREDICT_STEP)
        dt = te - t
        _lag(a, c, dt, Ta, m)
        _quat_R(qq, R)
        if has_vc:
            _mT3(R, kv[K_VC:K_VC + 3], vcb)
            nd = nu_dot_current(P, R[2, 0], R[2, 1], R[2, 2], n[0], n[1], n[2], n[3], n[4],
                                n[5], m[0], m[1], m[2], m[3], m[4], m[5], vcb[0], vcb[1], vcb[2])
        else:
            nd = _nu_dot(P, R[2, 0], R[2, 1], R[2, 2], n[0], n[1], n[2], n[3], n[4], n[5],
                         m[0], m[1], m[2], m[3], m[4], m[5])
        tw = t + 0.5 * dt - t0   # the waves at the sub-step's middle
        for j in range(6):
            wav[j] = 0.0
            if om[j] > 0.0:
                wav[j] = osc[2 * j] * math.cos(om[j] * tw) + osc[2 * j + 1] * math.sin(om[j] * tw)
        _mT3(R, wav[0:3], wb)
        for j in range(3):
            wav[j] = wb[j]
        # the translation's effectiveness per NED axis, where it is estimated (K_GP;
        # elsewhere gam_NED stays 0 and so does its regressor): R^T (gam_NED R
        # [M^-1 tau]_lin) added to the body acceleration; the filter's regressor u is
        # R [M^-1 tau]_lin
        if gp:
            _M6(P, P_MINV, m, mt)
            for j in range(3):
                an[j] = R[j, 0] * mt[0] + R[j, 1] * mt[1] + R[j, 2] * mt[2]
                u[j] += dt * an[j]
                an[j] = gam[j] * an[j]
            _mT3(R, an, ab)
        for j in range(6):
            acc = nd[j]
            if j >= 3:
                u[j] += dt * acc
                acc = (1.0 + gam[j]) * acc
            elif gp:
                acc = acc + ab[j]
            nn[j] = n[j] + dt * (acc + dacc[j] + wav[j])
        _rotvec_quat(dt * 0.5 * (n[3] + nn[3]), dt * 0.5 * (n[4] + nn[4]),
                     dt * 0.5 * (n[5] + nn[5]), dq)
        _quat_mul(qq, dq, qn)
        _quat_R(qn, R)
        _m3(R, nn[0:3], vn)
        for j in range(3):
            po[j] = po[j] + 0.5 * dt * (vw[j] + vn[j])
            vw[j] = vn[j]
        for j in range(4):
            qq[j] = qn[j]
        for j in range(6):
            n[j] = nn[j]
        t = te
    for j in range(4):
        qo[j] = qq[j]
    for j in range(3):
        vo[j] = vw[j]
        wo[j] = n[3 + j]
    if t1 > t0:
        for j in range(6):
            u[j] = u[j] / (t1 - t0)


@njit
def robust_errors(pos, q, nu, eta_d, eta_d_dot, eta_d_ddot, kv, ls, xi, xi_dot, pa):
    """The errors of a sample without stepping the law (min_feasible_tc): the
    measured pose carried forward kinematically by age + lead with the measured
    velocity and the last commanded acceleration ('kinematic' predictor's carry)."""
    R = np.empty((3, 3))
    _quat_R(q, R)
    v_w = np.empty(3)
    _m3(R, nu[0:3], v_w)
    lat = kv[K_LAT]
    ps, vs, qs, dq = np.empty(3), np.empty(3), np.empty(4), np.empty(4)
    for j in range(3):
        a = ls[S_APREV + j]
        ps[j] = pos[j] + lat * v_w[j] + 0.5 * lat * lat * a
        vs[j] = v_w[j] + lat * a
    if lat > 0.0:
        _rotvec_quat(lat * nu[3], lat * nu[4], lat * nu[5], dq)
        _quat_mul(q, dq, qs)
    else:
        for j in range(4):
            qs[j] = q[j]
    errors(ps, qs, vs, nu[3:6], eta_d, eta_d_dot, eta_d_ddot, kv[K_LEAD], xi, xi_dot, pa)
