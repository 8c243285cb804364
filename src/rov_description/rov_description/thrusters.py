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

from .allocation import (alloc_cache_size, alloc_kernel, alloc_rows_kernel,  # noqa: F401
                         alloc_scratch, bvls, polish)
from .thrust_curve import ThrustCurve  # noqa: F401  (numpy only; vehicle.py uses it)

#: W of the allocation policy: [X Y Z K M N]. Heave, roll, pitch 10x above
#: surge, sway, yaw; moment rows x5 (1 / 0.2 m, the thruster arms' order).
DEFAULT_WEIGHTS = (1.0, 1.0, 10.0, 50.0, 50.0, 5.0)
#: lam of the allocation policy (N^-2 relative to the weighted residual)
DEFAULT_REGULARISATION = 1e-6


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
        self._b = alloc_scratch(n)   # [W tau; 0] and the factorisations' cache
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
                          np.empty(self.n, np.int64), alloc_scratch(self.n), al.tol, al.maxit)
        return np.max(np.abs(F @ self.B.T - taus), axis=1, initial=0.0) <= atol
