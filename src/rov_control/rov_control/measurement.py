"""Measured state for the controllers: (position, quaternion, nu) -> (eta, nu, eta_dot).

The controllers of the paper work on eta = [x y z phi theta psi] as a vector,
with reference angles that grow without bound (eq. 36: phi_d = theta_d = t)
and initial angles of +-10 rad (experiment B). The Euler angles handed to
them must therefore be continuous ("unwrapped"), not the principal values.

Unwrapping (``AttitudeUnwrapper``). A rotation has, away from theta = +-pi/2,
exactly two families of ZYX triples:

    (phi, theta, psi) + 2 pi (k1, k2, k3)   and   (phi + pi, pi - theta, psi + pi) + 2 pi (k1, k2, k3)

Each update takes the principal triple (rov_description.frames.quat_to_euler),
forms both families, shifts every component by the multiple of 2 pi closest
to the previous output, and returns the candidate closest (Euclidean, in R^3)
to the previous output. The first sample is taken closest to ``seed`` (e.g.
the experiment's initial Euler angles, so x0 = [.., -10, 10, 10] comes out
as exactly that vector, not as its principal equivalent), or the principal
triple without a seed. As long as the attitude moves less than ~pi/2 per
sample in each angle (1 ms samples: any physical motion), the output is the
continuous Euler-angle path of the motion, also through theta = +-pi/2 when
the motion crosses it (the other family takes over and theta passes pi/2).

Near theta = +-pi/2 (gimbal lock) only one combination of phi and psi is
defined by the rotation: phi - psi at theta = +pi/2, phi + psi at -pi/2, and
the principal phi, psi carry errors ~ 1e-16 / |cos theta|. When |cos theta| <
``GIMBAL_COS`` (1e-6, where that error reaches ~1e-10 rad) the unwrapper
computes the defined combination c from the well-conditioned entries of R and
returns, among the exactly equivalent triples (phi, psi) with phi -+ psi = c,
the one closest to the previous output (the change of c is split equally
between phi and psi).

The Euler coordinates themselves remain singular there, and so is the
paper's formulation in them (e = eta - eta_d, eq. 17): a small rotation error
near the pole is a large error in the free combination of phi and psi, and
eta_dot = J(eta) nu (eq. 1) amplifies the body-rate error by 1/cos(theta).
Deviation (measured, docs/controllers.md): ``measurement_from_state`` forms
eta_dot with |cos theta| clamped at ``COS_THETA_MIN_MEAS`` = 1e-2 (0.57 deg
from the pole) instead of rov_description's 1e-9. Without it, the one 1 ms
sample that falls within ~1e-5 rad of the pole while tracking the spiral
(theta_d = t) sees |e_dot| of several rad/s from a body-rate error of 5e-5
rad/s; the sliding variable gets a kick that the predefined-time reaching law
then removes only slowly, and the geodesic attitude error jumped from 0.002 to
0.085 rad after one of the crossings in a 60 s run. With the clamp the
largest error after convergence was 0.009 rad (at the first crossing, while
the error was still decaying; at most 0.004 rad at every later one). Inside
the 0.57 deg window the Euler rates of the free combination are
under-estimated by |cos theta| / 1e-2; eq. (36) has psi_d_dot = 0 there.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import float_vector, njit

from .controllers.base import Measurement

TWO_PI = 2.0 * math.pi
#: below this |cos(theta)| the gimbal-lock branch is used (module docstring)
GIMBAL_COS = 1e-6
#: |cos(theta)| clamp in eta_dot = J(eta) nu (module docstring: a deviation)
COS_THETA_MIN_MEAS = 1e-2


@njit
def _near(a, ref):
    """a + 2 pi k closest to ref (k by round-half-even, as Python's round)."""
    return a + TWO_PI * np.rint((ref - a) / TWO_PI)


@njit
def _wrap(a):
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


@njit
def _unwrap(w, x, y, z, ref0, ref1, ref2, has_ref):
    """The unwrapped (phi, theta, psi) of the unit quaternion [w x y z], closest
    to (ref0, ref1, ref2) if has_ref, else the principal triple (module docstring)."""
    # rov_description.frames.quat_to_euler, written out
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    if not has_ref:
        return phi, theta, psi
    if abs(math.cos(theta)) < GIMBAL_COS:
        # theta ~ +-pi/2: keep the defined combination, closest to ref
        r01 = 2.0 * (x * y - w * z)
        r11 = 1.0 - 2.0 * (x * x + z * z)
        t1, t2 = _near(theta, ref1), _near(math.pi - theta, ref1)
        th = t1 if abs(t1 - ref1) <= abs(t2 - ref1) else t2
        if theta > 0.0:   # R01 = sin(phi - psi), R11 = cos(phi - psi)
            d = _wrap(math.atan2(r01, r11) - (ref0 - ref2))
            return ref0 + 0.5 * d, th, ref2 - 0.5 * d
        # theta = -pi/2: R01 = -sin(phi + psi), R11 = cos(phi + psi)
        d = _wrap(math.atan2(-r01, r11) - (ref0 + ref2))
        return ref0 + 0.5 * d, th, ref2 + 0.5 * d
    # the two families, each shifted by the 2 pi multiples closest to ref
    a0, a1, a2 = _near(phi, ref0), _near(theta, ref1), _near(psi, ref2)
    b0, b1, b2 = _near(phi + math.pi, ref0), _near(math.pi - theta, ref1), _near(psi + math.pi, ref2)
    da = (a0 - ref0) ** 2 + (a1 - ref1) ** 2 + (a2 - ref2) ** 2
    db = (b0 - ref0) ** 2 + (b1 - ref1) ** 2 + (b2 - ref2) ** 2
    if db < da:
        return b0, b1, b2
    return a0, a1, a2


class AttitudeUnwrapper:
    """Continuous ZYX Euler angles from a stream of quaternions (module docstring)."""

    def __init__(self, seed=None):
        self.seed = None
        if seed is not None:
            a = np.asarray(seed, dtype=float).reshape(-1)
            if a.shape != (3,) or not np.isfinite(a).all():
                raise ValueError(f"seed: must be 3 finite Euler angles [phi, theta, psi] (rad), "
                                 f"got {seed!r}")
            self.seed = tuple(a.tolist())
        self.prev: tuple[float, float, float] | None = None
        self.q_unit: tuple[float, float, float, float] | None = None  # last sample, normalised

    def reset(self, seed=None) -> None:
        """Start over (the next sample is taken near ``seed``, or the constructor's)."""
        if seed is not None:
            self.__init__(seed)
        self.prev = None

    def reference(self) -> tuple:
        """(ref0, ref1, ref2, has_ref): what the next sample is taken closest to."""
        ref = self.prev if self.prev is not None else self.seed
        return (0.0, 0.0, 0.0, False) if ref is None else (*ref, True)

    def update(self, q_wxyz) -> tuple[float, float, float]:
        w, x, y, z = _list(q_wxyz)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(n) and n > 0.0):
            raise ValueError(f"quaternion {list(q_wxyz)!r}: must be finite and non-zero")
        w, x, y, z = w / n, x / n, y / n, z / n
        self.q_unit = (w, x, y, z)  # the normalised sample, for measurement_from_state
        out = _unwrap(w, x, y, z, *self.reference())
        self.prev = out
        return out


@njit(refcounts=False)
def _measurement(p, q, nu, ref0, ref1, ref2, has_ref, cmin, out, q_unit):
    """eta (out[0:6]), nu (out[6:12]) and eta_dot = J(eta) nu (eq. 1; out[12:18]) from
    position p (3), quaternion q = [w x y z] (4, normalised into q_unit) and nu (6).
    -> 0, or 1 if q is not finite and non-zero, 2 if p is not finite, 3 if nu is not."""
    for j in range(3):
        if not math.isfinite(p[j]):
            return 2
    for j in range(6):
        if not math.isfinite(nu[j]):
            return 3
    w, x, y, z = q[0], q[1], q[2], q[3]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 0.0):
        return 1
    w, x, y, z = w / n, x / n, y / n, z / n
    q_unit[0], q_unit[1], q_unit[2], q_unit[3] = w, x, y, z
    phi, theta, psi = _unwrap(w, x, y, z, ref0, ref1, ref2, has_ref)
    u, v, ww, pp, qq, rr = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    out[0], out[1], out[2], out[3], out[4], out[5] = p[0], p[1], p[2], phi, theta, psi
    out[6], out[7], out[8], out[9], out[10], out[11] = u, v, ww, pp, qq, rr
    # p_dot = R nu1 (frames.quat_to_R written out)
    out[12] = (1 - 2 * (y * y + z * z)) * u + 2 * (x * y - w * z) * v + 2 * (x * z + w * y) * ww
    out[13] = 2 * (x * y + w * z) * u + (1 - 2 * (x * x + z * z)) * v + 2 * (y * z - w * x) * ww
    out[14] = 2 * (x * z - w * y) * u + 2 * (y * z + w * x) * v + (1 - 2 * (x * x + y * y)) * ww
    # eta2_dot = T(phi, theta) nu2, |cos theta| clamped at cmin (module docstring)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    if abs(ct) < cmin:
        ct = math.copysign(cmin, ct)
    tt = st / ct
    out[15] = pp + sf * tt * qq + cf * tt * rr
    out[16] = cf * qq - sf * rr
    out[17] = (sf * qq + cf * rr) / ct
    return 0


def measurement_from_state(position_ned, q_wxyz, nu_frd, unwrapper: AttitudeUnwrapper,
                           cos_theta_min: float | None = None) -> Measurement:
    """eta = [p_ned, unwrapped (phi, theta, psi)], nu, eta_dot = J(eta) nu (eq. 1).

    The linear part p_dot = R(q) nu1 uses the quaternion's rotation; the angular
    part eta2_dot = T(phi, theta) nu2 has 1/cos(theta), clamped to |cos theta|
    >= cos_theta_min (default COS_THETA_MIN_MEAS = 1e-2, see the module
    docstring; rov_description.model.COS_THETA_MIN = 1e-9 gives J(eta) itself).
    Compiled (``_measurement``); the unwrapper's state is updated as by
    ``unwrapper.update``.
    """
    cmin = COS_THETA_MIN_MEAS if cos_theta_min is None else float(cos_theta_min)
    p = float_vector("position_ned", position_ned, 3)
    q = float_vector("quaternion", q_wxyz, 4)
    nu = float_vector("nu_frd", nu_frd, 6)
    out, q_unit = np.empty(18), np.empty(4)
    code = _measurement(p, q, nu, *unwrapper.reference(), cmin, out, q_unit)
    if code:
        raise ValueError({1: f"quaternion {q.tolist()}: must be finite and non-zero",
                          2: f"position_ned: every entry must be finite, got {p.tolist()}",
                          3: f"nu_frd: every entry must be finite, got {nu.tolist()}"}[code])
    unwrapper.prev = (float(out[3]), float(out[4]), float(out[5]))
    unwrapper.q_unit = tuple(q_unit.tolist())
    return Measurement(out[0:6], out[6:12], out[12:18], q_unit)


def _list(v) -> list:
    """A flat sequence of numbers as a list of Python floats (ValueError if it is not one)."""
    if isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim == 1:
        return v.tolist()
    try:
        return [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]
    except (TypeError, ValueError):
        raise ValueError(f"must be a sequence of numbers, got {v!r}") from None
