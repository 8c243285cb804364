"""The bridge process: a Foxglove WebSocket server (``foxglove-sdk``) that
shows the ROV graph (``LiveView``: the raw topics with the run's /tf,
/tf_static, /robot_description and paths, the run's clock), fed from the graph in its domain (``serve``, source ``dds``) or
from frames on its stdin (``serve_pipe``, source ``pipe``). Started by
``live.bridge.start_bridge`` as ``python -m rov_bringup.live.server``; the
channels it serves are listed in live/bridge.py's docstring."""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time

from rov_bringup.live.bridge import (DEFAULT_PORT, DESCRIPTION_PERIOD, LIVE_TOPICS, PIPE_FRAME,
                                     RATE_HZ, READY_LINE, port_number)


#: the run's latched topics (experiment/scene.py): kept and sent again every
#: DESCRIPTION_PERIOD s, since a Foxglove server has no history for a viewer
#: that connects later
LATCHED = ("/tf_static", "/robot_description")
#: sent again like the latched ones, with their own stamps: each path message is
#: the whole trail (experiment/scene.py), and the last one stays on screen
RESENT = (*LATCHED, "/rov/path", "/rov/reference_path")
#: at most one time message per this many wall seconds
TIME_PERIOD = 0.05


class LiveView:
    """The Foxglove side: channels, and what each graph topic becomes.

    The server advertises the ``time`` capability and broadcasts the run's
    clock: the stamp of the newest message forwarded (sim time in a lockstep
    run, the wall clock on a vehicle), at most every ``TIME_PERIOD`` s, so a
    viewer's plots by header stamp show the run where its clock is."""

    def __init__(self, port: int, host: str = "127.0.0.1"):
        import foxglove
        from foxglove.websocket import Capability
        self._foxglove = foxglove
        self.server = foxglove.start_server(name="rov_ptsmc", host=host, port=port,
                                            capabilities=[Capability.Time])
        self.port = self.server.port
        self.raw: dict = {}
        self._last_desc = -math.inf
        self._latched: dict = {}   # topic -> (bytes, stamp)
        self.time_ns = None
        self._last_time_sent = -math.inf
        self.times_sent = 0

    def _raw_channel(self, topic: str, type_str: str):
        from rov_bringup.bag.schema import ros2msg_schema
        ch = self._foxglove.Channel(topic, message_encoding="cdr", schema=self._foxglove.Schema(
            name=type_str, encoding="ros2msg", data=ros2msg_schema(type_str).encode()))
        self.raw[topic] = ch
        return ch

    def add_topic(self, topic: str, type_str: str) -> None:
        if topic not in self.raw:
            self._raw_channel(topic, type_str)

    def tick(self, now: float) -> None:
        if now - self._last_desc >= DESCRIPTION_PERIOD:
            self._last_desc = now
            for topic, (data, stamp) in self._latched.items():
                self.raw[topic].log(data, log_time=stamp)

    def _clock(self, stamp: int, now: float) -> None:
        if self.time_ns is None or stamp > self.time_ns:
            self.time_ns = stamp
        if now - self._last_time_sent >= TIME_PERIOD:
            self._last_time_sent = now
            self.server.broadcast_time(int(self.time_ns))
            self.times_sent += 1

    def forward(self, topic: str, data: bytes, now: float) -> None:
        ch = self.raw[topic]
        stamp = _stamp_of(data, 8 if topic in ("/tf", "/tf_static") else 4)
        if topic in LATCHED:   # no stamp of its own (String) or the start's
            stamp = self.time_ns if self.time_ns is not None else stamp
        else:
            self._clock(stamp, now)
        if topic in RESENT:
            self._latched[topic] = (bytes(data), stamp)
        ch.log(bytes(data), log_time=stamp)

    def stop(self):
        self.server.stop()


def _stamp_of(data, at: int = 4) -> int:
    """The builtin_interfaces/Time at byte ``at`` of a stamped CDR message (ns;
    8: a TFMessage's first transform), or now."""
    import struct
    if len(data) >= at + 8:
        sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, at)
        if sec >= 0:
            return sec * 1_000_000_000 + nsec
    return time.time_ns()


def serve(port: int, rate: float = RATE_HZ, stop: threading.Event | None = None) -> None:
    """The bridge's loop: subscribe, take the newest sample of each topic every
    ``1/rate`` s, forward it; until ``stop`` is set or SIGINT/SIGTERM."""
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from rov_bringup.bag.errors import BagError
    from rov_bringup.bag.reader import message_class

    stop = stop or threading.Event()
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("rov_foxglove_bridge", context=ctx, start_parameter_services=False)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    # the latched topics and the paths as published (experiment/scene.py), so a late
    # bridge gets them
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    view = LiveView(port)
    print(f"{READY_LINE} ws://127.0.0.1:{view.port} (rate {rate:g} Hz)", flush=True)
    subs: dict = {}

    def subscribe(topic, type_str):
        try:
            cls = message_class(type_str)
        except BagError as exc:
            print(f"not shown: {topic}: {exc}", flush=True)
            subs[topic] = None
            return
        view.add_topic(topic, type_str)
        q = latched if topic in RESENT else qos
        subs[topic] = node.create_subscription(cls, topic, lambda _m: None, q, raw=True)

    for topic, type_str in LIVE_TOPICS.items():
        if type_str is not None:
            subscribe(topic, type_str)
    period = 1.0 / rate
    last_graph = -math.inf
    try:
        while not stop.is_set() and ctx.ok():
            now = time.monotonic()
            if now - last_graph > 1.0:  # topics of unknown type, once they appear
                last_graph = now
                pending = [t for t, ty in LIVE_TOPICS.items() if ty is None and t not in subs]
                if pending:
                    for name, types in node.get_topic_names_and_types():
                        if name in pending and types:
                            subscribe(name, types[0])
            view.tick(now)
            for topic, sub in subs.items():
                if sub is None:
                    continue
                got = newest = None
                while True:  # keep_last 1: at most one queued, take until empty
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    newest = got[0]
                if newest is not None:
                    view.forward(topic, newest, now)
            time.sleep(max(0.0, period - (time.monotonic() - now)))
    finally:
        view.stop()
        node.destroy_node()
        try:
            rclpy.shutdown(context=ctx)
        except Exception:  # noqa: BLE001
            pass


def serve_pipe(port: int, stop: threading.Event | None = None, stream=None) -> None:
    """The bridge fed through stdin (``Bridge.offer`` frames) instead of DDS: no
    ROS endpoint at all; the feeder decimates. Ends at EOF, SIGINT or SIGTERM."""
    import select as _select
    stop = stop or threading.Event()
    stream = stream or sys.stdin.buffer
    fd = stream.fileno()
    view = LiveView(port)
    print(f"{READY_LINE} ws://127.0.0.1:{view.port} (fed by the recorder or player)", flush=True)
    skip = {"/clock"}
    buf = b""
    try:
        while not stop.is_set():
            now = time.monotonic()
            view.tick(now)
            ready, _, _ = _select.select([fd], [], [], 0.2)
            if not ready:
                continue
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return  # the feeder closed the pipe
            buf += chunk
            while len(buf) >= PIPE_FRAME.size:
                nt, ny, nd = PIPE_FRAME.unpack_from(buf, 0)
                end = PIPE_FRAME.size + nt + ny + nd
                if len(buf) < end:
                    break
                topic = buf[PIPE_FRAME.size:PIPE_FRAME.size + nt].decode()
                type_str = buf[PIPE_FRAME.size + nt:PIPE_FRAME.size + nt + ny].decode()
                data = buf[PIPE_FRAME.size + nt + ny:end]
                buf = buf[end:]
                if topic in skip:
                    continue
                if topic not in view.raw:
                    try:
                        view.add_topic(topic, type_str)
                    except Exception as exc:  # noqa: BLE001 - a type without schema here
                        print(f"not shown: {topic} ({type_str}): {exc}", flush=True)
                        skip.add(topic)
                        continue
                view.forward(topic, data, now)
    finally:
        view.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rov_bringup.live.server",
                                 description="Foxglove WebSocket bridge of the ROV graph")
    ap.add_argument("--port", type=port_number, default=DEFAULT_PORT)
    ap.add_argument("--rate", type=float, default=RATE_HZ, help="Hz, forwarded samples per topic")
    ap.add_argument("--source", choices=("dds", "pipe"), default="dds",
                    help="dds: subscribe to the graph of this ROS_DOMAIN_ID (default); pipe: "
                         "read frames from stdin (rov-bringup run/play --foxglove)")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.rate) and args.rate > 0):
        print(f"rov-bringup: error: --rate = {args.rate}: must be > 0 Hz", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        if args.source == "pipe":
            serve_pipe(args.port, stop)
        else:
            serve(args.port, args.rate, stop)
    except RuntimeError as exc:  # e.g. the port is in use
        print(f"rov-bringup: error: foxglove server on port {args.port}: {exc}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
