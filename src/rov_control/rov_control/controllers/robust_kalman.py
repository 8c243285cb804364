"""robust_ptnftsmc's state and disturbance estimator: one discrete Kalman filter
per degree of freedom over (position, velocity, disturbance), run on the delayed
odometry at the samples' own times (robust_loop.robust_step calls it once per
sample, then predicts the estimate over the known delay with the commands sent
since, robust_loop._predict).

Model, per DOF j (translation: the three NED axes; rotation: the three body axes,
the attitude part an error state, the rotation vector of the predicted attitude
to the measured one, folded into the quaternion after each update):

    x_j' = v_j,   v_j' = a_j(nu, q, tau) + b_j,   b_j' = w_j       (white w_j)

a_j: the nominal model's acceleration of eq. (2) driven by the wrench the
thrusters gave (the commands sent, through their lag); the mean is carried
between samples by that model (robust_loop._predict), the covariance by the
linear part above (the model's own velocity terms, the damping D/M of
0.1-0.3 1/s, are left out of F: a deviation, small against the filter's gains).
b = [b_NED (m/s^2); beta_body (rad/s^2)]: the lumped disturbance (external
wrench and model error) as an acceleration; the wrench the law compensates is
d_hat = M [R^T b_NED; beta]. w_j: a random walk of intensity q_b = (rate_j /
M_jj)^2, rate_j the gains disturbance_rate_p / _q (N/s, N m/s: how fast the
disturbance is stated to change).

Discretisation over the sample interval dt (Brown & Hwang, "Introduction to
Random Signals and Applied Kalman Filtering", 4th ed. 2012, ch. 3-4, the
white-noise-jerk model; Fossen, "Handbook of Marine Craft Hydrodynamics and
Motion Control", 2nd ed. 2021, ch. 13, the Kalman filter for marine craft with a
bias / disturbance state; the error-state attitude after Markley 2003,
"Attitude error representations for Kalman filtering", J. Guid. Control Dyn.
26(2)):

    F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
    Q = q_b [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]
    measured: x and v, H = [[1, 0, 0], [0, 1, 0]], R = diag(sigma_x^2, sigma_v^2)

sigma_x, sigma_v: the odometry's noise, the gains position_noise, attitude_noise,
velocity_noise, rate_noise, filled from the run's sensing (its *_std fields;
robust_ptnftsmc.gains_from_run), floored at NOISE_FLOOR. The body velocity's
noise is taken to NED per axis (sum_k R_jk^2 sigma_k^2, the diagonal of R Sigma
R^T). The covariance is the decoupled per-DOF one (a deviation from a full 18-
state filter: the cross terms through the rotation are left out).

Each covariance is 3 x 3, row-major, 9 floats of the law's state (``S_KP``
slots of robust_kernel), DOF j at offset 9 j.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import njit

#: smallest noise std a measurement is given (m, m/s, rad, rad/s): a noise-free
#: run keeps the innovation covariance invertible
NOISE_FLOOR = 1e-4


@njit
def kf_init(Pc, o, sx, sv, sb):
    """The covariance of DOF at offset o before its first update: diag(sx^2, sv^2,
    sb^2) (the first sample's x, v; the disturbance's stated size)."""
    for i in range(9):
        Pc[o + i] = 0.0
    Pc[o] = sx * sx
    Pc[o + 4] = sv * sv
    Pc[o + 8] = sb * sb


@njit
def kf_predict(Pc, o, dt, qb):
    """P <- F P F^T + Q over dt (module docstring), in place."""
    h2 = 0.5 * dt * dt
    # F P
    fp = np.empty(9)
    for j in range(3):
        fp[j] = Pc[o + j] + dt * Pc[o + 3 + j] + h2 * Pc[o + 6 + j]
        fp[3 + j] = Pc[o + 3 + j] + dt * Pc[o + 6 + j]
        fp[6 + j] = Pc[o + 6 + j]
    # (F P) F^T
    for i in range(3):
        a, b, c = fp[3 * i], fp[3 * i + 1], fp[3 * i + 2]
        Pc[o + 3 * i] = a + dt * b + h2 * c
        Pc[o + 3 * i + 1] = b + dt * c
        Pc[o + 3 * i + 2] = c
    d2, d3 = dt * dt, dt * dt * dt
    d4, d5 = d3 * dt, d3 * dt * dt
    Pc[o] += qb * d5 / 20.0
    Pc[o + 1] += qb * d4 / 8.0
    Pc[o + 2] += qb * d3 / 6.0
    Pc[o + 3] += qb * d4 / 8.0
    Pc[o + 4] += qb * d3 / 3.0
    Pc[o + 5] += qb * d2 / 2.0
    Pc[o + 6] += qb * d3 / 6.0
    Pc[o + 7] += qb * d2 / 2.0
    Pc[o + 8] += qb * dt


@njit
def kf_update(Pc, o, rx, rv, yx, yv, k):
    """The measurement update with innovation (yx, yv) and noise variances (rx,
    rv): k (3) <- the correction of (x, v, b), P <- (I - K H) P (symmetrised).
    False if the innovation covariance is not positive (nothing changed)."""
    s00 = Pc[o] + rx
    s01 = Pc[o + 1]
    s10 = Pc[o + 3]
    s11 = Pc[o + 4] + rv
    det = s00 * s11 - s01 * s10
    if not det > 0.0:
        return False
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    K = np.empty(6)
    for i in range(3):
        p0, p1 = Pc[o + 3 * i], Pc[o + 3 * i + 1]
        K[2 * i] = p0 * i00 + p1 * i10
        K[2 * i + 1] = p0 * i01 + p1 * i11
        k[i] = K[2 * i] * yx + K[2 * i + 1] * yv
    new = np.empty(9)
    for i in range(3):
        for j in range(3):
            new[3 * i + j] = Pc[o + 3 * i + j] - K[2 * i] * Pc[o + j] - K[2 * i + 1] * Pc[o + 3 + j]
    for i in range(3):
        for j in range(3):
            Pc[o + 3 * i + j] = 0.5 * (new[3 * i + j] + new[3 * j + i])
    return True


def noise_floor(x: float) -> float:
    """A measurement noise std floored at NOISE_FLOOR."""
    return max(float(x), NOISE_FLOOR) if math.isfinite(x) else NOISE_FLOOR
