"""How a replay pairs recorded odometry with references, as the controller
node pairs them (offline/replay.py's docstring): ``Pairer`` (``stamp`` and
``latest``), ``probe_pairing`` (which one ``auto`` takes), ``ReplayedCommand`` (one
pair, answered or held). Pure message logic: the messages come in log-time
order from the caller (offline/replay.py reads the bag through
``play.ordered``), so nothing here opens a bag (tests/test_replay.py)."""
from __future__ import annotations

import numpy as np
from rov_description import frames

#: the node's default timeout (controller_node: parameter 'timeout'), s
DEFAULT_TIMEOUT = 0.5
#: odometry samples the ``auto`` pairing looks at
PROBE_SAMPLES = 100
PAIRINGS = ("auto", "stamp", "latest")


class ReplayedCommand:
    """One command of the replayed controller: odometry stamp, log time of the
    message that completed the pair, wrench as sent, its body frame id, the
    state row (None if held) and why it was held."""
    __slots__ = ("stamp", "log", "tau_out", "frame", "state", "reason")

    def __init__(self, stamp, log, tau_out, frame, state, reason):
        self.stamp, self.log, self.tau_out, self.frame = stamp, log, tau_out, frame
        self.state, self.reason = state, reason


class Pairer:
    """Odometry and reference, in log-time order, -> the controller's answers:
    ``feed_odom``/``feed_reference`` return the answers they complete, ``finish``
    the rest. The pairing rules of the controller node (module docstring);
    ``window_ns``: how long (log time) an odometry waits for its reference, the
    reading's re-ordering window (``play.REORDER_NS``)."""

    def __init__(self, core, pairing: str, timeout_ns: int, window_ns: int):
        from rov_control.controllers.base import Reference
        from rov_control.messages import (FrameError, MessageError, NonFiniteError,
                                          odometry_from_cdr, reference_from_cdr)
        self.core, self.pairing = core, pairing
        self.timeout_ns, self.window_ns = int(timeout_ns), int(window_ns)
        self._Reference = Reference
        self._errors = (FrameError, NonFiniteError, MessageError)
        self._odom, self._ref = odometry_from_cdr, reference_from_cdr
        self.refs: dict = {}          # stamp: stamp -> (Reference, log)
        self.queue: list = []         # stamp: odometry waiting, in arrival order
        self.queued: set = set()
        self.latest = None            # latest: (stamp, Reference, log)
        self.last_stamp = None        # the last odometry stamp answered with a computed command
        self.last_odom_log = None
        self.newest = -1
        self.unanswered: dict[str, int] = {}   # not answered, not counted by the node
        self.skipped_republished = 0
        self.zero_wrench = np.zeros(6)

    def _miss(self, why: str) -> None:
        self.unanswered[why] = self.unanswered.get(why, 0) + 1

    def feed_reference(self, log: int, data) -> list:
        self.newest = max(self.newest, log)
        try:
            stamp, eta_d, eta_d_dot, eta_d_ddot = self._ref(data)
        except self._errors[2]:
            self.core.count("reference")
            return self._drain()
        ref = self._Reference(eta_d, eta_d_dot, eta_d_ddot)
        self.latest = (stamp, ref, log)
        if self.pairing == "stamp":
            self.refs[stamp] = (ref, log)
        return self._drain()

    def feed_odom(self, log: int, data) -> list:
        self.newest = max(self.newest, log)
        FrameError, NonFiniteError, MessageError = self._errors
        try:
            item = self._odom(data)
        except FrameError:
            self.core.count("frame_id")
            return self._drain()
        except NonFiniteError as exc:   # the last safe command, held
            body = frames.body_convention(exc.child_frame_id)
            if self.pairing == "stamp":
                self.queue.append(("hold", exc.stamp_ns, log, body, exc.child_frame_id))
                return self._drain()
            return [self._answer(self.core.hold(exc.stamp_ns, body, "odometry"), log,
                                 exc.child_frame_id)]
        except MessageError:
            self.core.count("odometry")
            return self._drain()
        stamp = item[0]
        if self.pairing == "stamp":
            if stamp == self.last_stamp or stamp in self.queued:
                self.skipped_republished += 1   # a re-published state (the node skips it)
                return self._drain()
            self.queue.append(("odom", stamp, log, item))
            self.queued.add(stamp)
            return self._drain()
        # latest: the node's real-time path, its watchdog on log time
        gap = self.last_odom_log is not None and log - self.last_odom_log > self.timeout_ns
        self.last_odom_log = log
        if gap:
            self.core.zero()
        if self.latest is None or log - self.latest[2] > self.timeout_ns:
            self.core.zero()
            self._miss("stale_reference" if self.latest is not None else "no_reference_yet")
            return [ReplayedCommand(stamp, log, self.zero_wrench, item[7], None,
                           "stale_reference" if self.latest is not None else "no_reference_yet")]
        return [self._compute(item, self.latest[1], log)]

    def _compute(self, item, ref, log) -> ReplayedCommand:
        stamp, pos, quat, nu, world, body, _fid, child = item
        step = self.core.step(stamp, pos, quat, nu, world, body, ref)
        if step.reason is None and self.pairing == "stamp":
            self.last_stamp = stamp
        return self._answer(step, log, child)

    @staticmethod
    def _answer(step, log, child) -> ReplayedCommand:
        return ReplayedCommand(step.stamp_ns, log, step.tau_out, child, step.state, step.reason)

    def _drain(self, final: bool = False) -> list:
        out = []
        q = self.queue
        while q:
            kind, stamp, olog, *rest = q[0]
            if kind == "hold":
                body, child = rest
                q.pop(0)
                out.append(self._answer(self.core.hold(stamp, body, "odometry"), olog, child))
                continue
            hit = self.refs.get(stamp)
            if hit is None:
                if final or olog < self.newest - self.window_ns:
                    q.pop(0)
                    self.queued.discard(stamp)
                    self._miss("no_reference")   # the node would wait for it for ever
                    continue
                break
            q.pop(0)
            self.queued.discard(stamp)
            ref, rlog = hit
            del self.refs[stamp]
            for k in [k for k in self.refs if k < stamp]:   # as the node prunes
                del self.refs[k]
            out.append(self._compute(rest[0], ref, max(olog, rlog)))
        if not q and len(self.refs) > 4096:   # references no odometry asked for
            old = self.newest - self.window_ns
            for k in [k for k, (_r, lg) in self.refs.items() if lg < old]:
                del self.refs[k]
        return out

    def finish(self) -> list:
        return self._drain(final=True)


def probe_pairing(messages, odom_topic: str, ref_topic: str, rec: dict,
                  window_ns: int) -> tuple[str, str]:
    """``auto``: -> (pairing, why). ``messages``: (topic, log time, CDR bytes) of
    the odometry and reference topics in log-time order, an iterator read only
    as far as needed (not at all for a lockstep run of this project: ``rec``'s
    engine); ``window_ns`` as ``Pairer``'s."""
    from rov_control.messages import MessageError, odometry_from_cdr, reference_from_cdr

    if rec.get("engine") in ("graph", "batch"):
        return "stamp", f"a lockstep run of this project (engine {rec['engine']})"
    odom, refs, last = [], set(), None
    for topic, log, data in messages:
        if last is not None and log > last + window_ns:
            break
        try:
            if topic == odom_topic:
                if len(odom) < PROBE_SAMPLES:
                    odom.append(odometry_from_cdr(data)[0])
                    if len(odom) == PROBE_SAMPLES:
                        last = log
            else:
                refs.add(reference_from_cdr(data)[0])
        except MessageError:
            continue
    if odom and all(s in refs for s in odom):
        return "stamp", f"each of the first {len(odom)} odometry stamps has a reference of that stamp"
    n = sum(s in refs for s in odom)
    return "latest", f"{n} of the first {len(odom)} odometry stamps have a reference of that stamp"
