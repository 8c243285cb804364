"""Quaternions, ZYX Euler angles and the NED/FRD <-> ENU/FLU twins.

Quaternions are ``[w, x, y, z]`` (Hamilton), rotating body vectors into the
world frame. ROS messages store ``x, y, z, w``; convert at the message edge.

Frame ids (REP-103/105 and marine practice, see docs/interfaces.md):
world ``odom_ned`` (NED) / ``odom`` (ENU); body ``base_link_frd`` (FRD) /
``base_link`` (FLU).
"""
from __future__ import annotations

import math

import numpy as np

NED_WORLD_FRAMES = ("odom_ned", "map_ned", "world_ned")
ENU_WORLD_FRAMES = ("odom", "map", "world")
FRD_BODY_FRAMES = ("base_link_frd", "base_link_fsd")
FLU_BODY_FRAMES = ("base_link",)

_H = math.sqrt(0.5)
#: world NED -> ENU is a rotation by pi about (1, 1, 0)/sqrt 2
Q_ENU_NED = np.array([0.0, _H, _H, 0.0])
#: body FLU -> FRD is a rotation by pi about x
Q_FRD_FLU = np.array([0.0, 1.0, 0.0, 0.0])


def quat_mul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_normalize(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / math.sqrt(float(q @ q))


def quat_to_R(q) -> np.ndarray:
    """Rotation matrix (body -> world) of a unit quaternion [w x y z]."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def euler_to_quat(phi: float, theta: float, psi: float) -> np.ndarray:
    """Quaternion of R = Rz(psi) Ry(theta) Rx(phi) (ZYX, as Rzyx in model.py)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def quat_to_euler(q) -> tuple[float, float, float]:
    """Principal ZYX Euler angles: phi, psi in (-pi, pi], theta in [-pi/2, pi/2]."""
    w, x, y, z = q
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    theta = math.asin(s)
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return phi, theta, psi


def quat_angle_between(a, b) -> float:
    """Geodesic angle (rad, in [0, pi]) between two orientations."""
    d = abs(float(np.dot(quat_normalize(a), quat_normalize(b))))
    return 2.0 * math.acos(min(1.0, d))


# ---- NED/FRD <-> ENU/FLU -----------------------------------------------------
def ned_to_enu_vec(v) -> np.ndarray:
    """World vector NED -> ENU (also ENU -> NED: the map is its own inverse)."""
    return np.array([v[1], v[0], -v[2]])


def frd_to_flu_vec(v) -> np.ndarray:
    """Body vector FRD -> FLU (its own inverse)."""
    return np.array([v[0], -v[1], -v[2]])


def quat_ned_frd_to_enu_flu(q) -> np.ndarray:
    return quat_mul(quat_mul(Q_ENU_NED, q), Q_FRD_FLU)


# both fixed rotations are by pi, hence their own inverses (up to sign)
quat_enu_flu_to_ned_frd = quat_ned_frd_to_enu_flu


def world_convention(frame_id: str) -> str:
    """'ned' or 'enu' for a known world frame id; ValueError otherwise."""
    if frame_id in NED_WORLD_FRAMES:
        return "ned"
    if frame_id in ENU_WORLD_FRAMES:
        return "enu"
    raise ValueError(
        f"unknown world frame id {frame_id!r}: expected one of "
        f"{', '.join(NED_WORLD_FRAMES + ENU_WORLD_FRAMES)}")


def body_convention(frame_id: str) -> str:
    """'frd' or 'flu' for a known body frame id; ValueError otherwise."""
    if frame_id in FRD_BODY_FRAMES:
        return "frd"
    if frame_id in FLU_BODY_FRAMES:
        return "flu"
    raise ValueError(
        f"unknown body frame id {frame_id!r}: expected one of "
        f"{', '.join(FRD_BODY_FRAMES + FLU_BODY_FRAMES)}")


def pose_to_ned_frd(position, quat, world: str, body: str):
    """Position and orientation of a body in (world, body) conventions -> NED/FRD."""
    p = np.asarray(position, dtype=float)
    q = np.asarray(quat, dtype=float)
    if world == "enu":
        p = ned_to_enu_vec(p)
        q = quat_mul(Q_ENU_NED, q)
    if body == "flu":
        q = quat_mul(q, Q_FRD_FLU)
    return p, q


def pose_from_ned_frd(position, quat, world: str, body: str):
    """Inverse of pose_to_ned_frd."""
    return pose_to_ned_frd(position, quat, world, body)


def twist_to_frd(v, body: str) -> np.ndarray:
    """Body twist [v(3), w(3)] in FLU or FRD -> FRD (its own inverse)."""
    v = np.asarray(v, dtype=float)
    if body == "flu":
        return np.concatenate([frd_to_flu_vec(v[:3]), frd_to_flu_vec(v[3:])])
    return v


wrench_to_frd = twist_to_frd
wrench_from_frd = twist_to_frd
twist_from_frd = twist_to_frd
