"""The ROV model of the paper, eqs. (1)-(7), in Fossen's notation.

Frames: NED world, FRD body, origin CO. eta = [x y z phi theta psi],
nu = [u v w p q r], tau = [X Y Z K M N] (body).

Textbook functions (matrices, for reading against the paper and for tests):
    J, J_inv, J_inv_dot         eq. (1) and its inverse / derivative, eq. (3)
    M_RB, C_from_M, D, g        eq. (2)
    M_T, C_T, D_T               eqs. (5)-(7), the Earth-fixed form of eq. (4)
    reference_wrench            eq. (2) solved for tau along a reference (numpy
                                over rows): what following eta_d exactly needs

``VehicleModel`` evaluates the same terms with fewer numpy calls; it is what
the simulator and the controllers call every step. The tests hold the two
to agree.

Deviation, eqs. (5)-(6): the printed M_T contains "ΔM J^-1 η̈" and C_T the
term "-M J^-1 J̇ J^-1". Uncertainty belongs to the plant (rov_sim), so the
nominal forms here have no Δ terms, and -J^-1 J̇ J^-1 is written as
d(J^-1)/dt (an identity), which stays bounded at theta = ±pi/2 where J and
J̇ are not: C_T = C J^-1 + M d(J^-1)/dt.
"""
from __future__ import annotations

import math

import numpy as np


#: |cos(theta)| is kept at least this large where J(eta) divides by it.
COS_THETA_MIN = 1e-9


def S(a) -> np.ndarray:
    """Skew-symmetric matrix, S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def Rzyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation body -> NED for ZYX Euler angles (linear block of J, eq. 1)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf],
    ])


def _safe_cos(theta: float) -> float:
    c = math.cos(theta)
    if abs(c) < COS_THETA_MIN:  # deviation: clamp at gimbal lock, keeps J finite
        c = math.copysign(COS_THETA_MIN, c)
    return c


def Tzyx(phi: float, theta: float) -> np.ndarray:
    """Euler-rate transform, eta2_dot = T nu2 (angular block of J, eq. 1).

    Singular at theta = ±pi/2; |cos theta| is clamped to COS_THETA_MIN there.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct = _safe_cos(theta)
    tt = math.sin(theta) / ct
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def Tzyx_inv(phi: float, theta: float) -> np.ndarray:
    """Inverse of Tzyx, bounded everywhere: nu2 = T^-1 eta2_dot."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]])


def J(eta) -> np.ndarray:
    """Eq. (1): eta_dot = J(eta) nu."""
    out = np.zeros((6, 6))
    out[:3, :3] = Rzyx(eta[3], eta[4], eta[5])
    out[3:, 3:] = Tzyx(eta[3], eta[4])
    return out


def J_inv(eta) -> np.ndarray:
    """Eq. (3): nu = J^-1(eta) eta_dot; bounded at theta = ±pi/2."""
    out = np.zeros((6, 6))
    out[:3, :3] = Rzyx(eta[3], eta[4], eta[5]).T
    out[3:, 3:] = Tzyx_inv(eta[3], eta[4])
    return out


def J_inv_dot(eta, eta_dot) -> np.ndarray:
    """d/dt J^-1(eta) = -J^-1 J̇ J^-1 (eq. 3), written without J so it stays bounded.

    Linear block: d(R^T)/dt = -S(omega) R^T with omega = T^-1 eta2_dot.
    Angular block: the derivative of Tzyx_inv along (phi_dot, theta_dot).
    """
    phi, theta, psi = eta[3], eta[4], eta[5]
    dphi, dtheta = eta_dot[3], eta_dot[4]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    omega = Tzyx_inv(phi, theta) @ np.asarray(eta_dot[3:], dtype=float)
    out = np.zeros((6, 6))
    out[:3, :3] = -S(omega) @ Rzyx(phi, theta, psi).T
    out[3:, 3:] = np.array([
        [0.0, 0.0, -ct * dtheta],
        [0.0, -sf * dphi, -st * sf * dtheta + ct * cf * dphi],
        [0.0, -cf * dphi, -st * cf * dtheta - ct * sf * dphi],
    ])
    return out


def M_RB(m: float, r_g, I_o) -> np.ndarray:
    """Rigid-body mass matrix about CO (Fossen 2011, eq. 3.44); I_o about CO."""
    r_g = np.asarray(r_g, dtype=float)
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -m * S(r_g)
    out[3:, :3] = m * S(r_g)
    out[3:, 3:] = np.asarray(I_o, dtype=float)
    return out


def C_from_M(M, nu) -> np.ndarray:
    """Coriolis-centripetal matrix from a symmetric mass matrix (Fossen, Thm 3.2).

    C(nu) = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]],
    skew-symmetric for every nu. Linear in M, so C(M_RB + M_A) = C_RB + C_A (eq. 2).
    """
    Mnu = np.asarray(M) @ np.asarray(nu, dtype=float)
    out = np.zeros((6, 6))
    Sa = S(Mnu[:3])
    out[:3, 3:] = -Sa
    out[3:, :3] = -Sa
    out[3:, 3:] = -S(Mnu[3:])
    return out


def D(D_lin, D_quad, nu) -> np.ndarray:
    """Damping matrix (eq. 2), diagonal: D(nu) = D_lin + D_quad |nu|."""
    return np.diag(np.asarray(D_lin) + np.asarray(D_quad) * np.abs(nu))


def g(W: float, B: float, r_g, r_b, R) -> np.ndarray:
    """Restoring forces and moments (eq. 2), from the rotation body -> NED.

    f_g = R^T [0 0 W], f_b = -R^T [0 0 B], g = -[f_g + f_b; r_g x f_g + r_b x f_b].
    """
    e3 = np.asarray(R)[2, :]  # R^T [0 0 1]
    f_g = W * e3
    f_b = -B * e3
    return -np.concatenate([f_g + f_b, np.cross(r_g, f_g) + np.cross(r_b, f_b)])


def g_eta(W, B, r_g, r_b, eta) -> np.ndarray:
    """g(eta) of eq. (2) from Euler angles."""
    return g(W, B, r_g, r_b, Rzyx(eta[3], eta[4], eta[5]))


def M_T(M, eta) -> np.ndarray:
    """Eq. (5), nominal: M_T(eta) = M J^-1(eta)."""
    return np.asarray(M) @ J_inv(eta)


def C_T(M, eta, eta_dot) -> np.ndarray:
    """Eq. (6), nominal: C_T = C(nu) J^-1 - M J^-1 J̇ J^-1 = C(nu) J^-1 + M d(J^-1)/dt."""
    Ji = J_inv(eta)
    nu = Ji @ np.asarray(eta_dot, dtype=float)
    return C_from_M(M, nu) @ Ji + np.asarray(M) @ J_inv_dot(eta, eta_dot)


def D_T(D_lin, D_quad, eta, eta_dot) -> np.ndarray:
    """Eq. (7), nominal: D_T = D(nu) J^-1."""
    Ji = J_inv(eta)
    nu = Ji @ np.asarray(eta_dot, dtype=float)
    return D(D_lin, D_quad, nu) @ Ji


class VehicleModel:
    """The per-step evaluation of eq. (2) and eq. (4) for one vehicle.

    Same terms as the textbook functions above, with constants precomputed
    and the products C(nu) nu, D(nu) nu written out (no 6x6 matrices built).
    """

    def __init__(self, vehicle, M=None, D_lin=None, D_quad=None, W=None, B=None,
                 r_g=None, r_b=None, *, M_A=None, C_scale=1.0):
        """Nominal model of ``vehicle``; any term can be overridden (the plant's
        parametric uncertainty uses this).

        ``M_A`` is the added-mass part of ``M`` (default: the vehicle's); it only
        matters with a water current, where C_A and D act on the relative
        velocity (``nu_dot_current_f``). ``M_RB = M - M_A``. ``C_scale``
        multiplies the Coriolis-centripetal vector C(nu) nu (formed from M).
        """
        self.vehicle = vehicle
        self.M = np.array(vehicle.M if M is None else M, dtype=float)
        self.M_inv = np.linalg.inv(self.M)
        self.M_A = np.array(vehicle.M_A if M_A is None else M_A, dtype=float)
        self.M_RB = self.M - self.M_A
        self.C_scale = float(C_scale)
        self.D_lin = np.array(vehicle.D_lin if D_lin is None else D_lin, dtype=float)
        self.D_quad = np.array(vehicle.D_quad if D_quad is None else D_quad, dtype=float)
        self.W = float(vehicle.W if W is None else W)
        self.B = float(vehicle.B if B is None else B)
        self.r_g = np.array(vehicle.r_g if r_g is None else r_g, dtype=float)
        self.r_b = np.array(vehicle.r_b if r_b is None else r_b, dtype=float)
        # g = -[(W-B) e3 ; (W r_g - B r_b) x e3] with e3 = R^T [0 0 1]
        self._WB = self.W - self.B
        self._rW = (self.W * self.r_g - self.B * self.r_b).tolist()
        # the compiled module is imported here, not at the top: a Vehicle (vehicle.py
        # builds M_RB from this module) needs no numba, a VehicleModel does
        from . import kernels

        self._kernels = kernels
        #: the constants as one array, for the compiled eqs. (2) and (4) (kernels.py)
        self.P = kernels.model_vector(self)

    def nu_dot_f(self, e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N):
        """Eq. (2) solved for nu_dot on floats (``kernels.nu_dot``, the compiled
        form the plant integrates); (e0, e1, e2) = R^T [0 0 1]."""
        return self._kernels.nu_dot(self.P, e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N)

    def nu_dot_current_f(self, e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N, uc, vc, wc):
        """``nu_dot_f`` with a water current nu_c = [uc vc wc 0 0 0] in the body
        frame (``kernels.nu_dot_current``)."""
        return self._kernels.nu_dot_current(self.P, e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N,
                                      uc, vc, wc)

    # ---- eq. (2), body frame -------------------------------------------------
    def coriolis(self, nu) -> np.ndarray:
        """C(nu) nu = [nu2 x a ; nu1 x a + nu2 x b], [a; b] = M nu (Fossen, Thm 3.2)."""
        nu = np.asarray(nu, dtype=float)
        a0, a1, a2, b0, b1, b2 = (self.M @ nu).tolist()
        u, v, w, p, q, r = nu.tolist()
        return self.C_scale * np.array([
            q * a2 - r * a1, r * a0 - p * a2, p * a1 - q * a0,
            v * a2 - w * a1 + q * b2 - r * b1,
            w * a0 - u * a2 + r * b0 - p * b2,
            u * a1 - v * a0 + p * b1 - q * b0,
        ])

    def damping(self, nu) -> np.ndarray:
        """D(nu) nu with D(nu) = D_lin + D_quad |nu|."""
        nu = np.asarray(nu, dtype=float)
        return (self.D_lin + self.D_quad * np.abs(nu)) * nu

    def restoring(self, R) -> np.ndarray:
        """g of eq. (2) from the rotation body -> NED."""
        e0, e1, e2 = R[2, 0], R[2, 1], R[2, 2]
        k = self._WB
        x, y, z = self._rW
        return np.array([
            -k * e0, -k * e1, -k * e2,
            -(y * e2 - z * e1), -(z * e0 - x * e2), -(x * e1 - y * e0),
        ])

    def nu_dot(self, R, nu, tau) -> np.ndarray:
        """Eq. (2) solved for nu_dot: M^-1 (tau - C(nu) nu - D(nu) nu - g)."""
        nu = np.asarray(nu, dtype=float)
        return self.M_inv @ (np.asarray(tau, dtype=float) - self.coriolis(nu)
                             - self.damping(nu) - self.restoring(R))

    # ---- eq. (4), Earth-fixed -------------------------------------------------
    def tau_earth(self, eta, eta_dot, eta_ddot) -> np.ndarray:
        """Eq. (4) solved for tau: M_T eta_ddot + C_T eta_dot + D_T eta_dot + g.

        Evaluated as M nu_dot + C(nu) nu + D(nu) nu + g with
        nu = J^-1 eta_dot and nu_dot = J^-1 eta_ddot + d(J^-1)/dt eta_dot
        (eq. 3), which equals eqs. (5)-(7) term by term and needs no J.
        """
        # compiled (kernels.tau_earth)
        v = self._kernels.float_vector
        return self._kernels.tau_earth(self.P, v("eta", eta, 6), v("eta_dot", eta_dot, 6),
                                 v("eta_ddot", eta_ddot, 6), np.empty(6))


# ---- the wrench a reference needs (eqs. 1-2, vectorised) ---------------------------

def _rows(name, a, n=None) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 6 or (n is not None and a.shape[0] != n):
        want = f"({n}, 6)" if n is not None else "(N, 6)"
        raise ValueError(f"{name}: must be an array of shape {want}, got {np.shape(a)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: every entry must be finite")
    return a


def Rzyx_rows(phi, theta, psi) -> np.ndarray:
    """``Rzyx`` on arrays: (N, 3, 3) rotations body -> NED (eq. 1)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.stack([
        np.stack([cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st], axis=-1),
        np.stack([sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf], axis=-1),
        np.stack([-st, ct * sf, ct * cf], axis=-1),
    ], axis=-2)


def reference_nu(eta_d, eta_d_dot, eta_d_ddot=None, t=None):
    """Body velocity and acceleration of a reference: (nu_d, nu_dot_d), (N, 6) each.

    nu_d = J^-1(eta_d) eta_d_dot (eqs. 1, 3) = [R(eta_d)^T p_dot_d ; T^-1(eta_d) Theta_dot_d],
    with T^-1 (``Tzyx_inv``) the Euler-rate -> body-rate map, bounded at every
    attitude (eq. 36's theta_d = t passes +-pi/2; T itself is never formed).
    nu_dot_d:
      * analytic (``eta_d_ddot`` given): nu_dot_d = J^-1 eta_d_ddot + d(J^-1)/dt eta_d_dot
        (``J_inv_dot``), i.e. R^T p_ddot_d - omega_d x v_d and
        T^-1 Theta_ddot_d + dT^-1/dt Theta_dot_d;
      * else by finite differences of nu_d over the stamps ``t`` (s):
        numpy.gradient, second order inside, first order at the two ends.
    """
    eta_d = _rows("eta_d", eta_d)
    n = eta_d.shape[0]
    eta_d_dot = _rows("eta_d_dot", eta_d_dot, n)
    phi, theta, psi = eta_d[:, 3], eta_d[:, 4], eta_d[:, 5]
    R = Rzyx_rows(phi, theta, psi)
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    dphi, dth, dpsi = eta_d_dot[:, 3], eta_d_dot[:, 4], eta_d_dot[:, 5]
    v = np.einsum("nji,nj->ni", R, eta_d_dot[:, :3])              # R^T p_dot
    w = np.stack([dphi - st * dpsi,                              # Tzyx_inv Theta_dot
                  cf * dth + ct * sf * dpsi,
                  -sf * dth + ct * cf * dpsi], axis=1)
    nu = np.hstack([v, w])
    if eta_d_ddot is not None:
        a = _rows("eta_d_ddot", eta_d_ddot, n)
        v_dot = np.einsum("nji,nj->ni", R, a[:, :3]) - np.cross(w, v)
        ddphi, ddth, ddpsi = a[:, 3], a[:, 4], a[:, 5]
        w_dot = np.stack([
            ddphi - st * ddpsi - ct * dth * dpsi,
            cf * ddth + ct * sf * ddpsi - sf * dphi * dth + (-st * sf * dth + ct * cf * dphi) * dpsi,
            -sf * ddth + ct * cf * ddpsi - cf * dphi * dth + (-st * cf * dth - ct * sf * dphi) * dpsi,
        ], axis=1)
        nu_dot = np.hstack([v_dot, w_dot])
    else:
        if t is None:
            raise ValueError("t: needed (the stamps, s) when eta_d_ddot is not given")
        t = np.asarray(t, dtype=float).reshape(-1)
        if t.shape != (n,) or not np.all(np.isfinite(t)) or (n > 1 and np.any(np.diff(t) <= 0)):
            raise ValueError(f"t: must be {n} finite, strictly increasing stamps (s)")
        if n < 2:
            raise ValueError("t: finite differences need at least 2 samples")
        nu_dot = np.gradient(nu, t, axis=0, edge_order=1)
    return nu, nu_dot


def reference_wrench(model, eta_d, eta_d_dot, eta_d_ddot=None, t=None) -> np.ndarray:
    """The body wrench that makes the nominal vehicle follow a reference exactly:

        tau_ref = M nu_dot_d + C(nu_d) nu_d + D(nu_d) nu_d + g(eta_d)      (eq. 2)

    with nu_d, nu_dot_d from ``reference_nu`` (eqs. 1, 3; analytic with
    ``eta_d_ddot``, else finite differences over ``t``), C from M (Fossen,
    Thm 3.2, as ``VehicleModel.coriolis``), D(nu) = D_lin + D_quad |nu|, g
    from R(eta_d) (``g``). (N, 6) rows in, (N, 6) out; one row also works.

    ``model``: anything with the nominal terms M (6 x 6), D_lin, D_quad (6,),
    W, B, r_g, r_b: a ``Vehicle`` or a ``VehicleModel``. Still water: no
    current and no disturbance (the reference's own demand). The analytic
    form equals eq. (4) solved for tau (``VehicleModel.tau_earth``, which
    does the same per sample, compiled); this one is numpy over all samples
    and needs no numba (rov-analyze, benchmarks/bench_reference_feasibility.py).
    """
    nu, nu_dot = reference_nu(eta_d, eta_d_dot, eta_d_ddot, t)
    eta_d = _rows("eta_d", eta_d)
    M = np.asarray(model.M, dtype=float)
    Mnu = nu @ M.T
    a, b = Mnu[:, :3], Mnu[:, 3:]
    v, w = nu[:, :3], nu[:, 3:]
    Cnu = np.hstack([np.cross(w, a), np.cross(v, a) + np.cross(w, b)])
    Dnu = (np.asarray(model.D_lin, dtype=float) + np.asarray(model.D_quad, dtype=float)
           * np.abs(nu)) * nu
    R = Rzyx_rows(eta_d[:, 3], eta_d[:, 4], eta_d[:, 5])
    e3 = R[:, 2, :]                                  # R^T [0 0 1]
    rW = float(model.W) * np.asarray(model.r_g, dtype=float) - float(model.B) * np.asarray(
        model.r_b, dtype=float)
    g_rows = -np.hstack([(float(model.W) - float(model.B)) * e3, np.cross(rW, e3)])
    return nu_dot @ M.T + Cnu + Dnu + g_rows
