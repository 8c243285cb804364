"""The in-graph recorder: subscribe to topics and write what arrives to a bag.

``Recorder(node, writer, topics)`` subscribes on ``node`` to every topic of
``topics`` (topic -> ``pkg/msg/Type``) with ``raw=True``: the callback gets
the serialised CDR bytes, which go into the bag as they are (no
deserialisation cost), and the rmw's message info.

Times, as rosbag2's recorder (Jazzy) sets them:

* ``log_time`` = receive time. When the node's clock runs on ROS time fed by
  ``/clock`` (``use_sim_time``), it is the node's clock ``now()`` at the
  callback, i.e. sim time (rosbag2: ``node->now()``); otherwise the rmw's
  ``received_timestamp`` (wall clock).
  Under sim time the recorder's clock follows its own ``/clock`` subscription
  (rclpy's time source), so a message published right after ``/clock = t_k``
  may be logged at ``t_{k-1}`` if it is taken first; rosbag2 behaves the
  same. The message's own ``header.stamp`` is the exact sample time.
* ``publish_time`` = the rmw's ``source_timestamp`` (the publisher's wall
  clock at publication), as rosbag2 writes it.
* The MCAP ``sequence`` is the publisher's ``publication_sequence_number``
  (mod 2**32), so gaps would show dropped samples.

QoS: the subscriptions are reliable, volatile, keep_last ``depth`` (default
10000; the graph's publishers are reliable keep_last 5000, docs/architecture.md
says why, ``/clock`` included), so no sample a reliable publisher delivers
is overwritten before it is taken (10000 is ~7 s of a 1 kHz lockstep run).
The launcher also checks every run's recorded counts against what the nodes
published (graph.missing_messages) and fails a run whose bag misses any.
A topic is added to the bag with the offered QoS of its publishers
(``node.get_publishers_info_by_topic``) once they are known; ``stop()`` adds
the topics that got no message, so every requested topic is in the bag.
A sample can arrive before its publisher is in this process's graph cache
(rmw_fastrtps fills the cache from DDS discovery on a thread of its own,
apart from the matching that lets data through; on a machine at load 12 a
played bag's publishers were still missing 1 s after their first samples).
rosbag2 does not meet this, since it subscribes only to topics it has
discovered; this recorder subscribes to the topics it is given at once. So a
topic whose publishers are not known yet holds its samples (``pending``, in
order) and asks the graph again at every wake-up of the drain loop and every
sample (at most every ``QOS_RETRY`` s), without blocking; once the QoS shows,
the topic is added with it and the held samples are written. Only a topic
whose publishers stay unknown for ``QOS_WAIT`` s, or that holds
``PENDING_MAX`` samples, is added without QoS (a warning says so);
tests/test_recorder.py holds both.

Stamp mode (``times="stamp"``, what the lockstep launcher uses): both
times are the message's own stamp (``header.stamp``, or ``clock`` of a
Clock; every run topic starts with it), read from the CDR bytes, and the
sequence is 0. Deviation from rosbag2: in lockstep the stamp *is* the sim
time the sample belongs to, so a player schedules it exactly (receive
times lag by up to a tick, above), and the recorder needs no sim-time
clock of its own. The callback then takes no message info, so it also
works under rclpy's EventsExecutor (raw callbacks *with* message info crash
there with "SystemError: null argument to internal routine" in rclpy 7.1.6,
measured); the launcher uses neither, but the drain loop below.

Spinning. The subscriptions are ordinary rclpy subscriptions, so any
executor spinning ``node`` records. ``spin_drain(stop)`` is the cheaper way
the launcher uses: a wait set of just these subscriptions, and at each
wake-up every ready subscription is drained (all queued samples taken in
one go) instead of one callback per executor iteration. Measured in a
lockstep run (this machine, 1 kHz): the SingleThreadedExecutor cost the
recorder ~166 us of CPU per message, which made it the graph's largest
consumer (as much CPU as the controller node) and held the run to a
real-time factor of ~0.6; figures for the drain loop are in
docs/bags.md. It serves nothing else of the node (no timers, services or
``/clock`` time source), so it requires stamp times or a node on system
time.

The owner closes the bag: ``recorder.stop(); writer.close()`` in a
``finally`` (see ``rov_bringup.bag.writer`` on signals).
"""
from __future__ import annotations

import struct
import threading
import time

from rclpy.clock import ClockType
from rov_description import contract
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rov_bringup.bag import qos as _qos
from rov_bringup.bag.errors import BagError
from rov_bringup.bag.reader import message_class
from rov_bringup.bag.schema import full_type

#: The run's topics (rov_description.contract).
GRAPH_TOPICS = contract.TOPICS
#: wall s a topic's samples are held waiting for its publishers' QoS
QOS_WAIT = 10.0
#: at most this many samples are held per topic (10 s at 1 kHz)
PENDING_MAX = 10000
#: wall s between two graph queries for a topic whose QoS is not known yet
QOS_RETRY = 0.01


def recorder_qos(depth: int = 10000) -> QoSProfile:
    """Reliable, volatile, keep_last ``depth``."""
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise ValueError(f"recorder QoS depth = {depth!r}, must be an integer >= 1")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class DrainThread:
    """A recorder's own drain loop (``Recorder.spin_drain``) on a thread of its
    own, started at once; an error that ends it is kept in ``errors`` for the
    caller's loop to surface; ``stop`` ends it (waiting up to ``timeout`` s)."""

    def __init__(self, recorder: "Recorder"):
        self._stop = threading.Event()
        self.errors: list = []
        self._thread = threading.Thread(target=self._run, args=(recorder,), name="recorder",
                                        daemon=True)
        self._thread.start()

    def _run(self, recorder) -> None:
        try:
            recorder.spin_drain(self._stop)
        except Exception as exc:  # noqa: BLE001 - surfaced by the caller's loop
            self.errors.append(exc)

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout=timeout)


#: types whose CDR always ends on a 4-byte boundary (their last field is a
#: 4- or 8-byte number or a sequence of them, after which nothing unaligned
#: can follow): the run's high-rate topics, recorded as taken
ALIGNED_END = frozenset({
    "nav_msgs/msg/Odometry", "trajectory_msgs/msg/JointTrajectory",
    "geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/JointState",
    "rosgraph_msgs/msg/Clock", "tf2_msgs/msg/TFMessage",
})


def _stamp_offset(type_str: str):
    """Where a message's stamp is in its CDR (``Recorder._stamp_of``): 8 for
    tf2_msgs/TFMessage (the first transform's header), 4 for a type whose first
    field is a std_msgs/Header or builtin_interfaces/Time, None for one without."""
    if type_str == "tf2_msgs/msg/TFMessage":
        return 8
    fields = list(message_class(type_str).get_fields_and_field_types().values())
    first = fields[0] if fields else ""
    return 4 if first in ("std_msgs/Header", "builtin_interfaces/Time") else None


def _exact_length(cls):
    """f(data) -> data cut to its CDR length. A sample taken from another
    process arrives with the RTPS payload padding (zero to three bytes to a
    multiple of 4; Fast DDS leaves the encapsulation options at 0, so they do
    not say how many): std_msgs/Header with frame_id "armed", 22 bytes of CDR,
    arrives as 24. rosbag2 records those bytes as they come; a bag reader that
    checks for trailing bytes (rosbags) then refuses the message. The length
    is that of rclpy's re-serialisation of the decoded message; only a tail of
    fewer than 4 zero bytes is cut, anything else is kept as it came."""
    from rclpy.serialization import deserialize_message, serialize_message

    def trim(data):
        if len(data) % 4:
            return data
        try:
            n = len(serialize_message(deserialize_message(bytes(data), cls)))
        except Exception:  # noqa: BLE001 - not decodable: recorded as it came
            return data
        if n < len(data) and len(data) - n < 4 and not any(bytes(data[n:])):
            return bytes(data[:n])
        return data
    return trim


class Recorder:
    """Record ``topics`` seen by ``node`` into ``writer`` (a BagWriter).

    ``qos``: None (``recorder_qos()``), one QoSProfile for all topics, or a
    dict topic -> QoSProfile. ``flush_period``: wall seconds after which the
    open chunk is written even if not full (bounds what a hard kill of this
    process loses); None to write chunks only when full.
    """

    def __init__(self, node, writer, topics: dict[str, str], qos=None, *,
                 callback_group=None, flush_period: float | None = 1.0, times: str = "receive",
                 taps: dict | None = None):
        if not isinstance(topics, dict) or not topics:
            raise ValueError("topics must be a non-empty dict topic -> 'pkg/msg/Type'")
        if flush_period is not None and not (isinstance(flush_period, (int, float))
                                             and flush_period > 0):
            raise ValueError(f"flush_period = {flush_period!r}, must be > 0 seconds or None")
        if times not in ("receive", "stamp"):
            raise ValueError(f"times = {times!r}, must be 'receive' (rosbag2) or 'stamp'")
        self._stamp_times = times == "stamp"
        #: topic -> f(data), called with each message of that topic once it is
        #: written (in the recording thread; rov_bringup.experiment.scene derives /tf from
        #: the odometry this way)
        self._taps = dict(taps or {})
        #: topic -> f(data) -> data without the RTPS padding (types whose CDR
        #: may end off a 4-byte boundary; _exact_length)
        self._trim = {}
        #: stamp mode: topic -> where its stamp is (``_stamp_of``), None: it has none
        self._stamp_at = {}
        self._latest_stamp = 0
        self.node = node
        self.writer = writer
        self._flush_period = flush_period
        self._last_flush = time.monotonic()
        self._lock = threading.Lock()
        self._types: dict[str, str] = {}
        for topic, type_str in topics.items():
            try:
                t = full_type(type_str)
                message_class(t)
            except BagError as exc:
                raise ValueError(f"topic {topic!r}: {exc}") from None
            self._types[topic] = t
            if t not in ALIGNED_END:
                self._trim[topic] = _exact_length(message_class(t))
            self._stamp_at[topic] = _stamp_offset(t)
        self.counts: dict[str, int] = {t: 0 for t in self._types}
        #: topic -> log time (ns) of its latest recorded message (stamp mode: its stamp)
        self.last_ns: dict[str, int] = {t: -1 for t in self._types}
        self.dropped: dict[str, int] = {t: 0 for t in self._types}
        self._added: set[str] = set()
        #: topic -> [(data, log, pub, seq)] held until its publishers' QoS is known
        self.pending: dict[str, list] = {}
        self._pending_since: dict[str, float] = {}
        self._next_query: dict[str, float] = {}
        #: topic -> wall s its first sample waited for the QoS (0.0: known at once)
        self.qos_wait: dict[str, float] = {}
        self._clock_topics = {t for t, ty in self._types.items() if ty == "rosgraph_msgs/msg/Clock"}
        self._last_clock_ns = 0
        self._stopped = False
        self._clock = node.get_clock()
        self._subs = []
        for topic, t in self._types.items():
            q = qos.get(topic, recorder_qos()) if isinstance(qos, dict) else (qos or recorder_qos())
            self._subs.append(node.create_subscription(
                message_class(t), topic, self._callback_for(topic), q, raw=True,
                callback_group=callback_group))

    # ------------------------------------------------------------------
    def _callback_for(self, topic: str):
        if self._stamp_times:
            def on_stamped(data):
                self._record(topic, data, None)
            return on_stamped

        def on_message(data, info):
            self._record(topic, data, info)
        return on_message

    @staticmethod
    def _stamp_of(data, at: int = 4) -> int:
        """The builtin_interfaces/Time (sec, nanosec) at byte ``at`` of the CDR
        message: 4, a leading header stamp; 8, the first transform's of a
        tf2_msgs/TFMessage (after its count)."""
        if len(data) < at + 8:
            return 0
        sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, at)
        return max(0, sec * 1_000_000_000 + nsec)

    def _log_time(self, info) -> int:
        clock = self._clock
        if clock.clock_type == ClockType.ROS_TIME and clock.ros_time_is_active:
            return clock.now().nanoseconds
        t = info.get("received_timestamp") or 0
        return t if t > 0 else time.time_ns()

    def _record(self, topic, data, info):
        if self._stopped:
            return
        trim = self._trim.get(topic)
        if trim is not None:
            data = trim(data)
        if info is None:  # stamp mode
            at = self._stamp_at.get(topic, 4)
            if at is None:   # a type without a stamp (std_msgs/String): the latest stamp
                log = pub = self._latest_stamp
            else:
                log = pub = self._stamp_of(data, at)
                if log > self._latest_stamp:
                    self._latest_stamp = log
            seq = 0
        else:
            log = self._log_time(info)
            pub = info.get("source_timestamp") or 0
            seq = info.get("publication_sequence_number") or 0
        if self.pending:
            self.retry_pending()
        if topic not in self._added:
            held = self.pending.get(topic)
            if held is not None:
                held.append((data, log, pub, seq))
                return
            try:
                offered = self.offered_qos(topic)
            except Exception:  # noqa: BLE001 - graph query failed: held and asked again
                offered = []
            if not offered:
                now = time.monotonic()
                self.pending[topic] = [(data, log, pub, seq)]
                self._pending_since[topic] = self._next_query[topic] = now
                return
            self.qos_wait[topic] = 0.0
            why = self._add(topic, offered)
            if why is not None:
                self._drop(topic, why)
                return
        self._write(topic, data, log, pub, seq, info is None)

    def _add(self, topic: str, offered: list):
        """Add ``topic`` to the bag with ``offered``; -> None, or the BagError
        with which the bag refused it."""
        try:
            with self._lock:
                if topic not in self._added:
                    self.writer.add_topic(topic, self._types[topic], offered)
                    self._added.add(topic)
        except BagError as exc:
            return exc
        return None

    def retry_pending(self, force: bool = False) -> None:
        """Ask the graph again for the QoS of each topic holding samples; add
        the topics whose QoS shows (or that waited ``QOS_WAIT`` s, held
        ``PENDING_MAX`` samples, or ``force``: without QoS) and write what they
        held, in order."""
        now = time.monotonic()
        for topic in list(self.pending):
            if not force and now < self._next_query.get(topic, 0.0):
                continue
            self._next_query[topic] = now + QOS_RETRY
            try:
                offered = self.offered_qos(topic)
            except Exception:  # noqa: BLE001 - a shut-down context: added without QoS
                offered = []
            held = self.pending[topic]
            waited = now - self._pending_since[topic]
            if not offered and not force and waited < QOS_WAIT and len(held) < PENDING_MAX:
                continue
            if not offered:
                self.node.get_logger().warning(
                    f"recorder: {topic} added without offered QoS: its publishers did not "
                    f"show in the graph within {waited:.1f} s of its first sample")
            del self.pending[topic]
            self.qos_wait[topic] = waited
            why = self._add(topic, offered)
            if why is not None:
                for _ in held:
                    self._drop(topic, why)
                continue
            for data, log, pub, seq in held:
                self._write(topic, data, log, pub, seq, self._stamp_times)

    def _write(self, topic, data, log, pub, seq, stamped) -> None:
        try:
            self.writer.write(topic, data, log, pub if pub > 0 else 0, seq)
        except BagError as exc:
            self._drop(topic, exc)
            return
        self.counts[topic] += 1
        self.last_ns[topic] = log
        tap = self._taps.get(topic)
        if tap is not None:
            tap(data)
        if topic in self._clock_topics:
            # rosgraph_msgs/Clock is one builtin_interfaces/Time, read like a header stamp
            self._last_clock_ns = log if stamped else self._stamp_of(data)
        if self._flush_period is not None:
            now = time.monotonic()
            if now - self._last_flush >= self._flush_period:
                self._last_flush = now
                self.writer.flush()

    def spin_drain(self, stop, timeout: float = 0.1) -> int:
        """Take and record messages until ``stop`` (a threading.Event) is set or
        the context shuts down; -> messages recorded. See the module docstring.

        A sample rclpy cannot take ("Unable to convert call argument", rare in
        rclpy 7.1.6, see rov_control.executors.spin) is counted in ``dropped``
        and logged once; any other error ends the loop by raising."""
        from contextlib import ExitStack

        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        clock = self._clock
        if not self._stamp_times and clock.clock_type == ClockType.ROS_TIME:
            raise ValueError("spin_drain serves no /clock time source: use times='stamp' or a "
                             "node without use_sim_time")
        context = self.node.context
        subs = [(topic, sub) for topic, sub in zip(self._types, self._subs)]
        n = 0
        wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, context.handle)
        timeout_ns = int(timeout * 1e9)
        with ExitStack() as stack:
            for _, sub in subs:
                stack.enter_context(sub.handle)
            stack.enter_context(context.handle)
            while not stop.is_set() and context.ok() and not self._stopped:
                wait_set.clear_entities()
                for _, sub in subs:
                    wait_set.add_subscription(sub.handle)
                wait_set.wait(timeout_ns)
                if self.pending:   # topics whose publishers' QoS is not known yet
                    self.retry_pending()
                ready = wait_set.get_ready_entities("subscription")
                if not ready:
                    continue
                for topic, sub in subs:
                    if sub.handle.pointer not in ready:
                        continue
                    take, typ, raw = sub.handle.take_message, sub.msg_type, sub.raw
                    while True:
                        try:
                            got = take(typ, raw)
                        except RuntimeError as exc:
                            if "Unable to convert call argument" not in str(exc):
                                raise
                            self._drop(topic, f"rclpy could not take it ({exc})")
                            continue
                        if got is None:
                            break
                        self._record(topic, got[0], None if self._stamp_times else got[1])
                        n += 1
        return n

    def _drop(self, topic, why):
        first = not any(self.dropped.values())
        self.dropped[topic] += 1
        if first:
            self.node.get_logger().error(f"recorder: message on {topic} not recorded: {why}")

    def offered_qos(self, topic: str) -> list[dict]:
        """The QoS profiles the topic's publishers offer now (rosbag2 format)."""
        out = []
        for e in self.node.get_publishers_info_by_topic(topic):
            if e.topic_type == self._types[topic]:
                out.append(_qos.from_rclpy(e.qos_profile))
        return out

    # ------------------------------------------------------------------
    def matched_publishers(self, topic: str) -> int:
        """Publishers matched to this recorder's subscription of ``topic`` (0 if
        the topic is not recorded)."""
        for t, sub in zip(self._types, self._subs):
            if t == topic:
                return sub.get_publisher_count()
        return 0

    def last_clock_s(self) -> float:
        """The latest recorded ``/clock`` time in seconds (0.0 before the first)."""
        return self._last_clock_ns * 1e-9

    @property
    def last_clock_ns(self) -> int:
        return self._last_clock_ns

    @property
    def topics(self) -> dict[str, str]:
        return dict(self._types)

    def add_silent_topics(self) -> None:
        """Add the topics that got no message yet, with the QoS their publishers
        offer now: called while the nodes still run (``stop`` adds them too, but
        after the nodes are gone no publisher is left to say its QoS)."""
        for topic in self._types:
            if topic in self._added or topic in self.pending:   # the recording thread adds those
                continue
            try:
                offered = self.offered_qos(topic)
                if not offered:
                    continue
                with self._lock:
                    if topic not in self._added:
                        self.writer.add_topic(topic, self._types[topic], offered)
                        self._added.add(topic)
            except Exception:  # noqa: BLE001 - stop() adds it, without QoS
                continue

    def stop(self) -> None:
        """Unsubscribe and add the topics that got no message. Idempotent."""
        if self._stopped:
            return
        self._stopped = True
        for sub in self._subs:
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # node or context already gone
                pass
        self._subs = []
        self.retry_pending(force=True)   # held samples: with the QoS if it shows now
        for topic in self._types:
            if topic in self._added:
                continue
            try:
                offered = self.offered_qos(topic)
            except Exception as exc:  # graph query on a shut-down context
                offered = []
                self.node.get_logger().warning(
                    f"recorder: offered QoS of {topic} unknown at stop ({exc})")
            try:
                with self._lock:
                    if topic not in self._added:
                        self.writer.add_topic(topic, self._types[topic], offered)
                        self._added.add(topic)
            except BagError as exc:  # the bag was closed already
                self.node.get_logger().warning(f"recorder: {topic} not added to the bag: {exc}")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
