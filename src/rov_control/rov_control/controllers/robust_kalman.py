"""robust_ptnftsmc's state and disturbance estimator: one discrete Kalman filter
per degree of freedom over (position, velocity, disturbance; the rotations also
their control effectiveness), run on the delayed
odometry at the samples' own times (robust_loop.robust_step calls it once per
sample, then predicts the estimate over the known delay with the commands sent
since, robust_predict._predict).

Model, per DOF j (translation: the three NED axes; rotation: the three body axes,
the attitude part an error state, the rotation vector of the predicted attitude
to the measured one, folded into the quaternion after each update):

    x_j' = v_j,   v_j' = a_j(nu, q, tau) + b_j,   b_j' = w_j       (white w_j)

a_j: the nominal model's acceleration of eq. (2) driven by the wrench the
thrusters gave (the commands sent, through their lag); the mean is carried
between samples by that model (robust_predict._predict), the covariance by the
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
that share of the prediction error.

The translational DOFs carry the same fourth state, gamma_j per NED axis, where
the loop's delay is long (robust_delay.effectiveness_on: the delay at least
0.8 of the in-layer time constant; elsewhere its initial std and random walk are
0 and it stays 0):

    v_j' = a_j + gamma_j u_j + b_j,   u = R [M^-1 tau_given]_lin   (NED)

the same estimator, its regressor the thrust's share of the model's acceleration
(not M^-1 (tau - n): the damping, Coriolis and restoring terms of the filter's
own noisy estimate correlate with its errors, and gamma drifted, measured with
no model error at 10 Hz / 150 ms to 0.4; the model error in n is b's). The
predictor adds R^T (gamma_NED u) to the body acceleration, and the law's
inverse scales the command's share [M^-1 (tau_raw - n)]_lin by R^T diag(1 / (1
+ gamma_NED)) R (robust_loop). Why: with the plant 23-30 % lighter than the model
at 10 Hz / 150 ms and the 0.5 m/s current the heave response to the commands
already sent is under-predicted by that share, and heave and pitch (coupled
through the relative flow's moments) settled into a 1.2 Hz limit cycle that
kept the attitude out of the 0.05 rad ball (the law's inertia-error estimate
gamma_rot held at its true value did not remove it; the law given the plant's
heave mass did: docs/controllers.md). Its excitation: the thrust's variation
(the transient, the waves, the feedback); a constant thrust is not told from b,
and the random walk (effectiveness_rate) keeps it adaptable. Per NED axis, not
per body axis: a deviation (the per-DOF filter has no cross terms; a mass error
that differs between surge and sway turns with the heading, which the random
walk follows slowly). Where the delay is short it is left out: there the
in-layer gain is high, the odometry's noise fed back through it biases the joint
estimate (with no model error at 50 Hz / 20 ms the NED gammas reached their
bound 1.0 within 30 s; the extended Kalman filter's known parameter bias, Ljung
1979), and the loop holds the mass error without it.

Every DOF also carries a wave oscillator (c1_j, c2_j), the waves' part of the
disturbance as a harmonic state at the waves' frequency om_j (the internal
model of a sinusoidal disturbance: Francis & Wonham 1976, "The internal model
principle of control theory", Automatica 12(5); for marine craft the wave
filter's oscillator state in the Kalman filter, Balchen, Jenssen & Saelid 1976,
"Dynamic positioning using Kalman filtering and optimal control theory", IFAC
Symp. on Automation in Offshore Oil Field Operation, and Fossen 2021 ch. 10 (the
linear wave-response model, a second-order oscillator at the wave spectrum's
peak frequency) and ch. 13 (the wave states in the Kalman filter)):

    v_j' = ... + b_j + c1_j,   c1_j' = om_j c2_j,   c2_j' = -om_j c1_j + w_s

om_j from the run (the gain wave_frequency, filled from disturbance.frequency_hz:
robust_ptnftsmc.gains_from_run); om_j = 0 leaves the oscillator out (its states
stay 0, uncoupled, without noise). The oscillator is undamped (Fossen's wave
model has a relative damping of 0.05-0.1 for a wave spectrum; the experiment's
waves are one sinusoid per axis) and its random walk w_s (intensity (wave_rate_j
/ M_jj)^2, the gains wave_rate_p / _q, on c1 and c2 alike) lets its amplitude and
phase follow a changing sea. Its transition over dt is exact: the block
[[cos, sin], [-sin, cos]](om dt), and in the x and v rows (1 - cos)/om^2, (dt -
sin/om)/om and sin/om, (1 - cos)/om; its Q is qs dt on c1 and c2 (the first
order term: a deviation, its terms in x and v are O(dt^2) and smaller). Why:
the disturbance is predicted over the delay. A random walk is held constant
over the 200-250 ms from the sample to the step (and over the hold); at 0.125
Hz with twice the realistic waves (12 N surge) that leaves ~2 N of the waves'
force unpredicted at 10 Hz / 150 ms, and the attitude and position left the
0.05 ball in 194 of 200 draws (docs/controllers.md). The predictor carries the
oscillator over its horizon (c1(t) = c1 cos(om t) + c2 sin(om t)) and the law
compensates the disturbance predicted at the step's time + h/2.

Each covariance is 6 x 6 over (x, v, b, gamma, c1, c2), row-major, 36 floats of
the law's state: the translational ones at ``S_KP`` (robust_kernel), the
rotational ones at ``S_KP6``, DOF j at offset 36 j. The gammas are at ``S_GAM``
(6: NED, then body), the oscillator means at ``S_OSC`` (2 per DOF).
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import fma, njit, scratch, scratch_zeros

#: smallest noise std a measurement is given (m, m/s, rad, rad/s): a noise-free
#: run keeps the innovation covariance invertible
NOISE_FLOOR = 1e-4
#: the bounds of every DOF's estimated control effectiveness error gamma:
#: the plant's mass (translation) or inertia (rotation) between 1/2 and 2 x the model's
GAMMA_MIN, GAMMA_MAX = -0.5, 1.0


@njit(refcounts=False)
def kf_init_n(Pc, o, n, d):
    """The n x n covariance of a DOF at offset o before its first update: diag(d)
    (d: the first sample's x, v variances, the disturbance's stated size, ...)."""
    for i in range(n * n):
        Pc[o + i] = 0.0
    for i in range(n):
        Pc[o + (n + 1) * i] = d[i]


@njit(refcounts=False)
def kf_predict_n(Pc, o, n, dt, qb, qg, u, om, qs):
    """P <- F P F^T + Q over dt, in place, for the n-state DOF at offset o: n = 3
    (x, v, b), 4 (x, v, b, gamma), 5 (x, v, b, c1, c2) or 6 (x, v, b, gamma, c1,
    c2) (module docstring): the white-jerk block on (x, v, b) with intensity qb;
    gamma's column (u dt^2/2, u dt) and qg dt; the wave oscillator at om (rad/s)
    by its exact transition, qs dt on each of its states (om <= 0: the oscillator
    is left out, its states uncoupled and without noise)."""
    # the matrices in the frame's scratch for n <= 6 (kernels.scratch), on the heap beyond
    if n <= 6:
        _kf_predict_in(Pc, o, n, dt, qb, qg, u, om, qs, scratch_zeros(36)[:n * n].reshape((n, n)),
                       scratch(36)[:n * n].reshape((n, n)), scratch(36)[:n * n].reshape((n, n)))
    else:
        _kf_predict_heap(Pc, o, n, dt, qb, qg, u, om, qs)


@njit
def _kf_predict_heap(Pc, o, n, dt, qb, qg, u, om, qs):
    """``kf_predict_n`` with its matrices on the heap (n > 6)."""
    _kf_predict_in(Pc, o, n, dt, qb, qg, u, om, qs, np.zeros((n, n)), np.empty((n, n)),
                   np.empty((n, n)))


@njit(refcounts=False)
def _kf_predict_in(Pc, o, n, dt, qb, qg, u, om, qs, F, T, N):
    """``kf_predict_n`` on the matrices it is given (n x n each; F zeros)."""
    for i in range(n):
        F[i, i] = 1.0
    h2 = 0.5 * dt * dt
    F[0, 1], F[0, 2], F[1, 2] = dt, h2, dt
    gi = 3 if (n == 4 or n == 6) else -1
    if gi >= 0:
        F[0, gi], F[1, gi] = u * h2, u * dt
    c = n - 2 if n >= 5 else -1
    if c >= 0 and om > 0.0:
        ca, sa = math.cos(om * dt), math.sin(om * dt)
        F[1, c], F[1, c + 1] = sa / om, (1.0 - ca) / om
        F[0, c], F[0, c + 1] = (1.0 - ca) / (om * om), (dt - sa / om) / om
        F[c, c], F[c, c + 1], F[c + 1, c], F[c + 1, c + 1] = ca, sa, -sa, ca
    # N = (F P) F^T, each entry a fused multiply-add chain over k in order: the bits
    # of the BLAS product (F @ P) @ F.T (kernels.fma) without its two calls and
    # their temporaries (6 predictions a step: ~1 us each as BLAS calls, measured)
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s = fma(F[i, k], Pc[o + n * k + j], s)
            T[i, j] = s
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s = fma(T[i, k], F[j, k], s)
            N[i, j] = s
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
    if gi >= 0:
        N[gi, gi] += qg * dt
    if c >= 0 and om > 0.0:
        N[c, c] += qs * dt
        N[c + 1, c + 1] += qs * dt
    for i in range(n):
        for j in range(n):
            Pc[o + n * i + j] = 0.5 * (N[i, j] + N[j, i])


@njit(refcounts=False)
def osc_advance(c1, c2, om, dt):
    """The wave oscillator's mean carried over dt: (c1, c2) rotated by om dt."""
    ca, sa = math.cos(om * dt), math.sin(om * dt)
    return ca * c1 + sa * c2, -sa * c1 + ca * c2


@njit(refcounts=False)
def kf_update_n(Pc, o, n, rx, rv, yx, yv, k):
    """The measurement update of an n-state DOF (x, v, ...) from (x, v),
    its covariance n x n at Pc[o:], with innovation (yx, yv) and noise variances
    (rx, rv): k (n) <- the correction, P <- (I - K H) P (symmetrised), H = [I2 0].
    False if the innovation covariance S is not positive (nothing changed)."""
    if n <= 6:   # the gain and the new covariance in the frame (kernels.scratch)
        return _kf_update_in(Pc, o, n, rx, rv, yx, yv, k, scratch(12), scratch(36))
    return _kf_update_heap(Pc, o, n, rx, rv, yx, yv, k)


@njit
def _kf_update_heap(Pc, o, n, rx, rv, yx, yv, k):
    """``kf_update_n`` with its temporaries on the heap (n > 6)."""
    return _kf_update_in(Pc, o, n, rx, rv, yx, yv, k, np.empty(2 * n), np.empty(n * n))


@njit(refcounts=False)
def _kf_update_in(Pc, o, n, rx, rv, yx, yv, k, K, new):
    """``kf_update_n`` on the temporaries it is given: K (2 n), new (n^2)."""
    s00 = Pc[o] + rx
    s01 = Pc[o + 1]
    s10 = Pc[o + n]
    s11 = Pc[o + n + 1] + rv
    det = s00 * s11 - s01 * s10
    if not det > 0.0:
        return False
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    for i in range(n):
        p0, p1 = Pc[o + n * i], Pc[o + n * i + 1]
        K[2 * i] = p0 * i00 + p1 * i10
        K[2 * i + 1] = p0 * i01 + p1 * i11
        k[i] = K[2 * i] * yx + K[2 * i + 1] * yv
    for i in range(n):
        for j in range(n):
            new[n * i + j] = Pc[o + n * i + j] - K[2 * i] * Pc[o + j] - K[2 * i + 1] * Pc[o + n + j]
    for i in range(n):
        for j in range(n):
            Pc[o + n * i + j] = 0.5 * (new[n * i + j] + new[n * j + i])
    return True


def noise_floor(x: float) -> float:
    """A measurement noise std floored at NOISE_FLOOR."""
    return max(float(x), NOISE_FLOOR) if math.isfinite(x) else NOISE_FLOOR
