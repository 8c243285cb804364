"""The batch engine's struct-based CDR encoder writes what rclpy writes."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from rov_bringup.cdr import Encoder
from rov_control import messages as M

from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
rng = np.random.default_rng(7)


def _same(msg, data):
    """rclpy decodes our bytes to the same message, and they are byte for byte
    what the independent rosbags serializer writes for it (rclpy's own output
    cannot be compared bytewise: Fast CDR leaves padding uninitialised)."""
    back = deserialize_message(data, type(msg))
    assert back == msg
    typ = type(msg).__module__.split(".")[0] + "/msg/" + type(msg).__name__
    ours = TYPESTORE.deserialize_cdr(data, typ)   # strict: rejects trailing bytes
    assert TYPESTORE.serialize_cdr(ours, typ) == data
    assert len(serialize_message(msg)) >= len(data)


@pytest.mark.parametrize("t_ns", [0, 1_000_000, 12_345_678_901, 59_999_000_000])
def test_all_five_types(t_ns):
    enc = Encoder()
    c = Clock()
    c.clock = M.ns_to_time(t_ns)
    _same(c, enc.clock(t_ns))

    pos, q, nu = rng.normal(size=3), rng.normal(size=4), rng.normal(size=6)
    o = Odometry()
    o.header.stamp = M.ns_to_time(t_ns)
    o.header.frame_id, o.child_frame_id = "odom_ned", "base_link_frd"
    P, T = o.pose.pose, o.twist.twist
    P.position.x, P.position.y, P.position.z = pos
    P.orientation.w, P.orientation.x, P.orientation.y, P.orientation.z = q
    T.linear.x, T.linear.y, T.linear.z, T.angular.x, T.angular.y, T.angular.z = nu
    _same(o, enc.odometry(t_ns, pos, q, nu))

    tau = rng.normal(size=6) * 1e3
    _same(M.wrench_to_msg(t_ns, tau, "base_link_frd"), enc.wrench(t_ns, tau))

    ref = SimpleNamespace(eta_d=rng.normal(size=6), eta_d_dot=rng.normal(size=6),
                          eta_d_ddot=rng.normal(size=6))
    _same(M.reference_to_msg(t_ns, ref.eta_d, ref.eta_d_dot, ref.eta_d_ddot), enc.reference(t_ns, ref))

    out = SimpleNamespace(**{k: rng.normal(size=6) for k in M.STATE_QUANTITIES}, saturated=True)
    _same(M.state_to_msg(t_ns, out, 3, "base_link_frd"), enc.state(t_ns, out, 3))


def test_other_frame_ids():
    enc = Encoder("odom", "base_link")
    tau = np.arange(6.0)
    _same(M.wrench_to_msg(5, tau, "base_link"), enc.wrench(5, tau))
