"""CDR serialisation of the five message types of a run, without rclpy.

The batch engine writes millions of messages; building rclpy message objects
and calling ``serialize_message`` costs tens of microseconds each. These
types have fixed layouts once the frame ids and names are fixed, so each
message is one ``struct.pack`` of a precompiled format. The bytes are the
ones rclpy (Fast DDS, XCDR1 little endian) produces: tests/test_batch.py
compares them with ``rclpy.serialization.serialize_message``.

Layout rules used (OMG CDR, as Fast CDR writes ROS 2 messages): a 4-byte
encapsulation header ``00 01 00 00`` (CDR_LE), then the fields in order;
every primitive aligned to its own size relative to the end of the header;
a string is a uint32 length (with the NUL), its bytes and a NUL; a sequence
a uint32 count and its elements; fixed arrays have no count. (rclpy's
``serialize_message`` leaves a few uninitialised bytes after the last field
of types with sequences; these bytes are exact, as rosbags writes them.)
"""
from __future__ import annotations

import struct

import numpy as np

from rov_control.messages import DOFS, STATE_NAMES, STATE_QUANTITIES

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
    """Serialise the run's messages for fixed frame ids (``odom_ned``/``base_link_frd``)."""

    def __init__(self, world_frame: str = "odom_ned", body_frame: str = "base_link_frd"):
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
        w, x, y, z = np.asarray(quat_wxyz, dtype=float).tolist()
        return _HEADER + self._odom.pack(
            *self._time(t_ns), *self._odom_c1, *self._odom_c2,
            *np.asarray(pos, dtype=float).tolist(), x, y, z, w, *self._zeros36,
            *np.asarray(nu, dtype=float).tolist(), *self._zeros36)

    def wrench(self, t_ns: int, tau) -> bytes:
        return _HEADER + self._wrench.pack(*self._time(t_ns), *self._wrench_c,
                                           *np.asarray(tau, dtype=float).tolist())

    def reference(self, t_ns: int, ref) -> bytes:
        return _HEADER + self._ref.pack(
            *self._time(t_ns), *self._ref_c, len(DOFS), *self._ref_names, 1,
            6, *np.asarray(ref.eta_d, dtype=float).tolist(),
            6, *np.asarray(ref.eta_d_dot, dtype=float).tolist(),
            6, *np.asarray(ref.eta_d_ddot, dtype=float).tolist(), 0, 0, 0)

    def state(self, t_ns: int, out, rejected: int = 0) -> bytes:
        vals = np.concatenate([getattr(out, q) for q in STATE_QUANTITIES]).tolist()
        vals += [1.0 if out.saturated else 0.0, float(rejected)]
        return _HEADER + self._state.pack(
            *self._time(t_ns), *self._state_c, len(STATE_NAMES), *self._state_names,
            self._n_state, *vals, 0, 0)
