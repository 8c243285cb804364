"""Attitude on SO(3) with unit quaternions, for ``robust_ptnftsmc`` (pure numpy).

Quaternions are ``[w, x, y, z]`` (Hamilton), body FRD -> NED, as in
rov_description.frames. Sources: the quaternion error kinematics are textbook
(Fossen 2011, sec. 2.2.2, eq. 2.66: q_dot = 1/2 q (x) (0, omega)); the
Euler-rate map is eq. (1)'s T(Theta) of the paper, used only in the direction
Euler rates -> body rates, T^-1, which is bounded at every attitude
(rov_description.model.Tzyx_inv). T itself (1/cos theta) is never used here.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.frames import euler_to_quat, quat_mul

#: the scalar part of the error quaternion is floored at this value in G^-1
#: (only an attitude error above 2 acos(0.2) = 157 deg reaches it; see G_inv)
ETA_MIN = 0.2


def quat_conj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (numpy's cross costs ~10x more on this size)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


_I3 = np.eye(3)


def skew(a) -> np.ndarray:
    """S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def attitude_error(q, q_d):
    """q_e = q_d^* (x) q (the body attitude seen from the desired frame,
    R_e = R_d^T R), sign chosen so that its scalar part eta >= 0 (the shorter
    of the two rotations that represent it). -> (eta, eps) with |q_e| = 1."""
    q_e = quat_mul(quat_conj(q_d), q)
    q_e = q_e / math.sqrt(float(q_e @ q_e))
    if q_e[0] < 0.0:
        q_e = -q_e
    return float(q_e[0]), q_e[1:].copy()


def rotvec_quat(r) -> np.ndarray:
    """Unit quaternion of the rotation vector r (axis * angle)."""
    a = math.sqrt(float(r @ r))
    if not math.isfinite(a):   # absurd input: no rotation (the caller's guard acts)
        return np.array([1.0, 0.0, 0.0, 0.0])
    if a < 1e-12:
        return np.array([1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]]) / math.sqrt(1.0 + 0.25 * a * a)
    k = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), k * r[0], k * r[1], k * r[2]])


def G(eta, eps) -> np.ndarray:
    """eps_dot = G(q_e) omega_e, G = 1/2 (eta I + S(eps)) (from q_e_dot = 1/2 q_e (x) (0, omega_e),
    omega_e = omega - R_e^T omega_d in the body frame)."""
    return 0.5 * (eta * _I3 + skew(eps))


def G_inv(eta, eps) -> np.ndarray:
    """G^-1 = 2 (eta I + eps eps^T / eta - S(eps)) (closed form, |q_e| = 1).

    G is singular only at eta = 0, an attitude error of exactly pi (not at any
    attitude: the coordinates are those of the error, not Euler angles). eta is
    floored at ETA_MIN there (deviation, only for errors above 157 deg: the
    result is then a bounded matrix that still gives the right direction of
    descent, and the wrench is clipped to the envelope anyway)."""
    h = max(eta, ETA_MIN)
    return 2.0 * (h * _I3 + np.outer(eps, eps) / h - skew(eps))


def T_inv(phi, theta) -> np.ndarray:
    """Euler rates -> body rates, omega = T^-1(Theta) Theta_dot (eq. 1's T inverted,
    = rov_description.model.Tzyx_inv): bounded at every attitude."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]])


def T_inv_dot(phi, theta, dphi, dtheta) -> np.ndarray:
    """d/dt T^-1(Theta) along (phi_dot, theta_dot) (as the angular block of
    rov_description.model.J_inv_dot)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([
        [0.0, 0.0, -ct * dtheta],
        [0.0, -sf * dphi, -st * sf * dtheta + ct * cf * dphi],
        [0.0, -cf * dphi, -st * cf * dtheta - ct * sf * dphi],
    ])


def desired_attitude(Theta_d, Theta_d_dot, Theta_d_ddot):
    """(q_d, omega_d, omega_d_dot) from ZYX Euler angles and their first two
    derivatives: omega_d = T^-1 Theta_d_dot, omega_d_dot = T^-1 Theta_d_ddot +
    (d T^-1/dt) Theta_d_dot, both in the desired body frame. No division: any
    Theta_d, also theta_d = +-pi/2 (eq. 36's tumbling reference)."""
    phi, theta, psi = Theta_d
    q_d = euler_to_quat(phi, theta, psi)
    Ti = T_inv(phi, theta)
    omega_d = Ti @ Theta_d_dot
    omega_d_dot = Ti @ Theta_d_ddot + T_inv_dot(phi, theta, Theta_d_dot[0],
                                                 Theta_d_dot[1]) @ Theta_d_dot
    return q_d, omega_d, omega_d_dot
