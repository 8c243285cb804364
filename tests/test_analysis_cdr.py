"""The analysis's vectorised CDR decoders against rclpy's deserialize_message."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from rov_bringup.analysis import cdr

DOFS = ["x", "y", "z", "roll", "pitch", "yaw"]


def _odom(rng, frame, child):
    from nav_msgs.msg import Odometry
    m = Odometry()
    m.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    m.header.stamp.nanosec = int(rng.integers(0, 10**9))
    m.header.frame_id = frame
    m.child_frame_id = child
    p = m.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in rng.normal(size=3))
    q = rng.normal(size=4)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in q)
    m.pose.covariance = [float(v) for v in rng.normal(size=36)]
    t = m.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in rng.normal(size=3))
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in rng.normal(size=3))
    return m


def test_odometry_matches_rclpy_over_mixed_layouts():
    rng = np.random.default_rng(1)
    frames = [("odom_ned", "base_link_frd"), ("odom", "base_link"), ("map", "base_link_fsd"),
              ("", "x")]
    msgs = [_odom(rng, *frames[i % len(frames)]) for i in range(40)]
    datas = [serialize_message(m) for m in msgs]
    d = cdr.decode_many(cdr.ODOMETRY, datas)
    assert d.valid.all() and not d.bad
    assert len(d.groups) >= len(frames)        # one group per layout
    st = d.stamp_ns()
    pos, ori = d.f64("position", 3), d.f64("orientation", 4)
    lin, ang = d.f64("linear", 3), d.f64("angular", 3)
    fr, ch = d.info("frame_id"), d.info("child_frame_id")
    for i, data in enumerate(datas):
        m = deserialize_message(data, type(msgs[0]))
        assert st[i] == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert fr[i] == m.header.frame_id and ch[i] == m.child_frame_id
        p, o = m.pose.pose.position, m.pose.pose.orientation
        assert pos[i].tolist() == [p.x, p.y, p.z]
        assert ori[i].tolist() == [o.x, o.y, o.z, o.w]
        tl, ta = m.twist.twist.linear, m.twist.twist.angular
        assert lin[i].tolist() == [tl.x, tl.y, tl.z]
        assert ang[i].tolist() == [ta.x, ta.y, ta.z]


def test_same_length_different_frame_ids_are_told_apart():
    """'odom' and 'map_' have the same length: the layout check compares the
    string bytes too, so each row keeps its own frame id."""
    rng = np.random.default_rng(2)
    msgs = [_odom(rng, "odom" if i % 2 else "map_", "base_link") for i in range(10)]
    d = cdr.decode_many(cdr.ODOMETRY, [serialize_message(m) for m in msgs])
    assert d.info("frame_id").tolist() == [m.header.frame_id for m in msgs]


def test_wrench_and_clock_match_rclpy():
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    rng = np.random.default_rng(3)
    ws, cs = [], []
    for i in range(25):
        w = WrenchStamped()
        w.header.stamp.sec, w.header.stamp.nanosec = i, 1000 * i
        w.header.frame_id = "base_link_frd" if i % 3 else "base_link"
        v = rng.normal(size=6)
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(x) for x in v[:3])
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (float(x) for x in v[3:])
        ws.append(w)
        c = Clock()
        c.clock.sec, c.clock.nanosec = 7 * i, 999_999_999 - i
        cs.append(c)
    d = cdr.decode_many(cdr.WRENCH_STAMPED, [serialize_message(w) for w in ws])
    f, tq = d.f64("force", 3), d.f64("torque", 3)
    for i, w in enumerate(ws):
        assert f[i].tolist() == [w.wrench.force.x, w.wrench.force.y, w.wrench.force.z]
        assert tq[i].tolist() == [w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z]
        assert d.info("frame_id")[i] == w.header.frame_id
    dc = cdr.decode_many(cdr.CLOCK, [serialize_message(c) for c in cs])
    assert dc.stamp_ns().tolist() == [c.clock.sec * 10**9 + c.clock.nanosec for c in cs]


def test_big_endian_clock():
    """Encapsulation 00 00 = big-endian CDR (rclpy writes little endian only,
    so this message is built by hand)."""
    data = b"\x00\x00\x00\x00" + struct.pack(">iI", 12, 345)
    d = cdr.decode_many(cdr.CLOCK, [data])
    assert d.stamp_ns().tolist() == [12 * 10**9 + 345]


def test_joint_state_by_name_with_varying_names_and_empty_sequences():
    from sensor_msgs.msg import JointState
    rng = np.random.default_rng(4)
    names_a = [f"{q}.{d}" for q in ("e", "s") for d in DOFS] + ["saturated", "rejected"]
    names_b = ["rejected", "e.roll", "phase"]
    msgs = []
    for i in range(30):
        m = JointState()
        m.header.stamp.sec = i
        m.name = names_a if i % 4 else names_b
        m.position = [float(v) for v in rng.normal(size=len(m.name))]
        if i % 5 == 0:
            m.velocity = [1.0] * len(m.name)
        msgs.append(m)
    d = cdr.decode_many(cdr.JOINT_STATE, [serialize_message(m) for m in msgs])
    want = ("e.roll", "rejected", "phase", "saturated")
    v = d.named("position", "name", want)
    for i, m in enumerate(msgs):
        for j, n in enumerate(want):
            if n in m.name:
                assert v[i, j] == m.position[list(m.name).index(n)]
            else:
                assert np.isnan(v[i, j])
    vel = d.named("velocity", "name", ("e.x",))
    for i, m in enumerate(msgs):
        if i % 5 == 0 and "e.x" in m.name:
            assert vel[i, 0] == 1.0
        else:
            assert np.isnan(vel[i, 0])


def test_joint_trajectory_first_point_by_joint_name():
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    rng = np.random.default_rng(5)
    msgs = []
    for i in range(20):
        m = JointTrajectory()
        m.header.stamp.sec = i
        m.header.frame_id = "odom_ned"
        m.joint_names = DOFS if i % 2 else DOFS[::-1]
        pts = []
        for _ in range(1 + i % 2):
            p = JointTrajectoryPoint()
            p.positions = [float(v) for v in rng.normal(size=6)]
            p.velocities = [float(v) for v in rng.normal(size=6)]
            p.accelerations = [] if i % 3 == 0 else [float(v) for v in rng.normal(size=6)]
            p.effort = [1.0] if i % 4 == 0 else []
            p.time_from_start.sec = 3
            pts.append(p)
        m.points = pts
        msgs.append(m)
    empty = JointTrajectory()
    empty.joint_names = DOFS
    msgs.append(empty)
    d = cdr.decode_many(cdr.JOINT_TRAJECTORY, [serialize_message(m) for m in msgs])
    pos = d.named("positions", "joint_names", tuple(DOFS))
    vel = d.named("velocities", "joint_names", tuple(DOFS))
    acc = d.named("accelerations", "joint_names", tuple(DOFS))
    for i, m in enumerate(msgs[:-1]):
        names = list(m.joint_names)
        p = m.points[0]
        assert pos[i].tolist() == [p.positions[names.index(n)] for n in DOFS]
        assert vel[i].tolist() == [p.velocities[names.index(n)] for n in DOFS]
        if len(p.accelerations):
            assert acc[i].tolist() == [p.accelerations[names.index(n)] for n in DOFS]
        else:
            assert np.isnan(acc[i]).all()
    assert np.isnan(pos[-1]).all()            # no point: NaN, not garbage


def test_damaged_message_is_reported_and_the_rest_decoded():
    from geometry_msgs.msg import WrenchStamped
    good = []
    for i in range(5):
        w = WrenchStamped()
        w.header.frame_id = "base_link_frd"
        w.wrench.force.x = float(i)
        good.append(serialize_message(w))
    datas = good[:2] + [good[2][:30]] + good[3:] + [b"\x07\x01\x00\x00" + good[0][4:]]
    d = cdr.decode_many(cdr.WRENCH_STAMPED, datas)
    assert d.valid.tolist() == [True, True, False, True, True, False]
    reasons = dict(d.bad)
    assert "truncated" in reasons[2]
    assert "encapsulation" in reasons[5]
    f = d.f64("force", 3)[:, 0]
    assert f[[0, 1, 3, 4]].tolist() == [0.0, 1.0, 3.0, 4.0]


def test_unknown_type_is_refused_by_name():
    with pytest.raises(cdr.CdrError, match="geometry_msgs/msg/Twist"):
        cdr.walk("geometry_msgs/msg/Twist", b"\x00\x01\x00\x00")
