"""The eight thrusters: allocation matrix, T200 thrust curve, allocation, envelope.

ROS-free model data and math, used by the simulator's actuator model
(``rov_sim.actuators``), the allocator node and the controllers alike.

* **Allocation matrix** ``B`` (6 x n, Fossen's T(alpha) for fixed thrusters):
  tau = B f, column i = [d_i ; r_i x d_i] for a thruster at r_i (body FRD, m)
  pushing along the unit direction d_i with force f_i (N; > 0 along d_i).
* **Thrust curve** (``ThrustCurve``): thrust vs servo pulse (PWM, us) and
  supply voltage; the cited figures and the model's interpolation are in the
  vehicle file (``thrusters.curve``), stated there point by point.
* **Allocation** (``Allocator``): f = alloc(tau_cmd) with f_min <= f <= f_max.
  Policy (one definition, both solvers):

      f = argmin ||W (B f - tau)||^2 + lam ||f||^2   over f_min <= f <= f_max,

  then, when the thrusters left strictly inside their limits still span the
  six axes, the smallest correction of those thrusters that makes B f = tau
  exactly without leaving the limits ("polish"). So a feasible wrench is
  realised exactly (to rounding, |B f - tau| ~ 1e-13) with, to O(lam), the
  least ||f||; an infeasible one gives the bounded weighted least squares
  with W = diag(weights): heave, roll and pitch weighted 10x above surge,
  sway and yaw (the vehicle keeps its depth and stays level first), moments
  scaled by 1/0.2 m (the order of the thruster arms) onto the scale of
  forces. lam (1e-6) only makes the solution unique (B has a 2-D null
  space); it shifts an infeasible solution by ~lam |f| (1e-5 N).
  Two solvers of the same problem: ``alloc`` (compiled, a primal active-set
  method with Householder least squares on the free thrusters, 8 variables;
  the one that runs) and ``alloc_reference`` (scipy.optimize.lsq_linear,
  method 'bvls', and numpy's lstsq for the polish; the tests' oracle).
  benchmarks/bench_allocation.py measures both.
* **Envelope**: ``max_scale(direction)`` (the largest t with t * direction
  reachable: a linear program, scipy's HiGHS), ``axis_limits()`` (each axis
  alone, both signs), ``inscribed_box()`` (a box feasible at all 2^6
  vertices, hence everywhere inside it: the set of reachable wrenches is
  convex), ``feasible(tau)``.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from .kernels import njit
from .thrust_curve import ThrustCurve  # noqa: F401  (numpy only; vehicle.py uses it)

#: W of the allocation policy: [X Y Z K M N]. Heave, roll, pitch 10x above
#: surge, sway, yaw; moment rows x5 (1 / 0.2 m, the thruster arms' order).
DEFAULT_WEIGHTS = (1.0, 1.0, 10.0, 50.0, 50.0, 5.0)
#: lam of the allocation policy (N^-2 relative to the weighted residual)
DEFAULT_REGULARISATION = 1e-6


# ---- thrust curve ----------------------------------------------------------------

@njit
def _qr_lsq(M, y, m, k, z):
    """min ||M[:, :k] z - y|| by Householder QR (M and y overwritten), z[:k] out.
    M[:, :k] must have full column rank (the regularisation rows give it)."""
    for c in range(k):
        s = 0.0
        for i in range(c, m):
            s += M[i, c] * M[i, c]
        nrm = math.sqrt(s)
        if nrm == 0.0:
            continue
        alpha = -nrm if M[c, c] > 0.0 else nrm
        v0 = M[c, c] - alpha
        vn2 = v0 * v0 + s - M[c, c] * M[c, c]
        M[c, c] = alpha
        if vn2 <= 0.0:
            continue
        for cc in range(c + 1, k):
            d = v0 * M[c, cc]
            for i in range(c + 1, m):
                d += M[i, c] * M[i, cc]
            f = 2.0 * d / vn2
            M[c, cc] -= f * v0
            for i in range(c + 1, m):
                M[i, cc] -= f * M[i, c]
        d = v0 * y[c]
        for i in range(c + 1, m):
            d += M[i, c] * y[i]
        f = 2.0 * d / vn2
        y[c] -= f * v0
        for i in range(c + 1, m):
            y[i] -= f * M[i, c]
    for c in range(k - 1, -1, -1):
        s = y[c]
        for cc in range(c + 1, k):
            s -= M[c, cc] * z[cc]
        z[c] = s / M[c, c]


@njit
def bvls(A, b, lo, hi, x, state, tol, maxit):
    """min ||A x - b||^2 subject to lo <= x <= hi (A m x n of full column rank,
    lo <= 0 <= hi), primal active-set method: from x = 0, solve the least
    squares on the free variables with the others at their bounds; step to the
    first bound crossed and fix it, or, at the subproblem's optimum, free the
    fixed variable whose multiplier (gradient A^T (A x - b)) is most wrong,
    until none is (KKT within ``tol``). ``x``, ``state`` (0 free, -1 at lo,
    +1 at hi) out. Returns the iterations, or -iterations if ``maxit`` ran out
    (x is then feasible but not optimal)."""
    m, n = A.shape
    M = np.empty((m, n))
    y = np.empty(m)
    r = np.empty(m)
    z = np.empty(n)
    idx = np.empty(n, np.int64)
    for j in range(n):
        x[j] = min(max(0.0, lo[j]), hi[j])
        state[j] = 0
    it = 0
    while it < maxit:
        it += 1
        k = 0
        for j in range(n):
            if state[j] == 0:
                idx[k] = j
                k += 1
        for i in range(m):
            s = b[i]
            for j in range(n):
                if state[j] != 0:
                    s -= A[i, j] * x[j]
            y[i] = s
            for c in range(k):
                M[i, c] = A[i, idx[c]]
        if k > 0:
            _qr_lsq(M, y, m, k, z)
        alpha = 1.0
        block = -1
        side = 0
        for c in range(k):
            j = idx[c]
            if z[c] < lo[j]:
                a = (lo[j] - x[j]) / (z[c] - x[j])
                if a < alpha:
                    alpha, block, side = max(a, 0.0), j, -1
            elif z[c] > hi[j]:
                a = (hi[j] - x[j]) / (z[c] - x[j])
                if a < alpha:
                    alpha, block, side = max(a, 0.0), j, 1
        for c in range(k):
            j = idx[c]
            x[j] = min(max(x[j] + alpha * (z[c] - x[j]), lo[j]), hi[j])
        if block >= 0:
            x[block] = lo[block] if side < 0 else hi[block]
            state[block] = side
            continue
        for i in range(m):
            s = -b[i]
            for j in range(n):
                s += A[i, j] * x[j]
            r[i] = s
        worst = -1
        wv = tol
        for j in range(n):
            if state[j] == 0:
                continue
            g = 0.0
            for i in range(m):
                g += A[i, j] * r[i]
            v = -g if state[j] < 0 else g
            if v > wv:
                wv, worst = v, j
        if worst < 0:
            return it
        state[worst] = 0
    return -it


@njit
def polish(B, tau, lo, hi, x, state):
    """The smallest change of the free thrusters (state 0, strictly inside
    their limits) that makes B x = tau, keeping every limit: min-norm solution
    B_F d = tau - B x; a thruster it would push past a limit is fixed at that
    limit and the rest solved again. x is changed only on success (True);
    False if the free thrusters cannot span the six axes."""
    nr, n = B.shape
    free = np.empty(n, np.bool_)
    xt = x.copy()
    e = np.empty(nr)
    G = np.empty((nr, nr))
    L = np.empty((nr, nr))
    w = np.empty(nr)
    scale = 0.0
    for j in range(n):
        free[j] = state[j] == 0 and lo[j] < x[j] < hi[j]
        scale = max(scale, abs(lo[j]), abs(hi[j]))
    for _ in range(n + 1):
        emax = 0.0
        for i in range(nr):
            s = tau[i]
            for j in range(n):
                s -= B[i, j] * xt[j]
            e[i] = s
            emax = max(emax, abs(s))
        if emax == 0.0:
            break
        # G = B_F B_F^T, Cholesky
        tr = 0.0
        for i in range(nr):
            for c in range(nr):
                s = 0.0
                for j in range(n):
                    if free[j]:
                        s += B[i, j] * B[c, j]
                G[i, c] = s
            tr += G[i, i]
        ok = True
        for i in range(nr):
            for c in range(i + 1):
                s = G[i, c]
                for q in range(c):
                    s -= L[i, q] * L[c, q]
                if i == c:
                    if s <= 1e-12 * tr:
                        ok = False
                        break
                    L[i, i] = math.sqrt(s)
                else:
                    L[i, c] = s / L[c, c]
            if not ok:
                break
        if not ok:
            return False
        for i in range(nr):            # L w = e
            s = e[i]
            for q in range(i):
                s -= L[i, q] * w[q]
            w[i] = s / L[i, i]
        for i in range(nr - 1, -1, -1):  # L^T w = w
            s = w[i]
            for q in range(i + 1, nr):
                s -= L[q, i] * w[q]
            w[i] = s / L[i, i]
        worst = -1
        wv = 0.0
        for j in range(n):
            if not free[j]:
                continue
            d = 0.0
            for i in range(nr):
                d += B[i, j] * w[i]
            v = xt[j] + d
            over = max(lo[j] - v, v - hi[j])
            if over > wv:
                wv, worst = over, j
        if worst < 0:
            for j in range(n):
                if free[j]:
                    d = 0.0
                    for i in range(nr):
                        d += B[i, j] * w[i]
                    xt[j] += d
            for j in range(n):
                x[j] = xt[j]
            return True
        d = 0.0
        for i in range(nr):
            d += B[i, worst] * w[i]
        xt[worst] = lo[worst] if xt[worst] + d < lo[worst] else hi[worst]
        free[worst] = False
    for j in range(n):
        x[j] = xt[j]
    return True


@njit
def alloc_kernel(A, B, wts, tau, lo, hi, x, state, b, tol, maxit):
    """The allocation policy (module docstring) into ``x``: b = [W tau; 0],
    ``bvls`` on A = [W B; sqrt(lam) I], then ``polish``. Returns bvls's count."""
    nr = B.shape[0]
    for i in range(nr):
        b[i] = wts[i] * tau[i]
    for i in range(nr, b.shape[0]):
        b[i] = 0.0
    it = bvls(A, b, lo, hi, x, state, tol, maxit)
    polish(B, tau, lo, hi, x, state)
    return it


@njit
def alloc_rows_kernel(A, B, wts, taus, lo, hi, F, state, b, tol, maxit):
    """``alloc_kernel`` for every row of ``taus`` (R, 6) into ``F`` (R, n): the
    same allocation, row by row (each call starts from every thruster free), in
    one compiled loop instead of R Python calls."""
    for r in range(taus.shape[0]):
        alloc_kernel(A, B, wts, taus[r], lo, hi, F[r], state, b, tol, maxit)


class Allocator:
    """f = alloc(tau) onto n thrusters, B (6 x n), limits lower <= f <= upper
    (N, lower < 0 < upper), the policy of the module docstring."""

    def __init__(self, B, lower, upper, weights=DEFAULT_WEIGHTS,
                 regularisation=DEFAULT_REGULARISATION):
        B = np.array(B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or B.shape[1] < 1 or not np.all(np.isfinite(B)):
            raise ValueError(f"B: must be a finite 6 x n matrix, got shape {B.shape}")
        n = B.shape[1]
        lo = np.array(lower, dtype=float).reshape(-1)
        hi = np.array(upper, dtype=float).reshape(-1)
        if lo.shape != (n,) or hi.shape != (n,):
            raise ValueError(f"lower, upper: must be {n} numbers each (one per thruster)")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < 0) and np.all(hi > 0)):
            raise ValueError(f"lower, upper: need finite lower < 0 < upper, got {lo.tolist()}, {hi.tolist()}")
        w = np.array(weights, dtype=float).reshape(-1)
        if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"weights: must be 6 finite numbers > 0, got {weights!r}")
        lam = float(regularisation)
        if not (math.isfinite(lam) and 0 < lam <= 1.0):
            raise ValueError(f"regularisation: must be in (0, 1], got {regularisation!r}")
        self.B, self.lower, self.upper, self.weights, self.regularisation = B, lo, hi, w, lam
        self.n = n
        self.A = np.vstack([w[:, None] * B, math.sqrt(lam) * np.eye(n)])
        # KKT tolerance on the multipliers: ~1e3 x the rounding of A^T A x
        self.tol = 1e-13 * float(np.abs(self.A.T @ self.A).sum(axis=1).max()) * float(
            max(np.abs(lo).max(), hi.max()))
        self.maxit = 10 * n + 20
        for a in (self.B, self.lower, self.upper, self.weights, self.A):
            a.setflags(write=False)
        self._b = np.empty(6 + n)
        self._state = np.empty(n, np.int64)
        self.last_iterations = 0

    def alloc(self, tau, out=None) -> np.ndarray:
        """Thruster forces (N) for body wrench ``tau`` (compiled)."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"tau: must be 6 finite numbers, got {tau!r}")
        x = np.empty(self.n) if out is None else out
        self.last_iterations = alloc_kernel(self.A, self.B, self.weights, tau, self.lower,
                                            self.upper, x, self._state, self._b, self.tol,
                                            self.maxit)
        return x

    def alloc_reference(self, tau) -> np.ndarray:
        """The same policy by scipy.optimize.lsq_linear ('bvls') and numpy's
        lstsq for the polish: the oracle of the compiled ``alloc``."""
        from scipy.optimize import lsq_linear

        tau = np.asarray(tau, dtype=float)
        b = np.concatenate([self.weights * tau, np.zeros(self.n)])
        res = lsq_linear(self.A, b, bounds=(self.lower, self.upper), method="bvls",
                         tol=1e-14, lsmr_tol=None, max_iter=200)
        f = np.clip(res.x, self.lower, self.upper)
        free = (f > self.lower) & (f < self.upper)
        for _ in range(self.n + 1):
            e = tau - self.B @ f
            if not np.any(e):
                break
            BF = self.B[:, free]
            if BF.shape[1] < 6 or np.linalg.matrix_rank(BF) < 6:
                break
            d = np.linalg.lstsq(BF, e, rcond=None)[0]
            v = f[free] + d
            over = np.maximum(self.lower[free] - v, v - self.upper[free])
            if np.all(over <= 0):
                f[free] = v
                break
            j = np.flatnonzero(free)[np.argmax(over)]
            f[j] = self.lower[j] if v[np.argmax(over)] < self.lower[j] else self.upper[j]
            free[j] = False
        return f


# ---- the vehicle's thrusters -------------------------------------------------------

class ThrusterModel:
    """A vehicle's thrusters at one supply voltage: ``B``, limits, curve,
    allocation and envelope.

    ``voltage``: V; None = the vehicle file's ``thrusters.voltage``. Without a
    ``curve`` in the vehicle file only that voltage is known (the limits are
    ``max_forward`` / ``max_reverse``) and the PWM functions raise."""

    def __init__(self, vehicle, voltage=None, weights=DEFAULT_WEIGHTS,
                 regularisation=DEFAULT_REGULARISATION):
        th = vehicle.thrusters
        self.names = tuple(th.names)
        self.B = th.B.copy()
        self.B.setflags(write=False)
        self.n = self.B.shape[1]
        self.curve = ThrustCurve(th.curve) if th.curve is not None else None
        if voltage is None:
            voltage = th.voltage
        if self.curve is not None:
            V = self.curve._check_voltage(voltage)
            fmax, fmin = self.curve.f_max(V), self.curve.f_min(V)
        else:
            if voltage is not None and th.voltage is not None and float(voltage) != th.voltage:
                raise ValueError(f"voltage: the vehicle file has no thrust curve, so only its "
                                 f"thrusters.voltage ({th.voltage} V) is known, got {voltage}")
            V = None if voltage is None else float(voltage)
            fmax, fmin = th.max_forward, -th.max_reverse
        self.voltage = V
        self.f_max = np.full(self.n, float(fmax))
        self.f_min = np.full(self.n, float(fmin))
        self.f_max.setflags(write=False)
        self.f_min.setflags(write=False)
        self.allocator = Allocator(self.B, self.f_min, self.f_max, weights, regularisation)

    # -- allocation
    def alloc(self, tau) -> np.ndarray:
        return self.allocator.alloc(tau)

    def alloc_reference(self, tau) -> np.ndarray:
        return self.allocator.alloc_reference(tau)

    def wrench(self, f) -> np.ndarray:
        """tau = B f."""
        return self.B @ np.asarray(f, dtype=float)

    # -- curve
    def _need_curve(self):
        if self.curve is None:
            raise ValueError("thrusters.curve: the vehicle file has no thrust curve")
        return self.curve

    def pwm(self, f):
        """Pulse widths (us) for thruster forces ``f`` (N) at this voltage."""
        return self._need_curve().pwm(f, self.voltage)

    def thrust(self, pwm):
        return self._need_curve().thrust(pwm, self.voltage)

    def power(self, f):
        """Electrical power (W) per thruster for forces ``f`` (model)."""
        return self._need_curve().power(f, self.voltage)

    def dead_band_forces(self) -> tuple[float, float]:
        if self.curve is None:
            return (0.0, 0.0)
        return self.curve.dead_band_forces(self.voltage)

    # -- envelope
    def max_scale(self, direction) -> float:
        """The largest t >= 0 with t * direction = B f for some f within the
        limits (linear program, scipy.optimize.linprog, HiGHS)."""
        from scipy.optimize import linprog

        d = np.asarray(direction, dtype=float).reshape(-1)
        if d.shape != (6,) or not np.all(np.isfinite(d)) or not np.any(d):
            raise ValueError(f"direction: must be 6 finite numbers, not all 0, got {direction!r}")
        n = self.n
        c = np.zeros(n + 1)
        c[-1] = -1.0
        A_eq = np.hstack([self.B, -d[:, None]])
        bounds = [(lo, hi) for lo, hi in zip(self.f_min, self.f_max)] + [(0.0, None)]
        res = linprog(c, A_eq=A_eq, b_eq=np.zeros(6), bounds=bounds, method="highs")
        if res.status != 0:
            raise RuntimeError(f"max_scale: linprog failed ({res.message})")
        return float(res.x[-1])

    def axis_limits(self) -> np.ndarray:
        """(6, 2): [most negative, most positive] wrench of each axis alone
        (the other five held at 0), N and N m."""
        out = np.empty((6, 2))
        for k in range(6):
            e = np.zeros(6)
            e[k] = 1.0
            out[k] = (-self.max_scale(-e), self.max_scale(e))
        return out

    def inscribed_box(self, shape=None, margin=1e-6) -> np.ndarray:
        """Half-widths b (6,) of a box |tau_k| <= b_k feasible on all six axes at
        once: b = (1 - margin) s shape with s the least ``max_scale`` over the 64
        vertices sign * shape (the reachable set is convex, so the box is
        inside it). ``shape`` default: each axis' symmetric reach alone,
        min(-lo_k, hi_k) of ``axis_limits``."""
        if shape is None:
            lim = self.axis_limits()
            shape = np.minimum(-lim[:, 0], lim[:, 1])
        shape = np.asarray(shape, dtype=float)
        if shape.shape != (6,) or not np.all(np.isfinite(shape)) or np.any(shape < 0) or not np.any(shape):
            raise ValueError(f"shape: must be 6 finite numbers >= 0, not all 0, got {shape!r}")
        s = min(self.max_scale(np.array(sg) * shape)
                for sg in itertools.product((-1.0, 1.0), repeat=6))
        return (1.0 - margin) * s * shape

    def feasible(self, tau, atol=1e-6, exact=False) -> bool:
        """Whether some f within the limits gives B f = tau: the allocation's
        max |B f - tau| <= atol (N, N m); ``exact``: by the linear program
        (max_scale(tau) >= 1), slower."""
        tau = np.asarray(tau, dtype=float)
        if exact:
            return not np.any(tau) or self.max_scale(tau) >= 1.0 - 1e-12
        f = self.alloc(tau)
        return bool(np.max(np.abs(self.B @ f - tau)) <= atol)

    def feasible_rows(self, taus, atol=1e-6) -> np.ndarray:
        """``feasible`` of every row of ``taus`` (R, 6) -> (R,) bool: the same
        allocation per row in one compiled loop (``alloc_rows_kernel``), the
        residual max |B f - tau| of all rows from one matrix product (it may
        differ from ``feasible``'s in the last bits, far below ``atol``).
        tests/test_thrusters.py holds it equal to ``feasible`` row by row; the
        run metrics' reference check (analysis/actuators.py) calls it on a
        run's 3,000-60,000 reference samples."""
        taus = np.ascontiguousarray(taus, dtype=float)
        if taus.ndim != 2 or taus.shape[1] != 6 or not np.all(np.isfinite(taus)):
            raise ValueError(f"taus: must be finite rows of 6 numbers, got shape {taus.shape}")
        al = self.allocator
        F = np.empty((taus.shape[0], self.n))
        alloc_rows_kernel(al.A, al.B, al.weights, taus, al.lower, al.upper, F,
                          np.empty(self.n, np.int64), np.empty(6 + self.n), al.tol, al.maxit)
        return np.max(np.abs(F @ self.B.T - taus), axis=1, initial=0.0) <= atol
