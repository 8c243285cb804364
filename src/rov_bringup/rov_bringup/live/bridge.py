"""Live view in Foxglove: a WebSocket server (``foxglove-sdk``) fed from the ROS graph.

``--foxglove [PORT]`` on ``run`` and ``play`` (``add_foxglove_argument``;
another command attaches it the same way) starts the *bridge*, a separate
process (``python -m rov_bringup.live.server``) serving ``ws://127.0.0.1:PORT`` with
the Foxglove WebSocket protocol (foxglove-sdk 0.30.3 names its subprotocol
``foxglove.sdk.v1``, the protocol known as ``foxglove.websocket.v1``; see
docs/bags.md). Open it in Foxglove with "Open connection" -> Foxglove
WebSocket, and import the layout ``rov_bringup/foxglove/rov_live.json``
(``layout_path()``).

Two sources feed the bridge:

* ``pipe`` (``run`` and ``play``): the process that records (the run's bag
  writer, via ``LiveTap``) or publishes (``play.Player``'s ``tap``) offers
  each message to ``Bridge.offer``, which sends at most ``rate`` samples per
  topic and second through the bridge's stdin. The graph gets no extra DDS
  endpoint, so the lockstep run is not touched beyond one time check per
  recorded message.
* ``dds`` (``start_bridge(port, env)``, or ``python -m rov_bringup.live.server
  --port PORT`` by hand): the bridge subscribes to the graph of its domain,
  best-effort keep_last 1 (the graph's reliable publishers never wait for
  it), and every ``1 / rate`` s takes the newest sample of each topic; for a
  graph nobody here records (a vehicle). It adds DDS endpoints, measured
  dearer than the pipe (docs/bags.md).

Deviation: live channels are decimated to ``RATE_HZ`` = 50 samples per topic
and second (plenty for a screen; a bag holds every step).

Channels served:

| channel | encoding, schema | from |
|---|---|---|
| `/rov/odom`, `/rov/reference`, `/rov/cmd_wrench`, `/rov/controller/state`, `/rov/thrusters` (once it appears, any importable type) | `cdr`, `ros2msg` (the recorded bytes and the bag's schema text) | the topic as published |
| `/tf`, `/tf_static`, `/robot_description`, `/rov/path`, `/rov/reference_path` | `cdr`, `ros2msg` | the run's own (experiment/scene.py: the vehicle's transforms, the fixed ones, the URDF, the vehicle's and the reference's paths as nav_msgs/Path), as recorded; the latched two and the paths sent again every `DESCRIPTION_PERIOD` s for viewers that connect later |

The server advertises ``time`` and broadcasts the run's clock (the newest
forwarded stamp, ``LiveView._clock``), so the viewer's plots by header stamp
are in view: live stamps are sim seconds from 0, which a viewer on its own
wall clock would place 56 years before its window.

The raw channels carry the same bytes the graph publishes, so the layout's
plots (message paths such as ``/rov/controller/state.position[0]``) work the
same on a live run and on a bag opened in Foxglove.

``benchmarks/bench_foxglove.py`` measures a lockstep run's steps/s with and
without the live view (and a viewer connected).
"""
from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

from rov_bringup.bag.schema import full_type
from rov_bringup.bag.writer import BagWriter

DEFAULT_PORT = 8765
RATE_HZ = 50.0
DESCRIPTION_PERIOD = 2.0  # s between robot description messages
#: topic -> type of the live view (None: whatever type the graph shows)
LIVE_TOPICS = {
    "/rov/odom": "nav_msgs/msg/Odometry",
    "/rov/reference": "trajectory_msgs/msg/JointTrajectory",
    "/rov/cmd_wrench": "geometry_msgs/msg/WrenchStamped",
    "/rov/controller/state": "sensor_msgs/msg/JointState",
    "/rov/thrusters": None,
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/rov/path": "nav_msgs/msg/Path",
    "/rov/reference_path": "nav_msgs/msg/Path",
}
READY_LINE = "foxglove bridge listening on"


def layout_path() -> Path:
    """The Foxglove layout shipped with the project."""
    return Path(__file__).resolve().parents[1] / "foxglove" / "rov_live.json"


def urdf_path() -> Path:
    import rov_description
    return Path(rov_description.__file__).with_name("urdf") / "bluerov2_heavy.urdf"


# ------------------------------------------------------------------ the CLI option
def port_number(text: str) -> int:
    try:
        p = int(text)
    except ValueError:
        p = -1
    if not 1 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: a TCP port must be an integer 1..65535")
    return p


def add_foxglove_argument(parser) -> None:
    """Add ``--foxglove [PORT]`` to an argparse parser (``args.foxglove``: None or a port)."""
    parser.add_argument("--foxglove", type=port_number, nargs="?", const=DEFAULT_PORT, default=None,
                        metavar="PORT",
                        help=f"serve a live view on ws://127.0.0.1:PORT for Foxglove (default "
                             f"{DEFAULT_PORT}); layout: {layout_path().name} (README)")


PIPE_FRAME = struct.Struct("<HHI")  # topic length, type length, data length; then the three


def check_port(port: int, host: str = "127.0.0.1") -> None:
    """ValueError (one line) when ``port`` cannot be listened on."""
    import socket
    with socket.socket() as sock:
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise ValueError(f"--foxglove {port}: cannot listen on {host}:{port} "
                             f"({exc.strerror or exc}); choose another port") from None


class Bridge:
    """Handle of a running bridge process. With ``source="pipe"``, ``offer(topic,
    type, data)`` feeds it: at most one sample per topic every ``1/rate`` s is
    written to its stdin (non-blocking; a sample that does not fit the pipe is
    dropped, never waited for), everything else returns after one time check."""

    def __init__(self, proc: subprocess.Popen, port: int, rate: float = RATE_HZ):
        self.proc, self.port = proc, port
        self.period = 1.0 / rate
        self._next: dict = {}
        self._fd = None
        self.offered = self.sent = self.dropped = 0
        if proc.stdin is not None:
            self._fd = proc.stdin.fileno()
            os.set_blocking(self._fd, False)

    def offer(self, topic: str, type_str: str, data, now: float | None = None) -> None:
        """Feed one message (the caller's hot path: cheap, never blocks, never raises
        for a bridge that went away)."""
        self.offered += 1
        now = time.monotonic() if now is None else now
        if now < self._next.get(topic, 0.0) or self._fd is None:
            return
        self._next[topic] = now + self.period
        t, ty = topic.encode(), type_str.encode()
        frame = PIPE_FRAME.pack(len(t), len(ty), len(data)) + t + ty + bytes(data)
        try:
            n = os.write(self._fd, frame)
        except BlockingIOError:
            self.dropped += 1
            return
        except (BrokenPipeError, OSError):
            self._fd = None
            return
        if n < len(frame):  # a partial frame: finish it (rare; blocking briefly)
            os.set_blocking(self._fd, True)
            try:
                os.write(self._fd, frame[n:])
            finally:
                os.set_blocking(self._fd, False)
        self.sent += 1

    def stop(self, timeout: float = 5.0) -> int:
        p = self.proc
        if p.stdin is not None:
            try:
                p.stdin.close()
            except OSError:
                pass
        from rov_bringup.experiment.outcome import interrupt_and_wait

        return interrupt_and_wait(p, timeout)


def start_bridge(port: int, env: dict | None = None, *, source: str = "dds",
                 rate: float | None = None, timeout: float = 30.0, log=None) -> Bridge:
    """Start the bridge process and wait until its server listens. ``source``:
    ``"dds"``, it subscribes to the graph of the environment ``env`` (its
    ROS_DOMAIN_ID; default this process's environment); ``"pipe"``, it is fed
    by ``Bridge.offer`` (no DDS at all). A port in use or a bridge that dies ->
    RuntimeError."""
    if source not in ("dds", "pipe"):
        raise ValueError(f"source = {source!r}: 'dds' or 'pipe'")
    env = dict(os.environ if env is None else env)
    env["PYTHONUNBUFFERED"] = "1"
    rate = RATE_HZ if rate is None else rate
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.live.server", "--port", str(port),
                          "--rate", str(rate), "--source", source], env=env,
                         stdin=subprocess.PIPE if source == "pipe" else subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    lines = []
    end = time.monotonic() + timeout
    ready = threading.Event()

    def pump():  # the bridge's output goes to ``log`` (default: our stderr)
        for line in p.stdout:
            if READY_LINE in line:
                ready.set()
            lines.append(line)
            out = log or sys.stderr
            try:
                out.write(f"[foxglove] {line}")
                out.flush()
            except (ValueError, OSError):
                pass

    threading.Thread(target=pump, name="foxglove-log", daemon=True).start()
    while not ready.wait(0.05):
        if p.poll() is not None or time.monotonic() > end:
            Bridge(p, port, rate).stop()
            tail = "".join(lines[-5:]).strip().splitlines()
            raise RuntimeError(f"the Foxglove bridge on port {port} did not start"
                               f"{': ' + tail[-1] if tail else ''}")
    return Bridge(p, port, rate)


class LiveTap:
    """The live view of one graph run at a time, handed to
    ``rov_bringup.graph.run.run_graph(tap=...)``, which calls ``watch`` once the
    run's domain is claimed, ``writer`` for its bag writer, and ``stop`` when
    the run ends.

    ``source="pipe"`` (what ``run --foxglove`` uses): the run's bag writer is a
    ``BagWriter`` whose ``write`` also offers each recorded message to a bridge
    fed through its stdin (``Bridge.offer``: one time check per message,
    ``rate`` samples per topic and second sent), so the live view adds no DDS
    endpoint to the graph. ``source="dds"``: a bridge subscribes in the run's
    domain (``watch(env)``, the environment of the run's nodes)."""

    def __init__(self, port: int, rate: float | None = None, source: str = "pipe"):
        if source not in ("dds", "pipe"):
            raise ValueError(f"source = {source!r}: 'dds' or 'pipe'")
        self.port, self.rate, self.source = port, rate, source
        self._bridge = None

    def watch(self, env: dict) -> None:
        if self.source == "dds":
            self._bridge = start_bridge(self.port, env, rate=self.rate)

    def writer(self, bag_dir) -> BagWriter:
        if self.source != "pipe":
            return BagWriter(bag_dir)
        return LiveBagWriter(bag_dir, bridge=start_bridge(self.port, source="pipe",
                                                           rate=self.rate))

    def stop(self) -> None:
        bridge, self._bridge = self._bridge, None
        if bridge is not None:
            bridge.stop()


def graph_tap(port: int | None, rate: float | None = None,
              source: str = "pipe") -> LiveTap | None:
    """``--foxglove [PORT]`` of ``run``: None without a port, else a ``LiveTap``
    whose port is checked now (a port in use: ExperimentError, one line)."""
    if port is None:
        return None
    from rov_bringup.experiment.spec import ExperimentError
    try:
        check_port(port)
    except ValueError as exc:
        raise ExperimentError(str(exc)) from None
    return LiveTap(port, rate, source)


class LiveBagWriter(BagWriter):
    """A BagWriter that also offers each message it writes to a live bridge
    (``Bridge.offer``), and stops the bridge when it closes."""

    def __init__(self, *a, bridge, **kw):
        self._live = bridge
        self._live_types = {}
        try:
            super().__init__(*a, **kw)
        except BaseException:
            bridge.stop()
            raise

    def add_topic(self, name, msg_type, *a, **kw):
        cid = super().add_topic(name, msg_type, *a, **kw)
        self._live_types[name] = full_type(msg_type)
        return cid

    def write(self, topic, data, *a, **kw):
        super().write(topic, data, *a, **kw)
        self._live.offer(topic, self._live_types.get(topic, ""), data)

    def close(self):
        try:
            super().close()
        finally:
            self._live.stop()
