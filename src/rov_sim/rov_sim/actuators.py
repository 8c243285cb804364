"""Actuator models: what the commanded body wrench becomes before the plant.

The simulator core calls one ``Actuators`` object per run: ``command(tau_cmd)``
once per control step, then ``advance(dt)`` once per integration interval (per
RK4 step when the thrust dynamics are on) or ``advance_steps(dt, n)`` for the n
RK4 steps of a control period in one call; ``step(tau_cmd, dt)`` is command +
advance.
Three kinds (``ActuatorConfig.kind``):

* ``ideal``: tau = tau_cmd (the paper's runs).
* ``box``: tau = clip(tau_cmd, -tau_max, tau_max) per axis, tau_max =
  ``Vehicle.tau_max`` (today's ``Plant(saturate=True)``; it overstates what the
  thrusters can give, rov_description.thrusters measures by how much).
* ``thrusters``: the eight thrusters (``rov_description.thrusters``):
    1. allocation f_cmd = alloc(tau_cmd) within [f_min(V), f_max(V)] (the
       documented policy: exact when feasible, weighted bounded least squares
       with heave/roll/pitch first when not);
    2. dead band: a commanded force whose pulse, through the T200 curve, falls
       inside the +-25 us dead band gives 0 N, i.e. f_db = 0 for
       -F_rev (db/span)^2 < f_cmd < F_fwd (db/span)^2 (0.195 N / 0.156 N at 16 V);
       computed on the force (the same as thrust(pwm(f_cmd)) but with no
       sqrt/square rounding); ``dead_band: false`` skips it;
    3. first-order thrust dynamics T f_dot = f_db - f (``time_constant`` T,
       0 = none: f = f_db), integrated exactly over the interval dt with f_db
       held: f(t + dt) = f_db + (f(t) - f_db) exp(-dt / T);
    4. clip to [f_min, f_max] (a guard: steps 1-3 keep f inside);
    5. realised wrench tau = B f_bar, f_bar the mean force over the interval,
       f_db + (f(t) - f_db) (T / dt) (1 - exp(-dt / T)) (with T = 0: f_db), so
       the plant, which holds the wrench over the interval, gets the exact
       impulse of the lagged forces. ``advance`` returns (tau, f_bar): record
       f_bar as the thrusters' forces (it is what was integrated; B f_bar = tau
       exactly as computed).

The per-step math is compiled (``rov_description.kernels.njit``);
benchmarks/bench_allocation.py prints its cost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rov_description.kernels import clip_box, njit
from rov_description.thrusters import (DEFAULT_REGULARISATION, DEFAULT_WEIGHTS, ThrusterModel,
                                       alloc_kernel, alloc_scratch)

KINDS = ("ideal", "box", "thrusters")
#: motor and propeller lag of a T200 (order 0.1 s, docs/sim.md cites it)
DEFAULT_TIME_CONSTANT = 0.1


class ActuatorConfigError(ValueError):
    """A bad actuator setting; the message names the field and the allowed range."""


@dataclass(frozen=True)
class ActuatorConfig:
    """Settings of the actuator model (``actuators.*`` in an experiment).

    kind: ideal | box | thrusters. The rest apply to ``thrusters``:
    voltage (V, None = the vehicle file's ``thrusters.voltage``; within the
    curve's range, 10-20 V for the T200), time_constant (s, >= 0, 0 = no lag),
    dead_band (bool), weights (6 numbers > 0, the allocation's W),
    regularisation (lam of the allocation, (0, 1])."""
    kind: str = "ideal"
    voltage: float | None = None
    time_constant: float = DEFAULT_TIME_CONSTANT
    dead_band: bool = True
    weights: tuple = DEFAULT_WEIGHTS
    regularisation: float = DEFAULT_REGULARISATION

    FIELDS = ("kind", "voltage", "time_constant", "dead_band", "weights", "regularisation")

    def __post_init__(self):
        def bad(field, rule, value):
            return ActuatorConfigError(f"actuators.{field}: {rule}, got {value!r}")

        if self.kind not in KINDS:
            raise bad("kind", f"must be one of {', '.join(KINDS)}", self.kind)
        if self.voltage is not None:
            v = self.voltage
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise bad("voltage", "must be a finite number of volts > 0 (or null: the vehicle file's)", v)
            object.__setattr__(self, "voltage", float(v))
        T = self.time_constant
        if isinstance(T, bool) or not isinstance(T, (int, float)) or not math.isfinite(T) or T < 0 or T > 10:
            raise bad("time_constant", "must be in [0, 10] s (0 = no thrust dynamics)", T)
        object.__setattr__(self, "time_constant", float(T))
        if not isinstance(self.dead_band, bool):
            raise bad("dead_band", "must be true or false", self.dead_band)
        w = self.weights
        try:
            wa = [float(x) for x in w] if not isinstance(w, (str, bytes)) else None
        except (TypeError, ValueError):
            wa = None
        if (wa is None or len(wa) != 6 or any(isinstance(x, bool) for x in w)
                or not all(math.isfinite(x) and x > 0 for x in wa)):
            raise bad("weights", "must be 6 finite numbers > 0 ([X Y Z K M N])", w)
        object.__setattr__(self, "weights", tuple(wa))
        lam = self.regularisation
        if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not (math.isfinite(lam) and 0 < lam <= 1):
            raise bad("regularisation", "must be in (0, 1]", lam)
        object.__setattr__(self, "regularisation", float(lam))

    @classmethod
    def from_dict(cls, d) -> "ActuatorConfig":
        """From a mapping (an experiment's ``actuators``) or a kind name."""
        if isinstance(d, str):
            return cls(kind=d)
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ActuatorConfigError(f"actuators: must be a mapping or one of {', '.join(KINDS)}, got {d!r}")
        for k in d:
            if k not in cls.FIELDS:
                raise ActuatorConfigError(f"actuators.{k}: unknown field (allowed: {', '.join(cls.FIELDS)})")
        return cls(**d)

    def to_dict(self) -> dict:
        return {k: (list(getattr(self, k)) if k == "weights" else getattr(self, k)) for k in self.FIELDS}


@njit(refcounts=False)
def thrusters_command(A, B, wts, tau, lo, hi, db_fwd, db_rev, fcmd, state, b, tol, maxit):
    """Steps 1-2 (module docstring): allocation into ``fcmd``, then the dead band
    (db_fwd = db_rev = 0 for none). Returns the allocation's iteration count."""
    it = alloc_kernel(A, B, wts, tau, lo, hi, fcmd, state, b, tol, maxit)
    for j in range(fcmd.shape[0]):
        if -db_rev < fcmd[j] < db_fwd:
            fcmd[j] = 0.0
    return it


@njit(refcounts=False)
def forces_command(u, lo, hi, db_fwd, db_rev, fcmd, state):
    """Per-thruster force commands ``u`` (the allocation skipped) into ``fcmd``:
    clipped to [lo, hi] (max then min, as np.clip), then the dead band; ``state``
    says which are at a limit (-1 lower, 1 upper, 0 inside)."""
    for j in range(fcmd.shape[0]):
        v = u[j]
        v = v if v > lo[j] else lo[j]
        v = v if v < hi[j] else hi[j]
        if -db_rev < v < db_fwd:
            v = 0.0
        fcmd[j] = v
        state[j] = -1 if v <= lo[j] else (1 if v >= hi[j] else 0)


@njit(inline="always", refcounts=False)
def thrusters_advance(B, fcmd, f, decay, gain, lo, hi, fbar, tau):
    """Steps 3-5: f <- fcmd + (f - fcmd) decay (exact first order), fbar = the
    mean over the interval (fcmd + (f - fcmd) gain), both clipped; tau = B fbar."""
    n = f.shape[0]
    for j in range(n):
        d = f[j] - fcmd[j]
        fb = fcmd[j] + d * gain
        fe = fcmd[j] + d * decay
        fbar[j] = min(max(fb, lo[j]), hi[j])
        f[j] = min(max(fe, lo[j]), hi[j])
    for i in range(B.shape[0]):
        s = 0.0
        for j in range(n):
            s += B[i, j] * fbar[j]
        tau[i] = s


@njit(refcounts=False)
def thrusters_advance_steps(B, fcmd, f, decay, gain, lo, hi, n, taus, fbar, fmean):
    """``thrusters_advance`` n times (n intervals of one length): taus[k] = the
    wrench of interval k (n x 6), fmean = the mean force over all n (so
    B fmean = the mean of taus, to rounding); fbar = the last interval's."""
    m = f.shape[0]
    for j in range(m):
        fmean[j] = 0.0
    for k in range(n):
        thrusters_advance(B, fcmd, f, decay, gain, lo, hi, fbar, taus[k])
        for j in range(m):
            fmean[j] += fbar[j]
    for j in range(m):
        fmean[j] /= n


class Actuators:
    """The actuator model of one run (explicit state: the thrusters' forces).

    ``Actuators(vehicle, config)``; ``reset()`` at the start of a run;
    ``command(tau_cmd)`` when a new command is applied; ``advance(dt)`` ->
    (tau (6,), f (n,) or None) per integration interval; ``step(tau_cmd, dt)``
    = command + advance. The arrays returned are the object's own buffers,
    overwritten by the next call (copy to keep them)."""

    def __init__(self, vehicle, config: ActuatorConfig | None = None):
        self.config = config if config is not None else ActuatorConfig()
        self.kind = self.config.kind
        self.vehicle = vehicle
        self.tau_max = np.array(vehicle.tau_max, dtype=float)
        self._tau = np.zeros(6)
        self._tau_cmd = np.zeros(6)
        self._new = np.zeros(6)
        self._taus = None
        self.model = None
        self.names: tuple = ()
        self.n = 0
        if self.kind == "thrusters":
            c = self.config
            try:
                self.model = ThrusterModel(vehicle, voltage=c.voltage, weights=c.weights,
                                           regularisation=c.regularisation)
            except ValueError as exc:
                raise ActuatorConfigError(f"actuators.voltage: {exc}") from None
            m = self.model
            self.names, self.n = m.names, m.n
            al = m.allocator
            self._A, self._B, self._w = al.A, m.B, al.weights
            self._lo, self._hi = m.f_min, m.f_max
            self._tol, self._maxit = al.tol, al.maxit
            self._b = alloc_scratch(m.n)   # the allocation's scratch and its cache
            self._state = np.zeros(m.n, np.int64)
            self.db_fwd, self.db_rev = m.dead_band_forces() if c.dead_band else (0.0, 0.0)
            self.f_cmd = np.zeros(m.n)   # after allocation and dead band
            self.f = np.zeros(m.n)       # the thrusters' forces now (lag state)
            self.f_bar = np.zeros(m.n)   # mean over the last interval (what was integrated)
            self.f_mean = np.zeros(m.n)  # mean over the last advance_steps
            self._dt = None
            self._decay = self._gain = 0.0
            self.iterations = 0
        self.reset()

    def reset(self) -> None:
        """Zero command, forces at rest."""
        self._tau_cmd[:] = 0.0
        self._tau[:] = 0.0
        if self.model is not None:
            self.f_cmd[:] = 0.0
            self.f[:] = 0.0
            self.f_bar[:] = 0.0
            self.f_mean[:] = 0.0
            self._state[:] = 0

    @property
    def saturated(self) -> np.ndarray:
        """Per thruster: the last allocation put it at a limit (bool, n)."""
        if self.model is None:
            return np.zeros(0, dtype=bool)
        return self._state != 0

    def command(self, tau_cmd) -> None:
        """A new commanded body wrench [X Y Z K M N] (N, N m; body FRD). A
        non-finite one raises ValueError and the previous command stays."""
        t = self._new
        try:
            t[:] = tau_cmd
        except (TypeError, ValueError):
            raise ValueError(f"tau_cmd: must be 6 numbers, got {tau_cmd!r}") from None
        if not (math.isfinite(t[0]) and math.isfinite(t[1]) and math.isfinite(t[2])
                and math.isfinite(t[3]) and math.isfinite(t[4]) and math.isfinite(t[5])):
            # refused: the previous command stays in force
            raise ValueError(f"tau_cmd: every entry must be finite, got {tau_cmd!r}")
        self._tau_cmd[:] = t
        t = self._tau_cmd
        if self.model is not None:
            self.iterations = thrusters_command(self._A, self._B, self._w, t, self._lo, self._hi,
                                                self.db_fwd, self.db_rev, self.f_cmd,
                                                self._state, self._b, self._tol, self._maxit)

    def command_forces(self, f_cmd) -> None:
        """Per-thruster force commands (N, in the order of ``names``), as a driver
        that takes thruster commands gets them (rov_control's allocator_node):
        the allocation is skipped; the dead band, the lag and the limits apply
        as to an allocated command. Kind 'thrusters' only; a non-finite or
        mis-sized command raises ValueError and the previous one stays."""
        if self.model is None:
            raise ValueError("per-thruster commands need actuators.kind thrusters")
        f = np.asarray(f_cmd, dtype=float).reshape(-1)
        if f.shape != (self.n,) or not np.all(np.isfinite(f)):
            raise ValueError(f"thruster forces: must be {self.n} finite numbers, got {f_cmd!r}")
        forces_command(f, self._lo, self._hi, self.db_fwd, self.db_rev, self.f_cmd, self._state)
        self._tau_cmd[:] = self._B @ self.f_cmd

    def advance(self, dt: float):
        """The realised wrench over the next ``dt`` s and the thrusters' mean
        forces (None unless kind is thrusters)."""
        if self.kind == "ideal":
            self._tau[:] = self._tau_cmd
            return self._tau, None
        if self.kind == "box":
            clip_box(self._tau_cmd, self.tau_max, self._tau)
            return self._tau, None
        self._set_dt(dt)
        thrusters_advance(self._B, self.f_cmd, self.f, self._decay, self._gain, self._lo,
                          self._hi, self.f_bar, self._tau)
        return self._tau, self.f_bar

    def _set_dt(self, dt):
        if dt != self._dt:
            if not (dt > 0 and math.isfinite(dt)):
                raise ValueError(f"dt: must be a finite number of seconds > 0, got {dt!r}")
            T = self.config.time_constant
            if T > 0:
                self._decay = math.exp(-dt / T)
                self._gain = -math.expm1(-dt / T) * T / dt
            else:
                self._decay = self._gain = 0.0
            self._dt = dt

    def advance_steps(self, dt: float, n: int):
        """``advance(dt)`` n times in one compiled call, for a core that
        integrates a control period as n RK4 steps: (taus (n, 6), the wrench of
        each step; f_mean (n_thrusters,), the mean force over the n steps, or
        None). B f_mean is the period's mean wrench (what to record)."""
        n = int(n)
        if n < 1:
            raise ValueError(f"n: must be >= 1 steps, got {n}")
        if self._taus is None or self._taus.shape[0] != n:
            self._taus = np.empty((n, 6))
        if self.kind != "thrusters":
            tau, _ = self.advance(dt)
            self._taus[:] = tau
            return self._taus, None
        self._set_dt(dt)
        thrusters_advance_steps(self._B, self.f_cmd, self.f, self._decay, self._gain, self._lo,
                                self._hi, n, self._taus, self.f_bar, self.f_mean)
        return self._taus, self.f_mean

    def step(self, tau_cmd, dt: float):
        """``command(tau_cmd)`` then ``advance(dt)``."""
        self.command(tau_cmd)
        return self.advance(dt)


def warm_up(vehicle=None) -> float:
    """Compile (or load from numba's cache) every kernel of the thruster model:
    one command, one advance, one advance_steps. For rov_bringup.step.loop.warm_up
    (scripts/env.sh) so the first run does not pay it. -> seconds taken."""
    import time

    from rov_description import load_vehicle

    t0 = time.perf_counter()
    a = Actuators(vehicle if vehicle is not None else load_vehicle(),
                  ActuatorConfig(kind="thrusters"))
    a.command(np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]))
    a.advance(0.001)
    a.advance_steps(0.001, 2)
    return time.perf_counter() - t0
