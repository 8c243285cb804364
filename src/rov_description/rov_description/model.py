"""The ROV model of the paper, eqs. (1)-(7), in Fossen's notation.

Frames: NED world, FRD body, origin CO. eta = [x y z phi theta psi],
nu = [u v w p q r], tau = [X Y Z K M N] (body).

Textbook functions (matrices, for reading against the paper and for tests):
    J, J_inv, J_inv_dot         eq. (1) and its inverse / derivative, eq. (3)
    M_RB, C_from_M, D, g        eq. (2)
    M_T, C_T, D_T               eqs. (5)-(7), the Earth-fixed form of eq. (4)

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
        self.nu_dot_f, self.nu_dot_current_f = _make_scalar_nu_dot(self)
        self._M_rows = tuple(tuple(row) for row in self.M.tolist())   # for tau_earth
        self._Dl, self._Dq = self.D_lin.tolist(), self.D_quad.tolist()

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
        # On Python floats (measured: 12 us -> ~5 us per call with numpy 6-vectors);
        # the same products and sums, written out.
        phi, theta, psi = _floats(eta)[3:]
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        # R(Theta) body -> NED, by rows
        r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
        r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
        r20, r21, r22 = -st, ct * sf, ct * cf
        xd, yd, zd, dphi, dtheta, dpsi = _floats(eta_dot)
        ax, ay, az, aphi, atheta, apsi = _floats(eta_ddot)
        # nu = J^-1 eta_dot (eq. 1 inverted): v1 = R^T p_dot
        u = r00 * xd + r10 * yd + r20 * zd
        v = r01 * xd + r11 * yd + r21 * zd
        w = r02 * xd + r12 * yd + r22 * zd
        p = dphi - st * dpsi
        q = cf * dtheta + ct * sf * dpsi
        r = -sf * dtheta + ct * cf * dpsi
        # nu_dot = J^-1 eta_ddot + d(J^-1)/dt eta_dot (eq. 3)
        n0 = (r00 * ax + r10 * ay + r20 * az) + (v * r - w * q)
        n1 = (r01 * ax + r11 * ay + r21 * az) + (w * p - u * r)
        n2 = (r02 * ax + r12 * ay + r22 * az) + (u * q - v * p)
        n3 = aphi - st * apsi - ct * dtheta * dpsi
        n4 = (cf * atheta + ct * sf * apsi - sf * dphi * dtheta
              + (-st * sf * dtheta + ct * cf * dphi) * dpsi)
        n5 = (-sf * atheta + ct * cf * apsi - cf * dphi * dtheta
              + (-st * cf * dtheta - ct * sf * dphi) * dpsi)
        Mnd = [m0 * n0 + m1 * n1 + m2 * n2 + m3 * n3 + m4 * n4 + m5 * n5
               for m0, m1, m2, m3, m4, m5 in self._M_rows]
        # C(nu) nu = [nu2 x a ; nu1 x a + nu2 x b], [a; b] = M nu (as coriolis())
        a0, a1, a2, b0, b1, b2 = [m0 * u + m1 * v + m2 * w + m3 * p + m4 * q + m5 * r
                                  for m0, m1, m2, m3, m4, m5 in self._M_rows]
        cs = self.C_scale
        dl, dq = self._Dl, self._Dq
        k = self._WB
        gx, gy, gz = self._rW
        return np.array((
            Mnd[0] + cs * (q * a2 - r * a1) + (dl[0] + dq[0] * abs(u)) * u + -k * r20,
            Mnd[1] + cs * (r * a0 - p * a2) + (dl[1] + dq[1] * abs(v)) * v + -k * r21,
            Mnd[2] + cs * (p * a1 - q * a0) + (dl[2] + dq[2] * abs(w)) * w + -k * r22,
            Mnd[3] + cs * (v * a2 - w * a1 + q * b2 - r * b1) + (dl[3] + dq[3] * abs(p)) * p
            + -(gy * r22 - gz * r21),
            Mnd[4] + cs * (w * a0 - u * a2 + r * b0 - p * b2) + (dl[4] + dq[4] * abs(q)) * q
            + -(gz * r20 - gx * r22),
            Mnd[5] + cs * (u * a1 - v * a0 + p * b1 - q * b0) + (dl[5] + dq[5] * abs(r)) * r
            + -(gx * r21 - gy * r20),
        ))


def _floats(v) -> list:
    """6 numbers (numpy array, list, tuple) as a list of Python floats."""
    if type(v) is list:  # already floats (e.g. a controller's Python-float law)
        return v
    if isinstance(v, np.ndarray) and v.dtype == np.float64:
        return v.tolist()
    return [float(x) for x in v]


def _make_scalar_nu_dot(model):
    """Eq. (2) solved for nu_dot, on Python floats (no numpy call per evaluation).

    Returns two closures over the model's constants:

    ``nu_dot_f(e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N)`` ->
    (u_dot, ..., r_dot): M^-1 (tau - C(nu) nu - D(nu) nu - g), where
    (e0, e1, e2) = R^T [0 0 1] is the last row of the rotation body -> NED.

    ``nu_dot_current_f(..., uc, vc, wc)``: the same with an irrotational water
    current of body-frame velocity nu_c = [uc vc wc 0 0 0] = [R^T v_c; 0]
    (Fossen 2011, sec. 10.3, constant v_c in NED):
        M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r + g = tau,
        nu_r = nu - nu_c, nu_c_dot = [-(omega x R^T v_c); 0],
    solved as M nu_dot = tau - C_RB nu - C_A nu_r - D nu_r - g + M_A nu_c_dot.
    With C from Fossen's Thm 3.2 and c = M_RB nu + M_A nu_r, b = M_A nu_r:
        C_RB(nu) nu + C_A(nu_r) nu_r = [w x c1 ; v1 x c1 - v_c x b1 + w x c2].
    The tests hold both to the textbook matrices (C_from_M, D, g).
    """
    (m00, m01, m02, m03, m04, m05, m10, m11, m12, m13, m14, m15,
     m20, m21, m22, m23, m24, m25, m30, m31, m32, m33, m34, m35,
     m40, m41, m42, m43, m44, m45, m50, m51, m52, m53, m54, m55) = model.M.ravel().tolist()
    (n00, n01, n02, n03, n04, n05, n10, n11, n12, n13, n14, n15,
     n20, n21, n22, n23, n24, n25, n30, n31, n32, n33, n34, n35,
     n40, n41, n42, n43, n44, n45, n50, n51, n52, n53, n54, n55) = model.M_inv.ravel().tolist()
    # M_A[:, :3] (the columns that multiply a linear velocity)
    (h00, h01, h02, h10, h11, h12, h20, h21, h22,
     h30, h31, h32, h40, h41, h42, h50, h51, h52) = model.M_A[:, :3].ravel().tolist()
    # M_A[:3, 3:] (linear rows, angular columns)
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = model.M_A[:3, 3:].ravel().tolist()
    dl0, dl1, dl2, dl3, dl4, dl5 = model.D_lin.tolist()
    dq0, dq1, dq2, dq3, dq4, dq5 = model.D_quad.tolist()
    k = model._WB
    gx, gy, gz = model._rW
    cs = model.C_scale

    def nu_dot_f(e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N):
        # [a; b] = M nu
        a0 = m00 * u + m01 * v + m02 * w + m03 * p + m04 * q + m05 * r
        a1 = m10 * u + m11 * v + m12 * w + m13 * p + m14 * q + m15 * r
        a2 = m20 * u + m21 * v + m22 * w + m23 * p + m24 * q + m25 * r
        b0 = m30 * u + m31 * v + m32 * w + m33 * p + m34 * q + m35 * r
        b1 = m40 * u + m41 * v + m42 * w + m43 * p + m44 * q + m45 * r
        b2 = m50 * u + m51 * v + m52 * w + m53 * p + m54 * q + m55 * r
        # f = tau - C(nu) nu - D(nu) nu - g
        f0 = X - cs * (q * a2 - r * a1) - (dl0 + dq0 * abs(u)) * u + k * e0
        f1 = Y - cs * (r * a0 - p * a2) - (dl1 + dq1 * abs(v)) * v + k * e1
        f2 = Z - cs * (p * a1 - q * a0) - (dl2 + dq2 * abs(w)) * w + k * e2
        f3 = (K - cs * (v * a2 - w * a1 + q * b2 - r * b1) - (dl3 + dq3 * abs(p)) * p
              + (gy * e2 - gz * e1))
        f4 = (M - cs * (w * a0 - u * a2 + r * b0 - p * b2) - (dl4 + dq4 * abs(q)) * q
              + (gz * e0 - gx * e2))
        f5 = (N - cs * (u * a1 - v * a0 + p * b1 - q * b0) - (dl5 + dq5 * abs(r)) * r
              + (gx * e1 - gy * e0))
        return (n00 * f0 + n01 * f1 + n02 * f2 + n03 * f3 + n04 * f4 + n05 * f5,
                n10 * f0 + n11 * f1 + n12 * f2 + n13 * f3 + n14 * f4 + n15 * f5,
                n20 * f0 + n21 * f1 + n22 * f2 + n23 * f3 + n24 * f4 + n25 * f5,
                n30 * f0 + n31 * f1 + n32 * f2 + n33 * f3 + n34 * f4 + n35 * f5,
                n40 * f0 + n41 * f1 + n42 * f2 + n43 * f3 + n44 * f4 + n45 * f5,
                n50 * f0 + n51 * f1 + n52 * f2 + n53 * f3 + n54 * f4 + n55 * f5)

    def nu_dot_current_f(e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N, uc, vc, wc):
        ur, vr, wr = u - uc, v - vc, w - wc
        # M_A nu_c (nu_c has no angular part)
        g0 = h00 * uc + h01 * vc + h02 * wc
        g1 = h10 * uc + h11 * vc + h12 * wc
        g2 = h20 * uc + h21 * vc + h22 * wc
        g3 = h30 * uc + h31 * vc + h32 * wc
        g4 = h40 * uc + h41 * vc + h42 * wc
        g5 = h50 * uc + h51 * vc + h52 * wc
        # c = M_RB nu + M_A nu_r = M nu - M_A nu_c
        a0 = m00 * u + m01 * v + m02 * w + m03 * p + m04 * q + m05 * r - g0
        a1 = m10 * u + m11 * v + m12 * w + m13 * p + m14 * q + m15 * r - g1
        a2 = m20 * u + m21 * v + m22 * w + m23 * p + m24 * q + m25 * r - g2
        b0 = m30 * u + m31 * v + m32 * w + m33 * p + m34 * q + m35 * r - g3
        b1 = m40 * u + m41 * v + m42 * w + m43 * p + m44 * q + m45 * r - g4
        b2 = m50 * u + m51 * v + m52 * w + m53 * p + m54 * q + m55 * r - g5
        # first three rows of M_A nu_r
        c0 = h00 * ur + h01 * vr + h02 * wr + j00 * p + j01 * q + j02 * r
        c1 = h10 * ur + h11 * vr + h12 * wr + j10 * p + j11 * q + j12 * r
        c2 = h20 * ur + h21 * vr + h22 * wr + j20 * p + j21 * q + j22 * r
        # M_A nu_c_dot, nu_c_dot = -(omega x nu_c) = nu_c x omega
        z0, z1, z2 = vc * r - wc * q, wc * p - uc * r, uc * q - vc * p
        f0 = (X - cs * (q * a2 - r * a1) - (dl0 + dq0 * abs(ur)) * ur + k * e0
              + h00 * z0 + h01 * z1 + h02 * z2)
        f1 = (Y - cs * (r * a0 - p * a2) - (dl1 + dq1 * abs(vr)) * vr + k * e1
              + h10 * z0 + h11 * z1 + h12 * z2)
        f2 = (Z - cs * (p * a1 - q * a0) - (dl2 + dq2 * abs(wr)) * wr + k * e2
              + h20 * z0 + h21 * z1 + h22 * z2)
        f3 = (K - cs * (v * a2 - w * a1 - (vc * c2 - wc * c1) + q * b2 - r * b1)
              - (dl3 + dq3 * abs(p)) * p + (gy * e2 - gz * e1)
              + h30 * z0 + h31 * z1 + h32 * z2)
        f4 = (M - cs * (w * a0 - u * a2 - (wc * c0 - uc * c2) + r * b0 - p * b2)
              - (dl4 + dq4 * abs(q)) * q + (gz * e0 - gx * e2)
              + h40 * z0 + h41 * z1 + h42 * z2)
        f5 = (N - cs * (u * a1 - v * a0 - (uc * c1 - vc * c0) + p * b1 - q * b0)
              - (dl5 + dq5 * abs(r)) * r + (gx * e1 - gy * e0)
              + h50 * z0 + h51 * z1 + h52 * z2)
        return (n00 * f0 + n01 * f1 + n02 * f2 + n03 * f3 + n04 * f4 + n05 * f5,
                n10 * f0 + n11 * f1 + n12 * f2 + n13 * f3 + n14 * f4 + n15 * f5,
                n20 * f0 + n21 * f1 + n22 * f2 + n23 * f3 + n24 * f4 + n25 * f5,
                n30 * f0 + n31 * f1 + n32 * f2 + n33 * f3 + n34 * f4 + n35 * f5,
                n40 * f0 + n41 * f1 + n42 * f2 + n43 * f3 + n44 * f4 + n45 * f5,
                n50 * f0 + n51 * f1 + n52 * f2 + n53 * f3 + n54 * f4 + n55 * f5)

    return nu_dot_f, nu_dot_current_f
