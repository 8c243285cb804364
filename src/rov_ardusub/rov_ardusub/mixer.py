"""ArduSub's vectored-6DOF mixer, its inverse, and the RC channels of both ways
of driving a BlueROV2 Heavy (ROS-free; numpy and rov_description only).

**The mixer** (libraries/AP_Motors/AP_Motors6DOF.cpp, ``setup_motors`` for
SUB_FRAME_VECTORED_6DOF and ``output_armed_stabilizing_vectored_6dof``; read
for its facts, not copied). Each of the eight motors has six factors
(roll, pitch, yaw, throttle, forward, lateral), ``VECTORED_6DOF_FACTORS``. With
the normalised pilot inputs p (each in [-1, 1]):

    rpt_i = roll R_i + pitch P_i + throttle T_i          (the vertical thrusters)
    yfl_i = yaw Y_i + forward F_i + lateral L_i          (the horizontal ones)
    u_i   = clip(MOT_i_DIRECTION (rpt_i / max(1, max_k |rpt_k|)
                                  + yfl_i / max(1, max_k |yfl_k|)), -1, 1)
    pwm_i = clip(1500 + 400 u_i, 1100, 1900)             (calc_thrust_to_pwm)

In MANUAL (ArduSub/mode_manual.cpp) the pilot inputs are the RC channels'
``norm_input()`` (channel - trim) / 400 with the defaults 1100 / 1500 / 1900,
straight into the mixer, no stabilisation; disarmed, every motor is 1500.
Channel map (ArduSub/radio.cpp defaults): 1 pitch, 2 roll, 3 throttle, 4 yaw,
5 forward, 6 lateral (``CHANNEL_AXIS``).

**Motors and the project's thrusters.** ArduSub numbers the Heavy's motors
its own way; the vehicle file numbers them after von Benzon et al. ``motor_map``
pairs each ArduSub motor with the project thruster whose column of B (scaled
by +-1) has the signs its factors say (roll -> K, pitch -> M, yaw -> N,
throttle -> -Z (up), forward -> X, lateral -> Y), and checks the pairing is
one to one. A positive u_i pushes along that signed column ("the factor
direction"), on a vehicle whose MOT_n_DIRECTION are set so that the pilot's
forward moves it forward; the ESC's forward (the T200's stronger side) is then
MOT_n_DIRECTION times the factor direction: that is why the direction of each
motor is a parameter here (``directions``) and must match the vehicle's.

**The inverse** (``PilotInverse.solve``): the pilot inputs whose realised
wrench (mixer, pulse truncation, T200 curve, B) is the commanded one. A start
from the project's allocation (rov_description.thrusters) mapped to thrust
commands and projected on the mixer's 6-D range, then damped Gauss-Newton on
the realised wrench with the mixer as ArduSub runs it, then rounding to whole
microseconds. Inside the part of the envelope the mixer reaches the residual is
the channel quantisation (1 us in 400); outside it, the weighted least-squares
answer of the allocation policy's weights. tests/test_ardusub_mixer.py holds
the mixer against the double's own reading of AP_Motors6DOF.cpp and measures
the residual; benchmarks/bench_ardusub.py measures it along a flight.

**Pass-through** (``passthrough_pwm``): each thruster's ESC pulse straight from
the allocated force, for a vehicle whose SERVOn_FUNCTION are RCIN(8+n): motor n
follows RC channel 8 + n, armed or not (libraries/SRV_Channel/SRV_Channel_aux.cpp).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import os

import numpy as np

from .mixer_kernels import (PWM_MAX, PWM_MIN, PWM_TRIM, _feasible, _lm, _realised_kernel,
                            _solve_kernel)

#: the pilot axes, in ArduSub's factor order (AP_Motors6DOF.cpp ``add_motor_raw_6dof``)
PILOT_AXES = ("roll", "pitch", "yaw", "throttle", "forward", "lateral")

#: SUB_FRAME_VECTORED_6DOF (the BlueROV2 Heavy), AP_Motors6DOF.cpp ``setup_motors``:
#: one row per ArduSub motor 1..8, columns PILOT_AXES
VECTORED_6DOF_FACTORS = np.array([
    [0.0, 0.0, 1.0, 0.0, -1.0, 1.0],
    [0.0, 0.0, -1.0, 0.0, -1.0, -1.0],
    [0.0, 0.0, -1.0, 0.0, 1.0, 1.0],
    [0.0, 0.0, 1.0, 0.0, 1.0, -1.0],
    [1.0, -1.0, 0.0, -1.0, 0.0, 0.0],
    [-1.0, -1.0, 0.0, -1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0, -1.0, 0.0, 0.0],
    [-1.0, 1.0, 0.0, -1.0, 0.0, 0.0],
])
VECTORED_6DOF_FACTORS.setflags(write=False)
#: the factors of the roll/pitch/throttle group and of the yaw/forward/lateral group
RPT = (0, 1, 3)
YFL = (2, 4, 5)

#: the body wrench component (index into [X Y Z K M N], FRD) and sign of each pilot axis
AXIS_WRENCH = {"roll": (3, 1.0), "pitch": (4, 1.0), "yaw": (5, 1.0),
               "throttle": (2, -1.0), "forward": (0, 1.0), "lateral": (1, 1.0)}

#: RC channel -> pilot axis (ArduSub/radio.cpp defaults: RCMAP_*)
CHANNEL_AXIS = {1: "pitch", 2: "roll", 3: "throttle", 4: "yaw", 5: "forward", 6: "lateral"}
#: RC_CHANNELS_OVERRIDE: channels 1-8, 65535 = leave unchanged, 0 = release; channels
#: 9-18, 0 or 65535 = leave, 65534 = release (libraries/GCS_MAVLink/GCS_Common.cpp)
LEAVE = 65535
RELEASE_LOW = 0
RELEASE_HIGH = 65534
#: pass-through: ArduSub motor n (1..8) follows RC channel PASSTHROUGH_FIRST + n - 1
PASSTHROUGH_FIRST = 9
#: ``PilotInverse.reachable_box``: the realised-vs-commanded error (share of each
#: axis' reach) every checked point of the box must keep, and the scale kept free
#: below the largest box that does (the channel quantisation alone is 0.1-0.4 %)
#: a command beyond this many times an axis' reach (``PilotInverse.axis_reach``) is
#: scaled down to it, its direction kept, before the inverse (``PilotInverse.within_reach``)
REACH_SCALE = 3.0
BOX_TOL = 0.01
BOX_MARGIN = 0.02
#: the supply voltage both drivers model the T200s at by default (their ``voltage``
#: parameter): a 4S battery's nominal 14.8-16.8 V
DRIVER_VOLTAGE = 16.0


def mix(pilot, directions=None) -> np.ndarray:
    """ArduSub's thrust command u (8,) in [-1, 1] for the pilot inputs (6,
    PILOT_AXES order, each clipped to [-1, 1]), as
    ``output_armed_stabilizing_vectored_6dof`` computes it."""
    p = np.clip(np.asarray(pilot, dtype=float), -1.0, 1.0)
    d = np.ones(8) if directions is None else np.asarray(directions, dtype=float)
    A = VECTORED_6DOF_FACTORS
    rpt = A[:, RPT] @ p[list(RPT)]
    yfl = A[:, YFL] @ p[list(YFL)]
    rpt_max = max(1.0, float(np.max(np.abs(rpt))))
    yfl_max = max(1.0, float(np.max(np.abs(yfl))))
    return np.clip(d * (rpt / rpt_max + yfl / yfl_max), -1.0, 1.0)


def motor_pwm(u) -> np.ndarray:
    """calc_thrust_to_pwm: 1500 + 400 u, to whole microseconds (int16 truncation),
    clipped to 1100..1900."""
    # (1e-6 us: a u that is k / 400 to rounding gives k, not k - 1)
    raw = np.floor(PWM_TRIM + 400.0 * np.asarray(u, dtype=float) + 1e-6)
    return np.clip(raw, PWM_MIN, PWM_MAX).astype(int)


#: the pilot axis index (PILOT_AXES) of RC channels 1..6
_CHANNEL_INDEX = tuple(PILOT_AXES.index(CHANNEL_AXIS[ch]) for ch in range(1, 7))
_CH_INDEX = np.array(_CHANNEL_INDEX)      # the same, for the compiled kernels
_FACTORS = np.ascontiguousarray(VECTORED_6DOF_FACTORS)


def pilot_to_channels(pilot) -> list[int]:
    """RC channels 1..6 (us) for pilot inputs (PILOT_AXES order): trim + 400 p,
    rounded, clipped to 1100..1900."""
    p = np.asarray(pilot, dtype=float)
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise ValueError(f"pilot: must be 6 finite numbers, got {pilot!r}")
    # plain floats: this runs once per override (np.clip on a scalar costs ~10 us)
    v = p.tolist()
    return [min(PWM_MAX, max(PWM_MIN, int(round(PWM_TRIM + 400.0 * v[k]))))
            for k in _CHANNEL_INDEX]


def channels_to_pilot(channels) -> np.ndarray:
    """The normalised pilot inputs (PILOT_AXES order) of RC channels 1..6
    (RC_Channel::norm_input with min 1100, trim 1500, max 1900)."""
    p = np.zeros(6)
    for ch, k in enumerate(_CHANNEL_INDEX):
        p[k] = min(1.0, max(-1.0, (float(channels[ch]) - PWM_TRIM) / 400.0))
    return p


def neutral_override(passthrough: bool = False) -> list[int]:
    """The 18 values of a neutral RC_CHANNELS_OVERRIDE: channels 1-6 at 1500, 7-8
    (camera) left alone; with pass-through channels 9-16 at 1500 too (an
    explicit stop: a released channel keeps its last value on a sub without an
    RC receiver, libraries/RC_Channel/RC_Channel.cpp), 17-18 left."""
    out = [PWM_TRIM] * 6 + [LEAVE, LEAVE] + [RELEASE_LOW] * 10
    if passthrough:
        out[8:16] = [PWM_TRIM] * 8
    return out


def motor_map(B) -> list[tuple[int, float]]:
    """For each ArduSub motor (0..7): (project thruster index, sign) with
    sign * B[:, j] pushing the way the motor's factors say. ValueError when the
    vehicle's thrusters do not pair one to one with the frame's motors."""
    B = np.asarray(B, dtype=float)
    if B.shape != (6, 8):
        raise ValueError(f"the vectored-6DOF frame has 8 thrusters; B is {B.shape}")
    pairs = []
    for i, row in enumerate(VECTORED_6DOF_FACTORS):
        want = np.zeros(6)
        for k, ax in enumerate(PILOT_AXES):
            comp, sgn = AXIS_WRENCH[ax]
            want[comp] = sgn * row[k]
        best, best_score = None, 0.0
        for j in range(8):
            for s in (1.0, -1.0):
                col = s * B[:, j]
                nz = want != 0
                if np.all(np.sign(col[nz]) == np.sign(want[nz])):
                    score = float(want[nz] @ col[nz])
                    if score > best_score:
                        best, best_score = (j, s), score
        if best is None:
            raise ValueError(f"ArduSub motor {i + 1}: no thruster of the vehicle pushes the way "
                             f"its factors {row.tolist()} say")
        pairs.append(best)
    if len({j for j, _ in pairs}) != 8:
        raise ValueError(f"the vehicle's thrusters do not pair one to one with ArduSub's "
                         f"motors: {pairs}")
    return pairs


def _curve_constants(curve, V) -> np.ndarray:
    s = curve.spec
    return np.array([curve.max_forward(V), curve.max_reverse(V), s.exponent, s.pwm_stop,
                     curve.span_fwd, curve.span_rev, s.pwm_min, s.pwm_max, s.dead_band])


class PilotInverse:
    """The inverse of the mixer for one vehicle (``rov_description`` ThrusterModel
    with a thrust curve) and one set of MOT_n_DIRECTION.

    ``solve(tau)`` -> (channels 1..6, pilot inputs, realised wrench). Invariant
    (tests/test_ardusub_mixer.py): ``realised(channels)`` is the wrench the
    double's mixer and curve give for those channels, and inside the reachable
    set it is within the channel quantisation of ``tau``.

    The iterations keep each group's mix inside [-1, 1] (a step that leaves it is
    scaled back, which is what ArduSub's normalisation does to it), so the model
    they use is the mixer without its normalisation: u = A p, linear, and the
    Jacobian of the realised wrench is analytic, B_m diag(d T'(u)) A. Past the
    allocation, ``solve`` is one compiled call (``_solve_kernel``,
    rov_description.jit) and so is ``realised``: 0.27 ms a command at a load of
    8, against 0.9-1.7 ms with the numpy steps (``solve_reference``, which
    tests/test_ardusub_mixer.py holds it equal to; benchmarks/bench_ardusub.py
    prints the time). The driver pays it once per command."""

    def __init__(self, thrusters, directions=None, iterations: int = 10):
        from rov_description.thrusters import DEFAULT_WEIGHTS

        if thrusters.curve is None:
            raise ValueError("thrusters.curve: the pilot-axes inverse needs the T200 curve")
        self.tm = thrusters
        self.directions = np.ones(8) if directions is None else np.asarray(directions, float)
        if self.directions.shape != (8,) or not np.all(np.isin(self.directions, (-1.0, 1.0))):
            raise ValueError(f"directions (MOT_n_DIRECTION): 8 values of 1 or -1, got "
                             f"{directions!r}")
        self.pairs = motor_map(thrusters.B)
        self.idx = np.array([j for j, _ in self.pairs])
        self.sign = np.array([s for _, s in self.pairs])
        self.Bm = thrusters.B[:, self.idx] * self.sign   # wrench per N along the factor directions
        #: the residual's weights [X Y Z K M N]: the allocation policy's
        #: (rov_description.thrusters.DEFAULT_WEIGHTS): level and depth first
        self.W = np.array(DEFAULT_WEIGHTS)
        self.iterations = int(iterations)
        self.A = VECTORED_6DOF_FACTORS * self.directions[:, None]   # u = A p (unnormalised)
        self.A_pinv = np.linalg.pinv(self.A)
        c, V = thrusters.curve, thrusters.voltage
        self.F, self.R = c.max_forward(V), c.max_reverse(V)
        self.e = float(c.spec.exponent)
        self.db = c.spec.dead_band / 400.0
        self.WBm = self.W[:, None] * self.Bm
        self._cv = _curve_constants(c, V)
        self._lm = np.array([self.F, self.R, self.e, self.db])
        self._idx = np.ascontiguousarray(self.idx, dtype=np.int64)
        self._sign = np.ascontiguousarray(self.sign, dtype=float)
        self._reach = self.axis_reach()

    # -- forward model
    def motor_forces(self, pwm) -> np.ndarray:
        """Force (N) of each ArduSub motor along its factor direction for its pulse."""
        return self.directions * self.tm.thrust(np.asarray(pwm, dtype=float))

    def realised(self, channels) -> np.ndarray:
        """The body wrench (FRD) that RC channels 1..6 give in MANUAL, armed: ``mix``,
        ``motor_pwm``, the T200 curve, B_m (compiled, ``_realised_kernel``;
        tests/test_ardusub_mixer.py holds it equal to those functions and the
        double's own mixer)."""
        w = np.empty(6)
        _realised_kernel(np.array([float(x) for x in channels[:6]]), self.directions,
                         self.Bm, self._cv, w, _FACTORS, _CH_INDEX)
        return w

    def realised_reference(self, channels) -> np.ndarray:
        """``realised`` by the module's numpy functions (mix, motor_pwm, the
        ThrusterModel's curve): what the compiled one is held to."""
        u = mix(channels_to_pilot(channels), self.directions)
        return self.Bm @ self.motor_forces(motor_pwm(u))

    def _feasible(self, p):
        p = np.array(p, dtype=float)
        _feasible(self.A, p)
        return p

    # -- inverse
    def start(self, tau) -> np.ndarray:
        """Pilot inputs from the project's allocation projected on the mixer's range."""
        f = self.tm.alloc(tau)
        g = self.sign * f[self.idx]                        # along the factor directions
        pwm = self.tm.pwm(self.directions * g)             # the ESC's pulse
        u = (pwm - PWM_TRIM) / 400.0                       # the mixer's output u = A p
        return self._feasible(self.A_pinv @ u)

    def within_reach(self, tau) -> np.ndarray:
        """``tau`` scaled down, its direction kept, so that no axis asks more than
        ``REACH_SCALE`` times its reach; unchanged inside that (every command a
        bounded controller sends). Beyond it the least squares is one axis'
        alone: a finite but absurd surge of 1e5 N came out as the 127 N surge with
        80 N of heave the weights then buy, and 1e308 as a LinAlgError; scaled,
        either is the saturated surge of a 3x command, with no heave
        (tests/test_ardusub_mixer.py::test_an_absurd_finite_command_is_the_saturated_one)."""
        r = self._reach
        # an axis with no reach (none on this frame) cannot scale the command: left out
        over = float(np.max(np.abs(tau[r > 0.0]) / r[r > 0.0], initial=0.0)) / REACH_SCALE
        return tau / over if over > 1.0 else tau

    def solve_reference(self, tau):
        """``solve`` step by step in Python (``start``, ``_lm``, ``pilot_to_channels``,
        ``realised_reference``): what the compiled solve is held to."""
        tau = self.within_reach(np.asarray(tau, dtype=float))
        if not np.any(tau):
            return [PWM_TRIM] * 6, np.zeros(6), np.zeros(6)
        p = self.start(tau)
        _lm(self.A, self.WBm, self.directions, self.W * tau, p, self.F, self.R, self.e,
            self.db, self.iterations)
        ch = pilot_to_channels(p)
        return ch, channels_to_pilot(ch), self.realised_reference(ch)

    def solve(self, tau):
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"tau: must be 6 finite numbers, got {tau!r}")
        if not np.any(tau):
            return [PWM_TRIM] * 6, np.zeros(6), np.zeros(6)
        tau = self.within_reach(tau)
        # one compiled call past the allocation (each numpy step of the start, the
        # channel rounding and the realised wrench cost 10-300 us in Python: the
        # driver pays this per command, benchmarks/bench_ardusub.py)
        f = self.tm.alloc(tau)
        ch = np.empty(6)
        w = np.empty(6)
        _solve_kernel(f, self._idx, self._sign, self.A, self.A_pinv, self.WBm, self.directions,
                      self.W * tau, self.Bm, self._cv, self._lm, self.iterations, ch, w,
                      _FACTORS, _CH_INDEX)
        chans = [int(x) for x in ch]
        return chans, channels_to_pilot(chans), w

    # -- the reachable range, as a box the controller can bound its output by
    def axis_reach(self) -> np.ndarray:
        """Each axis' symmetric reach with the thrusters alone (N, N m; the
        allocation's envelope, rov_description.thrusters ``axis_limits``): the
        scale the realised-vs-commanded error is stated in."""
        lim = self.tm.axis_limits()
        return np.minimum(-lim[:, 0], lim[:, 1])

    def realised_error(self, tau, reach=None) -> float:
        """max_k |realised_k - tau_k| / reach_k of ``solve(tau)``: the share of
        each axis' reach the vehicle misses a commanded wrench by."""
        reach = self.axis_reach() if reach is None else reach
        tau = np.asarray(tau, dtype=float)
        return float(np.max(np.abs(self.solve(tau)[2] - tau) / reach))

    def reachable_box(self, shape=None, tol: float = BOX_TOL, margin: float = BOX_MARGIN,
                      cache: bool = True):
        """Half-widths b (6,) of a box |tau_k| <= b_k [X Y Z K M N] inside what
        this mixer realises: every point of the box's surface grid {-1, 0, 1}^6
        (its 64 corners, the edges' and faces' midpoints) is realised within
        ``tol`` of each axis' reach (``realised_error``), at (1 - margin) of the
        largest such scale. About 1,300 solves, 4.6 s at a load of 4
        (the points on the range's edge take the inverse's full iterations).

        The box is ``shape`` (default: the allocation's inscribed box,
        ThrusterModel.inscribed_box, so the same proportions) scaled down:
        ArduSub's two normalisations (each group's mix divided by its largest
        motor command) and the horizontal thrusters' share of K and M leave a
        narrower 6-D range than the eight thrusters' envelope, and a controller
        bounded by that envelope commands wrenches the mixer cannot give
        (38-47 % error at a large start-up error, docs/ardusub.md). The range is
        the image of a convex set under the T200 curve, not convex itself: the
        scale bisected along the corners is checked on the whole grid and
        lowered by 2 % steps until every point passes. The vehicle command gives the result to the
        controller as its output bound (rov_bringup/graph/hardware.py);
        tests/test_ardusub_mixer.py holds random points inside it to ``tol``.

        ``cache``: the result is kept in the compiled code's cache directory
        (rov_description.jit.cache_dir, named by the sources' digest), under a
        name hashed from everything it depends on (B, the allocation's limits
        and weights, the curve and voltage, the directions, the inverse's
        weights and iterations, shape, tol, margin); warm_up fills it for the
        shipped vehicle."""
        path = self._box_cache_path(shape, tol, margin) if cache else None
        if path is not None and os.path.isfile(path):
            try:
                with open(path) as fh:
                    box = np.array(json.load(fh), dtype=float)
                if box.shape == (6,) and np.all(np.isfinite(box)) and np.all(box >= 0):
                    return box
            except (OSError, ValueError):
                pass
        box = self._reachable_box(shape, tol, margin)
        if path is not None:
            try:
                tmp = f"{path}.{os.getpid()}"
                with open(tmp, "w") as fh:
                    json.dump(box.tolist(), fh)
                os.replace(tmp, path)
            except OSError:
                pass
        return box

    def _box_cache_path(self, shape, tol, margin):
        from rov_description.jit import cache_dir

        base = cache_dir()
        if base is None:
            return None
        al = self.tm.allocator
        h = hashlib.sha256()
        for a in (self.tm.B, al.lower, al.upper, al.weights, self.directions, self.W,
                  [self.F, self.R, self.e, self.db, self.iterations, tol, margin],
                  [] if shape is None else shape):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
            h.update(b"|")
        return os.path.join(base, f"ardusub_box-{h.hexdigest()[:24]}.json")

    def _reachable_box(self, shape, tol, margin):
        shape = self.tm.inscribed_box() if shape is None else np.asarray(shape, dtype=float)
        reach = self.axis_reach()

        def ok(tau):
            return self.realised_error(tau, reach) <= tol

        # the largest scale along each corner (where the range is narrowest), by
        # bisection below the scale found so far (to 0.4 %, inside the margin)
        s = 1.0
        for c in itertools.product((-1.0, 1.0), repeat=6):
            c = np.array(c)
            if ok(s * c * shape):
                continue
            lo, hi = 0.0, s
            for _ in range(8):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ok(mid * c * shape) else (lo, mid)
            s = lo
        grid = [np.array(g) for g in itertools.product((-1.0, 0.0, 1.0), repeat=6) if any(g)]
        while s > 0.0 and not all(ok(s * g * shape) for g in grid):   # not star-shaped
            s *= 0.98
        return (1.0 - margin) * s * shape


def passthrough_pwm(thrusters, tau, pairs, directions=None) -> list[int]:
    """Pass-through: the ESC pulse (us) of each ArduSub motor 1..8 for the body
    wrench ``tau`` (FRD): the project's allocation (rov_description.thrusters,
    exact inside the envelope), each force along the ESC's own axis
    (MOT_n_DIRECTION x the factor direction) through the T200 curve, rounded.
    Sent on RC channels 9..16 (PASSTHROUGH_FIRST)."""
    d = np.ones(8) if directions is None else np.asarray(directions, dtype=float)
    f = thrusters.alloc(np.asarray(tau, dtype=float))
    idx = np.array([j for j, _ in pairs])
    s = np.array([x for _, x in pairs])
    esc_force = d * s * f[idx]
    pwm = thrusters.pwm(esc_force)
    return [int(np.clip(round(float(x)), PWM_MIN, PWM_MAX)) for x in pwm]


def passthrough_realised(thrusters, pwm, pairs, directions=None) -> np.ndarray:
    """The body wrench that ESC pulses ``pwm`` (ArduSub motors 1..8) give."""
    d = np.ones(8) if directions is None else np.asarray(directions, dtype=float)
    idx = np.array([j for j, _ in pairs])
    s = np.array([x for _, x in pairs])
    esc = thrusters.thrust(np.asarray(pwm, dtype=float))
    f = np.zeros(8)
    f[idx] = d * s * esc
    return thrusters.B @ f


def warm_up() -> float:
    """Compile the inverse's kernels (or load them from the on-disk cache,
    rov_description.jit): scripts/env.sh calls it after installing, so the first
    driver does not pay the compilation before its first override. -> seconds."""
    import time

    from rov_description.thrusters import ThrusterModel
    from rov_description.vehicle import load_vehicle

    t0 = time.perf_counter()
    inv = PilotInverse(ThrusterModel(load_vehicle("bluerov2_heavy"), voltage=DRIVER_VOLTAGE))
    inv.solve(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    inv.reachable_box()   # the vehicle command's output bound, cached (reachable_box)
    return time.perf_counter() - t0


def output_bound(vehicle: str, voltage: float = None, directions=None) -> np.ndarray:
    """The box ``reachable_box`` of the pilot method for a vehicle file, at the
    drivers' voltage (default DRIVER_VOLTAGE) and MOT_n_DIRECTION (default all 1):
    what ``rov-bringup vehicle --driver ardusub|mavros`` gives the controller as
    its output bound (rov_bringup/graph/hardware.py)."""
    from rov_description.thrusters import ThrusterModel
    from rov_description.vehicle import load_vehicle

    tm = ThrusterModel(load_vehicle(vehicle),
                       voltage=DRIVER_VOLTAGE if voltage is None else voltage)
    return PilotInverse(tm, directions).reachable_box()
