"""robust_ptnftsmc's law, compiled: the slots of its constants and state, the
errors on SO(3) and the wrench's parts (the step itself, over these, is
robust_loop.robust_step; the plan's smallest feasible Tc is robust_plan).

The equations, their sources and the symbols are in robust_ptnftsmc.py's
module docstring and docs/controllers.md ("robust_ptnftsmc", "The loop a real
vehicle gives"); robust_loop.robust_step writes them out on floats, so that one
compiled call does the whole law: the Kalman filter over position, velocity and
disturbance at the sample's time (robust_kalman), the state predictor over the commands already sent through
the thrusters' lag, the errors on SO(3) (``errors``), the plan of the error
profile with the smallest feasible Tc on the thrust envelope (robust_plan.tc_min), the
sliding surface with its boundary layer, the body wrench of eq. (2)
(``nu_dot_cmd``) and its bound onto the envelope
(``rov_description.thrusters.alloc_kernel``, the allocation every node uses).

Everything the law remembers between steps is in ``ls`` (the ``S_*`` slots,
then the commands sent, ``H_W`` floats each); everything it is configured with
is in ``kv`` (the ``K_*`` slots, then the thrusters' matrices). The plugin
(RobustPTNFTSMC) builds both; ``ControllerCore`` and the batch engine's
compiled loop hand them to ``rov_control.step.control_step``, which calls
``robust_step`` for this law, so the node (one call per odometry message), the
Python step loop and the compiled loop run the same compiled code
(tests/test_compiled_loop.py holds the two loops equal to the bit).

Compiled without fast-math (rov_description.jit); every division is guarded
(numba's float division by zero raises). A non-finite value inside the law
ends in LAW_NON_FINITE: the caller holds the last safe command, the Kalman
filter restarts, the count is kept (``S_NNONFINITE``).
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.allocation import alloc_cache_size
from rov_description.kernels import P_M, P_RW, P_WB, njit, scratch

#: the scalar part of the error quaternion is floored at this value in G^-1 (so3.ETA_MIN)
ETA_MIN = 0.2

# ---- slots of kv (float64): the gains and constants -------------------------------------
_names = ("TC", "TC_MARGIN", "POLICY", "RHO", "DBAR_F", "DBAR_M", "ETAK", "H", "TA", "LEAD",
          "AGE", "LAT", "PRED_MODEL", "BLEND", "TV", "CUR", "RESERVE", "SW",
          "PHI0", "THR", "NTHR", "TOL", "MAXIT", "NMTT", "NMTR", "NMRT", "NMRR", "QG", "SG0",
          "GMIN", "GMAXE", "HAS_VC", "VC", "VC1", "VC2", "GP", "DPLAN", "TS", "TS_SHARE",
          "TS_BUDGET")
(K_TC, K_TC_MARGIN, K_POLICY, K_RHO, K_DBAR_F, K_DBAR_M, K_ETAK, K_H, K_TA, K_LEAD, K_AGE,
 K_LAT, K_PRED_MODEL, K_BLEND, K_TV, K_CUR, K_RESERVE, K_SW, K_PHI0, K_THR,
 K_NTHR, K_TOL, K_MAXIT, K_NMTT, K_NMTR, K_NMRT, K_NMRR, K_QG, K_SG0, K_GMIN,
 K_GMAXE, K_HAS_VC, K_VC, _K_VC1, _K_VC2, K_GP, K_DPLAN, K_TS, K_TS_SHARE,
 K_TS_BUDGET) = range(len(_names))
#: K_HAS_VC: whether the model has a water current, K_VC.. + 3 its NED velocity (m/s):
#: the predictor and the feed-forward use the relative-velocity model (kernels.nu_dot_current);
#: K_GP: whether the translations estimate their control effectiveness (1) or take the
#: model's mass as is (0; robust_delay.effectiveness_on); K_DPLAN: whether the law's
#: feed-forward takes the damping at the plan's velocity (1) or at the predicted one (0;
#: the gain damping_feedforward, robust_loop); K_TS: whether the profile runs on its own
#: clock, slowed near the envelope (1; the gain time_scaling, robust_clock._clock) or on
#: the run's time (0), K_TS_SHARE the share of a thruster's limit above which it slows,
#: K_TS_BUDGET the time it may lose, as a share of the profile's duration
_o = len(_names)
#: per DOF (6 each), after the surface, reaching and layer gains: K_QB the Kalman
#: filter's disturbance random-walk intensity, K_SX / K_SV the odometry's noise std
#: of the pose / the twist (body for the velocity), K_SB0 the disturbance's initial
#: std (robust_kalman), K_OM the wave oscillator's frequency (rad/s; 0: none), K_QS
#: its states' random-walk intensity, K_DW the external wrench of unknown sign the plan
#: keeps room for per body axis, K_DC the constant external wrench it holds against
#: (signed; robust_plan)
(K_LAM, K_K, K_KPHI, K_QB, K_GMAX, K_DLIM, K_TLIM, K_MD, K_SX, K_SV,
 K_SB0, K_OM, K_QS, K_DW, K_DC) = (_o + 6 * i for i in range(15))
#: the first slot of the thrusters' arrays: A ((6 + n) x n), B (6 x n), weights (6),
#: lo (n), hi (n), B^+ (n x 6), row-major, then the plan's waves' amplitude at each
#: thruster (n; robust_plan) (``kv_size``)
K_ARR = _o + 90
#: switching functions (params 'switching')
SW_SIGN, SW_SAT, SW_TANH = 0, 1, 2


def kv_size(n: int) -> int:
    """The length of kv for n thrusters (0: the box envelope), with the
    allocation's scratch at its end (``_alloc_slot``)."""
    return K_ARR + (6 + n) * n + 6 * n + 6 + 2 * n + 6 * n + n + _alloc_size(n)


@njit(refcounts=False)
def _arr_slots(n):
    a = K_ARR
    b = a + (6 + n) * n
    w = b + 6 * n
    lo = w + 6
    hi = lo + n
    bp = hi + n
    return a, b, w, lo, hi, bp


@njit(refcounts=False)
def _alloc_size(n: int) -> int:
    """Floats of the output bound's allocation scratch for n thrusters (none for
    the box): ``rov_description.allocation.alloc_scratch``'s length, [W tau; 0]
    and the cache of the factorisations that depend on A and B only."""
    return 6 + n + alloc_cache_size(n) if n > 0 else 0


@njit(refcounts=False)
def _alloc_slot(n):
    """The first slot of the allocation scratch in kv (after the plan's wave
    amplitudes), and its length. It is zeros when kv is built (no cache yet);
    the law's first bounded step fills the cache, tied to the A and B in the
    same kv, and later steps reuse it: the same allocation to the last bit
    (tests/test_thrusters.py), about 1.8 us a step less (4.0 -> 2.2 us for a
    feasible wrench, benchmarks/bench_allocation.py)."""
    return _arr_slots(n)[5] + 7 * n, _alloc_size(n)


# ---- slots of ls (float64): the law's state -----------------------------------------------
_snames = ("PLANNED", "T0", "T", "TV_PLAN", "TCMIN", "TIME", "HAS_TLAST", "TLAST", "NSTEPS",
           "NBOUNDED", "NNONFINITE", "HAS_F", "HAS_TM", "TM_LAST", "TREL", "HN", "HCAP", "ACTED",
           "TP", "TAU", "SD", "SDD", "TAU_T", "USHARE", "LOST", "HOLD")
(S_PLANNED, S_T0, S_T, S_TV_PLAN, S_TCMIN, S_TIME, S_HAS_TLAST, S_TLAST, S_NSTEPS, S_NBOUNDED,
 S_NNONFINITE, S_HAS_F, S_HAS_TM, S_TM_LAST, S_TREL, S_HN, S_HCAP, S_ACTED,
 S_TP, S_TAU, S_SD, S_SDD, S_TAU_T, S_USHARE, S_LOST, S_HOLD) = range(len(_snames))
#: S_T the predefined time the plan promises (plan.tc), S_TP the profile's duration on
#: its own clock (S_T without time scaling), S_TAU that clock, S_SD / S_SDD its rate and
#: acceleration, S_TAU_T the run's time at its last update, S_USHARE the largest share of
#: a thruster's limit the last command asked, S_LOST the time the clock may lose
#: (robust_clock._clock), S_HOLD the share of the envelope the hold asked at planning
#: (robust_plan.hold_share: the reference held at its own attitude then; which
#: of its two reasons S_TCMIN is inf for, robust_plan.reported_tc_min; the law does
#: not read it)
_o = len(_snames)
#: S_BD the Kalman filter's disturbance b = [NED (m/s^2); body (rad/s^2)], S_DHAT
#: the wrench it gives (M [R^T b_NED; beta], bounded), S_TAUA the thrusters' lag state
(S_A, S_V, S_BD, S_DHAT, S_TAUA, S_PHI, S_SIGMA, S_REACH) = (_o + 6 * i for i in range(8))
_o += 48
#: the Kalman filter's estimate at the last sample's time: position, velocity (NED),
#: the last commanded acceleration (kinematic predictor), attitude, body rate, and the
#: three translational 6 x 6 covariances over (x, v, b, gamma, c1, c2) (robust_kalman)
S_PF, S_VF, S_APREV = _o, _o + 3, _o + 6
S_QF, S_WF, S_KP = _o + 9, _o + 13, _o + 16
#: every DOF's control effectiveness error gamma (6: the NED axes, then the body
#: axes), the wave oscillator's states (c1, c2) per DOF (12: DOF j at 2 j; NED for the
#: translation, body for the rotation), the rotational 6 x 6 covariances over (x, v,
#: b, gamma, c1, c2)
S_GAM, S_OSC, S_KP6 = _o + 124, _o + 130, _o + 142
#: the commands sent, oldest first: HCAP entries of (t issued, tau (6), the commanded NED
#: acceleration (3))
S_HIST = _o + 250
H_W = 10


def ls_size(cap: int) -> int:
    return S_HIST + H_W * cap


def hist_cap(age: float, h: float) -> int:
    """Room for the commands the Kalman filter and the predictor look back on: those
    issued from 2 periods before the sample's time on (4 x that at the
    configured period, for a loop that runs faster than it; 64 at least)."""
    return int(min(4096, max(64, 4.0 * (age + 2.0 * h) / h + 8.0)))


# ---- small vector helpers ----------------------------------------------------------------------
@njit(refcounts=False)
def _quat_mul(a, b, out):
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw


@njit(refcounts=False)
def _quat_R(q, R):
    """Rotation matrix (body -> world) of a unit quaternion [w x y z] (frames.quat_to_R)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(refcounts=False)
def _euler_quat(phi, theta, psi, q):
    """Quaternion of R = Rz(psi) Ry(theta) Rx(phi) (frames.euler_to_quat)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy


@njit(refcounts=False)
def _rotvec_quat(r0, r1, r2, q):
    """Unit quaternion of the rotation vector r (axis * angle) (so3.rotvec_quat)."""
    a = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if not math.isfinite(a):   # absurd input: no rotation (the caller's guard acts)
        q[0], q[1], q[2], q[3] = 1.0, 0.0, 0.0, 0.0
    elif a < 1e-12:
        n = math.sqrt(1.0 + 0.25 * a * a)
        q[0], q[1], q[2], q[3] = 1.0 / n, 0.5 * r0 / n, 0.5 * r1 / n, 0.5 * r2 / n
    else:
        k = math.sin(0.5 * a) / a
        q[0], q[1], q[2], q[3] = math.cos(0.5 * a), k * r0, k * r1, k * r2


@njit(refcounts=False)
def _mT3(R, x, out):
    """out = R^T x (3 x 3)."""
    for i in range(3):
        out[i] = R[0, i] * x[0] + R[1, i] * x[1] + R[2, i] * x[2]


@njit(refcounts=False)
def _m3(R, x, out):
    """out = R x (3 x 3)."""
    for i in range(3):
        out[i] = R[i, 0] * x[0] + R[i, 1] * x[1] + R[i, 2] * x[2]


@njit(refcounts=False)
def _M6(P, o, x, out):
    """out = the 6 x 6 matrix at P[o:o+36] (row-major) times x."""
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += P[o + 6 * i + j] * x[j]
        out[i] = s


@njit(refcounts=False)
def _n_of(P, nu, R, out):
    """C(nu) nu + D(nu) nu + g(q) of eq. (2), nominal model (VehicleModel's coriolis,
    damping, restoring; kernels.P slots)."""
    a = scratch(6)
    _M6(P, P_M, nu, a)
    a0, a1, a2, b0, b1, b2 = a[0], a[1], a[2], a[3], a[4], a[5]
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    cs = P[115]   # kernels.P_CS
    c = (q * a2 - r * a1, r * a0 - p * a2, p * a1 - q * a0,
         v * a2 - w * a1 + q * b2 - r * b1, w * a0 - u * a2 + r * b0 - p * b2,
         u * a1 - v * a0 + p * b1 - q * b0)
    e0, e1, e2 = R[2, 0], R[2, 1], R[2, 2]
    k = P[P_WB]
    x, y, z = P[P_RW], P[P_RW + 1], P[P_RW + 2]
    g = (-k * e0, -k * e1, -k * e2, -(y * e2 - z * e1), -(z * e0 - x * e2), -(x * e1 - y * e0))
    for j in range(6):
        out[j] = cs * c[j] + (P[99 + j] + P[105 + j] * abs(nu[j])) * nu[j] + g[j]


@njit(refcounts=False)
def _restoring(P, R, out):
    e0, e1, e2 = R[2, 0], R[2, 1], R[2, 2]
    k = P[P_WB]
    x, y, z = P[P_RW], P[P_RW + 1], P[P_RW + 2]
    out[0], out[1], out[2] = -k * e0, -k * e1, -k * e2
    out[3], out[4], out[5] = -(y * e2 - z * e1), -(z * e0 - x * e2), -(x * e1 - y * e0)


# ---- the error profile (robust_parts._profile_eval, per coordinate) -------------------------
@njit(refcounts=False)
def profile(A, V, T, Tv, t, w):
    """xi*(t), xi*_dot, xi*_ddot of one coordinate (robust_parts._profile_eval:
    the velocity part over Tv, the quintic blended with the quartic by w over T)."""
    u = min(t / Tv, 1.0)
    s = min(t / T, 1.0)
    D = 0.5 * V * Tv
    x = V * Tv * (u - u ** 3 + 0.5 * u ** 4)
    xd = V * (1.0 - 3.0 * u ** 2 + 2.0 * u ** 3)
    xdd = V / Tv * (6.0 * u ** 2 - 6.0 * u)
    c = A + D
    S = (1.0 - w) * (10.0 * s ** 3 - 15.0 * s ** 4 + 6.0 * s ** 5) + w * (4.0 * s ** 3 - 3.0 * s ** 4)
    S1 = (1.0 - w) * (30.0 * s ** 2 - 60.0 * s ** 3 + 30.0 * s ** 4) + w * (12.0 * s ** 2 - 12.0 * s ** 3)
    S2 = (1.0 - w) * (60.0 * s - 180.0 * s ** 2 + 120.0 * s ** 3) + w * (24.0 * s - 36.0 * s ** 2)
    if not t < T:
        S2 = 0.0          # the profile is 0 from T on: no acceleration
    return x - D + c * (1.0 - S), xd - c * S1 / T, xdd - c * S2 / T ** 2


# ---- the errors on SO(3) -------------------------------------------------------------------
# slots of the parts array pa (what the wrench and the feasibility test need)
PA_R, PA_V, PA_W, PA_AD, PA_VD, PA_H, PA_EPS, PA_RE, PA_WDB, PA_WDD, PA_WD, PA_WE, PA_EQD, \
    PA_SIZE = 0, 9, 12, 15, 18, 21, 22, 25, 34, 37, 40, 43, 46, 49


@njit(refcounts=False)
def errors(pos, q, v_w, w, eta_d, eta_d_dot, eta_d_ddot, lead, xi, xi_dot, pa):
    """(xi, xi_dot) and the parts (``PA_*``) at the state (pos, q, v NED, omega)
    and the reference carried to t + lead (robust_ptnftsmc.py, "Errors")."""
    R = pa[PA_R:PA_R + 9].reshape((3, 3))
    _quat_R(q, R)
    ed, edd = scratch(6), scratch(6)
    for j in range(6):
        ed[j] = eta_d[j]
        edd[j] = eta_d_dot[j]
    if lead > 0.0:   # the reference at t + lead (second order)
        for j in range(6):
            ed[j] = eta_d[j] + lead * eta_d_dot[j] + 0.5 * lead * lead * eta_d_ddot[j]
            edd[j] = eta_d_dot[j] + lead * eta_d_ddot[j]
    v = pa[PA_V:PA_V + 3]
    _mT3(R, v_w, v)
    for j in range(3):
        pa[PA_W + j] = w[j]
        pa[PA_AD + j] = eta_d_ddot[j]
        pa[PA_VD + j] = edd[j]
    # desired attitude (so3.desired_attitude): q_d, omega_d = T^-1 Theta_dot,
    # omega_d_dot = T^-1 Theta_ddot + dT^-1/dt Theta_dot (bounded at every attitude)
    phi, theta = ed[3], ed[4]
    qd = scratch(4)
    _euler_quat(phi, theta, ed[5], qd)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    dphi, dth, dpsi = edd[3], edd[4], edd[5]
    ddphi, ddth, ddpsi = eta_d_ddot[3], eta_d_ddot[4], eta_d_ddot[5]
    wd0 = dphi - st * dpsi
    wd1 = cf * dth + ct * sf * dpsi
    wd2 = -sf * dth + ct * cf * dpsi
    wdd0 = ddphi - st * ddpsi + (-ct * dth) * dpsi
    wdd1 = cf * ddth + ct * sf * ddpsi + ((-sf * dphi) * dth + (-st * sf * dth + ct * cf * dphi) * dpsi)
    wdd2 = -sf * ddth + ct * cf * ddpsi + ((-cf * dphi) * dth + (-st * cf * dth - ct * sf * dphi) * dpsi)
    pa[PA_WD], pa[PA_WD + 1], pa[PA_WD + 2] = wd0, wd1, wd2
    pa[PA_WDD], pa[PA_WDD + 1], pa[PA_WDD + 2] = wdd0, wdd1, wdd2
    for j in range(3):
        xi[j] = pos[j] - ed[j]
        xi_dot[j] = v_w[j] - edd[j]
    # q_e = q_d^* (x) q, eta >= 0 (so3.attitude_error)
    qc = scratch(4)
    qc[0], qc[1], qc[2], qc[3] = qd[0], -qd[1], -qd[2], -qd[3]
    qe = scratch(4)
    _quat_mul(qc, q, qe)
    n = math.sqrt(qe[0] * qe[0] + qe[1] * qe[1] + qe[2] * qe[2] + qe[3] * qe[3])
    sgn = 1.0 / n if n > 0.0 else math.nan
    if qe[0] < 0.0:
        sgn = -sgn
    for j in range(4):
        qe[j] *= sgn
    h = qe[0]
    pa[PA_H] = h
    for j in range(3):
        pa[PA_EPS + j] = qe[1 + j]
        xi[3 + j] = qe[1 + j]
    Re = pa[PA_RE:PA_RE + 9].reshape((3, 3))
    _quat_R(qe, Re)
    wdb = pa[PA_WDB:PA_WDB + 3]
    _mT3(Re, pa[PA_WD:PA_WD + 3], wdb)
    for j in range(3):
        pa[PA_WE + j] = w[j] - wdb[j]
    # e_q_dot = G(q_e) omega_e, G = 1/2 (eta I + S(eps))
    e0, e1, e2 = qe[1], qe[2], qe[3]
    we0, we1, we2 = pa[PA_WE], pa[PA_WE + 1], pa[PA_WE + 2]
    g0 = 0.5 * (h * we0 + (-e2 * we1 + e1 * we2))
    g1 = 0.5 * (h * we1 + (e2 * we0 - e0 * we2))
    g2 = 0.5 * (h * we2 + (-e1 * we0 + e0 * we1))
    pa[PA_EQD], pa[PA_EQD + 1], pa[PA_EQD + 2] = g0, g1, g2
    xi_dot[3], xi_dot[4], xi_dot[5] = g0, g1, g2


@njit(refcounts=False)
def _G_inv(pa, Gi):
    """G^-1 = 2 (eta I + eps eps^T / eta - S(eps)), eta floored at ETA_MIN (so3.G_inv)."""
    h = max(pa[PA_H], ETA_MIN)
    e = pa[PA_EPS:PA_EPS + 3]
    for i in range(3):
        for j in range(3):
            Gi[i, j] = 2.0 * ((h if i == j else 0.0) + e[i] * e[j] / h)
    Gi[0, 1] -= 2.0 * -e[2]
    Gi[0, 2] -= 2.0 * e[1]
    Gi[1, 0] -= 2.0 * e[2]
    Gi[1, 2] -= 2.0 * -e[0]
    Gi[2, 0] -= 2.0 * -e[1]
    Gi[2, 1] -= 2.0 * e[0]


@njit(refcounts=False)
def nu_dot_cmd(xi_dd, pa, Gi, linear_only, out):
    """nu_dot that gives xi_ddot = xi_dd (robust_ptnftsmc.py): with linear_only, the
    part linear in xi_dd alone (for adding the robust term)."""
    R = pa[PA_R:PA_R + 9].reshape((3, 3))
    tmp = scratch(3)
    if linear_only:
        _mT3(R, xi_dd[0:3], tmp)
        for i in range(3):
            out[i] = tmp[i]
            out[3 + i] = Gi[i, 0] * xi_dd[3] + Gi[i, 1] * xi_dd[4] + Gi[i, 2] * xi_dd[5]
        return
    a = scratch(3)
    for i in range(3):
        a[i] = pa[PA_AD + i] + xi_dd[i]
    _mT3(R, a, tmp)
    v0, v1, v2 = pa[PA_V], pa[PA_V + 1], pa[PA_V + 2]
    w0, w1, w2 = pa[PA_W], pa[PA_W + 1], pa[PA_W + 2]
    out[0] = tmp[0] - (w1 * v2 - w2 * v1)
    out[1] = tmp[1] - (w2 * v0 - w0 * v2)
    out[2] = tmp[2] - (w0 * v1 - w1 * v0)
    e0, e1, e2 = pa[PA_EPS], pa[PA_EPS + 1], pa[PA_EPS + 2]
    we0, we1, we2 = pa[PA_WE], pa[PA_WE + 1], pa[PA_WE + 2]
    q0, q1, q2 = pa[PA_EQD], pa[PA_EQD + 1], pa[PA_EQD + 2]
    h_dot = -0.5 * (e0 * we0 + e1 * we1 + e2 * we2)
    # G_dot = 1/2 (h_dot I + S(e_q_dot)); r = xi_dd_q - G_dot omega_e
    r0 = xi_dd[3] - 0.5 * (h_dot * we0 + (-q2 * we1 + q1 * we2))
    r1 = xi_dd[4] - 0.5 * (h_dot * we1 + (q2 * we0 - q0 * we2))
    r2 = xi_dd[5] - 0.5 * (h_dot * we2 + (-q1 * we0 + q0 * we1))
    Re = pa[PA_RE:PA_RE + 9].reshape((3, 3))
    _mT3(Re, pa[PA_WDD:PA_WDD + 3], tmp)
    d0, d1, d2 = pa[PA_WDB], pa[PA_WDB + 1], pa[PA_WDB + 2]
    cx = (we1 * d2 - we2 * d1, we2 * d0 - we0 * d2, we0 * d1 - we1 * d0)
    for i in range(3):
        out[3 + i] = (Gi[i, 0] * r0 + Gi[i, 1] * r1 + Gi[i, 2] * r2) + tmp[i] - cx[i]
