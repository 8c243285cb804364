"""Message <-> array conversions of the topic contract (docs/interfaces.md).

Kept apart from the nodes so the batch engine writes bit-identical messages.
Two forms: rclpy message objects (``*_to_msg`` / ``*_from_msg``, for tools and
tests) and raw CDR bytes (``run_encoder``, ``*_from_cdr``), which the nodes
use on their lockstep path (rov_description.cdr says why).
"""
from __future__ import annotations

import functools
import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from rov_description import cdr, frames
from rov_description.kernels import njit
from rov_description.contract import BODY_FRAME, DOFS, STATE_NAMES, STATE_QUANTITIES, WORLD_FRAME  # noqa: F401



def time_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


# ---- /rov/reference: trajectory_msgs/JointTrajectory ---------------------------
def reference_to_msg(stamp_ns: int, eta_d, eta_d_dot, eta_d_ddot, frame_id=WORLD_FRAME) -> JointTrajectory:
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

    def __init__(self, text: str, stamp_ns: int, child_frame_id: str | None = None):
        super().__init__(text)
        self.stamp_ns = stamp_ns
        self.child_frame_id = child_frame_id  # the message's body frame (checked before the values)


class FrameError(MessageError):
    """A frame id that is not one of the accepted conventions (never guessed)."""


# ---- the contract's rules, one place for both forms (message objects, raw CDR) --------
def _conventions(frame_id: str, child_frame_id: str):
    """(world, body) conventions of an odometry's frame ids; FrameError if unknown."""
    try:
        return frames.world_convention(frame_id), frames.body_convention(child_frame_id)
    except ValueError as exc:
        raise FrameError(str(exc)) from None


def _odometry_checked(stamp_ns, position, orientation_wxyz, twist, child_frame_id):
    """Three arrays, or NonFiniteError (with the stamp and the body frame, for
    the held command) for NaN/Inf values."""
    vals = (*position, *orientation_wxyz, *twist)
    if not all(map(math.isfinite, vals)):
        raise NonFiniteError("odometry holds NaN/Inf", stamp_ns, child_frame_id)
    return np.array(position), np.array(orientation_wxyz), np.array(twist)


def _reference_checked(joint_names, n_points: int, positions, velocities, accelerations):
    """The reference's three vectors as arrays; MessageError naming the broken rule."""
    if tuple(joint_names) != DOFS:
        raise MessageError(f"reference joint_names must be {list(DOFS)}, got {list(joint_names)}")
    if n_points != 1:
        raise MessageError(f"reference must carry exactly one point, got {n_points}")
    arrs = []
    for field, vals in (("positions", positions), ("velocities", velocities),
                        ("accelerations", accelerations)):
        if len(vals) != 6:
            raise MessageError(f"reference points[0].{field} must have 6 values, got {len(vals)}")
        if not all(map(math.isfinite, vals)):
            raise MessageError(f"reference points[0].{field} holds NaN/Inf")
        arrs.append(np.array(vals, dtype=float))
    return arrs


def reference_frame_checked(frame_id: str) -> str:
    """The reference's header.frame_id: eta_d is NED / ZYX Euler (the paper's
    convention), so only a NED world frame is accepted; FrameError otherwise
    (an ENU ``odom`` reference used as NED would send the vehicle elsewhere)."""
    if frame_id not in frames.NED_WORLD_FRAMES:
        raise FrameError(f"reference header.frame_id {frame_id!r}: must be a NED world frame "
                         f"({', '.join(frames.NED_WORLD_FRAMES)}); eta_d is NED")
    return frame_id


def reference_from_msg(msg: JointTrajectory):
    """-> (stamp_ns, eta_d, eta_d_dot, eta_d_ddot); MessageError if malformed,
    FrameError if its frame is not NED."""
    reference_frame_checked(msg.header.frame_id)
    pt = msg.points[0] if len(msg.points) == 1 else None
    fields = [list(getattr(pt, f)) for f in ("positions", "velocities", "accelerations")] \
        if pt is not None else [[]] * 3
    return (time_to_ns(msg.header.stamp),
            *_reference_checked(msg.joint_names, len(msg.points), *fields))


# ---- /rov/cmd_wrench ------------------------------------------------------------
def wrench_to_msg(stamp_ns: int, tau, frame_id: str) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in tau)
    return msg


# ---- /rov/controller/state: sensor_msgs/JointState ---------------------------------
def state_to_msg(stamp_ns: int, out, rejected: int, frame_id: str = "") -> JointState:
    """ControlOutput -> JointState with name '<quantity>.<dof>' and values in position[]."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(STATE_NAMES)
    msg.position = state_values(out, rejected)
    return msg


# ---- /rov/odom: nav_msgs/Odometry -------------------------------------------------
def odometry_arrays(msg):
    """Odometry -> (stamp_ns, position, quat_wxyz, twist, world, body) as sent.

    FrameError for an unknown frame id (never guessed), NonFiniteError for NaN/Inf."""
    world, body = _conventions(msg.header.frame_id, msg.child_frame_id)
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    t, w = msg.twist.twist.linear, msg.twist.twist.angular
    stamp = time_to_ns(msg.header.stamp)
    pos, quat, nu = _odometry_checked(stamp, (p.x, p.y, p.z), (o.w, o.x, o.y, o.z),
                                      (t.x, t.y, t.z, w.x, w.y, w.z), msg.child_frame_id)
    return stamp, pos, quat, nu, world, body


#: | |q| - 1 | above this: the orientation is refused as not a unit quaternion.
#: A float32 quaternion normalised by the sender (MAVROS, ArduSub) is within
#: ~1e-7 of 1; 1e-3 leaves room for a sender that normalises loosely and refuses
#: a quaternion that is not a rotation (|q|^2 0.64..1.69, say).
QUAT_NORM_TOLERANCE = 1e-3


def odometry_to_ned_frd(pos, quat, nu, world: str, body: str):
    """Odometry arrays in any accepted convention -> NED/FRD (pos, unit quat, nu).

    The one conversion the controller node and the batch engine share."""
    w, x, y, z = quat.tolist()
    qn = w * w + x * x + y * y + z * z   # Python floats: an overflow is inf, no warning
    if not abs(math.sqrt(qn) - 1.0) <= QUAT_NORM_TOLERANCE:
        raise MessageError(f"orientation is not a unit quaternion (|q| = {math.sqrt(qn):.6g}, "
                           f"must be within {QUAT_NORM_TOLERANCE:g} of 1)")
    pos, quat = frames.pose_to_ned_frd(pos, quat / math.sqrt(qn), world, body)
    return pos, quat, frames.twist_to_frd(nu, body)


# ---- raw CDR (the nodes' path) ----------------------------------------------------
@functools.lru_cache(maxsize=16)
def run_encoder(world_frame: str = WORLD_FRAME, body_frame: str = BODY_FRAME,
                state_names: tuple = STATE_NAMES) -> cdr.Encoder:
    """The CDR encoder of the contract's five types for these frame ids (and the
    controller-state names: ``ControllerCore.state_names``, STATE_NAMES unless the
    core was asked for a plugin's extras)."""
    return cdr.Encoder(world_frame, body_frame, DOFS, tuple(state_names))


def state_row(out, rejected: int) -> np.ndarray:
    """ControlOutput -> the values of /rov/controller/state (STATE_NAMES order) as
    one array: the per-DOF quantities (contract.STATE_QUANTITIES), then saturated
    and rejected. The one definition of the row: the controller node publishes
    it, the batch engine records it (rov_control.core)."""
    row = np.empty(len(STATE_NAMES))
    _state_row(row, out.e, out.e_dot, out.s, out.reaching, out.cv, out.phase, out.tau_raw,
               1.0 if out.saturated else 0.0, float(rejected))
    return row


def state_values(out, rejected: int) -> list:
    """``state_row`` as a list of floats."""
    return state_row(out, rejected).tolist()


@njit(refcounts=False)
def _state_row(row, e, e_dot, s, reaching, cv, phase, tau_raw, saturated, rejected):
    """``state_row``, compiled (STATE_QUANTITIES in order, 6 values each)."""
    for j in range(6):
        row[j] = e[j]
        row[6 + j] = e_dot[j]
        row[12 + j] = s[j]
        row[18 + j] = reaching[j]
        row[24 + j] = cv[j]
        row[30 + j] = phase[j]
        row[36 + j] = tau_raw[j]
    row[42] = saturated
    row[43] = rejected


assert STATE_QUANTITIES == ("e", "e_dot", "s", "reaching", "cv", "phase", "tau_raw") \
    and len(STATE_NAMES) == 44, "_state_row writes this layout"


_ODOM = cdr.Decoder(cdr.ODOMETRY)
_REF = cdr.Decoder(cdr.JOINT_TRAJECTORY)
_WRENCH = cdr.Decoder(cdr.WRENCH_STAMPED)
_CLOCK = cdr.Decoder(cdr.CLOCK)


def _decode(dec, data, what):
    try:
        return dec.decode(data)
    except cdr.CdrError as exc:  # (the walker checks every length before reading)
        raise MessageError(f"{what}: malformed CDR ({exc})") from None


def odometry_from_cdr(data: bytes):
    """CDR Odometry -> (stamp_ns, position, quat_wxyz, twist, world, body,
    frame_id, child_frame_id); the checks of ``odometry_arrays``."""
    v, info = _decode(_ODOM, data, "odometry")
    fid, cid = info["frame_id"], info["child_frame_id"]
    world, body = _conventions(fid, cid)
    x, y, z, w = v["orientation"]
    pos, quat, nu = _odometry_checked(v["stamp"], v["position"], (w, x, y, z),
                                      v["linear"] + v["angular"], cid)
    return v["stamp"], pos, quat, nu, world, body, fid, cid


def reference_from_cdr(data: bytes):
    """CDR JointTrajectory -> (stamp_ns, eta_d, eta_d_dot, eta_d_ddot); the
    checks of ``reference_from_msg``."""
    v, info = _decode(_REF, data, "reference")
    reference_frame_checked(info["frame_id"])
    fields = [v.get(f, ()) for f in ("positions", "velocities", "accelerations")]
    return (v["stamp"], *_reference_checked(info["joint_names"], info["n_points"], *fields))


def wrench_from_cdr(data: bytes):
    """CDR WrenchStamped -> (stamp_ns, frame_id, (X, Y, Z, K, M, N))."""
    v, info = _decode(_WRENCH, data, "wrench")
    return v["stamp"], info["frame_id"], v["force"] + v["torque"]


def clock_from_cdr(data: bytes) -> int:
    """CDR rosgraph_msgs/Clock -> ns."""
    return _decode(_CLOCK, data, "clock")[0]["stamp"]
