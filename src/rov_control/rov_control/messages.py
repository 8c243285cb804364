"""Message <-> array conversions of the topic contract (docs/interfaces.md).

Kept apart from the nodes so the batch engine writes bit-identical messages.
Two forms: rclpy message objects (``*_to_msg`` / ``*_from_msg``, for tools and
tests) and raw CDR bytes (``run_encoder``, ``*_from_cdr``), which the nodes
use on their lockstep path (rov_description.cdr says why).
"""
from __future__ import annotations

import functools
import math
import struct

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from rov_description import cdr

DOFS = ("x", "y", "z", "roll", "pitch", "yaw")
#: per-DOF quantities of /rov/controller/state, in this order
STATE_QUANTITIES = ("e", "e_dot", "s", "reaching", "cv", "phase", "tau_raw")
STATE_NAMES = [f"{q}.{d}" for q in STATE_QUANTITIES for d in DOFS] + ["saturated", "rejected"]


def time_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def seconds_to_ns(t: float) -> int:
    """Sim time in s -> integer ns (rounded, so k * 1 ms maps to k * 1e6 ns)."""
    return int(round(t * 1e9))


def all_finite(*arrays) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


# ---- /rov/reference: trajectory_msgs/JointTrajectory ---------------------------
def reference_to_msg(stamp_ns: int, eta_d, eta_d_dot, eta_d_ddot, frame_id="odom_ned") -> JointTrajectory:
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = list(DOFS)
    pt = JointTrajectoryPoint()
    pt.positions = [float(v) for v in eta_d]
    pt.velocities = [float(v) for v in eta_d_dot]
    pt.accelerations = [float(v) for v in eta_d_ddot]
    msg.points = [pt]
    return msg


class MessageError(ValueError):
    """A message breaks the contract; the text says which field and why."""


class NonFiniteError(MessageError):
    """A well-formed message with NaN/Inf values; ``stamp_ns`` is its stamp."""

    def __init__(self, text: str, stamp_ns: int):
        super().__init__(text)
        self.stamp_ns = stamp_ns


class FrameError(MessageError):
    """A frame id that is not one of the accepted conventions (never guessed)."""


def reference_from_msg(msg: JointTrajectory):
    """-> (stamp_ns, eta_d, eta_d_dot, eta_d_ddot); MessageError if malformed."""
    if list(msg.joint_names) != list(DOFS):
        raise MessageError(f"reference joint_names must be {list(DOFS)}, got {list(msg.joint_names)}")
    if len(msg.points) != 1:
        raise MessageError(f"reference must carry exactly one point, got {len(msg.points)}")
    pt = msg.points[0]
    arrs = []
    for field in ("positions", "velocities", "accelerations"):
        a = np.array(getattr(pt, field), dtype=float)
        if a.shape != (6,):
            raise MessageError(f"reference points[0].{field} must have 6 values, got {a.size}")
        if not np.all(np.isfinite(a)):
            raise MessageError(f"reference points[0].{field} holds NaN/Inf")
        arrs.append(a)
    return time_to_ns(msg.header.stamp), arrs[0], arrs[1], arrs[2]


# ---- /rov/cmd_wrench ------------------------------------------------------------
def wrench_to_msg(stamp_ns: int, tau, frame_id: str) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in tau)
    return msg


def wrench_from_msg(msg: WrenchStamped) -> np.ndarray:
    f, m = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])


# ---- /rov/controller/state: sensor_msgs/JointState ---------------------------------
def state_to_msg(stamp_ns: int, out, rejected: int, frame_id: str = "") -> JointState:
    """ControlOutput -> JointState with name '<quantity>.<dof>' and values in position[]."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = STATE_NAMES
    vals = np.concatenate([np.asarray(getattr(out, q), dtype=float) for q in STATE_QUANTITIES])
    msg.position = vals.tolist() + [1.0 if out.saturated else 0.0, float(rejected)]
    return msg


# ---- /rov/odom: nav_msgs/Odometry -------------------------------------------------
def odometry_arrays(msg):
    """Odometry -> (stamp_ns, position, quat_wxyz, twist, world, body) as sent.

    MessageError for an unknown frame id (never guessed) or NaN/Inf values."""
    from rov_description import frames

    try:
        world = frames.world_convention(msg.header.frame_id)
        body = frames.body_convention(msg.child_frame_id)
    except ValueError as exc:
        raise FrameError(str(exc)) from None
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    t, w = msg.twist.twist.linear, msg.twist.twist.angular
    pos = np.array([p.x, p.y, p.z])
    quat = np.array([o.w, o.x, o.y, o.z])
    nu = np.array([t.x, t.y, t.z, w.x, w.y, w.z])
    if not all_finite(pos, quat, nu):
        raise MessageError("odometry holds NaN/Inf")
    return time_to_ns(msg.header.stamp), pos, quat, nu, world, body


def odometry_to_ned_frd(pos, quat, nu, world: str, body: str):
    """Odometry arrays in any accepted convention -> NED/FRD (pos, unit quat, nu).

    The one conversion the controller node and the batch engine share."""
    from rov_description import frames

    qn = float(quat @ quat)
    if not 0.5 < qn < 2.0:
        raise MessageError(f"orientation is not a unit quaternion (|q|^2 = {qn:.3g})")
    pos, quat = frames.pose_to_ned_frd(pos, quat / math.sqrt(qn), world, body)
    return pos, quat, frames.twist_to_frd(nu, body)


# ---- raw CDR (the nodes' path) ----------------------------------------------------
@functools.lru_cache(maxsize=16)
def run_encoder(world_frame: str = "odom_ned", body_frame: str = "base_link_frd") -> cdr.Encoder:
    """The CDR encoder of the contract's five types for these frame ids."""
    return cdr.Encoder(world_frame, body_frame, DOFS, STATE_NAMES)


def state_values(out, rejected: int) -> list:
    """ControlOutput -> the values of /rov/controller/state, in STATE_NAMES order."""
    vals = []
    for q in STATE_QUANTITIES:
        v = getattr(out, q)
        vals += v.tolist() if hasattr(v, "tolist") else list(v)
    return vals + [1.0 if out.saturated else 0.0, float(rejected)]


_ODOM = cdr.Decoder(cdr.ODOMETRY)
_REF = cdr.Decoder(cdr.JOINT_TRAJECTORY)
_WRENCH = cdr.Decoder(cdr.WRENCH_STAMPED)
_CLOCK = cdr.Decoder(cdr.CLOCK)


def _decode(dec, data, what):
    try:
        return dec.decode(data)
    except (cdr.CdrError, struct.error) as exc:
        raise MessageError(f"{what}: malformed CDR ({exc})") from None


def odometry_from_cdr(data: bytes):
    """CDR Odometry -> (stamp_ns, position, quat_wxyz, twist, world, body,
    frame_id, child_frame_id); the checks of ``odometry_arrays``."""
    from rov_description import frames

    v, info = _decode(_ODOM, data, "odometry")
    fid, cid = info["frame_id"], info["child_frame_id"]
    try:
        world = frames.world_convention(fid)
        body = frames.body_convention(cid)
    except ValueError as exc:
        raise FrameError(str(exc)) from None
    x, y, z, w = v["orientation"]
    pos = np.array(v["position"])
    quat = np.array((w, x, y, z))
    nu = np.array(v["linear"] + v["angular"])
    isf = math.isfinite
    if not all(isf(a) for a in (*v["position"], *v["orientation"], *v["linear"], *v["angular"])):
        raise NonFiniteError("odometry holds NaN/Inf", v["stamp"])
    return v["stamp"], pos, quat, nu, world, body, fid, cid


def reference_from_cdr(data: bytes):
    """CDR JointTrajectory -> (stamp_ns, eta_d, eta_d_dot, eta_d_ddot); the
    checks of ``reference_from_msg``."""
    v, info = _decode(_REF, data, "reference")
    if info["joint_names"] != DOFS:
        raise MessageError(f"reference joint_names must be {list(DOFS)}, "
                           f"got {list(info['joint_names'])}")
    if info["n_points"] != 1:
        raise MessageError(f"reference must carry exactly one point, got {info['n_points']}")
    arrs = []
    for field in ("positions", "velocities", "accelerations"):
        vals = v[field]
        if len(vals) != 6:
            raise MessageError(f"reference points[0].{field} must have 6 values, got {len(vals)}")
        if not all(map(math.isfinite, vals)):
            raise MessageError(f"reference points[0].{field} holds NaN/Inf")
        arrs.append(np.array(vals))
    return v["stamp"], arrs[0], arrs[1], arrs[2]


def wrench_from_cdr(data: bytes):
    """CDR WrenchStamped -> (stamp_ns, frame_id, (X, Y, Z, K, M, N))."""
    v, info = _decode(_WRENCH, data, "wrench")
    return v["stamp"], info["frame_id"], v["force"] + v["torque"]


def clock_from_cdr(data: bytes) -> int:
    """CDR rosgraph_msgs/Clock -> ns."""
    return _decode(_CLOCK, data, "clock")[0]["stamp"]
