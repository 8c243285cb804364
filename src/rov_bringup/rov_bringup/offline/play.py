"""``rov-bringup play``: republish a rosbag2 MCAP bag (the pip wheels have no rosbag2).

    rov-bringup play BAG [--rate R] [--topics T ...] [--start S] [--duration D]
                         [--loop] [--clock [HZ]] [--delay S] [--wait-for-subscribers]
                         [--domain N] [--foxglove [PORT]]

What it does, and where it follows or leaves ``ros2 bag play`` (rosbag2, Jazzy):

* Messages are published as the CDR bytes stored in the bag (rclpy's
  ``Publisher.publish(bytes)`` publishes serialised data as is), so what a
  subscriber receives is byte for byte what was recorded, stamps included.
  A topic's type must be importable here (``pkg.msg`` of the type name, as
  the reader's ``message_class``); an unknown type is refused before
  anything is published, with one line naming the topic and the type.
* Order and timing: by log time (rosbag2 plays by the recorded receive
  time, the MCAP log time), ties in file order; message k goes out at
  ``wall_0 + (log_k - begin) / rate``. The reader yields file order; a
  bounded re-ordering buffer (``REORDER_NS`` of log time) sorts it, which is
  exact for any bag whose messages are at most that much out of order in
  the file (our writer's are at most one drain cycle, rosbag2's one cache
  flush).
* QoS: from the offered profiles the bag stores per topic (metadata.yaml /
  the MCAP channel metadata, ``bag/qos.py``): reliability and durability as
  offered (several publishers that differ: best_effort wins over reliable
  and volatile over transient_local, rosbag2's "most compatible" rule),
  liveliness and finite deadline/lifespan/lease durations as offered.
  History is keep_last ``depth``: discovered endpoints report history
  ``unknown`` and depth 0 (DDS does not transmit them), so the depth is this
  project's topic depth (``ros_params.TOPIC_DEPTH`` = 5000, the reason in
  docs/architecture.md) unless a profile names one. Deviation: rosbag2 uses a
  depth of its own ``--read-ahead-queue-size`` logic; ours is what a lockstep
  recorder needs to lose nothing.
* ``--start S`` / ``--duration D``: seconds from the bag's first log time
  (rosbag2's ``--start-offset`` / ``--playback-duration``).
* ``--clock [HZ]``: publish ``/clock`` (rosgraph_msgs/Clock) with the playback
  time, i.e. the bag time being played (``begin + wall elapsed * rate``), at
  HZ (default 100) and once at the start and the end (rosbag2's ``--clock``,
  default 40 Hz there). The bag's own ``/clock`` topic, if recorded, is then
  not republished (two clocks would fight).
* ``--loop``: play the selection again and again until stopped.
* The domain: this environment's ``ROS_DOMAIN_ID`` (0 if unset) or
  ``--domain N``, printed at the start.
* ``/tf``, ``/tf_static``, ``/robot_description``: played as recorded when
  the bag has them; a bag without ``/tf`` whose selection plays
  ``/rov/odom`` gets them derived (``rov_bringup.experiment.scene``: /tf from each
  odometry sample played, the static transforms and the URDF latched at the
  start), so RViz and Foxglove show the vehicle either way.
* Ctrl-C (SIGINT) or SIGTERM stop at once, after the message being
  published; the command prints what it played and exits 130 for either
  (the launcher turns SIGTERM into the same KeyboardInterrupt). An ended
  playback waits up to 5 s for reliable subscribers to acknowledge (rclpy
  ``wait_for_all_acked``), then exits 0.

The pieces without ROS (``open_bag``, ``select``, ``ordered``, ``Pacer``) are
what ``replay`` reuses to read a bag in order and in time.
"""
from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from typing import Iterator

from rov_bringup.bag.errors import BagError
from rov_bringup.bag.reader import BagReader, message_class

#: How far out of log-time order the file may hold messages (ns of log time).
REORDER_NS = 2_000_000_000
#: ``--clock`` default frequency, Hz.
CLOCK_HZ = 100.0
CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


class PlayError(Exception):
    """Bad input to play (one line, printed as ``rov-bringup: error: ...``)."""


# ------------------------------------------------------------------ reading (ROS-free)
def open_bag(path) -> BagReader:
    """Open a bag for playing; a missing path or a folder that is no bag -> PlayError."""
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise PlayError(f"BAG: {exc}") from None
    if reader.message_count == 0:
        reader.close()
        raise PlayError(f"BAG: {str(path)!r} holds no messages")
    return reader


@dataclass(frozen=True)
class Selection:
    """What to play: topics, and the log-time window [begin_ns, end_ns] (inclusive)."""
    topics: tuple
    begin_ns: int
    end_ns: int

    @property
    def span_s(self) -> float:
        return (self.end_ns - self.begin_ns) * 1e-9


#: the largest --start, --duration, --delay (s): ~32 years, beyond any bag (a larger
#: finite number overflowed the nanosecond and time_t conversions: tracebacks)
MAX_SECONDS = 1e9
#: the fastest --clock (Hz): /clock every 0.1 ms of bag time (rosbag2's default is 40 Hz;
#: 1e9 Hz left the player publishing clock ticks instead of the bag's messages)
MAX_CLOCK_HZ = 1e4


def check_seconds(value, name: str, *, allow_zero: bool) -> float:
    if value is None:
        return None
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero) or v > MAX_SECONDS:
        raise PlayError(f"{name} = {value!r}: must be a finite number of seconds "
                        f"{'>= 0' if allow_zero else '> 0'} and <= {MAX_SECONDS:g}")
    return v


def select(reader: BagReader, topics=None, start: float = 0.0,
           duration: float | None = None, exclude=()) -> Selection:
    """Check ``--topics/--start/--duration`` against the bag -> Selection."""
    if topics:
        unknown = [t for t in topics if t not in reader.topics]
        if unknown:
            raise PlayError(f"--topics: {', '.join(unknown)} not in the bag; "
                            f"it has {', '.join(sorted(reader.topics))}")
        chosen = list(dict.fromkeys(topics))
    else:
        chosen = sorted(reader.topics)
    chosen = [t for t in chosen if t not in set(exclude)]
    if not chosen:
        raise PlayError("--topics: nothing left to play")
    start = check_seconds(start or 0.0, "--start", allow_zero=True)
    duration = check_seconds(duration, "--duration", allow_zero=False)
    first, last = reader.start_ns, reader.end_ns
    begin = first + round(start * 1e9)
    if begin > last:
        raise PlayError(f"--start = {start:g} s is beyond the bag's end: its messages span "
                        f"0 .. {(last - first) * 1e-9:.6g} s")
    end = last if duration is None else min(last, begin + round(duration * 1e9))
    return Selection(tuple(chosen), begin, end)


def check_types(reader: BagReader, topics) -> dict:
    """topic -> message class; an unknown type -> PlayError naming topic and type."""
    out = {}
    for t in topics:
        type_str = reader.topics[t].type
        try:
            out[t] = message_class(type_str)
        except BagError as exc:
            raise PlayError(f"topic {t}: cannot play type {type_str!r} "
                            f"({str(exc).split(': ', 1)[-1]})") from None
    return out


def ordered(reader: BagReader, sel: Selection, window_ns: int = REORDER_NS, *,
            full: bool = False) -> Iterator[tuple]:
    """``(topic, log_ns, data)`` of the selection in log-time order (ties in file order);
    ``full``: ``(topic, log_ns, (publish_ns, sequence, data))``, all of a record (replay
    copies it)."""
    heap: list = []
    newest = -1
    i = 0
    for topic, log, pub, seq, data in reader.records(list(sel.topics)):
        if log < sel.begin_ns or log > sel.end_ns:
            continue
        heapq.heappush(heap, (log, i, topic, (pub, seq, data) if full else data))
        i += 1
        if log > newest:
            newest = log
        while heap and heap[0][0] <= newest - window_ns:
            log0, _, t0, d0 = heapq.heappop(heap)
            yield t0, log0, d0
    while heap:
        log0, _, t0, d0 = heapq.heappop(heap)
        yield t0, log0, d0


class Pacer:
    """Bag time -> wall time at ``rate``: ``due(log_ns)`` is the monotonic time
    message ``log_ns`` goes out; ``now_bag()`` the bag time being played now."""

    def __init__(self, begin_ns: int, rate: float, clock=None):
        self.begin_ns, self.rate = begin_ns, float(rate)
        self._clock = clock = clock or time.monotonic
        self.wall0 = clock()

    def due(self, log_ns: int) -> float:
        return self.wall0 + (log_ns - self.begin_ns) * 1e-9 / self.rate

    def now_bag(self) -> int:
        return self.begin_ns + int((self._clock() - self.wall0) * self.rate * 1e9)


# ------------------------------------------------------------------ QoS
def qos_from_profiles(profiles: list, default_depth: int | None = None):
    """The rclpy QoSProfile a player offers for a topic recorded with ``profiles``."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    from rov_description.ros_params import TOPIC_DEPTH

    depth = default_depth or TOPIC_DEPTH
    named = [p["depth"] for p in profiles if p["history"] == "keep_last" and p["depth"] > 0]
    if named:
        depth = max(named)
    rel = {p["reliability"] for p in profiles}
    dur = {p["durability"] for p in profiles}
    live = {p["liveliness"] for p in profiles}
    reliability = (ReliabilityPolicy.BEST_EFFORT if "best_effort" in rel
                   else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if dur == {"transient_local"}
                  else DurabilityPolicy.VOLATILE)
    liveliness = (LivelinessPolicy.MANUAL_BY_TOPIC if live == {"manual_by_topic"}
                  else LivelinessPolicy.AUTOMATIC)
    q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                   durability=durability, liveliness=liveliness)

    def finite(key):  # the shortest finite, non-zero duration offered, else None
        vals = [p[key]["sec"] * 1_000_000_000 + p[key]["nsec"] for p in profiles]
        vals = [v for v in vals if 0 < v < 9223372036854775807]
        return Duration(nanoseconds=min(vals)) if vals else None

    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        d = finite(key)
        if d is not None:
            setattr(q, key, d)
    return q


# ------------------------------------------------------------------ the player
class Player:
    """Publish a selection of a bag on ``node`` (one publisher per topic)."""

    def __init__(self, node, reader: BagReader, sel: Selection, *, rate: float = 1.0,
                 clock_hz: float | None = None, tap=None):
        """``tap(topic, type, data)``: called after each publication (the live view's
        ``Bridge.offer``)."""
        self.node, self.reader, self.sel = node, reader, sel
        self.tap = tap
        self.types = {t: reader.topics[t].type for t in sel.topics}
        self.rate = float(rate)
        self.clock_hz = clock_hz
        classes = check_types(reader, sel.topics)
        self.publishers = {t: node.create_publisher(classes[t], t,
                                                    qos_from_profiles(reader.topics[t].qos))
                           for t in sel.topics}
        self.clock_pub = None
        if clock_hz:
            from rosgraph_msgs.msg import Clock
            from rov_description.ros_params import topic_qos
            self.clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, topic_qos())
        self.published = 0
        self.clocks = 0

    def wait_for_subscribers(self, stop=None, period: float = 0.05):
        """Until every played topic but /tf_static and /robot_description has a
        subscriber: those two hold one message each, which reaches a subscriber
        that comes later (latched), and a viewer may never come. The paths are
        latched too but hold a message per second of the run, of which a later
        subscriber would get only the newest, so they are waited for."""
        from rov_bringup.experiment.scene import ROBOT_DESCRIPTION, TF_STATIC
        pubs = [p for t, p in self.publishers.items() if t not in (TF_STATIC, ROBOT_DESCRIPTION)]
        while any(p.get_subscription_count() == 0 for p in pubs):
            if stop is not None and stop():
                return
            time.sleep(period)

    def _publish_clock(self, ns: int):
        from rosgraph_msgs.msg import Clock
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(max(ns, 0), 1_000_000_000)
        self.clock_pub.publish(c)
        self.clocks += 1

    def play_once(self) -> int:
        """One pass over the selection, paced; -> messages published."""
        import itertools
        sel = self.sel
        # the first message before the clock starts: the reader's re-ordering buffer
        # reads REORDER_NS of log time ahead, which must not make the start late
        stream = ordered(self.reader, sel)
        first = next(stream, None)
        stream = itertools.chain([first] if first is not None else [], stream)
        self.pacer = pacer = Pacer(sel.begin_ns, self.rate)
        period = 1.0 / self.clock_hz if self.clock_pub else None
        next_tick = math.inf
        if period:
            self._publish_clock(sel.begin_ns)
            next_tick = pacer.wall0 + period
        pubs, tap, types = self.publishers, self.tap, self.types
        n = 0
        sleep, mono = time.sleep, time.monotonic
        for topic, log, data in stream:
            due = pacer.due(log)
            while True:
                now = mono()
                if now >= next_tick:
                    self._publish_clock(min(pacer.now_bag(), sel.end_ns))
                    next_tick += period * max(1, math.floor((now - next_tick) / period) + 1)
                    continue
                if now >= due:
                    break
                sleep(min(due, next_tick) - now)
            pubs[topic].publish(data)
            if tap is not None:
                tap(topic, types[topic], data)
            n += 1
            self.published += 1
        if period:  # wait out the selection's tail, then the final clock
            while mono() < pacer.due(sel.end_ns):
                now = mono()
                if now >= next_tick:
                    self._publish_clock(min(pacer.now_bag(), sel.end_ns))
                    next_tick += period
                sleep(max(0.0, min(pacer.due(sel.end_ns), next_tick) - mono()))
            self._publish_clock(sel.end_ns)
        return n

    def wait_acked(self, timeout_s: float = 5.0) -> bool:
        from rclpy.duration import Duration
        ok = True
        pubs = list(self.publishers.values()) + ([self.clock_pub] if self.clock_pub else [])
        for p in pubs:
            ok = p.wait_for_all_acked(Duration(seconds=timeout_s)) and ok
        return ok
