"""The compiled kernels of the mixer inverse (rov_ardusub.mixer, whose docstring
gives the model): the T200 curve and its inverse, the mixer as ArduSub runs it
(``_realised_kernel``), the feasibility scaling, the damped Gauss-Newton and the
whole solve past the allocation (``_solve_kernel``). ROS-free; numpy and
rov_description.jit only. tests/test_ardusub_mixer.py holds them equal to the
module's numpy functions (``solve_reference``, ``realised_reference``)."""
from __future__ import annotations

import numpy as np

from rov_description.jit import njit

#: RC / motor pulses (us): ArduSub's defaults, RC_Channel and calc_thrust_to_pwm
PWM_MIN, PWM_TRIM, PWM_MAX = 1100, 1500, 1900


@njit
def _esc_thrust(u, F, R, e, db, T, dT):
    """ESC thrust T and dT/du of commands u (the curve's model, F u^e forward, -R |u|^e
    reverse, 0 in the dead band |u| < db; there the derivative at its edge, so the
    Jacobian stays regular)."""
    for i in range(u.shape[0]):
        a = abs(u[i])
        k = F if u[i] >= 0.0 else R
        if a >= db:
            T[i] = k * a ** e if u[i] >= 0.0 else -k * a ** e
        else:
            T[i] = 0.0
        dT[i] = e * k * max(a, db) ** (e - 1.0)


@njit
def _feasible(A, p):
    """Clip p to [-1, 1] and scale each group (rpt: motors 5-8 with roll, pitch,
    throttle; yfl: motors 1-4 with yaw, forward, lateral) so its mix stays in [-1, 1]."""
    for k in range(6):
        p[k] = min(1.0, max(-1.0, p[k]))
    for g in range(2):
        m = 0.0
        for i in range(4):
            row = 4 + i if g == 0 else i
            v = 0.0
            for k in range(6):
                if (g == 0) == (k == 0 or k == 1 or k == 3):
                    v += A[row, k] * p[k]
            m = max(m, abs(v))
        if m > 1.0:
            for k in range(6):
                if (g == 0) == (k == 0 or k == 1 or k == 3):
                    p[k] /= m


@njit
def _lm(A, WBm, d, Wtau, p, F, R, e, db, iterations):
    """Damped Gauss-Newton (Levenberg-Marquardt) on r(p) = W (B_m d T(A p) - tau), p
    kept feasible; p updated in place; -> the final cost."""
    n = A.shape[0]
    u = np.empty(n)
    T = np.empty(n)
    dT = np.empty(n)
    Tn = np.empty(n)
    dTn = np.empty(n)
    u[:] = A @ p
    _esc_thrust(u, F, R, e, db, T, dT)
    r = WBm @ (d * T) - Wtau
    cost = r @ r
    lam = 1e-4
    pn = np.empty(6)
    for _ in range(iterations):
        J = (WBm * (d * dT)) @ A
        JTJ = J.T @ J
        g = J.T @ r
        ok = False
        cn = cost
        rn = r
        for _try in range(5):
            M = JTJ.copy()
            for k in range(6):
                M[k, k] += lam * JTJ[k, k] + 1e-9
            pn[:] = p - np.linalg.solve(M, g)
            _feasible(A, pn)
            u[:] = A @ pn
            _esc_thrust(u, F, R, e, db, Tn, dTn)
            rn = WBm @ (d * Tn) - Wtau
            cn = rn @ rn
            if cn < cost:
                ok = True
                break
            lam *= 10.0
        if not ok:
            break
        done = cost - cn < 1e-9 * (1.0 + cost)
        p[:] = pn
        r = rn
        cost = cn
        dT[:] = dTn
        lam = max(lam * 0.3, 1e-9)
        if done or cost < 1e-8:
            break
    return cost


@njit
def _curve_thrust(pwm, cv, out):
    """ThrustCurve.thrust (rov_description.thrust_curve) for pulses ``pwm``, the
    curve's constants in ``cv`` (``_curve_constants``), into ``out``."""
    F, R, e, stop, span_f, span_r, lo, hi, db = cv[0], cv[1], cv[2], cv[3], cv[4], cv[5], \
        cv[6], cv[7], cv[8]
    for i in range(pwm.shape[0]):
        off = min(max(pwm[i], lo), hi) - stop
        if off >= db:
            out[i] = F * (off / span_f) ** e
        elif off <= -db:
            out[i] = -R * (-off / span_r) ** e
        else:
            out[i] = 0.0


@njit
def _curve_pwm(f, cv, out):
    """ThrustCurve.pwm: the pulse of each force ``f`` (N), into ``out``."""
    F, R, ie, stop, span_f, span_r = cv[0], cv[1], 1.0 / cv[2], cv[3], cv[4], cv[5]
    for i in range(f.shape[0]):
        if f[i] > 0.0:
            out[i] = stop + span_f * min(f[i] / F, 1.0) ** ie
        elif f[i] < 0.0:
            out[i] = stop - span_r * min(-f[i] / R, 1.0) ** ie
        else:
            out[i] = stop


@njit
def _realised_kernel(ch, d, Bm, cv, w, factors, ch_index):
    """``realised``: the wrench ``w`` (6,) RC channels 1..6 give, as ``mix``,
    ``motor_pwm``, the curve and B_m compute it (the pilot inputs from the
    channels by ``ch_index``, the pilot axis of each channel; ``factors`` the
    frame's, VECTORED_6DOF_FACTORS)."""
    p = np.empty(6)
    for c in range(6):
        p[ch_index[c]] = min(1.0, max(-1.0, (ch[c] - PWM_TRIM) / 400.0))
    A = factors
    rpt = np.zeros(8)
    yfl = np.zeros(8)
    for i in range(8):
        for k in (0, 1, 3):
            rpt[i] += A[i, k] * p[k]
        for k in (2, 4, 5):
            yfl[i] += A[i, k] * p[k]
    rm = 1.0
    ym = 1.0
    for i in range(8):
        rm = max(rm, abs(rpt[i]))
        ym = max(ym, abs(yfl[i]))
    pwm = np.empty(8)
    for i in range(8):
        u = min(1.0, max(-1.0, d[i] * (rpt[i] / rm + yfl[i] / ym)))
        pwm[i] = min(float(PWM_MAX), max(float(PWM_MIN), np.floor(PWM_TRIM + 400.0 * u + 1e-6)))
    T = np.empty(8)
    _curve_thrust(pwm, cv, T)
    for r in range(6):
        s = 0.0
        for i in range(8):
            s += Bm[r, i] * d[i] * T[i]
        w[r] = s


@njit
def _solve_kernel(f, idx, sign, A, A_pinv, WBm, d, Wtau, Bm, cv, lm, iterations, ch, w,
                  factors, ch_index):
    """``solve`` past the allocation ``f``: its start (the forces along the
    factor directions, their pulses, the mixer's output, projected on its range),
    the damped Gauss-Newton, the rounding to channels ``ch`` (6,) and their
    realised wrench ``w``; one compiled call per command."""
    g = np.empty(8)
    for i in range(8):
        g[i] = d[i] * sign[i] * f[idx[i]]
    pwm = np.empty(8)
    _curve_pwm(g, cv, pwm)
    u = (pwm - PWM_TRIM) / 400.0
    p = A_pinv @ u
    _feasible(A, p)
    _lm(A, WBm, d, Wtau, p, lm[0], lm[1], lm[2], lm[3], iterations)
    for c in range(6):
        ch[c] = min(float(PWM_MAX), max(float(PWM_MIN), np.rint(PWM_TRIM + 400.0 * p[ch_index[c]])))
    _realised_kernel(ch, d, Bm, cv, w, factors, ch_index)
