"""The struct-based CDR encoder (nodes and batch engine) writes what rclpy writes."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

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
    enc = M.run_encoder()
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
    _same(M.state_to_msg(t_ns, out, 3, "base_link_frd"), enc.state(t_ns, M.state_values(out, 3)))


def test_other_frame_ids():
    enc = M.run_encoder("odom", "base_link")
    tau = np.arange(6.0)
    _same(M.wrench_to_msg(5, tau, "base_link"), enc.wrench(5, tau))


# ---- decoding (the nodes' raw subscriptions) ---------------------------------------
def _odom_msg(t_ns, pos, q, nu, world="odom_ned", body="base_link_frd"):
    o = Odometry()
    o.header.stamp = M.ns_to_time(t_ns)
    o.header.frame_id, o.child_frame_id = world, body
    P, T = o.pose.pose, o.twist.twist
    P.position.x, P.position.y, P.position.z = pos
    P.orientation.w, P.orientation.x, P.orientation.y, P.orientation.z = q
    T.linear.x, T.linear.y, T.linear.z, T.angular.x, T.angular.y, T.angular.z = nu
    o.pose.covariance = rng.normal(size=36)  # ignored, but must not shift anything
    return o


@pytest.mark.parametrize("world,body", [("odom_ned", "base_link_frd"), ("odom", "base_link"),
                                        ("map_ned", "base_link_frd"), ("map", "base_link")])
def test_odometry_from_cdr_matches_the_message_path(world, body):
    """rclpy-serialised odometry (any frame ids, so layouts differ) decodes to
    exactly what odometry_arrays reads from the message object; a stream with
    changing frame ids re-walks the layout instead of misreading it."""
    for t_ns in (0, 7_000_000, 3_000_000_001):
        pos, q, nu = rng.normal(size=3), rng.normal(size=4), rng.normal(size=6)
        q /= np.linalg.norm(q)
        msg = _odom_msg(t_ns, pos, q, nu, world, body)
        got = M.odometry_from_cdr(serialize_message(msg))
        want = M.odometry_arrays(msg)
        assert got[0] == want[0] == t_ns
        for a, b in zip(got[1:4], want[1:4]):
            assert np.array_equal(a, b)
        assert got[4:6] == want[4:6]
        assert got[6:] == (world, body)


def test_reference_and_wrench_and_clock_from_cdr():
    for t_ns in (0, 1_000_000, 12_345_678_901):
        a, b, c = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
        msg = M.reference_to_msg(t_ns, a, b, c)
        for data in (serialize_message(msg), M.run_encoder().reference(
                t_ns, SimpleNamespace(eta_d=a, eta_d_dot=b, eta_d_ddot=c))):
            got = M.reference_from_cdr(data)
            want = M.reference_from_msg(msg)
            assert got[0] == want[0] == t_ns
            for x, y in zip(got[1:], want[1:]):
                assert np.array_equal(x, y)
        tau = rng.normal(size=6) * 1e3
        assert M.wrench_from_cdr(serialize_message(M.wrench_to_msg(t_ns, tau, "base_link"))) == (
            t_ns, "base_link", tuple(tau.tolist()))
        ck = Clock()
        ck.clock = M.ns_to_time(t_ns)
        assert M.clock_from_cdr(serialize_message(ck)) == t_ns


def test_reference_from_cdr_refuses_what_the_message_path_refuses():
    good = M.reference_to_msg(0, np.zeros(6), np.zeros(6), np.zeros(6))
    bad_names = M.reference_to_msg(0, np.zeros(6), np.zeros(6), np.zeros(6))
    bad_names.joint_names = ["a", "b", "c", "d", "e", "f"]
    with pytest.raises(M.MessageError, match="joint_names"):
        M.reference_from_cdr(serialize_message(bad_names))
    two = M.reference_to_msg(0, np.zeros(6), np.zeros(6), np.zeros(6))
    two.points = [two.points[0], two.points[0]]
    with pytest.raises(M.MessageError, match="exactly one point"):
        M.reference_from_cdr(serialize_message(two))
    short = M.reference_to_msg(0, np.zeros(6), np.zeros(6), np.zeros(6))
    short.points[0].velocities = [0.0] * 5
    with pytest.raises(M.MessageError, match="velocities must have 6"):
        M.reference_from_cdr(serialize_message(short))
    nan = M.reference_to_msg(0, np.zeros(6), np.full(6, np.nan), np.zeros(6))
    with pytest.raises(M.MessageError, match="NaN"):
        M.reference_from_cdr(serialize_message(nan))
    with pytest.raises(M.MessageError, match="malformed"):
        M.reference_from_cdr(serialize_message(good)[:40])


def test_odometry_from_cdr_refuses_bad_frames_nan_and_truncation():
    msg = _odom_msg(0, np.zeros(3), [1.0, 0, 0, 0], np.zeros(6), "world_xyz", "base_link_frd")
    with pytest.raises(M.FrameError):
        M.odometry_from_cdr(serialize_message(msg))
    msg = _odom_msg(0, [0.0, np.inf, 0.0], [1.0, 0, 0, 0], np.zeros(6))
    with pytest.raises(M.MessageError, match="NaN/Inf"):
        M.odometry_from_cdr(serialize_message(msg))
    data = serialize_message(_odom_msg(0, np.zeros(3), [1.0, 0, 0, 0], np.zeros(6)))
    with pytest.raises(M.MessageError, match="malformed"):
        M.odometry_from_cdr(data[:100])
