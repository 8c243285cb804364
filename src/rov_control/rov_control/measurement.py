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

from rov_description.frames import quat_to_euler

from .controllers.base import Measurement

TWO_PI = 2.0 * math.pi
#: below this |cos(theta)| the gimbal-lock branch is used (module docstring)
GIMBAL_COS = 1e-6
#: |cos(theta)| clamp in eta_dot = J(eta) nu (module docstring: a deviation)
COS_THETA_MIN_MEAS = 1e-2


def _near(a: float, ref: float) -> float:
    """a + 2 pi k closest to ref."""
    return a + TWO_PI * round((ref - a) / TWO_PI)


def _wrap(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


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

    def update(self, q_wxyz) -> tuple[float, float, float]:
        w, x, y, z = _list(q_wxyz)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(n) and n > 0.0):
            raise ValueError(f"quaternion {list(q_wxyz)!r}: must be finite and non-zero")
        w, x, y, z = w / n, x / n, y / n, z / n
        self.q_unit = (w, x, y, z)  # the normalised sample, for measurement_from_state
        ref = self.prev if self.prev is not None else self.seed
        phi, theta, psi = quat_to_euler((w, x, y, z))
        if ref is None:
            out = (phi, theta, psi)
        elif abs(math.cos(theta)) < GIMBAL_COS:
            out = self._gimbal(w, x, y, z, theta, ref)
        else:
            best, bestd = None, math.inf
            for cand in ((phi, theta, psi), (phi + math.pi, math.pi - theta, psi + math.pi)):
                c = tuple(_near(a, r) for a, r in zip(cand, ref))
                d = (c[0] - ref[0]) ** 2 + (c[1] - ref[1]) ** 2 + (c[2] - ref[2]) ** 2
                if d < bestd:
                    best, bestd = c, d
            out = best
        self.prev = out
        return out

    @staticmethod
    def _gimbal(w, x, y, z, theta_p, ref):
        """theta ~ +-pi/2: keep the defined combination, closest to ref."""
        r01 = 2.0 * (x * y - w * z)
        r11 = 1.0 - 2.0 * (x * x + z * z)
        phr, thr, psr = ref
        th = min((_near(theta_p, thr), _near(math.pi - theta_p, thr)), key=lambda a: abs(a - thr))
        if theta_p > 0.0:   # R01 = sin(phi - psi), R11 = cos(phi - psi)
            d = _wrap(math.atan2(r01, r11) - (phr - psr))
            return (phr + 0.5 * d, th, psr - 0.5 * d)
        # theta = -pi/2: R01 = -sin(phi + psi), R11 = cos(phi + psi)
        d = _wrap(math.atan2(-r01, r11) - (phr + psr))
        return (phr + 0.5 * d, th, psr + 0.5 * d)


def measurement_from_state(position_ned, q_wxyz, nu_frd, unwrapper: AttitudeUnwrapper,
                           cos_theta_min: float | None = None) -> Measurement:
    """eta = [p_ned, unwrapped (phi, theta, psi)], nu, eta_dot = J(eta) nu (eq. 1).

    The linear part p_dot = R(q) nu1 uses the quaternion's rotation; the angular
    part eta2_dot = T(phi, theta) nu2 has 1/cos(theta), clamped to |cos theta|
    >= cos_theta_min (default COS_THETA_MIN_MEAS = 1e-2, see the module
    docstring; rov_description.model.COS_THETA_MIN = 1e-9 gives J(eta) itself).
    """
    cmin = COS_THETA_MIN_MEAS if cos_theta_min is None else float(cos_theta_min)
    p = _list(position_ned)
    nu_l = _list(nu_frd)
    isf = math.isfinite
    if len(p) != 3 or not all(map(isf, p)):
        raise ValueError(f"position_ned: must be 3 finite numbers, got {position_ned!r}")
    if len(nu_l) != 6 or not all(map(isf, nu_l)):
        raise ValueError(f"nu_frd: must be 6 finite numbers, got {nu_frd!r}")
    phi, theta, psi = unwrapper.update(q_wxyz)
    w, x, y, z = unwrapper.q_unit  # normalised once, there
    u, v, ww, pp, qq, rr = nu_l
    # p_dot = R nu1 (frames.quat_to_R written out)
    pdot = [
        (1 - 2 * (y * y + z * z)) * u + 2 * (x * y - w * z) * v + 2 * (x * z + w * y) * ww,
        2 * (x * y + w * z) * u + (1 - 2 * (x * x + z * z)) * v + 2 * (y * z - w * x) * ww,
        2 * (x * z - w * y) * u + 2 * (y * z + w * x) * v + (1 - 2 * (x * x + y * y)) * ww,
    ]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    if abs(ct) < cmin:
        ct = math.copysign(cmin, ct)
    tt = st / ct
    eta2dot = [pp + sf * tt * qq + cf * tt * rr, cf * qq - sf * rr, (sf * qq + cf * rr) / ct]
    return Measurement(np.array(p + [phi, theta, psi]), np.array(nu_l), np.array(pdot + eta2dot))


def _list(v) -> list:
    """A flat sequence of numbers as a list of Python floats (ValueError if it is not one)."""
    if isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim == 1:
        return v.tolist()
    try:
        return [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]
    except (TypeError, ValueError):
        raise ValueError(f"must be a sequence of numbers, got {v!r}") from None
