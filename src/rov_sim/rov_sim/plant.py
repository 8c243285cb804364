"""The true plant: 6-DOF ROV dynamics, fixed-step RK4, uncertainty, disturbance.

State ``x = [p_n(3), q(4), nu(6)]`` (13 floats): NED position of the body
origin (CO), unit quaternion ``[w x y z]`` body FRD -> NED, body velocity
``nu = [u v w p q r]`` (docs/architecture.md).

Dynamics (the paper's eqs. 1-2, Fossen form):

* kinematics, eq. (1) written with a quaternion instead of J(eta) (the
  paper's reference drives pitch through +-90 deg, where the Euler form is
  singular; the quaternion form is not):
  p_dot = R(q) nu1,  q_dot = 1/2 q (x) (0, omega),  omega = nu2;
* kinetics, eq. (2): M_true nu_dot + C_true(nu) nu + D_true(nu) nu + g_true
  = tau_applied + tau_d(t), evaluated by ``rov_description.model.VehicleModel``.

Parametric uncertainty (``Uncertainty``, relative errors of the true plant
against the nominal vehicle, the paper's Delta M, Delta C, Delta D, Delta g
of eq. 2): M_true = (1 + dM) M, C_true = (1 + dC) C(nu) (C formed from the
nominal M), D_true = (1 + dD) D(nu), g_true = (1 + dg) g.

Disturbance (``Disturbance``, Assumption 1: bounded with bounded derivative):
tau_d(t) = constant + amplitude * sin(2 pi f t + phase), body frame, added to
the applied wrench; and a constant irrotational water current v_c (NED),
handled in the hydrodynamics: C_A and D act on nu_r = nu - [R^T v_c; 0], plus
the term M_A nu_c_dot with nu_c_dot = [-(omega x R^T v_c); 0] (Fossen 2011,
sec. 10.3). With dM != 0 the added mass in that term is scaled as well.

Integration: classic RK4 with step dt, the wrench held constant over the
step; the quaternion is renormalised after every step. Time is
t = t0 + k * dt with an integer step counter k (no drift from summing dt).

Two implementations of the same dynamics: ``Plant`` (the equations written
out on floats and compiled, ``_rk4_steps`` with ``rov_description.kernels.nu_dot``;
the one that runs) and ``ReferencePlant`` (textbook 6x6 matrices from
``rov_description.model``, numpy; for tests and the benchmark). They agree
to rounding (tests/test_plant.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rov_description import kernels
from rov_description import model as _model
from rov_description.frames import euler_to_quat, quat_mul, quat_to_R
from rov_description.kernels import clip_box, njit
from rov_description.model import VehicleModel

from . import schema

#: |nu| (any component) above this counts as diverged (m/s, rad/s).
NU_LIMIT = 1e6
#: |p| (any component) above this counts as diverged (m).
POSITION_LIMIT = 1e9
#: rows of ``_rk4_steps``' scratch: four stages, the trial state, three wrenches, and
#: the disturbance at the end of the last step (row ``RK4_DIST``: its time, then tau_d)
RK4_WORK = 9
RK4_DIST = 8


class PlantDiverged(RuntimeError):
    """The state became non-finite or absurdly large."""


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be {n} numbers, got {value!r}") from None
    if a.shape != (n,):
        raise ValueError(f"{name}: must be {n} numbers, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: every entry must be finite, got {a.tolist()}")
    return a


@dataclass(frozen=True)
class Uncertainty:
    """Relative errors of the true plant vs the nominal model (eq. 2's Delta terms).

    Each must be finite, > -1 (the true term is (1 + d) times the nominal one,
    so it keeps its sign; M_true stays positive definite) and <= 10: the rules
    of ``rov_sim.schema.UncertaintySpec``, which experiment files and sim_node
    use too.
    """
    dM: float = 0.0
    dC: float = 0.0
    dD: float = 0.0
    dg: float = 0.0

    def __post_init__(self):
        spec = _spec(schema.UncertaintySpec, "Uncertainty",
                     {k: getattr(self, k) for k in schema.UncertaintySpec.model_fields})
        for name in schema.UncertaintySpec.model_fields:
            object.__setattr__(self, name, float(getattr(spec, name)))


def _spec(model, owner: str, values: dict):
    """``values`` validated by the schema model; ValueError 'Owner.field: rule'."""
    try:
        return schema.check(model, values)
    except schema.SchemaError as exc:
        raise ValueError(f"{owner}.{exc}") from None


def _zeros6():
    return np.zeros(6)


def _zeros3():
    return np.zeros(3)


@dataclass(frozen=True, eq=False)
class Disturbance:
    """External disturbance (Assumption 1: bounded, bounded derivative).

    tau_d(t) = constant + amplitude * sin(2 pi frequency_hz t + phase), body
    frame [X Y Z K M N] (N, N m; Hz; rad), and a constant irrotational water
    current ``current_ned`` (m/s, NED) that enters the hydrodynamics. The rules
    (lengths, finite, amplitude and frequency_hz >= 0) are those of
    ``rov_sim.schema.DisturbanceSpec``; the arrays are read-only.
    """
    constant: np.ndarray = field(default_factory=_zeros6)
    amplitude: np.ndarray = field(default_factory=_zeros6)
    frequency_hz: np.ndarray = field(default_factory=_zeros6)
    phase: np.ndarray = field(default_factory=_zeros6)
    current_ned: np.ndarray = field(default_factory=_zeros3)

    def __post_init__(self):
        names = tuple(schema.DisturbanceSpec.model_fields)
        spec = _spec(schema.DisturbanceSpec, "Disturbance",
                     {k: getattr(self, k) for k in names})
        for name in names:
            a = np.array(getattr(spec, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def has_wrench(self) -> bool:
        return bool(np.any(self.constant != 0) or np.any(self.amplitude != 0))

    @property
    def has_current(self) -> bool:
        return bool(np.any(self.current_ned != 0))

    def tau_d(self, t: float) -> np.ndarray:
        """Disturbance wrench at time t (body frame)."""
        return self.constant + self.amplitude * np.sin(
            2.0 * math.pi * self.frequency_hz * t + self.phase)

    def bound(self) -> np.ndarray:
        """|tau_d| <= bound, per axis (Assumption 1)."""
        return np.abs(self.constant) + self.amplitude

    def rate_bound(self) -> np.ndarray:
        """|d tau_d / dt| <= rate_bound, per axis (Assumption 1)."""
        return self.amplitude * 2.0 * math.pi * self.frequency_hz


class Plant:
    """The true vehicle, integrated with fixed-step RK4 (module docstring)."""

    def __init__(self, vehicle, dt: float = 0.001, uncertainty: Uncertainty | None = None,
                 disturbance: Disturbance | None = None, saturate: bool = False):
        dt = float(dt)
        if not math.isfinite(dt) or not 0.0 < dt <= 1.0:
            raise ValueError(f"dt = {dt}: must be in (0, 1] s")
        if uncertainty is not None and not isinstance(uncertainty, Uncertainty):
            raise TypeError("uncertainty: must be an rov_sim.plant.Uncertainty or None")
        if disturbance is not None and not isinstance(disturbance, Disturbance):
            raise TypeError("disturbance: must be an rov_sim.plant.Disturbance or None")
        self.vehicle = vehicle
        self.dt = dt
        self.uncertainty = uncertainty or Uncertainty()
        self.disturbance = disturbance or Disturbance()
        self.saturate = bool(saturate)
        self.tau_max = np.array(vehicle.tau_max, dtype=float)
        u = self.uncertainty
        # The true plant's eq. (2), as a VehicleModel with the Delta terms folded in.
        self.model = VehicleModel(
            vehicle, M=(1.0 + u.dM) * vehicle.M, M_A=(1.0 + u.dM) * vehicle.M_A,
            D_lin=(1.0 + u.dD) * vehicle.D_lin, D_quad=(1.0 + u.dD) * vehicle.D_quad,
            W=(1.0 + u.dg) * vehicle.W, B=(1.0 + u.dg) * vehicle.B,
            C_scale=(1.0 + u.dC) / (1.0 + u.dM))  # C(M_true) = (1 + dM) C(M)
        d = self.disturbance
        self._dist_on = d.has_wrench
        self._has_current = d.has_current
        # the disturbance and current as the compiled integrator takes them
        self._dist_arr = np.array([d.constant, d.amplitude, 2.0 * math.pi * d.frequency_hz,
                                   d.phase], dtype=float)
        self._cur = np.array(d.current_ned, dtype=float)
        self._bad = np.empty(13)  # the state that failed the divergence check
        self._wk = np.empty((RK4_WORK, 13))   # the RK4 stages' scratch (_rk4_steps)
        self._wk[RK4_DIST, 0] = math.nan      # no disturbance value kept yet
        self.last_tau_applied = np.zeros(6)
        self.reset(np.zeros(6))

    # ---- state ---------------------------------------------------------------
    def reset(self, eta0, nu0=None, t0: float = 0.0) -> None:
        """Start at pose eta0 = [x y z phi theta psi] (NED, ZYX; any real angles)
        and body velocity nu0 (default zero) at time t0."""
        eta0 = _vector("eta0", eta0, 6)
        nu0 = np.zeros(6) if nu0 is None else _vector("nu0", nu0, 6)
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ValueError(f"t0 = {t0}: must be finite")
        q = euler_to_quat(*eta0[3:])
        self._xa = np.concatenate([eta0[:3], q, nu0])
        self._t0 = t0
        self._k = 0
        self.last_tau_applied = np.zeros(6)

    @property
    def state_array(self) -> np.ndarray:
        """The state itself (13 floats, updated in place by ``step``; read, do not write)."""
        return self._xa

    @property
    def t(self) -> float:
        return self._t0 + self._k * self.dt

    @property
    def steps(self) -> int:
        """Number of RK4 steps since reset."""
        return self._k

    @property
    def x(self) -> np.ndarray:
        return self._xa.copy()

    @property
    def position(self) -> np.ndarray:
        return self._xa[0:3].copy()

    @property
    def quaternion(self) -> np.ndarray:
        return self._xa[3:7].copy()

    @property
    def nu(self) -> np.ndarray:
        return self._xa[7:13].copy()

    @property
    def R(self) -> np.ndarray:
        return quat_to_R(self._xa[3:7])

    # ---- inputs ----------------------------------------------------------------
    def saturated(self, tau) -> np.ndarray:
        """tau clipped per axis to +-vehicle.tau_max when saturation is on."""
        tau = np.asarray(tau, dtype=float)
        out = np.empty(6)
        if self.saturate:
            clip_box(np.asarray(tau, dtype=float), self.tau_max, out)
        else:
            out[:] = tau
        return out

    def tau_d(self, t: float) -> np.ndarray:
        return self.disturbance.tau_d(t) if self._dist_on else np.zeros(6)

    # ---- dynamics --------------------------------------------------------------
    def derivative(self, t: float, x, tau) -> np.ndarray:
        """x_dot (13,) at time t for state x and commanded wrench tau (saturated
        here if saturation is on; the disturbance at t is added)."""
        x = _vector("x", x, 13)
        tau = self.saturated(_vector("tau", tau, 6))
        if self._dist_on:
            tau_d = np.empty(6)
            _tau_d_plus(tau, self._dist_arr, float(t), tau_d)
            tau = tau_d
        return np.array(self._f(x, tau))

    def _f(self, x, tau):
        """x_dot on floats (``_xdot``); tau already saturated and disturbed."""
        out = np.empty(13)
        _xdot(self.model.P, np.asarray(x, dtype=float), *map(float, tau), self._cur,
              self._has_current, out)
        return tuple(out.tolist())

    def step(self, tau, n_steps: int = 1) -> None:
        """Advance n_steps RK4 steps of dt with tau (body wrench, commanded)
        held constant (saturated first if saturation is on)."""
        if (type(tau) is np.ndarray and tau.shape == (6,) and tau.dtype == np.float64
                and all(map(math.isfinite, tau.tolist()))):
            tau_c = tau.copy()  # the common case, checked without building new arrays
        else:
            tau_c = _vector("tau", tau, 6)
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"n_steps = {n_steps!r}: must be an integer >= 0")
        tau_a = self.saturated(tau_c) if self.saturate else tau_c
        self.last_tau_applied = tau_a
        bad = self._bad
        done = _rk4_steps(self.model.P, self._xa, tau_a, int(n_steps), self.dt, self._t0,
                          self._k, self._dist_arr, self._dist_on, self._cur,
                          self._has_current, bad, self._wk)
        self._k += done
        if done < n_steps:
            self._diverged(bad, tau_c, tau_a)

    def _diverged(self, x, tau_c, tau_a):
        """x: the state that failed the check, one step after self._k."""
        t = self._t0 + (self._k + 1) * self.dt
        raise PlantDiverged(
            f"plant state diverged at t = {t:.6f} s (state {np.array(x).tolist()}); "
            f"last commanded tau = {tau_c.tolist()}, applied tau = {tau_a.tolist()}")

    # ---- convenience -------------------------------------------------------------
    @property
    def eta(self) -> np.ndarray:
        """Principal ZYX Euler pose [x y z phi theta psi] (angles wrapped)."""
        from rov_description.frames import quat_to_euler
        return np.concatenate([self.position, quat_to_euler(self._xa[3:7])])

    def kinetic_energy(self) -> float:
        """1/2 nu^T M_true nu."""
        nu = self.nu
        return 0.5 * float(nu @ self.model.M @ nu)


class ReferencePlant(Plant):
    """The same plant, written with the textbook matrices of rov_description.model
    (C_from_M, D, g, 6x6 numpy products, np.linalg.solve) and a numpy RK4.

    Slow and plain: the yardstick for ``Plant`` in tests and benchmarks.
    """

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        veh, u = self.vehicle, self.uncertainty
        self._M_true = (1.0 + u.dM) * veh.M
        self._M_A_true = (1.0 + u.dM) * veh.M_A

    def _f(self, x, tau):
        veh, unc = self.vehicle, self.uncertainty
        x = np.asarray(x, dtype=float)
        tau = np.asarray(tau, dtype=float)
        q = x[3:7]
        nu = x[7:13]
        R = quat_to_R(q)
        v_c = self.disturbance.current_ned
        nu_c = np.concatenate([R.T @ v_c, np.zeros(3)])
        nu_r = nu - nu_c
        omega = nu[3:]
        nu_c_dot = np.concatenate([-np.cross(omega, R.T @ v_c), np.zeros(3)])
        C_nu = (1.0 + unc.dC) * (_model.C_from_M(veh.M_RB, nu) @ nu
                                 + _model.C_from_M(veh.M_A, nu_r) @ nu_r)
        D_nu = (1.0 + unc.dD) * (_model.D(veh.D_lin, veh.D_quad, nu_r) @ nu_r)
        g_ = (1.0 + unc.dg) * _model.g(veh.W, veh.B, veh.r_g, veh.r_b, R)
        rhs = tau - C_nu - D_nu - g_ + self._M_A_true @ nu_c_dot
        nu_dot = np.linalg.solve(self._M_true, rhs)  # eq. (2)
        p_dot = R @ nu[:3]  # eq. (1)
        q_dot = 0.5 * quat_mul(q, np.concatenate([[0.0], omega]))
        return np.concatenate([p_dot, q_dot, nu_dot])

    def step(self, tau, n_steps: int = 1) -> None:
        tau_c = _vector("tau", tau, 6)
        tau_a = self.saturated(tau_c)
        self.last_tau_applied = tau_a
        h = self.dt
        x = self._xa.copy()
        for _ in range(int(n_steps)):
            t = self._t0 + self._k * h
            k1 = self._f(x, tau_a + self.tau_d(t))
            k2 = self._f(x + 0.5 * h * k1, tau_a + self.tau_d(t + 0.5 * h))
            k3 = self._f(x + 0.5 * h * k2, tau_a + self.tau_d(t + 0.5 * h))
            k4 = self._f(x + h * k3, tau_a + self.tau_d(t + h))
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if not np.all(np.isfinite(x)) or np.abs(x[7:]).max() >= NU_LIMIT:
                self._diverged(x, tau_c, tau_a)
            x[3:7] /= np.linalg.norm(x[3:7])
            self._k += 1
            self._xa = x


# ---- the compiled integrator (the one that runs, in the sim node and the batch engine) ----
@njit(inline="always")
def _xdot(P, x, X, Y, Z, K, M, N, cur, has_cur, out):
    """x_dot (13) into ``out`` for state x and wrench [X Y Z K M N] (saturated
    and disturbed already): eq. (1) with the quaternion, eq. (2) by
    ``kernels.nu_dot`` (``nu_dot_current`` with a water current v_c = cur, NED)."""
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    u, v, w, p, q, r = x[7], x[8], x[9], x[10], x[11], x[12]
    # R(q), body -> NED (frames.quat_to_R written out)
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    if has_cur:
        cn, ce, cd = cur[0], cur[1], cur[2]  # nu_c1 = R^T v_c
        ud, vd, wd, pd, qd, rd = kernels.nu_dot_current(
            P, r20, r21, r22, u, v, w, p, q, r, X, Y, Z, K, M, N,
            r00 * cn + r10 * ce + r20 * cd, r01 * cn + r11 * ce + r21 * cd,
            r02 * cn + r12 * ce + r22 * cd)
    else:
        ud, vd, wd, pd, qd, rd = kernels.nu_dot(P, r20, r21, r22, u, v, w, p, q, r,
                                                X, Y, Z, K, M, N)
    # eq. (1), linear part: p_dot = R nu1
    out[0] = r00 * u + r01 * v + r02 * w
    out[1] = r10 * u + r11 * v + r12 * w
    out[2] = r20 * u + r21 * v + r22 * w
    # q_dot = 1/2 q (x) (0, omega)
    out[3] = -0.5 * (qx * p + qy * q + qz * r)
    out[4] = 0.5 * (qw * p + qy * r - qz * q)
    out[5] = 0.5 * (qw * q - qx * r + qz * p)
    out[6] = 0.5 * (qw * r + qx * q - qy * p)
    out[7], out[8], out[9], out[10], out[11], out[12] = ud, vd, wd, pd, qd, rd


@njit(inline="always")
def _dist_at(dist, t, j):
    """tau_d(t) of axis j: constant + amplitude sin(omega t + phase)."""
    return dist[0, j] + dist[1, j] * math.sin(dist[2, j] * t + dist[3, j])


@njit(inline="always")
def _tau_d_plus(tau, dist, t, out):
    """out = tau + tau_d(t), tau_d = constant + amplitude sin(omega t + phase) per axis."""
    for j in range(6):
        out[j] = tau[j] + _dist_at(dist, t, j)


@njit(refcounts=False)
def _rk4_steps(P, x, tau, n, h, t0, k0, dist, dist_on, cur, has_cur, bad, wk):
    """n classic RK4 steps of h from x (13, updated in place) with tau held and
    the disturbance at t = t0 + k h, t + h/2, t + h; the quaternion renormalised
    after each step. Returns the steps done: < n if a step's state failed the
    divergence check (not finite, |nu_i| >= NU_LIMIT, |p_i| >= POSITION_LIMIT,
    |q| outside (0.5, 2)); that state is left in ``bad`` and x at the last good one.
    ``wk`` (RK4_WORK x 13) is the stages' scratch, the caller's: nothing is
    allocated per call (eight arrays a call cost ~0.3 us, measured). Its row
    RK4_DIST keeps tau_d at the last step's end, t + h, with that time: the next
    step starts at a time t' = t0 + (k + 1) h that equals it in about 70 % of the
    steps (not always: t + h and t0 + (k + 1) h round apart), and then its tau_d(t')
    is that value (the same function of the same time: the same bits) instead of
    six more sines. The row is tied to the plant's ``dist`` (``Plant`` owns both;
    its disturbance is fixed)."""
    h2 = 0.5 * h
    h6 = h / 6.0
    k1, k2, k3, k4, xt = wk[0], wk[1], wk[2], wk[3], wk[4]
    ta, tm, tb = wk[5, 0:6], wk[6, 0:6], wk[7, 0:6]
    de = wk[RK4_DIST]
    for j in range(6):
        ta[j] = tm[j] = tb[j] = tau[j]
    for i in range(n):
        if dist_on:
            t = t0 + (k0 + i) * h
            if t == de[0]:   # tau_d(t) kept from the step before (NaN: none)
                for j in range(6):
                    ta[j] = tau[j] + de[1 + j]
            else:
                _tau_d_plus(tau, dist, t, ta)
            _tau_d_plus(tau, dist, t + h2, tm)
            te = t + h
            for j in range(6):
                d = _dist_at(dist, te, j)
                de[1 + j] = d
                tb[j] = tau[j] + d
            de[0] = te
        _xdot(P, x, ta[0], ta[1], ta[2], ta[3], ta[4], ta[5], cur, has_cur, k1)
        for j in range(13):
            xt[j] = x[j] + h2 * k1[j]
        _xdot(P, xt, tm[0], tm[1], tm[2], tm[3], tm[4], tm[5], cur, has_cur, k2)
        for j in range(13):
            xt[j] = x[j] + h2 * k2[j]
        _xdot(P, xt, tm[0], tm[1], tm[2], tm[3], tm[4], tm[5], cur, has_cur, k3)
        for j in range(13):
            xt[j] = x[j] + h * k3[j]
        _xdot(P, xt, tb[0], tb[1], tb[2], tb[3], tb[4], tb[5], cur, has_cur, k4)
        for j in range(13):
            xt[j] = x[j] + h6 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
        qn = math.sqrt(xt[3] * xt[3] + xt[4] * xt[4] + xt[5] * xt[5] + xt[6] * xt[6])
        ok = 0.5 < qn < 2.0  # False for NaN
        for j in range(3):
            ok = ok and abs(xt[j]) < POSITION_LIMIT
        for j in range(7, 13):
            ok = ok and abs(xt[j]) < NU_LIMIT
        if not ok:
            for j in range(13):
                bad[j] = xt[j]
            return i
        for j in range(13):
            x[j] = xt[j]
        x[3], x[4], x[5], x[6] = xt[3] / qn, xt[4] / qn, xt[5] / qn, xt[6] / qn
    return n
