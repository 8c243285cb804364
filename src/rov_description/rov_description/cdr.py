"""CDR, the wire format of the run's five message types, without rclpy.

Why here: the simulator, the controller and trajectory nodes, the batch
engine and the analysis all read or write these bytes, and rov_description is
the one package every other one depends on. Building rclpy message objects
and converting them costs tens of microseconds per message (measured in the
lockstep loop: Python-side construction plus the C conversion made up about
a third of a node's time per step), so the nodes publish and subscribe raw
CDR and use this module, and the batch engine writes the same bytes.

CDR rules used (XCDR1 "plain CDR", what rmw_fastrtps writes): a 4-byte
encapsulation header (``00 01`` little endian, ``00 00`` big endian, then two
option bytes); every primitive aligned to its own size relative to the byte
after the header; ``string`` = uint32 length including the NUL, the bytes, the
NUL; ``sequence<T>`` = uint32 count then the elements (no alignment padding
when the count is 0); ``builtin_interfaces/Time`` = int32 sec, uint32 nanosec.
Padding bytes and bytes after the payload are unspecified (rmw leaves garbage
there) and are never compared.

* ``walk(type, data)``: the byte offset of every numeric field of one message
  and the spans (string bytes, length prefixes) that fix its layout.
* ``Decoder(type).decode(data)``: one message -> its fields; the layout of
  the previous message is reused when its spans are byte-equal (a stream of
  one publisher's messages has the same frame ids and names every time).
* ``Encoder``: the five types for fixed frame ids and names, one
  ``struct.pack`` of a precompiled format each. Bytes are what the
  independent rosbags serializer writes (tests/test_cdr.py); rclpy's own
  ``serialize_message`` leaves a few padding bytes uninitialised.
"""
from __future__ import annotations

import struct

#: ROS type names (as stored in a bag) this module decodes.
ODOMETRY = "nav_msgs/msg/Odometry"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
CLOCK = "rosgraph_msgs/msg/Clock"


class CdrError(ValueError):
    """A message's bytes do not hold the layout of its type."""


class _Cursor:
    """Walks one CDR message, recording offsets (relative to the buffer)."""

    __slots__ = ("buf", "pos", "end", "fmt", "spans")

    def __init__(self, buf: bytes):
        if len(buf) < 4:
            raise CdrError(f"message of {len(buf)} bytes is shorter than the CDR header")
        if buf[0] != 0 or buf[1] not in (0, 1):
            raise CdrError(f"unsupported CDR encapsulation {buf[:2].hex()} (expected 0000 or 0001)")
        self.buf = buf
        self.pos = 4
        self.end = len(buf)
        self.fmt = "<" if buf[1] == 1 else ">"
        self.spans: list[tuple[int, int]] = [(0, 2)]  # the encapsulation kind

    def align(self, n: int) -> None:
        r = (self.pos - 4) % n
        if r:
            self.pos += n - r

    def _need(self, n: int) -> None:
        if self.pos + n > self.end:
            raise CdrError(f"message truncated: need {n} bytes at offset {self.pos}, "
                           f"have {self.end - self.pos}")

    def u32(self, layout: bool = True) -> int:
        self.align(4)
        self._need(4)
        v = struct.unpack_from(self.fmt + "I", self.buf, self.pos)[0]
        if layout:
            self.spans.append((self.pos, self.pos + 4))
        self.pos += 4
        return v

    def time(self) -> int:
        """builtin_interfaces/Time -> offset of its 8 bytes."""
        self.align(4)
        self._need(8)
        off = self.pos
        self.pos += 8
        return off

    def string(self) -> str:
        n = self.u32()
        self._need(n)
        raw = self.buf[self.pos:self.pos + n]
        if n:
            self.spans.append((self.pos, self.pos + n))
        self.pos += n
        return raw[:-1].decode("utf-8", errors="replace") if n else ""

    def f64(self, n: int) -> int:
        """n doubles -> their offset."""
        if n == 0:
            return self.pos
        self.align(8)
        self._need(8 * n)
        off = self.pos
        self.pos += 8 * n
        return off

    def f64seq(self) -> tuple[int, int]:
        n = self.u32()
        return self.f64(n), n

    def strseq(self) -> list[str]:
        n = self.u32()
        if n > self.end:
            raise CdrError(f"sequence count {n} larger than the message")
        return [self.string() for _ in range(n)]


# ---- per-type layouts -------------------------------------------------------
# Each walker returns (layout, info): layout maps a field to (offset, count) of
# doubles (or the Time offset), info holds the strings of that message.

def _walk_header(c: _Cursor, lay: dict, info: dict) -> None:
    lay["stamp"] = c.time()
    info["frame_id"] = c.string()


def _walk_odometry(c: _Cursor):
    lay, info = {}, {}
    _walk_header(c, lay, info)
    info["child_frame_id"] = c.string()
    lay["position"] = (c.f64(3), 3)
    lay["orientation"] = (c.f64(4), 4)   # x y z w
    c.f64(36)                            # pose covariance
    lay["linear"] = (c.f64(3), 3)
    lay["angular"] = (c.f64(3), 3)
    c.f64(36)                            # twist covariance
    return lay, info


def _walk_wrench(c: _Cursor):
    lay, info = {}, {}
    _walk_header(c, lay, info)
    lay["force"] = (c.f64(3), 3)
    lay["torque"] = (c.f64(3), 3)
    return lay, info


def _walk_joint_state(c: _Cursor):
    lay, info = {}, {}
    _walk_header(c, lay, info)
    info["name"] = tuple(c.strseq())
    lay["position"] = c.f64seq()
    lay["velocity"] = c.f64seq()
    lay["effort"] = c.f64seq()
    return lay, info


def _walk_joint_trajectory(c: _Cursor):
    """Only the first point is decoded (the contract sends exactly one)."""
    lay, info = {}, {}
    _walk_header(c, lay, info)
    info["joint_names"] = tuple(c.strseq())
    npts = c.u32()
    info["n_points"] = npts
    if npts:
        lay["positions"] = c.f64seq()
        lay["velocities"] = c.f64seq()
        lay["accelerations"] = c.f64seq()
        c.f64seq()                       # effort
        c.time()                         # time_from_start
    return lay, info


def _walk_clock(c: _Cursor):
    return {"stamp": c.time()}, {}


_WALKERS = {
    ODOMETRY: _walk_odometry,
    WRENCH_STAMPED: _walk_wrench,
    JOINT_STATE: _walk_joint_state,
    JOINT_TRAJECTORY: _walk_joint_trajectory,
    CLOCK: _walk_clock,
}

SUPPORTED_TYPES = tuple(_WALKERS)


def walk(type_str: str, data: bytes):
    """Offsets and strings of one message: (layout, info, endian_fmt)."""
    try:
        walker = _WALKERS[type_str]
    except KeyError:
        raise CdrError(f"no CDR layout for type {type_str!r}; supported: "
                       f"{', '.join(SUPPORTED_TYPES)}") from None
    c = _Cursor(data)
    lay, info = walker(c)
    return lay, info, c.fmt, c.spans


class Decoder:
    """Decode messages of one type (``walk``'s types) one at a time.

    ``decode(data) -> (values, info)``: ``values`` maps each numeric field of
    the walker to a tuple of floats (``stamp`` to integer ns), ``info`` holds
    the strings (frame ids, names) and counts. The layout found for one
    message is reused for the next when its length and every layout span are
    byte-equal; otherwise the message is walked again. CdrError for bytes
    that do not hold the type."""

    def __init__(self, type_str: str):
        if type_str not in _WALKERS:
            raise CdrError(f"no CDR layout for type {type_str!r}; supported: "
                           f"{', '.join(SUPPORTED_TYPES)}")
        self.type = type_str
        self._cached = None  # (length, spans, span bytes, plan, info)

    def decode(self, data: bytes):
        c = self._cached
        if c is not None and len(data) == c[0] and all(
                data[a:b] == ref for (a, b), ref in zip(c[1], c[2])):
            plan, info = c[3], c[4]
        else:
            lay, info, fmt, spans = walk(self.type, data)
            plan = []
            for name, v in lay.items():
                if name == "stamp":
                    plan.append((name, struct.Struct(fmt + "iI"), v, True))
                else:
                    off, n = v
                    plan.append((name, struct.Struct(f"{fmt}{n}d"), off, False))
            self._cached = c = (len(data), spans, [data[a:b] for a, b in spans], plan, info)
        values = {}
        for name, st, off, is_stamp in plan:
            v = st.unpack_from(data, off)
            values[name] = v[0] * 1_000_000_000 + v[1] if is_stamp else v
        return values, info


def _floats(v) -> list:
    """A sequence of numbers (list, tuple, numpy array) as a list."""
    tolist = getattr(v, "tolist", None)
    return tolist() if tolist is not None else list(v)   # struct's 'd' takes ints too


_HEADER = b"\x00\x01\x00\x00"


class _Layout:
    """Builds a struct format plus constant chunks for one message type."""

    def __init__(self):
        self.fmt = ["<"]
        self.size = 0  # bytes after the encapsulation header

    def _align(self, n):
        pad = (-self.size) % n
        if pad:
            self.fmt.append(f"{pad}x")
            self.size += pad

    def prim(self, code, n=1):
        width = struct.calcsize("<" + code)
        self._align(width)
        self.fmt.append(f"{n}{code}" if n > 1 else code)
        self.size += width * n

    def const_bytes(self, data: bytes):
        self.fmt.append(f"{len(data)}s")
        self.size += len(data)
        return data

    def string(self, text: str):
        raw = text.encode() + b"\x00"
        self._align(4)
        self.fmt.append("I")
        self.size += 4
        consts = [len(raw), self.const_bytes(raw)]
        return consts

    def empty_f64_seq(self):
        """An empty float64[]: just its count (no padding: there is no element)."""
        self.prim("I")

    def header(self, frame_id: str):
        """std_msgs/Header: builtin_interfaces/Time stamp, then frame_id."""
        self.prim("i")
        self.prim("I")
        return self.string(frame_id)

    def compile(self):
        return struct.Struct("".join(self.fmt))


class Encoder:
    """Serialise the run's five message types for fixed frame ids and names.

    ``joint_names``: the reference's joint names (the six DOFs);
    ``state_names``: the controller state's names (its values are passed in
    that order to ``state``)."""

    def __init__(self, world_frame: str, body_frame: str, joint_names, state_names):
        DOFS, STATE_NAMES = tuple(joint_names), tuple(state_names)
        # rosgraph_msgs/Clock: Time clock
        lay = _Layout()
        lay.prim("i")
        lay.prim("I")
        self._clock = lay.compile()

        # nav_msgs/Odometry
        lay = _Layout()
        self._odom_c1 = lay.header(world_frame)
        self._odom_c2 = lay.string(body_frame)
        lay.prim("d", 7)    # position, orientation x y z w
        lay.prim("d", 36)   # pose covariance
        lay.prim("d", 6)    # twist linear, angular
        lay.prim("d", 36)   # twist covariance
        self._odom = lay.compile()
        self._zeros36 = (0.0,) * 36

        # geometry_msgs/WrenchStamped
        lay = _Layout()
        self._wrench_c = lay.header(body_frame)
        lay.prim("d", 6)
        self._wrench = lay.compile()

        # trajectory_msgs/JointTrajectory with one point
        lay = _Layout()
        self._ref_c = lay.header(world_frame)
        lay.prim("I")  # joint_names count
        self._n_joints = len(DOFS)
        self._ref_names = []
        for n in DOFS:
            self._ref_names += lay.string(n)
        lay.prim("I")  # points count
        for _ in range(3):  # positions, velocities, accelerations
            lay.prim("I")
            lay.prim("d", 6)
        lay.empty_f64_seq()  # effort
        lay.prim("i")  # time_from_start
        lay.prim("I")
        self._ref = lay.compile()

        # sensor_msgs/JointState
        lay = _Layout()
        self._state_c = lay.header(body_frame)
        lay.prim("I")
        self._state_names = []
        for n in STATE_NAMES:
            self._state_names += lay.string(n)
        lay.prim("I")
        lay.prim("d", len(STATE_NAMES))
        lay.empty_f64_seq()  # velocity
        lay.empty_f64_seq()  # effort
        self._state = lay.compile()
        self._n_state = len(STATE_NAMES)

    @staticmethod
    def _time(ns: int):
        return ns // 1_000_000_000, ns % 1_000_000_000

    def clock(self, t_ns: int) -> bytes:
        return _HEADER + self._clock.pack(*self._time(t_ns))

    def odometry(self, t_ns: int, pos, quat_wxyz, nu) -> bytes:
        w, x, y, z = _floats(quat_wxyz)
        return _HEADER + self._odom.pack(
            *self._time(t_ns), *self._odom_c1, *self._odom_c2,
            *_floats(pos), x, y, z, w, *self._zeros36, *_floats(nu), *self._zeros36)

    def wrench(self, t_ns: int, tau) -> bytes:
        return _HEADER + self._wrench.pack(*self._time(t_ns), *self._wrench_c, *_floats(tau))

    def reference(self, t_ns: int, ref) -> bytes:
        return _HEADER + self._ref.pack(
            *self._time(t_ns), *self._ref_c, self._n_joints, *self._ref_names, 1,
            6, *_floats(ref.eta_d), 6, *_floats(ref.eta_d_dot), 6, *_floats(ref.eta_d_ddot),
            0, 0, 0)

    def state(self, t_ns: int, vals) -> bytes:
        """vals: one float per state name, in order."""
        return _HEADER + self._state.pack(
            *self._time(t_ns), *self._state_c, self._n_state, *self._state_names,
            self._n_state, *vals, 0, 0)


class JointStateEncoder:
    """sensor_msgs/JointState for fixed names and frame id, with ``position`` and
    ``effort`` per name and an empty ``velocity`` (the thrusters' topic: commanded
    and realised force per thruster, docs/sim.md)."""

    def __init__(self, frame_id: str, names):
        names = tuple(names)
        lay = _Layout()
        self._c = lay.header(frame_id)
        lay.prim("I")
        self._names = []
        for n in names:
            self._names += lay.string(n)
        lay.prim("I")
        lay.prim("d", len(names))   # position
        lay.empty_f64_seq()         # velocity
        lay.prim("I")
        lay.prim("d", len(names))   # effort
        self._s = lay.compile()
        self._n = len(names)

    def encode(self, t_ns: int, position, effort) -> bytes:
        n = self._n
        return _HEADER + self._s.pack(
            t_ns // 1_000_000_000, t_ns % 1_000_000_000, *self._c, n, *self._names,
            n, *_floats(position), 0, n, *_floats(effort))
