"""Odometry sensor model: its own rate, latency, seeded noise and bias.

``OdometrySensor(config, plant_dt)``; ``reset(seed, t0_ns=0)``; then once per
plant step ``sample(t_ns, x)`` with the true state x = [p_n(3), q(4), nu(6)]
at plant time t_ns. It returns None, or ``(stamp_ns, x_measured)``: the
measurement that becomes available at t_ns, stamped with the time it was
taken (t_ns - latency).

* Rate: a measurement is taken at t0 + offset + k * period, period = 1 / rate_hz,
  which must be a whole number of plant steps (and whole ns); otherwise the
  constructor refuses with an error naming ``sensing.rate_hz`` and the nearest
  rates that fit (no silent rounding: 30 Hz on a 1 ms plant would alternate
  33 and 34 ms). Measured at t_k, available at t_k + latency.
* Timing (``timing``): where the sampling instants sit against the control
  instants t0 + m * period (the controller steps at the odometry's rate):
    grid     offset 0: sampled at the control instants. A latency that is not a
             whole number of periods is then rounded up at the step: the newest
             sample at t_m was taken at the last instant <= t_m - latency
             (10 Hz, 150 ms: a 200 ms old sample).
    arrival  offset = (-latency) mod period: each sample arrives at a control
             instant, so the controller that steps on it uses it latency old,
             as the controller node does on a vehicle, where it steps on each
             odometry message (10 Hz, 150 ms: sampled at 0.05 + 0.1 k s, used
             150 ms old). With a latency of whole periods both are the same.
* Latency: a delay line of measurements, ``latency`` s, a whole number of plant
  steps (else refused likewise); 0 = available in the same call. ``sample``
  returns the newest measurement available at or before t_ns not yet returned
  (older ones still queued are dropped, counted in ``dropped``), so calling it
  only at control instants still works with timing 'grid' ('arrival' samples
  between the control instants: it needs every plant step, as the simulator
  core calls it); called at every plant step, each measurement comes out
  exactly at t_k + latency.
* Noise (numpy Generator PCG64, seeded in ``reset``; 12 standard normals per
  measurement, drawn in the order position, attitude, linear velocity,
  angular velocity: bit-reproducible for a seed):
    p_m  = p + b_p + s_p n_p                          (NED, m)
    q_m  = q (x) exp(b_a + s_a n_a)                   (small rotation, body axes x y z, rad)
    nu_m = nu + [b_v + s_v n_v ; b_w + s_w n_w]       (body FRD, m/s, rad/s)
  b: the optional constant biases, s: the standard deviations (per axis).

Default figures (``SensingConfig()``: a BlueROV2 Heavy with ArduSub's EKF
through MAVROS; the sources are the project's reference notes on the
BlueROV2 Heavy, which docs/sim.md repeats):
  rate 50 Hz, latency 20 ms   odometry "typically at tens of Hz" with "a latency of tens
                              of milliseconds end to end" (the issue's realistic case)
  position x, y: 0.1 m        acoustic (USBL-type) positioning: "decimetre-level noise"
  position z: 0.002 m         pressure sensor, Blue Robotics Bar30 "resolves millimetres"
  roll, pitch: 0.0087 rad     IMU attitude "good and fast": 0.5 deg is an assumption
  yaw: 0.0175 rad             1 deg (assumption: heading from a magnetometer is worse)
  u, v, w: 0.01 m/s           DVL A50 +-0.1 cm/s long-term accuracy; 10x that assumed for
                              the short-term noise of a 50 Hz stream from a 4-15 Hz DVL
  p, q, r: 0.005 rad/s        gyro at 100 Hz and more (assumption, no figure cited)
  biases 0.
Not modelled: the slow update and drift of dead-reckoned horizontal position
(the noise is white), outliers, dropped samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rov_description.kernels import njit, quat_norm2
from rov_description.stamps import sample_age

#: the BlueROV2 defaults (module docstring)
DEFAULT_RATE_HZ = 50.0
DEFAULT_LATENCY = 0.02
DEFAULT_POSITION_STD = (0.1, 0.1, 0.002)
DEFAULT_ATTITUDE_STD = (math.radians(0.5), math.radians(0.5), math.radians(1.0))
DEFAULT_LINEAR_VELOCITY_STD = (0.01, 0.01, 0.01)
DEFAULT_ANGULAR_VELOCITY_STD = (0.005, 0.005, 0.005)
_ZERO3 = (0.0, 0.0, 0.0)


class SensingConfigError(ValueError):
    """A bad sensing setting; the message names the field and the rule."""


def _triple(field, v, nonneg):
    try:
        a = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        a = None
    if a is None or len(a) != 3 or any(isinstance(x, bool) for x in v) or not all(map(math.isfinite, a)):
        raise SensingConfigError(f"sensing.{field}: must be 3 finite numbers, got {v!r}")
    if nonneg and any(x < 0 for x in a):
        raise SensingConfigError(f"sensing.{field}: every entry must be >= 0 (a standard deviation), got {v!r}")
    return a


@dataclass(frozen=True)
class SensingConfig:
    """rate_hz (Hz, (0, 1000]; 10-100 for a real odometry stream), latency
    (s, [0, 1]), *_std (standard deviations >= 0, 3 per quantity), *_bias
    (constant offsets, 3 per quantity). Units and frames: module docstring."""
    rate_hz: float = DEFAULT_RATE_HZ
    latency: float = DEFAULT_LATENCY
    position_std: tuple = DEFAULT_POSITION_STD
    attitude_std: tuple = DEFAULT_ATTITUDE_STD
    linear_velocity_std: tuple = DEFAULT_LINEAR_VELOCITY_STD
    angular_velocity_std: tuple = DEFAULT_ANGULAR_VELOCITY_STD
    position_bias: tuple = _ZERO3
    attitude_bias: tuple = _ZERO3
    linear_velocity_bias: tuple = _ZERO3
    angular_velocity_bias: tuple = _ZERO3
    timing: str = "grid"

    FIELDS = ("rate_hz", "latency", "position_std", "attitude_std", "linear_velocity_std",
              "angular_velocity_std", "position_bias", "attitude_bias", "linear_velocity_bias",
              "angular_velocity_bias", "timing")
    #: where the sampling instants sit against the control instants (module docstring)
    TIMINGS = ("grid", "arrival")

    def __post_init__(self):
        r = self.rate_hz
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and 0 < r <= 1000):
            raise SensingConfigError(f"sensing.rate_hz: must be in (0, 1000] Hz, got {r!r}")
        object.__setattr__(self, "rate_hz", float(r))
        L = self.latency
        if isinstance(L, bool) or not isinstance(L, (int, float)) or not (math.isfinite(L) and 0 <= L <= 1):
            raise SensingConfigError(f"sensing.latency: must be in [0, 1] s, got {L!r}")
        object.__setattr__(self, "latency", float(L))
        for f in self.FIELDS:
            if f.endswith(("_std", "_bias")):
                object.__setattr__(self, f, _triple(f, getattr(self, f), f.endswith("_std")))
        if self.timing not in self.TIMINGS:
            raise SensingConfigError(f"sensing.timing: must be one of {', '.join(self.TIMINGS)}, "
                                     f"got {self.timing!r}")

    def sample_age(self, period: float) -> float:
        """The age (s) of the newest sample at a control instant of a loop of this
        period (the odometry's: the controller steps at its rate): the latency
        with ``timing`` 'arrival' (or of whole periods), else rounded up to whole
        periods (module docstring)."""
        return sample_age(self.latency, float(period), self.timing)

    @classmethod
    def perfect(cls, rate_hz=DEFAULT_RATE_HZ, latency=0.0) -> "SensingConfig":
        """No noise, no bias: only rate and latency."""
        return cls(rate_hz=rate_hz, latency=latency, position_std=_ZERO3, attitude_std=_ZERO3,
                   linear_velocity_std=_ZERO3, angular_velocity_std=_ZERO3)

    @classmethod
    def from_dict(cls, d) -> "SensingConfig":
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise SensingConfigError(f"sensing: must be a mapping, got {d!r}")
        for k in d:
            if k not in cls.FIELDS:
                raise SensingConfigError(f"sensing.{k}: unknown field (allowed: {', '.join(cls.FIELDS)})")
        return cls(**d)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in ((f, getattr(self, f)) for f in self.FIELDS)}


# ---- slots of OdometrySensor.ss (int64) --------------------------------------------
(S_NEXT, S_PERIOD, S_LAT, S_HEAD, S_COUNT, S_ZI, S_NOISY, S_OVER, S_TAKEN, S_DELIVERED,
 S_DROPPED, S_STAMP, S_SIZE) = range(13)
_NO_NORMALS = np.zeros((0, 12))
_NO_STATE = np.zeros(13)


def _whole_steps(field, seconds, step_ns, what):
    """seconds as a whole number of plant steps (int), else SensingConfigError."""
    ns = seconds * 1e9
    k = round(ns / step_ns)
    if abs(k * step_ns - ns) > 1e-6 * max(ns, 1.0) + 1e-3:
        raise SensingConfigError(
            f"sensing.{field}: {what} = {seconds * 1e3:.6g} ms is not a whole number of plant "
            f"steps ({step_ns * 1e-6:.6g} ms): {ns / step_ns:.4g} steps")
    return int(k)


class OdometrySensor:
    """The odometry stream of one run (module docstring). Explicit state: the
    random generator, the delay line, the next sampling instant."""

    def __init__(self, config: SensingConfig | None = None, plant_dt: float = 0.001):
        self.config = c = config if config is not None else SensingConfig()
        if not (isinstance(plant_dt, (int, float)) and math.isfinite(plant_dt) and plant_dt > 0):
            raise SensingConfigError(f"plant_dt: must be a finite number of seconds > 0, got {plant_dt!r}")
        step_ns = round(plant_dt * 1e9)
        if step_ns < 1 or abs(step_ns - plant_dt * 1e9) > 1e-3:
            raise SensingConfigError(f"plant_dt: must be whole nanoseconds, got {plant_dt!r}")
        self.step_ns = int(step_ns)
        if 1e9 / c.rate_hz < self.step_ns * (1 - 1e-9):
            raise SensingConfigError(f"sensing.rate_hz: {c.rate_hz:g} Hz is faster than the plant "
                                     f"({1e9 / self.step_ns:g} Hz)")
        try:
            k = _whole_steps("rate_hz", 1.0 / c.rate_hz, self.step_ns, "the period 1/rate")
        except SensingConfigError as exc:
            fits = [1e9 / (self.step_ns * m) for m in range(1, 100000)
                    if 10 <= 1e9 / (self.step_ns * m) <= 100 and (1e9 / (self.step_ns * m)).is_integer()]
            raise SensingConfigError(f"{exc}; rates that fit: {', '.join(f'{f:g}' for f in fits[-8:])} Hz"
                                     if fits else str(exc)) from None
        self.period_steps = k
        self.period_ns = k * self.step_ns
        self.latency_steps = _whole_steps("latency", c.latency, self.step_ns, "the latency")
        self.latency_ns = self.latency_steps * self.step_ns
        #: the first sampling instant after t0 (ns; ``timing``, module docstring)
        self.offset_ns = (-self.latency_ns) % self.period_ns if c.timing == "arrival" else 0
        #: the standard deviations (row 0) and biases (row 1) of the 12 error terms
        self._sb = np.array([c.position_std + c.attitude_std + c.linear_velocity_std
                             + c.angular_velocity_std,
                             c.position_bias + c.attitude_bias + c.linear_velocity_bias
                             + c.angular_velocity_bias], dtype=float)
        self._std, self._bias = self._sb[0], self._sb[1]
        self._noisy = bool(np.any(self._std)) or bool(np.any(self._bias))
        self.reset(0)

    def reset(self, seed: int, t0_ns: int = 0) -> None:
        """Start a run: generator seeded with ``seed`` (int >= 0), the first
        measurement at t0_ns + the timing's offset, empty delay line."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise SensingConfigError(f"seed: must be an integer >= 0, got {seed!r}")
        self.rng = np.random.Generator(np.random.PCG64(int(seed)))
        self.t0_ns = int(t0_ns)
        #: the sensor's state (the S_* slots), the delay line as a ring (the time each
        #: measurement becomes available, its stamp, the measurement): what
        #: ``sense`` steps, here and in the batch engine's compiled loop
        self.ss = np.zeros(S_SIZE, np.int64)
        self.ss[S_NEXT], self.ss[S_PERIOD] = self.t0_ns + self.offset_ns, self.period_ns
        self.ss[S_LAT] = self.latency_ns
        self.ss[S_NOISY] = self._noisy
        cap = self.latency_ns // self.period_ns + 4
        self.qavail, self.qstamp = np.zeros(cap, np.int64), np.zeros(cap, np.int64)
        self.qmeas = np.zeros((cap, 13))
        self._out = np.empty(13)

    @property
    def next_ns(self) -> int:
        """The next sampling instant (ns)."""
        return int(self.ss[S_NEXT])

    @property
    def taken(self) -> int:
        return int(self.ss[S_TAKEN])

    @property
    def delivered(self) -> int:
        return int(self.ss[S_DELIVERED])

    @property
    def dropped(self) -> int:
        """Measurements superseded in the delay line before they were published."""
        return int(self.ss[S_DROPPED])

    def measure(self, x) -> np.ndarray:
        """One noisy measurement of state x (draws 12 normals when noisy):
        ``measure_into``, the one form the batch engine's compiled loop calls too."""
        x = np.asarray(x, dtype=float)
        if x.shape != (13,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x: must be 13 finite numbers [p(3) q(4) nu(6)], got shape {x.shape}")
        m = x.copy()
        if not self._noisy:
            return m
        measure_into(x, self.rng.standard_normal(12), self._std, self._bias, m)
        return m

    def sample(self, t_ns: int, x):
        """Call at each plant step with the true state at t_ns: takes a
        measurement when t_ns is a sampling instant, and returns the newest one
        that is available now, (stamp_ns, x_measured), or None (``sense``)."""
        t_ns = int(t_ns)
        ss = self.ss
        if not _due(t_ns, ss, self.qavail):
            return None   # no sampling instant, nothing due: what sense would answer
        z = _NO_NORMALS
        if t_ns == ss[S_NEXT]:
            x = np.asarray(x, dtype=float)
            if x.shape != (13,) or not np.all(np.isfinite(x)):
                raise ValueError(f"x: must be 13 finite numbers [p(3) q(4) nu(6)], "
                                 f"got shape {x.shape}")
            if ss[S_COUNT] >= self.qavail.shape[0]:
                self._grow()
            if self._noisy:
                z = self.rng.standard_normal((1, 12))
        else:
            x = _NO_STATE
        ss[S_ZI] = 0
        if not sense(t_ns, x, ss, z, self._std, self._bias, self.qavail, self.qstamp,
                     self.qmeas, self._out):
            return None
        return int(ss[S_STAMP]), self._out.copy()

    def _grow(self) -> None:
        """Twice the room in the delay line (calls that skip no sampling instant but
        deliver late never need it; a caller with gaps may)."""
        n, h, c = self.qavail.shape[0], int(self.ss[S_HEAD]), int(self.ss[S_COUNT])
        order = [(h + i) % n for i in range(c)]
        for name in ("qavail", "qstamp", "qmeas"):
            a = getattr(self, name)
            b = np.zeros((2 * n,) + a.shape[1:], a.dtype)
            b[:c] = a[order]
            setattr(self, name, b)
        self.ss[S_HEAD] = 0


@njit(refcounts=False)
def measure_into(x, z, std, bias, m):
    """A noisy measurement of state x (13: p, q [w x y z], nu) with the 12 standard
    normals z into m: e = bias + std z; position and twist + e, the attitude
    q (x) exp(delta) with delta = e[3:6] a rotation vector in body axes,
    renormalised (|q|^2 by ``kernels.quat_norm2``). Allocates nothing (the
    product is formed in m[3:7]), so it runs without reference counting."""
    for j in range(13):
        m[j] = x[j]
    for j in range(3):
        m[j] += bias[j] + std[j] * z[j]
    for j in range(6):
        m[7 + j] += bias[6 + j] + std[6 + j] * z[6 + j]
    dx = bias[3] + std[3] * z[3]
    dy = bias[4] + std[4] * z[4]
    dz = bias[5] + std[5] * z[5]
    ang = math.sqrt(dx * dx + dy * dy + dz * dz)
    if ang > 0.0:
        s = math.sin(0.5 * ang) / ang
        bw, bx, by, bz = math.cos(0.5 * ang), s * dx, s * dy, s * dz
        aw, ax, ay, az = x[3], x[4], x[5], x[6]
        m[3] = aw * bw - ax * bx - ay * by - az * bz
        m[4] = aw * bx + ax * bw + ay * bz - az * by
        m[5] = aw * by - ax * bz + ay * bw + az * bx
        m[6] = aw * bz + ax * by - ay * bx + az * bw
        n = math.sqrt(quat_norm2(m, 3))
        for j in range(4):
            m[3 + j] = m[3 + j] / n


@njit(inline="always")
def due(t, ss, qavail):
    """Whether ``sense`` at t (ns) has anything to do: a sampling instant reached, or a
    measurement in the delay line available by t. Otherwise it changes nothing and
    delivers nothing, so its callers skip it (rov_sim.step.sim_step, compiled;
    OdometrySensor.sample, through ``_due``, the same definition in Python)."""
    return t >= ss[S_NEXT] or (ss[S_COUNT] > 0 and qavail[ss[S_HEAD]] <= t)


#: ``due`` as plain Python for OdometrySensor.sample (a dispatcher call would cost more
#: than the test; with NUMBA_DISABLE_JIT ``due`` is the function itself)
_due = getattr(due, "py_func", due)


@njit(refcounts=False)
def sense(t, x, ss, Z, std, bias, qavail, qstamp, qmeas, meas):
    """The sensor at a plant step with the true state x at t (ns): at a sampling
    instant a measurement (``measure_into`` with the normals Z[ss[S_ZI]] when
    noisy) goes into the delay line, available latency later; the newest one
    available by t goes into ``meas`` (its stamp in ss[S_STAMP]). -> whether one
    was delivered. ss[S_OVER] is set (and nothing taken) if the ring is full or
    the normals ran out: the caller makes room for both beforehand."""
    period = ss[S_PERIOD]
    cap = qavail.shape[0]
    if t >= ss[S_NEXT]:
        if t == ss[S_NEXT]:
            if ss[S_COUNT] >= cap:
                ss[S_OVER] = 1
                return False
            slot = (ss[S_HEAD] + ss[S_COUNT]) % cap
            if ss[S_NOISY] != 0:
                if ss[S_ZI] >= Z.shape[0]:
                    ss[S_OVER] = 2
                    return False
                measure_into(x, Z[ss[S_ZI]], std, bias, qmeas[slot])
                ss[S_ZI] += 1
            else:
                for j in range(13):
                    qmeas[slot, j] = x[j]
            qavail[slot] = t + ss[S_LAT]
            qstamp[slot] = t
            ss[S_COUNT] += 1
            ss[S_TAKEN] += 1
        # a call that skipped sampling instants takes none for them
        ss[S_NEXT] += ((t - ss[S_NEXT]) // period + 1) * period
    got = False
    while ss[S_COUNT] > 0 and qavail[ss[S_HEAD]] <= t:
        if got:
            ss[S_DROPPED] += 1
        h = ss[S_HEAD]
        for j in range(13):
            meas[j] = qmeas[h, j]
        ss[S_STAMP] = qstamp[h]
        ss[S_HEAD] = (h + 1) % cap
        ss[S_COUNT] -= 1
        got = True
    if got:
        ss[S_DELIVERED] += 1
    return got
