"""robust_ptnftsmc's step, compiled (``robust_step``): the Kalman filter over
position, velocity and disturbance at the sample's time (robust_kalman), the commands already sent through
the thrusters' lag and the state predictor (robust_predict), the plan (robust_plan), the sliding surface and the
bounded wrench, over the constants ``kv`` and the state ``ls`` whose slots
robust_kernel names (its docstring says who calls this and why it is one
function). The equations and their sources: robust_ptnftsmc.py and
docs/controllers.md."""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import (P_DL, P_DQ, P_M, P_MINV, njit, nu_dot_current, scratch,
                                     scratch_int, scratch_zeros)
from rov_description.thrusters import alloc_kernel

from .robust_kalman import kf_init_n, kf_predict_n, kf_update_n, osc_advance
from .robust_kernel import (H_W, K_AGE, K_BLEND, K_DBAR_F, K_DBAR_M, K_DLIM, K_DPLAN, K_ETAK,
                            K_GMAXE, K_GP,
                            K_GMIN, K_H, K_HAS_VC, K_K, K_KPHI, K_LAM, K_LAT, K_LEAD, K_MAXIT,
                            K_NMRR, K_NMRT, K_NMTR, K_NMTT, K_NTHR, K_OM, K_PHI0, K_POLICY,
                            K_PRED_MODEL, K_QB, K_QG, K_QS, K_RHO, K_SB0, K_SG0, K_SV, K_SW,
                            K_SX, K_TA, K_TC, K_TC_MARGIN, K_THR, K_TLIM, K_TOL, K_TV, K_VC,
                            PA_AD, PA_R, PA_SIZE, PA_V, PA_W, SW_SAT, SW_TANH, S_A, S_ACTED,
                            S_APREV, S_BD, S_DHAT, S_GAM, S_HAS_F, S_HAS_TLAST, S_HAS_TM,
                            S_HCAP, S_HIST, S_HN, S_KP, S_KP6, S_NBOUNDED, S_NNONFINITE,
                            S_NSTEPS, S_OSC, S_PF, S_PHI, S_PLANNED, S_QF, S_REACH, S_SIGMA,
                            S_T, S_T0, S_TAUA, S_TCMIN, S_TIME, S_TLAST, S_TM_LAST, S_TREL,
                            S_TV_PLAN, S_V, S_VF, S_WF, K_TS, K_TS_BUDGET, S_LOST, S_HOLD,
                            S_SD, S_SDD, S_TAU, S_TAU_T, S_TP, S_USHARE, errors, nu_dot_cmd, profile, _G_inv,
                            _M6, _alloc_slot, _arr_slots, _m3, _mT3, _n_of, _quat_R, _quat_mul, _rotvec_quat)
from .robust_clock import U_DECAY, _clock, _profile_duration
from .robust_plan import _side, least_demanding_t, plan_tc, reported_tc_min
from .robust_predict import _applied_mean, _predict

# ---- what robust_step answers (and law_rows: R_BOUNDED is R_OK with the bound acting) -------
R_OK, R_BAD_TIME, R_NON_FINITE, R_INFEASIBLE, R_BOUNDED = 0, 1, 2, 3, 4
#: the state-row extras law_rows writes when xo has room (STATE_EXTRA: plan.tc,
#: plan.tc_min, plan.t, d_hat.<dof>)
N_EXTRA = 9

@njit(refcounts=False)
def restart(ls):
    """Forget the internal state after the non-finite guard acted (the plan stays):
    the next step starts the Kalman filter again."""
    ls[S_HAS_F] = 0.0
    ls[S_HAS_TM] = 0.0
    ls[S_HN] = 0.0
    for j in range(3):
        ls[S_APREV + j] = 0.0
    for j in range(6):
        ls[S_TAUA + j] = 0.0
        ls[S_DHAT + j] = 0.0


@njit(refcounts=False)
def reset(ls, cap):
    """A fresh state (no plan, no history) with room for ``cap`` commands."""
    ls[:] = 0.0
    ls[S_HCAP] = cap
    ls[S_TCMIN] = ls[S_HOLD] = math.nan
    ls[S_T] = math.nan


@njit(refcounts=False)
def _finite(a):
    for j in range(a.shape[0]):
        if not math.isfinite(a[j]):
            return False
    return True


@njit(refcounts=False)
def _damping_at_plan(P, kv, R_p, nu_p, delta_dot, Gi, n):
    """The feed-forward's damping taken at the plan's velocity instead of the
    predicted one (the gain damping_feedforward 'planned'; desired compensation:
    Sadegh & Horowitz 1990, "Stability and robustness analysis of a class of
    adaptive controllers for robotic manipulators", Int. J. Robotics Research 9(3),
    the model's terms on the desired trajectory, not the measured one; a
    dissipative term left to act: Sepulchre, Jankovic & Kokotovic 1997,
    "Constructive Nonlinear Control", Springer): n <- n - D(nu_r) nu_r + D(nu*_r) nu*_r, per DOF
    (D diagonal, linear + quadratic: VehicleModel's damping, kernels.P_DL / P_DQ),
    nu_r = nu - [R^T v_c; 0] relative to the model's water current. The plan's
    body velocity is the one whose errors' rates are the profile's: e_p_dot = R v -
    p_d_dot and eps_dot = G omega_e, so v* = v - R^T delta_dot_p and omega* = omega -
    G^-1 delta_dot_eps (the same R and R_e). The plant's own damping then acts on the
    deviation nu - nu* (dissipative whatever its error), where the predicted one
    cancelled it with the model's: a plant with less damping than the model then had
    the difference as negative damping, and the estimate's noise passed the damping's
    slope into the wrench (docs/controllers.md, "The feed-forward's damping at the
    plan's velocity"). The predictor and the Kalman filter keep the model at the
    estimate: they predict the plant."""
    dvb = scratch(3)
    _mT3(R_p, delta_dot[0:3], dvb)
    vcb = scratch_zeros(3)
    if kv[K_HAS_VC] != 0.0:
        _mT3(R_p, kv[K_VC:K_VC + 3], vcb)
    for j in range(6):
        if j < 3:
            a = nu_p[j] - vcb[j]
            b = a - dvb[j]
        else:
            i = j - 3
            a = nu_p[j]
            b = a - (Gi[i, 0] * delta_dot[3] + Gi[i, 1] * delta_dot[4] + Gi[i, 2] * delta_dot[5])
        dl, dq = P[P_DL + j], P[P_DQ + j]
        n[j] += (dl + dq * abs(b)) * b - (dl + dq * abs(a)) * a


@njit(refcounts=False)
def _onto_envelope(kv, ls, dt, tau, tau_raw, f, st):
    """The output bound on the thrust envelope: tau (the wrench clipped to the |tau|
    bound) allocated onto the thrusters (alloc_kernel, its cache kept in kv) and, where
    that changes the wrench by more than 1e-9, the wrench the forces f give; tau_raw
    where it is inside. With time scaling (K_TS), the largest share of a limit asked
    into ls[S_USHARE]. ``f`` and ``st`` (n): the forces' and the limit states' room.
    -> whether the bound acted."""
    n = f.shape[0]
    acted = False
    a_o, b_o, w_o, lo_o, hi_o, _bp = _arr_slots(n)
    A = kv[a_o:a_o + (6 + n) * n].reshape((6 + n, n))
    B = kv[b_o:b_o + 6 * n].reshape((6, n))
    sc_o, sc_n = _alloc_slot(n)   # the scratch with its kept factorisations
    alloc_kernel(A, B, kv[w_o:w_o + 6], tau, kv[lo_o:lo_o + n], kv[hi_o:hi_o + n], f,
                 st, kv[sc_o:sc_o + sc_n], kv[K_TOL], int(kv[K_MAXIT]))
    dev = 0.0
    te = scratch(6)
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += B[i, j] * f[j]
        te[i] = s
        dev = max(dev, abs(s - tau_raw[i]))
    if dev <= 1e-9:   # inside the envelope: as the law gave it
        for i in range(6):
            tau[i] = tau_raw[i]
    else:
        acted = True
        for i in range(6):
            tau[i] = te[i]
    if kv[K_TS] != 0.0:   # the largest share of a limit asked, for the clock
        u = 1.0 if acted else 0.0
        for i in range(n):
            u = max(u, _side(f[i], kv[hi_o + i], 1.0), _side(f[i], kv[lo_o + i], -1.0))
        ls[S_USHARE] = max(u, ls[S_USHARE] - U_DECAY * dt)
    return acted


@njit
def _onto_envelope_heap(kv, ls, dt, tau, tau_raw, n):
    """``_onto_envelope`` for more than 16 thrusters: the forces' room on the heap."""
    return _onto_envelope(kv, ls, dt, tau, tau_raw, np.empty(n), np.empty(n, np.int64))


# ---- the step --------------------------------------------------------------------------------
@njit(refcounts=False)
def robust_step(t, use_t, pos_m, q_m, nu_m, eta_d, eta_d_dot, eta_d_ddot, P, kv, ls, bound,
                sat_out, tau_max, tau_raw, tau, o6):
    """One step of robust_ptnftsmc at time t (s; ``use_t`` False: steps of
    control_period are counted) from the sample (NED position, unit quaternion,
    FRD twist), ``latency`` old, and the reference at t. Fills tau (the bounded
    wrench), tau_raw, and o6 (6 x 6: e, e_dot, sigma, reaching, phase, d_hat);
    ls[S_TREL], ls[S_T], ls[S_TCMIN] and ls[S_PHI:] hold the rest of the answer.
    -> R_OK (ls[S_ACTED]: whether the bound changed the wrench), R_BAD_TIME (t went back; nothing changed), R_NON_FINITE
    (held: the internal state restarted, counted), R_INFEASIBLE (tc_policy
    'error' and Tc below the smallest feasible one: ls[S_TCMIN] has it)."""
    h = kv[K_H]
    # ---- the time (compute(meas, ref, t)) ----
    dt = 0.0
    if use_t:
        if ls[S_HAS_TLAST] != 0.0:
            dt = t - ls[S_TLAST]
            if not dt >= 0.0:
                return R_BAD_TIME
        ls[S_TLAST] = t
        ls[S_HAS_TLAST] = 1.0
    elif ls[S_NSTEPS] > 0:
        dt = h
    ls[S_TIME] += dt
    t_step = ls[S_TIME]
    Ta = kv[K_TA]
    R_m = scratch(9).reshape((3, 3))   # temporaries in the frame: kernels.scratch
    _quat_R(q_m, R_m)
    t_m = t_step - kv[K_AGE]
    dt_m = t_m - ls[S_TM_LAST] if ls[S_HAS_TM] != 0.0 else 0.0
    pred_model = kv[K_PRED_MODEL] != 0.0
    pf = ls[S_PF:S_PF + 3]
    vf = ls[S_VF:S_VF + 3]
    qf = ls[S_QF:S_QF + 4]
    wf = ls[S_WF:S_WF + 3]
    bd = ls[S_BD:S_BD + 6]
    gam = ls[S_GAM:S_GAM + 6]
    Pc = ls[S_KP:S_KP + 108]
    P6 = ls[S_KP6:S_KP6 + 108]
    osc = ls[S_OSC:S_OSC + 12]
    om = kv[K_OM:K_OM + 6]
    apv = ls[S_APREV:S_APREV + 3]
    tau_a = ls[S_TAUA:S_TAUA + 6]
    v_m = scratch(3)
    _m3(R_m, nu_m[0:3], v_m)
    # the odometry's noise per DOF (robust_kalman): the pose's, and the body
    # velocity's taken to NED (the diagonal of R Sigma R^T)
    rv = scratch(6)
    for i in range(3):
        s2 = 0.0
        for j in range(3):
            s2 += R_m[i, j] * R_m[i, j] * kv[K_SV + j] * kv[K_SV + j]
        rv[i] = s2
        rv[3 + i] = kv[K_SV + 3 + i] * kv[K_SV + 3 + i]
    # ---- the Kalman filter at the sample's time (robust_kalman): the last estimate
    # carried to this sample by the nominal model with the commands the thrusters
    # gave (the predictor's model) and d_hat, then corrected by the sample ----
    if ls[S_HAS_F] == 0.0 or not dt_m > 0.0:
        if ls[S_HAS_F] == 0.0:
            for j in range(3):
                pf[j] = pos_m[j]
                vf[j] = v_m[j]
                wf[j] = nu_m[3 + j]
            for j in range(4):
                qf[j] = q_m[j]
            for j in range(6):
                bd[j] = 0.0
            d6 = scratch(6)
            for j in range(12):
                osc[j] = 0.0
            for j in range(6):
                gam[j] = 0.0
                so = kv[K_SB0 + j] if om[j] > 0.0 else 0.0
                d6[0], d6[1], d6[2] = kv[K_SX + j] ** 2, rv[j], kv[K_SB0 + j] ** 2
                sg = kv[K_SG0] * (kv[K_GP] if j < 3 else 1.0)
                d6[3], d6[4], d6[5] = sg * sg, so * so, so * so
                kf_init_n(Pc if j < 3 else P6, 36 * (j % 3), 6, d6)
            ls[S_HAS_F] = 1.0
    else:
        pp, vp, qp, wp = scratch(3), scratch(3), scratch(4), scratch(3)
        nu_f = scratch(6)
        R_f = scratch(9).reshape((3, 3))
        _quat_R(qf, R_f)
        _mT3(R_f, vf, nu_f[0:3])
        for j in range(3):
            nu_f[3 + j] = wf[j]
        uu = scratch(6)
        _predict(ls, P, kv, pf, qf, nu_f, tau_a, t_m - dt_m, t_m, ls[S_DHAT:S_DHAT + 6], gam, osc,
                 om, Ta, pp, qp, vp, wp, uu)
        for j in range(6):   # the wave oscillators' mean to t_m
            if om[j] > 0.0:
                osc[2 * j], osc[2 * j + 1] = osc_advance(osc[2 * j], osc[2 * j + 1], om[j], dt_m)
        mean = scratch(6)
        _applied_mean(ls, tau_a, t_m - dt_m, t_m, Ta, mean)   # the lag state to t_m
        # innovations: position and NED velocity; the attitude's rotation vector
        # from the predicted attitude to the measured one (body), the body rate
        qc, qe = scratch(4), scratch(4)
        qc[0], qc[1], qc[2], qc[3] = qp[0], -qp[1], -qp[2], -qp[3]
        _quat_mul(qc, q_m, qe)
        if qe[0] < 0.0:
            for j in range(4):
                qe[j] = -qe[j]
        sn = math.sqrt(qe[1] * qe[1] + qe[2] * qe[2] + qe[3] * qe[3])
        ang = 2.0 * math.atan2(sn, qe[0])
        sc = ang / sn if sn > 1e-12 else 2.0
        k = scratch_zeros(6)
        dth = scratch(3)
        ok = True
        for j in range(6):
            sx2 = kv[K_SX + j] * kv[K_SX + j]
            i = j % 3
            Pj = Pc if j < 3 else P6
            qg = kv[K_QG] * (kv[K_GP] if j < 3 else 1.0)
            kf_predict_n(Pj, 36 * i, 6, dt_m, kv[K_QB + j], qg, uu[j], om[j], kv[K_QS + j])
            if j < 3:
                upd = kf_update_n(Pj, 36 * i, 6, sx2, rv[j], pos_m[j] - pp[j], v_m[j] - vp[j], k)
            else:
                upd = kf_update_n(Pj, 36 * i, 6, sx2, rv[j], sc * qe[1 + i], nu_m[j] - wp[i], k)
            if not upd:
                for i2 in range(6):
                    k[i2] = 0.0
            if j < 3:
                pf[j] = pp[j] + k[0]
                vf[j] = vp[j] + k[1]
            else:
                dth[i] = k[0]
                wf[i] = wp[i] + k[1]
            bd[j] += k[2]
            gam[j] = min(max(gam[j] + k[3], kv[K_GMIN]), kv[K_GMAXE])
            osc[2 * j] += k[4]
            osc[2 * j + 1] += k[5]
            ok = ok and upd
        dq = scratch(4)
        _rotvec_quat(dth[0], dth[1], dth[2], dq)
        _quat_mul(qp, dq, qf)
        nq = math.sqrt(qf[0] * qf[0] + qf[1] * qf[1] + qf[2] * qf[2] + qf[3] * qf[3])
        for j in range(4):
            qf[j] = qf[j] / nq if nq > 0.0 else math.nan
        if not (ok and _finite(pf) and _finite(vf) and _finite(qf) and _finite(wf)
                and _finite(bd) and _finite(gam) and _finite(osc)):
            ls[S_NNONFINITE] += 1.0
            restart(ls)
            return R_NON_FINITE
    # d_hat = M [R_f^T b_NED; beta], each axis bounded by its reach: the constant
    # part (the predictor adds the waves over its horizon); d_law: the wrench the
    # law compensates, with the wave oscillators carried to t_step + lead (the
    # disturbance predicted over the delay and the hold's mean delay)
    R_f = scratch(9).reshape((3, 3))
    _quat_R(qf, R_f)
    acc = scratch(6)
    _mT3(R_f, bd[0:3], acc[0:3])
    for j in range(3):
        acc[3 + j] = bd[3 + j]
    d_hat = scratch(6)
    _M6(P, P_M, acc, d_hat)
    tw = t_step + kv[K_LEAD] - t_m
    wav, wb = scratch_zeros(6), scratch(3)
    for j in range(6):
        if om[j] > 0.0:
            wav[j] = osc[2 * j] * math.cos(om[j] * tw) + osc[2 * j + 1] * math.sin(om[j] * tw)
    _mT3(R_f, wav[0:3], wb)
    for j in range(3):
        acc[j] += wb[j]
        acc[3 + j] += wav[3 + j]
    d_law = scratch(6)
    _M6(P, P_M, acc, d_law)
    for j in range(6):
        lim = kv[K_DLIM + j]
        d_hat[j] = min(max(d_hat[j], -lim), lim)
        d_law[j] = min(max(d_law[j], -lim), lim)
    ls[S_TM_LAST] = t_m
    ls[S_HAS_TM] = 1.0
    nu = scratch(6)
    _mT3(R_f, vf, nu[0:3])
    for j in range(3):
        nu[3 + j] = wf[j]
    # ---- the state at t_step + lead, and the errors there ----
    lead = kv[K_LEAD]
    ps, qs, vs, ws = scratch(3), scratch(4), scratch(3), scratch(3)
    if pred_model:
        uu = scratch(6)
        _predict(ls, P, kv, pf, qf, nu, tau_a, t_m, t_step + lead, d_hat, gam, osc, om, Ta, ps, qs,
                 vs, ws, uu)
    else:   # kinematic: the filtered sample carried by age + lead
        lat = kv[K_LAT]
        for j in range(3):
            ps[j] = pf[j] + lat * vf[j] + 0.5 * lat * lat * apv[j]
            vs[j] = vf[j] + lat * apv[j]
            ws[j] = wf[j]
        dq = scratch(4)
        _rotvec_quat(lat * wf[0], lat * wf[1], lat * wf[2], dq)
        _quat_mul(qf, dq, qs)
    xi, xi_dot, pa = scratch(6), scratch(6), scratch(PA_SIZE)
    errors(ps, qs, vs, ws, eta_d, eta_d_dot, eta_d_ddot, lead, xi, xi_dot, pa)
    # ---- the plan: T = max(Tc, tc_margin x tc_min) (tc_policy) ----
    if ls[S_PLANNED] == 0.0:
        tc = kv[K_TC]
        tcm, ls[S_HOLD] = plan_tc(xi, xi_dot, pa, P, kv)   # the hold: why tcm is inf
        if kv[K_TS] != 0.0:   # the smallest feasible promise: the profile's, and the loss
            tcm *= 1.0 + kv[K_TS_BUDGET]
        ls[S_TCMIN] = tcm
        # no_feasible_start (still reported): plan at the least demanding profile
        tplan = tcm
        if not math.isfinite(tcm) and ls[S_HOLD] <= 1.0:
            tplan = least_demanding_t(xi, xi_dot, pa, P, kv)
            if kv[K_TS] != 0.0:
                tplan *= 1.0 + kv[K_TS_BUDGET]
        want = kv[K_TC_MARGIN] * tplan
        if tc < want:
            if kv[K_POLICY] != 0.0 and tc < tcm:
                return R_INFEASIBLE
            T = want if math.isfinite(want) else tc
        else:
            T = tc
        ls[S_PLANNED] = 1.0
        ls[S_T0] = ls[S_TIME]
        ls[S_T] = T
        Tp = T
        if kv[K_TS] != 0.0:   # the profile ends early enough that its clock may lose
            Tp = _profile_duration(tc, T, kv[K_TC_MARGIN] * tplan / (1.0 + kv[K_TS_BUDGET]))
            ls[S_LOST] = T - Tp
            ls[S_TAU], ls[S_SD], ls[S_SDD], ls[S_TAU_T], ls[S_USHARE] = 0.0, 1.0, 0.0, 0.0, 0.0
        ls[S_TP] = Tp
        ls[S_TV_PLAN] = min(Tp, kv[K_TV])
        for j in range(6):
            ls[S_A + j] = xi[j]
            ls[S_V + j] = xi_dot[j]
    t_rel = ls[S_TIME] - ls[S_T0]
    T, Tv, w = ls[S_TP], ls[S_TV_PLAN], kv[K_BLEND]
    scaled = kv[K_TS] != 0.0
    tau_p, sd, sdd = t_rel, 1.0, 0.0
    if scaled:
        tau_p, sd, sdd = _clock(ls, kv, t_rel, h, T)
    delta, delta_dot, sigma, xs_dd = scratch(6), scratch(6), scratch(6), scratch(6)
    for j in range(6):
        xs, xs_d, xs_dd[j] = profile(ls[S_A + j], ls[S_V + j], T, Tv, tau_p, w)
        if scaled:   # xi*(tau(t)): d/dt = xi*' s_dot, d2/dt2 = xi*'' s_dot^2 + xi*' s_ddot
            xs_dd[j] = xs_dd[j] * sd * sd + xs_d * sdd
            xs_d = xs_d * sd
        delta[j] = xi[j] - xs
        delta_dot[j] = xi_dot[j] - xs_d
        sigma[j] = delta_dot[j] + kv[K_LAM + j] * delta[j]
    R_p = pa[PA_R:PA_R + 9].reshape((3, 3))
    nu_p = scratch(6)
    for j in range(3):
        nu_p[j] = pa[PA_V + j]
        nu_p[3 + j] = pa[PA_W + j]
    n_pred = scratch(6)
    if kv[K_HAS_VC] != 0.0:   # n of the relative-velocity model: -M nu_dot at tau = 0
        vcb = scratch(3)
        _mT3(R_p, kv[K_VC:K_VC + 3], vcb)
        nd = nu_dot_current(P, R_p[2, 0], R_p[2, 1], R_p[2, 2], nu_p[0], nu_p[1], nu_p[2],
                            nu_p[3], nu_p[4], nu_p[5], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                            vcb[0], vcb[1], vcb[2])
        ndv = scratch(6)
        for j in range(6):
            ndv[j] = -nd[j]
        _M6(P, P_M, ndv, n_pred)
    else:
        _n_of(P, nu_p, R_p, n_pred)
    # ---- the nominal acceleration command, then the wrench (eq. 2 solved for tau) ----
    xi_dd0 = scratch(6)
    for j in range(6):
        xi_dd0[j] = xs_dd[j] - kv[K_LAM + j] * delta_dot[j] - kv[K_K + j] * sigma[j]
    Gi = scratch(9).reshape((3, 3))
    _G_inv(pa, Gi)
    if kv[K_DPLAN] != 0.0:
        _damping_at_plan(P, kv, R_p, nu_p, delta_dot, Gi, n_pred)
    nd0 = scratch(6)
    nu_dot_cmd(xi_dd0, pa, Gi, False, nd0)
    Mnd = scratch(6)
    _M6(P, P_M, nd0, Mnd)
    tau_nom = scratch(6)
    for j in range(6):
        tau_nom[j] = Mnd[j] + n_pred[j] - d_law[j]
    # the robust gain from the stated bounds, per group
    rho = kv[K_RHO]
    ut = rho * math.sqrt(tau_nom[0] ** 2 + tau_nom[1] ** 2 + tau_nom[2] ** 2) + kv[K_DBAR_F]
    ur = rho * math.sqrt(tau_nom[3] ** 2 + tau_nom[4] ** 2 + tau_nom[5] ** 2) + kv[K_DBAR_M]
    Kt = kv[K_NMTT] * ut + kv[K_NMTR] * ur + kv[K_ETAK]
    Kr = 0.5 * (kv[K_NMRT] * ut + kv[K_NMRR] * ur) + kv[K_ETAK]   # |G| <= 1/2
    # the boundary layer: the stated one, K / layer_gain, and the sampled-data band of
    # the discrete reaching law (Gao, Wang & Homaifa 1995): phi >= K h / (1 - k h)
    phi = ls[S_PHI:S_PHI + 6]
    robust = scratch(6)
    reaching = ls[S_REACH:S_REACH + 6]
    sw = kv[K_SW]
    for j in range(6):
        K = Kt if j < 3 else Kr
        ph = max(kv[K_PHI0], K / kv[K_KPHI + j])
        ph = max(ph, K * h / max(1.0 - kv[K_K + j] * h, 0.1))
        phi[j] = ph
        x = sigma[j] / ph
        if sw == SW_SAT:
            g = min(max(x, -1.0), 1.0)
        elif sw == SW_TANH:
            g = math.tanh(x)
        else:
            g = 1.0 if sigma[j] > 0.0 else (-1.0 if sigma[j] < 0.0 else 0.0)
        robust[j] = -K * g
        reaching[j] = -kv[K_K + j] * sigma[j] + robust[j]
        ls[S_SIGMA + j] = sigma[j]
    ndr = scratch(6)
    nu_dot_cmd(robust, pa, Gi, True, ndr)
    _M6(P, P_M, ndr, Mnd)
    for j in range(6):
        tau_raw[j] = tau_nom[j] + Mnd[j]
    # the estimated control effectiveness (robust_kalman), the predictor's model
    # solved for tau: the thrust's NED acceleration R [M^-1 tau]_lin is scaled by
    # 1 + gam_NED per axis, so the command's a_lin = [M^-1 tau_raw]_lin becomes R^T
    # diag(1 / (1 + gam_NED)) R a_lin (M [that - a_lin; 0] added to the wrench; 0
    # when gam_NED is 0, so not formed where it is not estimated); the rotations'
    # nu_dot = (1 + gam) M^-1 (tau - n) + beta
    # per body axis
    if kv[K_GP] != 0.0:   # where the translations estimate it (gam_NED is 0 elsewhere)
        ainc = scratch(6)
        for j in range(6):
            ainc[j] = tau_raw[j]
        alin = scratch(6)
        _M6(P, P_MINV, ainc, alin)
        an, cb = scratch(3), scratch(3)
        _m3(R_p, alin[0:3], an)
        for j in range(3):
            an[j] = an[j] * (1.0 / (1.0 + gam[j]) - 1.0)
        _mT3(R_p, an, cb)
        for j in range(3):
            ainc[j] = cb[j]
            ainc[3 + j] = 0.0
        _M6(P, P_M, ainc, alin)
        for j in range(6):
            tau_raw[j] += alin[j]
    for j in range(3):
        tau_raw[3 + j] = n_pred[3 + j] + (tau_raw[3 + j] - n_pred[3 + j]) / (1.0 + gam[3 + j])
    a_cmd = scratch(3)
    for j in range(3):
        a_cmd[j] = pa[PA_AD + j] + xi_dd0[j] + robust[j]
    # ---- the non-finite guard: any internal value not finite -> held, restarted ----
    if not (_finite(tau_raw) and _finite(d_law) and _finite(bd) and _finite(pf)
            and _finite(vf) and _finite(xi) and _finite(xi_dot) and _finite(a_cmd)):
        ls[S_NNONFINITE] += 1.0
        restart(ls)
        return R_NON_FINITE
    # ---- the output bound: the thrust envelope (or the box), the |tau| bound ----
    acted = False
    for j in range(6):
        b = min(bound, tau_max[j]) if sat_out else bound
        tau[j] = min(max(tau_raw[j], -b), b)
    if kv[K_THR] != 0.0:
        n = int(kv[K_NTHR])
        if n <= 16:   # the forces and limit states in the frame (kernels.scratch)
            acted = _onto_envelope(kv, ls, dt, tau, tau_raw, scratch(16)[:n], scratch_int(16)[:n])
        else:
            acted = _onto_envelope_heap(kv, ls, dt, tau, tau_raw, n)
    else:
        for j in range(6):
            lim = kv[K_TLIM + j]
            v = min(max(tau[j], -lim), lim)
            if v != tau_raw[j]:
                acted = True
            tau[j] = v
        if kv[K_TS] != 0.0:
            u = 1.0 if acted else 0.0
            for j in range(6):
                if kv[K_TLIM + j] > 0.0:
                    u = max(u, abs(tau[j]) / kv[K_TLIM + j])
            ls[S_USHARE] = max(u, ls[S_USHARE] - U_DECAY * dt)
    if not pred_model:
        for j in range(3):
            apv[j] = a_cmd[j]
    # ---- the command sent, kept for the Kalman filter and the predictor ----
    nh = int(ls[S_HN])
    cap = int(ls[S_HCAP])
    if nh == cap:   # full (a loop much faster than control_period): drop the oldest
        for i in range(S_HIST, S_HIST + H_W * (cap - 1)):   # forwards: no copy needed
            ls[i] = ls[i + H_W]
        nh -= 1
    o = S_HIST + H_W * nh
    ls[o] = t_step
    for j in range(6):
        ls[o + 1 + j] = tau[j]
    for j in range(3):
        ls[o + 7 + j] = a_cmd[j]
    nh += 1
    keep = t_m - 2.0 * max(h, 0.0)   # the command active at the next sample on
    drop = 0
    while nh - drop > 1 and ls[S_HIST + H_W * (drop + 1)] <= keep:
        drop += 1
    if drop > 0:
        for i in range(S_HIST, S_HIST + H_W * (nh - drop)):   # forwards: no copy needed
            ls[i] = ls[i + H_W * drop]
        nh -= drop
    ls[S_HN] = nh
    for j in range(6):
        ls[S_DHAT + j] = d_hat[j]
    ls[S_NSTEPS] += 1.0
    if acted:
        ls[S_NBOUNDED] += 1.0
    ls[S_TREL] = t_rel
    for j in range(6):
        o6[0, j] = xi[j] if j < 3 else 2.0 * xi[j]
        o6[1, j] = xi_dot[j] if j < 3 else 2.0 * xi_dot[j]
        o6[2, j] = sigma[j]
        o6[3, j] = reaching[j]
        o6[4, j] = 1.0 if abs(sigma[j]) > phi[j] else 0.0
        o6[5, j] = d_law[j]
    ls[S_ACTED] = 1.0 if acted else 0.0
    return R_OK


@njit(refcounts=False)
def law_rows(t, mo, q_unit, eta_d, eta_d_dot, eta_d_ddot, P, kv, ls, bound, sat_out, tau_max,
             e, e_dot, out, xo, tau_raw, tau):
    """``robust_step`` as a law of rov_control.step (its ``law``, after pre_law):
    the sample's position, unit quaternion and twist from pre_law's measurement
    ``mo`` and ``q_unit``, the time t of the odometry's stamp. It forms its
    wrench itself (tau_raw, tau) and writes what the state row reports: the
    errors at the predicted state (e, e_dot), ``out`` (5 x 6: no acceleration
    command (0), sigma, reaching, cv (0), phase) and, when ``xo`` has room for
    them, its STATE_EXTRA (plan.tc, plan.tc_min (robust_plan.reported_tc_min: -1
    or -2 for inf), plan.t, d_hat).
    -> R_OK or R_BOUNDED (the bound changed the wrench), R_BAD_TIME (t went
    back), R_NON_FINITE (held, its state restarted) or R_INFEASIBLE
    (tc_policy 'error')."""
    o6 = scratch(36).reshape((6, 6))
    r = robust_step(t, True, mo[0:3], q_unit, mo[6:12], eta_d, eta_d_dot, eta_d_ddot, P, kv, ls,
                    bound, sat_out, tau_max, tau_raw, tau, o6)
    if r != R_OK:
        return r
    for j in range(6):
        e[j] = o6[0, j]
        e_dot[j] = o6[1, j]
        out[0, j] = 0.0
        out[1, j] = o6[2, j]
        out[2, j] = o6[3, j]
        out[3, j] = 0.0
        out[4, j] = o6[4, j]
    if xo.shape[0] >= N_EXTRA:
        xo[0] = ls[S_T]
        xo[1] = reported_tc_min(ls[S_TCMIN], ls[S_HOLD])
        xo[2] = ls[S_TREL]
        for j in range(6):
            xo[3 + j] = o6[5, j]
    return R_BOUNDED if ls[S_ACTED] != 0.0 else R_OK

