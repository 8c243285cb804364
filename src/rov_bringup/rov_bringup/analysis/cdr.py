"""Vectorised decoding of the five fixed-layout messages a run's bag holds.

Why: ``rclpy.serialization.deserialize_message`` costs 15-40 us per message
(measured: Odometry 38 us, JointState 14 us, JointTrajectory 15 us,
WrenchStamped 16 us), so the four topics of a 60 s run at 1 kHz
(240 000 messages) take ~20 s per run before any analysis. These types have a
layout that only varies with the lengths of their strings and sequences, and
in a recorded run those lengths are the same message after message. So:

1. walk the CDR of *one* message with a cursor (``_Cursor``), which gives the
   byte offset of every numeric field and the spans that fix the layout
   (every string and sequence length prefix, and the string bytes themselves);
2. stack all messages of the same byte length into a 2-D ``uint8`` array and
   keep the rows whose layout spans equal the first row's (vectorised compare);
   those rows share every offset, so each field is one strided numpy view;
3. rows that differ are walked one by one (same cursor, still no rclpy).

CDR rules used (XCDR1 "plain CDR", what rmw_fastrtps writes): a 4-byte
encapsulation header (``00 01`` little endian, ``00 00`` big endian, then two
option bytes); every primitive aligned to its own size relative to the byte
after the header; ``string`` = uint32 length including the NUL, the bytes, the
NUL; ``sequence<T>`` = uint32 count then the elements (no alignment padding
when the count is 0); ``builtin_interfaces/Time`` = int32 sec, uint32 nanosec.
Padding bytes and bytes after the payload are unspecified (rmw leaves garbage
there) and are never compared. The decoders are tested field by field against
``deserialize_message`` (tests/test_analysis_cdr.py).
"""
from __future__ import annotations

import struct

import numpy as np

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


# ---- vectorised extraction --------------------------------------------------

def _rows_f64(A: np.ndarray, off: int, n: int, fmt: str) -> np.ndarray:
    if n == 0:
        return np.empty((A.shape[0], 0))
    return np.ascontiguousarray(A[:, off:off + 8 * n]).view(fmt + "f8").astype(float)


def _rows_stamp(A: np.ndarray, off: int, fmt: str) -> np.ndarray:
    raw = np.ascontiguousarray(A[:, off:off + 8])
    sec = raw[:, :4].copy().view(fmt + "i4")[:, 0].astype(np.int64)
    nsec = raw[:, 4:].copy().view(fmt + "u4")[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nsec


class Decoded:
    """Decoded columns of one topic; groups of rows share one layout.

    ``groups``: list of (row_indices, layout, info, fmt, A) where A holds the
    rows' bytes. Use the accessors below; they return arrays in message order.
    """

    def __init__(self, type_str: str, n: int):
        self.type = type_str
        self.n = n
        self.groups: list = []
        #: rows that could not be decoded: (index, reason); False in ``valid``
        self.bad: list[tuple[int, str]] = []
        self.valid = np.ones(n, dtype=bool)

    def stamp_ns(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=np.int64)
        for idx, lay, info, fmt, A in self.groups:
            out[idx] = _rows_stamp(A, lay["stamp"], fmt)
        return out

    def info(self, key: str) -> np.ndarray:
        """A string field per row (e.g. frame_id), as an object array."""
        out = np.full(self.n, None, dtype=object)
        for idx, lay, info, fmt, A in self.groups:
            out[idx] = info.get(key)
        return out

    def infos(self, key: str) -> list:
        """The distinct values of a string field, in first-seen order."""
        seen = []
        for _, _, info, _, _ in self.groups:
            v = info.get(key)
            if v not in seen:
                seen.append(v)
        return seen

    def f64(self, field: str, width: int) -> np.ndarray:
        """(n, width) doubles of a field; NaN where a row's field is shorter or absent."""
        out = np.full((self.n, width), np.nan)
        for idx, lay, info, fmt, A in self.groups:
            if field not in lay:
                continue
            off, cnt = lay[field]
            k = min(cnt, width)
            if k:
                out[idx, :k] = _rows_f64(A, off, cnt, fmt)[:, :k]
        return out

    def named(self, field: str, names_key: str, names: tuple) -> np.ndarray:
        """(n, len(names)) values of a sequence field addressed by a name list
        (JointState position by name, JointTrajectory positions by joint_names);
        NaN where a row lacks that name."""
        out = np.full((self.n, len(names)), np.nan)
        for idx, lay, info, fmt, A in self.groups:
            if field not in lay:
                continue
            off, cnt = lay[field]
            row_names = info.get(names_key, ())
            vals = _rows_f64(A, off, cnt, fmt)
            for j, nm in enumerate(names):
                try:
                    k = row_names.index(nm)
                except ValueError:
                    continue
                if k < cnt:
                    out[idx, j] = vals[:, k]
        return out


def decode_many(type_str: str, datas: list) -> Decoded:
    """Decode a list of CDR messages of one type (see the module docstring)."""
    n = len(datas)
    dec = Decoded(type_str, n)
    if n == 0:
        return dec
    datas = [d if isinstance(d, bytes) else bytes(d) for d in datas]
    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    uniq = np.unique(lengths)
    for L in uniq:
        if uniq.size == 1:
            idx_all = np.arange(n)
            blob = b"".join(datas)
        else:
            idx_all = np.flatnonzero(lengths == L)
            blob = b"".join([datas[i] for i in idx_all])
        A_all = np.frombuffer(blob, dtype=np.uint8).reshape(idx_all.size, int(L))
        pending = np.ones(idx_all.size, dtype=bool)
        while pending.any():
            rows = np.flatnonzero(pending)
            A = A_all if rows.size == idx_all.size else A_all[rows]
            try:
                lay, info, fmt, spans = walk(type_str, datas[idx_all[rows[0]]])
            except CdrError as exc:
                dec.bad.append((int(idx_all[rows[0]]), str(exc)))
                dec.valid[idx_all[rows[0]]] = False
                pending[rows[0]] = False
                continue
            # every byte that fixes the layout, compared in one go
            cols = np.concatenate([np.arange(a, b) for a, b in spans])
            ref = A[0, cols]
            same = (A[:, cols] == ref).all(axis=1)
            dec.groups.append((idx_all[rows[same]], lay, info, fmt,
                               A if same.all() else A[same]))
            pending[rows[same]] = False
    return dec
