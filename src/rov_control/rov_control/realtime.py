"""The controller's real-time policy, ROS-free: decode -> stamps -> arming -> core.

``RealtimeController`` is what ``controller_node`` does with every odometry
and reference sample, every watchdog tick and every arm or disarm request in
real time (``lockstep:=false``); the node only gives it the bytes and its
clock and publishes what it answers. Kept apart from rclpy so the whole path
runs in-process, without DDS, under a property-based test
(tests/test_fuzz_realtime.py).

The invariant (docs/interfaces.md, "Timeouts and failure behaviour"): every
command answered is finite, inside the envelope, and the zero wrench whenever
the controller is disarmed or the last *accepted* odometry (its stamp passed
``StampCheck`` and the core took its values) or the reference for it is older
than ``timeout``. Freshness is judged on accepted odometry only: a stream
stamped now whose quaternion is not a unit one, or whose twist overflows,
holds the last safe command for at most ``timeout``, then zero, as a stream of
NaN or future stamps does.
"""
from __future__ import annotations

import statistics
from collections import deque
from typing import NamedTuple

import numpy as np

from rov_description import frames
from rov_description.contract import BODY_FRAME

from .controllers.base import Reference
from .core import ReferenceTrack, StampCheck
from .measurement import AttitudeUnwrapper, measurement_from_state
from .messages import (FrameError, MessageError, NonFiniteError, odometry_from_cdr,
                       odometry_to_ned_frd, reference_from_cdr)


class Answer(NamedTuple):
    """One wrench to publish: stamp, the wrench in ``frame_id``'s body convention,
    the state row (None for a held or zero command), and why, for the log."""
    stamp_ns: int
    tau_out: np.ndarray
    frame_id: str
    state: np.ndarray | None = None
    reason: str | None = None
    detail: str = ""


_ZERO = np.zeros(6)


class LoopTiming:
    """The loop a real vehicle gives, from the odometry's stamps against the node
    clock: the period (median of the last ``n`` differences of accepted stamps)
    and the latency (median of the last ``n`` ages, clock - stamp, at arrival).
    A median, so one late burst, a dropped sample or a scheduling hiccup does not
    move it (tests/test_robust_loop_timing.py). None until ``min_samples``."""

    def __init__(self, n: int = 21, min_samples: int = 5):
        self.ages: deque = deque(maxlen=n)
        self.gaps: deque = deque(maxlen=n)
        self.min_samples = min_samples
        self.last_ns: int | None = None

    def recent(self) -> tuple[float | None, float | None]:
        """(period, latency) over the last ``min_samples`` only (medians; None until
        then): what a loop that has just slowed gives, within 3 of 5 samples (the
        21-sample medians take 11), while one dropped or late sample moves neither."""
        k = self.min_samples
        if len(self.gaps) < k or len(self.ages) < k:
            return None, None
        return (statistics.median(list(self.gaps)[-k:]) * 1e-9,
                statistics.median(list(self.ages)[-k:]) * 1e-9)

    def add(self, stamp_ns: int, now_ns: int) -> None:
        self.ages.append(max(0, now_ns - stamp_ns))
        if self.last_ns is not None and stamp_ns > self.last_ns:
            self.gaps.append(stamp_ns - self.last_ns)
        self.last_ns = stamp_ns

    @property
    def latency_s(self) -> float | None:
        if len(self.ages) < self.min_samples:
            return None
        return statistics.median(self.ages) * 1e-9

    @property
    def period_s(self) -> float | None:
        if len(self.gaps) < self.min_samples:
            return None
        return statistics.median(self.gaps) * 1e-9


class RealtimeController:
    """Real-time odometry/reference handling around a ``ControllerCore``.

    A plugin with ``set_loop(period, latency)`` (robust_ptnftsmc: a law that
    predicts over the odometry's age) gets the loop measured from the stamps
    (``LoopTiming``) before every step, once enough samples have arrived (its
    configured ``control_period`` and ``latency`` until then); it is stepped at
    the sample's stamp plus that latency (the time its command goes out, never
    going back), with the reference for that time. The paper's laws are
    stepped at the stamp, with the reference for it."""

    def __init__(self, core, timeout_s: float, future_tolerance_s: float):
        self.core = core
        self.timeout_s = float(timeout_s)
        self.future_tolerance_s = float(future_tolerance_s)
        self.stamps = StampCheck(timeout_s, future_tolerance_s)
        self.track = ReferenceTrack()
        self.armed = False
        self.arm_ns: int | None = None
        #: stamp of the last odometry accepted by the stamp check AND the core (or,
        #: disarmed, whose values the core would take): what freshness is judged on
        self.good_ns: int | None = None
        #: the body frame id of the last valid odometry (a zero is stamped in it)
        self.body_frame = BODY_FRAME
        self.seen = False          # a valid odometry arrived: a zero can be addressed
        self.zeroed = False        # the watchdog has commanded zero since the last good step
        #: the period and latency of the odometry, measured (``LoopTiming``)
        self.timing = LoopTiming()
        self._loop = getattr(core.ctrl, "set_loop", None)
        self._t_law_ns: int | None = None   # the last time the law was stepped at

    @property
    def timeout_ns(self) -> int:
        return int(self.timeout_s * 1e9)

    def set_timeout(self, timeout_s: float) -> None:
        self.timeout_s = float(timeout_s)
        self.stamps.set_timeout(timeout_s)

    # ---- freshness ---------------------------------------------------------------
    def odometry_fresh(self, now_ns: int) -> bool:
        return self.good_ns is not None and now_ns - self.good_ns <= self.timeout_ns

    def reference_fresh(self, now_ns: int) -> bool:
        newest = self.track.newest_ns
        return newest is not None and now_ns - newest <= self.timeout_ns

    # ---- inputs ------------------------------------------------------------------
    def on_reference(self, data: bytes, now_ns: int):
        """A reference sample: kept, or refused -> (reason, detail) (counted)."""
        try:
            stamp, eta_d, eta_d_dot, eta_d_ddot = reference_from_cdr(data)
        except FrameError as exc:
            return self._count("reference_frame", str(exc))
        except MessageError as exc:
            return self._count("reference", str(exc))
        if stamp - now_ns > self.future_tolerance_s * 1e9:
            return self._count("reference_future", f"reference stamp {stamp * 1e-9:.3f} s is "
                               f"{(stamp - now_ns) * 1e-9:.3f} s ahead of the clock")
        if now_ns - stamp > self.timeout_s * 1e9:
            return self._count("reference_stale", f"reference stamp {stamp * 1e-9:.3f} s is "
                               f"{(now_ns - stamp) * 1e-9:.3f} s old (timeout {self.timeout_s} s)")
        self.track.add(stamp, Reference(eta_d, eta_d_dot, eta_d_ddot))
        return None

    def _count(self, reason: str, detail: str):
        self.core.count(reason)
        return reason, detail

    def on_odometry(self, data: bytes, now_ns: int):
        """An odometry sample -> an Answer to publish, or (reason, detail) for one
        that cannot be answered (malformed bytes, an unknown frame id: counted)."""
        try:
            stamp, pos, quat, nu, world, body, _fid, child = odometry_from_cdr(data)
        except FrameError as exc:
            return self._count("frame_id", str(exc))
        except NonFiniteError as exc:  # NaN/Inf: the last safe command (zero once stale)
            return self._hold(now_ns, exc.child_frame_id, "odometry", str(exc))
        except MessageError as exc:    # malformed bytes: no stamp to answer
            return self._count("odometry", str(exc))
        bad = self.stamps.check(stamp, now_ns)
        if bad is not None:            # stale, future, backwards: refused and counted
            if bad[0] == "stale":
                self.core.zero()       # a command for an old state is no command
            return self._hold(now_ns, child, *bad)
        self.timing.add(stamp, now_ns)
        if not self.armed:
            # disarmed: the zero wrench, but only for odometry the core would take,
            # so that arming needs valid data (not merely a fresh stamp)
            why = odometry_refusal(pos, quat, nu, world, body, self.core.unwrapper)
            if why is not None:
                return self._hold(now_ns, child, "odometry", why)
            self._good(stamp, child)
            return Answer(stamp, _ZERO, child)
        outside = self.loop_outside()
        if outside is not None:        # a loop the law was not run on: stop the thrusters
            why = odometry_refusal(pos, quat, nu, world, body, self.core.unwrapper)
            if why is not None:
                return self._hold(now_ns, child, "odometry", why)
            self._good(stamp, child)
            self.core.zero()
            self.core.count("loop_envelope")
            return Answer(stamp, _ZERO, child, None, "loop_envelope", outside)
        t_law = self._law_time(stamp)
        ref = self.track.at(t_law, self.timeout_ns)   # the reference for that time
        if ref is None:
            why = odometry_refusal(pos, quat, nu, world, body, self.core.unwrapper)
            if why is not None:
                return self._hold(now_ns, child, "odometry", why)
            self._good(stamp, child)
            self.core.zero()
            return Answer(stamp, _ZERO, child)
        step = self.core.step(t_law, pos, quat, nu, world, body, ref)
        if step.reason is not None:   # rejected by the core: held, zero once stale
            return self._held(now_ns, child, step.reason, step.detail)
        self._t_law_ns = t_law
        self._good(stamp, child)
        self.zeroed = False
        return Answer(stamp, step.tau_out, child, step.state)

    def loop_outside(self) -> str | None:
        """Why the loop measured now (``LoopTiming.recent``: the medians of the last 5
        periods and ages of the odometry) is outside the plugin's gains ``loop_max_period`` and
        ``loop_max_age`` (robust_ptnftsmc: the slowest period and the oldest age it
        is run on), or None: inside it, not
        measured yet (the first samples), or a plugin without these gains (the
        paper's laws)."""
        params = getattr(self.core.ctrl, "params", None) or {}
        if "loop_max_period" not in params or "loop_max_age" not in params:
            return None
        max_period, max_age = float(params["loop_max_period"]), float(params["loop_max_age"])
        period, age = self.timing.recent()
        if period is not None and period > max_period:
            return (f"odometry period {period:.3f} s ({1.0 / period:.3g} Hz) is slower than "
                    f"loop_max_period = {max_period:g} s ({1.0 / max_period:.3g} Hz), the "
                    f"slowest the law is run on: zero wrench until the loop is back")
        if age is not None and age > max_age:
            return (f"odometry age {age:.3f} s is older than loop_max_age = {max_age:g} s, "
                    f"the oldest the law is run on: zero wrench until the loop is back")
        return None

    def _law_time(self, stamp_ns: int) -> int:
        """The time the law is stepped at: the stamp; for a plugin with set_loop,
        the measured loop handed to it and the stamp plus the latency it uses
        (after the last step's time, so its clock never goes back)."""
        if self._loop is None:
            return stamp_ns
        period, latency = self.timing.period_s, self.timing.latency_s
        if period is not None and latency is not None:
            self._loop(period, latency)
        t = stamp_ns + int(round(self.core.ctrl.loop[1] * 1e9))
        if self._t_law_ns is not None and t <= self._t_law_ns:
            t = self._t_law_ns + 1
        return t

    def _good(self, stamp_ns: int, child: str) -> None:
        self.good_ns = stamp_ns
        self.body_frame = child
        self.seen = True

    def _hold(self, now_ns: int, child: str, reason: str, detail: str) -> Answer:
        self.core.count(reason)
        return self._held(now_ns, child, reason, detail)

    def _held(self, now_ns: int, child: str, reason: str, detail: str) -> Answer:
        """The last safe command (counted already), stamped now; the zero wrench
        when disarmed or when no accepted odometry is younger than the timeout."""
        if not self.armed or not self.odometry_fresh(now_ns):
            self.core.zero()
        tau = self.core.last_safe_tau
        return Answer(now_ns, frames.wrench_from_frd(tau, frames.body_convention(child)), child,
                      None, reason, detail)

    # ---- the watchdog, arming --------------------------------------------------------
    def watchdog(self, now_ns: int):
        """-> (Answer, what is stale: 'odometry' | 'reference') when the zero wrench
        must be commanded now, else None. Nothing before the first valid odometry
        (nothing was commanded; the body frame is unknown) and nothing disarmed
        (every odometry is answered with zero already)."""
        if not self.seen or not self.armed:
            return None
        odom_ok, ref_ok = self.odometry_fresh(now_ns), self.reference_fresh(now_ns)
        if odom_ok and ref_ok:
            return None
        self.zeroed = True
        self.core.zero()
        return Answer(now_ns, _ZERO, self.body_frame), ("reference" if odom_ok else "odometry")

    def arm(self, now_ns: int, odom_topic: str = "odometry", reference_topic: str = "reference"):
        """-> (success, message). Refused, naming why, unless a valid odometry (its
        stamp and its values accepted) and a reference younger than the timeout
        have arrived."""
        if self.armed:
            return True, "already armed"
        if not self.odometry_fresh(now_ns):
            return False, (f"not armed: no valid odometry on {odom_topic} within timeout = "
                           f"{self.timeout_s} s (a stamp within the timeout, finite values, a "
                           f"unit quaternion)")
        if not self.reference_fresh(now_ns):
            return False, (f"not armed: no reference on {reference_topic} within timeout = "
                           f"{self.timeout_s} s")
        outside = self.loop_outside()
        if outside is not None:
            return False, f"not armed: {outside.split(': zero wrench')[0]}"
        self.armed, self.arm_ns = True, now_ns
        self._t_law_ns = None
        self.track.clear()      # references from before arming are the trajectory's t = 0 hold
        self.core.zero()
        self.zeroed = False
        return True, f"armed at {now_ns * 1e-9:.9f} s"

    def disarm(self, now_ns: int):
        """-> (was armed, the zero Answer to publish or None before any odometry)."""
        was = self.armed
        self.armed = False
        self.core.zero()
        return was, (Answer(now_ns, _ZERO, self.body_frame) if self.seen else None)


def odometry_refusal(pos, quat, nu, world: str, body: str, unwrapper: AttitudeUnwrapper):
    """Why ``ControllerCore.step`` would refuse these odometry values (not a unit
    quaternion, eta_dot = J(eta) nu not finite), or None; the unwrapper is left
    as it was."""
    try:
        p, q, v = odometry_to_ned_frd(pos, quat, nu, world, body)
        scratch = AttitudeUnwrapper()
        scratch.seed, scratch.prev = unwrapper.seed, unwrapper.prev
        with np.errstate(all="ignore"):
            meas = measurement_from_state(p, q, v, scratch)
    except (MessageError, ValueError) as exc:
        return str(exc)
    if not np.all(np.isfinite(meas.eta_dot)):
        return "eta_dot = J(eta) nu is not finite (the twist overflows)"
    return None
