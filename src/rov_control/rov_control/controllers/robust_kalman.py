"""robust_ptnftsmc's state and disturbance estimator: one discrete Kalman filter
per degree of freedom over (position, velocity, disturbance; the rotations also
their control effectiveness), run on the delayed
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

The rotational DOFs carry a fourth state, gamma_j, the relative error of their
control effectiveness (the plant's inertia against the model's):

    v_j' = (1 + gamma_j) u_j + b_j,   u = [M^-1 (tau_given - n(nu, q))]_rot,   gamma_j' = w_g

(joint state and parameter estimation by the extended Kalman filter: Ljung 1979,
"Asymptotic behavior of the extended Kalman filter as a parameter estimator for
linear systems", IEEE TAC 24(1); Simon, "Optimal State Estimation", 2006, ch.
13.4). F gains the column (u dt^2/2, u dt, 0, 1), Q the random walk
effectiveness_rate^2 dt on gamma, its initial std effectiveness_std; gamma is
held in [GAMMA_MIN, GAMMA_MAX]. The predictor over the delay and the law's
inverse (tau_rot = n + (M nu_dot_cmd - d_hat)_rot / (1 + gamma)) use it. Why:
with the plant's inertia 30 % below the model's and a 150-250 ms old sample,
the predictor under-predicts the response to the commands already sent by the
same share, and the attitude loop settled into a 1.7-2.4 Hz limit cycle of
0.1-0.2 rad (measured, docs/controllers.md); the effectiveness state removes
that share of the prediction error. Translation keeps three states (its
failures were not measured to come from the mass error).

Each translational covariance is 3 x 3, row-major, 9 floats of the law's state
(``S_KP`` slots of robust_kernel), DOF j at offset 9 j; each rotational one 4 x
4, 16 floats (``S_KP4``), at 16 j.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import njit

#: smallest noise std a measurement is given (m, m/s, rad, rad/s): a noise-free
#: run keeps the innovation covariance invertible
NOISE_FLOOR = 1e-4
#: the bounds of the rotational DOFs' estimated control effectiveness error gamma:
#: the plant's inertia between 1/2 and 2 x the model's
GAMMA_MIN, GAMMA_MAX = -0.5, 1.0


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
def kf_update_n(Pc, o, n, rx, rv, yx, yv, k):
    """The measurement update of an n-state DOF (x, v, b[, gamma]) from (x, v),
    its covariance n x n at Pc[o:], with innovation (yx, yv) and noise variances
    (rx, rv): k (n) <- the correction, P <- (I - K H) P (symmetrised), H = [I2 0].
    False if the innovation covariance S is not positive (nothing changed)."""
    s00 = Pc[o] + rx
    s01 = Pc[o + 1]
    s10 = Pc[o + n]
    s11 = Pc[o + n + 1] + rv
    det = s00 * s11 - s01 * s10
    if not det > 0.0:
        return False
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    K = np.empty(2 * n)
    for i in range(n):
        p0, p1 = Pc[o + n * i], Pc[o + n * i + 1]
        K[2 * i] = p0 * i00 + p1 * i10
        K[2 * i + 1] = p0 * i01 + p1 * i11
        k[i] = K[2 * i] * yx + K[2 * i + 1] * yv
    new = np.empty(n * n)
    for i in range(n):
        for j in range(n):
            new[n * i + j] = Pc[o + n * i + j] - K[2 * i] * Pc[o + j] - K[2 * i + 1] * Pc[o + n + j]
    for i in range(n):
        for j in range(n):
            Pc[o + n * i + j] = 0.5 * (new[n * i + j] + new[n * j + i])
    return True


@njit
def kf_update(Pc, o, rx, rv, yx, yv, k):
    """The measurement update of a translational DOF (x, v, b): kf_update_n, n = 3."""
    return kf_update_n(Pc, o, 3, rx, rv, yx, yv, k)


def noise_floor(x: float) -> float:
    """A measurement noise std floored at NOISE_FLOOR."""
    return max(float(x), NOISE_FLOOR) if math.isfinite(x) else NOISE_FLOOR


# ---- the rotational DOFs with their control effectiveness: (x, v, b, gamma) ----------------
@njit
def kf4_init(Pc, o, sx, sv, sb, sg):
    """The 4 x 4 covariance of a rotational DOF before its first update:
    diag(sx^2, sv^2, sb^2, sg^2)."""
    for i in range(16):
        Pc[o + i] = 0.0
    Pc[o] = sx * sx
    Pc[o + 5] = sv * sv
    Pc[o + 10] = sb * sb
    Pc[o + 15] = sg * sg


@njit
def kf4_predict(Pc, o, dt, qb, qg, u):
    """P <- F P F^T + Q over dt for (x, v, b, gamma) with v' = (1 + gamma) u + b + ...:
    F = [[1, dt, dt^2/2, u dt^2/2], [0, 1, dt, u dt], [0, 0, 1, 0], [0, 0, 0, 1]],
    Q the white-jerk block on (x, v, b) and qg dt on gamma (a random walk)."""
    h2 = 0.5 * dt * dt
    F = np.zeros((4, 4))
    F[0, 0], F[0, 1], F[0, 2], F[0, 3] = 1.0, dt, h2, u * h2
    F[1, 1], F[1, 2], F[1, 3] = 1.0, dt, u * dt
    F[2, 2] = 1.0
    F[3, 3] = 1.0
    A = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            A[i, j] = Pc[o + 4 * i + j]
    FA = F @ A
    N = FA @ F.T
    d2, d3 = dt * dt, dt * dt * dt
    d4, d5 = d3 * dt, d3 * dt * dt
    N[0, 0] += qb * d5 / 20.0
    N[0, 1] += qb * d4 / 8.0
    N[0, 2] += qb * d3 / 6.0
    N[1, 0] += qb * d4 / 8.0
    N[1, 1] += qb * d3 / 3.0
    N[1, 2] += qb * d2 / 2.0
    N[2, 0] += qb * d3 / 6.0
    N[2, 1] += qb * d2 / 2.0
    N[2, 2] += qb * dt
    N[3, 3] += qg * dt
    for i in range(4):
        for j in range(4):
            Pc[o + 4 * i + j] = 0.5 * (N[i, j] + N[j, i])


@njit
def kf4_update(Pc, o, rx, rv, yx, yv, k):
    """The measurement update of a rotational DOF (x, v, b, gamma): kf_update_n, n = 4."""
    return kf_update_n(Pc, o, 4, rx, rv, yx, yv, k)