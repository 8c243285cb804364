"""rov_sim.sim_node through a real ROS 2 graph (the node runs as a subprocess
in this test's domain; the test's own node answers in lockstep)."""
from __future__ import annotations

import json
import math
import signal
import time

import numpy as np
import pytest

from rov_description import load_vehicle
from rov_sim.plant import Disturbance, Plant, Uncertainty

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from rov_sim.sim_node import QOS, StartupError, build_config, PARAMS  # noqa: E402

NS = 1_000_000_000


def ros_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(ros_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def start_sim(procs, **params):
    args = ["--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={ros_value(v)}"]
    return procs.python("rov_sim.sim_node", *args)


class GraphTester:
    """In-process node: a command publisher, an odometry and /clock recorder."""

    def __init__(self, ctx, answer=None):
        self.node = Node("tester", context=ctx)
        self.pub = self.node.create_publisher(WrenchStamped, "/rov/cmd_wrench", QOS)
        self.odom = []   # (stamp_ns, pos, quat_wxyz, twist, frame ids)
        self.clock = []
        self.seen = set()
        self.answer = answer
        self.node.create_subscription(Odometry, "/rov/odom", self._on_odom, QOS)
        self.node.create_subscription(Clock, "/clock", lambda m: self.clock.append(
            m.clock.sec * NS + m.clock.nanosec), QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def _on_odom(self, m):
        ns = m.header.stamp.sec * NS + m.header.stamp.nanosec
        p, o = m.pose.pose.position, m.pose.pose.orientation
        tl, ta = m.twist.twist.linear, m.twist.twist.angular
        self.odom.append((ns, np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z]),
                          np.array([tl.x, tl.y, tl.z, ta.x, ta.y, ta.z]),
                          (m.header.frame_id, m.child_frame_id)))
        first = ns not in self.seen
        self.seen.add(ns)
        if self.answer is not None:
            for msg in self.answer(ns, first):
                self.pub.publish(msg)

    def spin_until(self, pred, timeout):
        end = time.monotonic() + timeout
        while not pred() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)
        return pred()

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


def wrench(ns, tau, frame="base_link_frd"):
    m = WrenchStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = ns // NS, ns % NS
    m.header.frame_id = frame
    f, t = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in tau)
    return m


def tau_seq(k):
    """An open-loop wrench sequence; axis 0 exceeds the thruster limit sometimes."""
    return [150.0 * math.sin(0.3 * k), 20.0 * math.cos(0.2 * k), -10.0 + k, 0.5, -0.3 * math.sin(k),
            0.2]


def unique_by_stamp(odom):
    out = {}
    for rec in odom:
        out.setdefault(rec[0], rec)
    return [out[k] for k in sorted(out)]


def assert_matches_plant(odom, plant, taus, n_sub, cp_ns):
    """Every published state equals the in-process plant fed the same wrenches."""
    states = unique_by_stamp(odom)
    assert len(states) == len(taus) + 1
    for k, (ns, pos, quat, nu, _) in enumerate(states):
        assert ns == k * cp_ns
        np.testing.assert_allclose(pos, plant.position, rtol=0, atol=1e-9)
        np.testing.assert_allclose(quat, plant.quaternion, rtol=0, atol=1e-9)
        np.testing.assert_allclose(nu, plant.nu, rtol=0, atol=1e-9)
        if k < len(taus):
            plant.step(taus[k], n_sub)


SIM = dict(vehicle="bluerov2_heavy_wu2018", dt=0.002, control_period=0.01,
           initial_eta=[1.0, 2.0, 3.0, 0.1, -0.2, 3.0], initial_nu=[0.1, 0.0, -0.1, 0.0, 0.2, 0.0],
           **{"uncertainty.dM": 0.1, "uncertainty.dD": -0.2, "uncertainty.dg": 0.05,
              "disturbance.constant": [1.0, 0.0, -2.0, 0.0, 0.1, 0.0],
              "disturbance.amplitude": [2.0, 1.0, 0.0, 0.1, 0.0, 0.0],
              "disturbance.frequency_hz": [1.0, 0.5, 0.0, 2.0, 0.0, 0.0],
              "disturbance.phase": [0.0, 1.0, 0.0, 0.5, 0.0, 0.0],
              "disturbance.current_ned": [0.2, -0.1, 0.05]},
           saturate=True)


def sim_plant():
    p = Plant(load_vehicle(SIM["vehicle"]), dt=SIM["dt"],
              uncertainty=Uncertainty(dM=0.1, dD=-0.2, dg=0.05),
              disturbance=Disturbance(**{k: SIM[f"disturbance.{k}"] for k in (
                  "constant", "amplitude", "frequency_hz", "phase", "current_ned")}),
              saturate=True)
    p.reset(SIM["initial_eta"], SIM["initial_nu"])
    return p


def test_open_loop_lockstep_matches_in_process_plant(procs, rclpy_context, tmp_path):
    stats = tmp_path / "stats.json"
    cp_ns = 10_000_000
    K = 30
    taus = [tau_seq(k) for k in range(K)]
    tester = GraphTester(rclpy_context, answer=lambda ns, first: [wrench(ns, taus[ns // cp_ns])]
                    if first and ns // cp_ns < K else [])
    try:
        p = start_sim(procs, **SIM, duration=K * 0.01, stats_file=str(stats))
        assert tester.spin_until(lambda: p.poll() is not None, 60), "sim did not finish"
        tester.spin_until(lambda: any(r[0] == K * cp_ns for r in tester.odom), 2)
        rc, out = procs.stop(p)
        assert rc == 0, out
        assert "duration reached" in out
    finally:
        tester.close()
    assert_matches_plant(tester.odom, sim_plant(), taus, n_sub=5, cp_ns=cp_ns)
    assert tester.odom[0][4] == ("odom_ned", "base_link_frd")
    # /clock published t_k for each state, before its odometry
    assert sorted(set(tester.clock)) == [k * cp_ns for k in range(K + 1)]
    s = json.loads(stats.read_text())
    assert s["exit"] == "duration_reached"
    assert s["final_time"] == pytest.approx(K * 0.01, abs=1e-12)
    assert s["published"]["/rov/odom"] == len(tester.odom)
    assert s["published"]["/clock"] == len(tester.clock)
    assert s["received"]["/rov/cmd_wrench"] == K and s["rejected"] == {}


def test_bad_commands_rejected_counted_never_integrated(procs, rclpy_context, tmp_path):
    stats = tmp_path / "stats.json"
    cp_ns, K = 10_000_000, 10
    good = [tau_seq(k) for k in range(K)]

    def answer(ns, first):
        k = ns // cp_ns
        if not first or k >= K:
            return []
        bad = [wrench(ns, [float("nan")] + good[k][1:]),
               wrench(ns, [0, 0, float("inf"), 0, 0, 0]),
               wrench(ns, [500, 0, 0, 0, 0, 0], frame="base_link"),   # wrong frame
               wrench(ns + cp_ns, [500, 0, 0, 0, 0, 0])]               # not the awaited stamp
        if k > 1:  # (ns - cp_ns is the last applied stamp: a duplicate, ignored)
            bad.append(wrench(ns - 2 * cp_ns, [500, 0, 0, 0, 0, 0]))   # from the past
        bad.append(b"\x00\x01\x00\x00\x07")                             # malformed CDR
        return bad + [wrench(ns, good[k]), wrench(ns, [900, 0, 0, 0, 0, 0])]  # + duplicate

    tester = GraphTester(rclpy_context, answer=answer)
    try:
        p = start_sim(procs, **SIM, duration=K * 0.01, stats_file=str(stats))
        assert tester.spin_until(lambda: p.poll() is not None, 60), "sim did not finish"
        rc, out = procs.stop(p)
        assert rc == 0, out
        assert "command rejected (non_finite)" in out  # warned (throttled)
    finally:
        tester.close()
    s = json.loads(stats.read_text())
    assert s["rejected"] == {"non_finite": 2 * K, "wrong_frame": K, "not_awaited_stamp": K,
                             "stamp_in_past": K - 2, "malformed": K}
    assert s["duplicates"] == K - 1  # the last one arrives after the run ended
    # only the good commands were integrated
    assert_matches_plant(tester.odom, sim_plant(), good, n_sub=5, cp_ns=cp_ns)


def test_republish_then_command_timeout(procs, rclpy_context, tmp_path):
    stats = tmp_path / "stats.json"
    tester = GraphTester(rclpy_context, answer=None)  # never answers
    try:
        p = start_sim(procs, startup_timeout=2.0, republish_period=0.2, stats_file=str(stats))
        assert tester.spin_until(lambda: p.poll() is not None, 30)
        rc, out = procs.stop(p)
    finally:
        tester.close()
    assert rc == 1
    assert "no command stamped 0.000000000 s" in out and "startup_timeout" in out
    stamps = [r[0] for r in tester.odom]
    assert len(stamps) >= 4 and set(stamps) == {0}  # the state re-published, never advanced
    s = json.loads(stats.read_text())
    assert s["exit"].startswith("error: no command") and s["published"]["/rov/odom"] == len(stamps)


def test_diverged_state_stops_with_time_and_command(procs, rclpy_context):
    tester = GraphTester(rclpy_context, answer=lambda ns, first: [wrench(ns, [1e300, 0, 0, 0, 0, 0])]
                    if first else [])
    try:
        p = start_sim(procs)
        assert tester.spin_until(lambda: p.poll() is not None, 30)
        rc, out = procs.stop(p)
    finally:
        tester.close()
    assert rc == 1
    assert "diverged at t = 0.001000 s" in out and "1e+300" in out


@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_real_time_holds_then_zeroes_command_and_exits_on_sigint(procs, rclpy_context, tmp_path):
    stats = tmp_path / "stats.json"
    tester = GraphTester(rclpy_context)
    try:
        p = start_sim(procs, lockstep=False, control_period=0.01, command_timeout=0.3,
                      stats_file=str(stats))
        assert tester.spin_until(lambda: len(tester.odom) > 5, 30), "no odometry"
        # the commands are sent once the simulator's subscription has matched the
        # tester's publisher (odometry flowing is the other direction's match)
        assert tester.spin_until(lambda: tester.pub.get_subscription_count() >= 1, 30)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:  # hold 20 N surge, 10 Hz
            tester.pub.publish(wrench(tester.node.get_clock().now().nanoseconds,
                                      [20, 0, 0, 0, 0, 0]))
            tester.spin_until(lambda: False, 0.1)
        u_on = tester.odom[-1][3][0]
        n_on = len(tester.odom)
        tester.spin_until(lambda: False, 1.5)  # no command: zeroed after 0.3 s
        u_off = tester.odom[-1][3][0]
        assert tester.node.count_publishers("/clock") == 0
        rc, out = procs.stop(p, sig=signal.SIGINT)
    finally:
        tester.close()
    assert rc == 0, out
    assert u_on > 0.05 and u_off < 0.5 * u_on
    assert n_on > 50  # ~100 Hz for > 1 s
    s = json.loads(stats.read_text())
    assert s["exit"] == "sigint" and s["stale_periods"] > 0, s
    assert s["published"]["/rov/odom"] >= len(tester.odom), s


def test_bad_parameters_exit_2(procs):
    p = start_sim(procs, control_period=0.0015)
    rc, out = procs.stop(p, timeout=30) if p.wait(timeout=30) is not None else (None, "")
    assert rc == 2 and "'control_period'" in out and "integer multiple of dt" in out
    p = start_sim(procs, duration=1)  # an int for a double parameter
    p.wait(timeout=30)
    rc, out = procs.stop(p)
    assert rc == 2 and "'duration'" in out and "1.0, not 1" in out


def defaults():
    return {k: v[0] for k, v in PARAMS.items()}


@pytest.mark.parametrize("key,value,fragment", [
    ("control_period", 0.0005, "integer multiple of dt"),
    ("duration", -1.0, "'duration'"),
    ("initial_eta", [0.0] * 5, "'initial_eta'"),
    ("initial_nu", [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0], "'initial_nu'"),
    ("uncertainty.dM", -1.0, "'uncertainty.dM'"),
    ("disturbance.frequency_hz", [-1.0] + [0.0] * 5, "'disturbance.frequency_hz'"),
    ("disturbance.current_ned", [0.0] * 6, "'disturbance.current_ned'"),
    ("world_frame", "map_enu_typo", "'world_frame'"),
    ("body_frame", "odom", "'body_frame'"),
    ("vehicle", "no_such_vehicle", "'vehicle'"),
    ("cmd_topic", "relative", "'cmd_topic'"),
    ("sensing.timing", "on_arrival", "'sensing.timing': must be one of grid, arrival"),
])
def test_build_config_rejects(key, value, fragment):
    v = defaults()
    v[key] = value
    with pytest.raises(StartupError, match=fragment.replace("(", r"\(")):
        build_config(v)


def test_build_config_defaults():
    c = build_config(defaults())
    assert c["n_sub"] == 1 and c["cp_ns"] == 1_000_000 and c["k_end"] == 0
    v = defaults()
    v.update(dt=0.002, control_period=0.01, duration=0.305)
    c = build_config(v)
    assert c["n_sub"] == 5 and c["k_end"] == 31  # ends at the first control instant >= duration


def test_sim_consumes_per_thruster_commands_from_the_allocator_node(procs, rclpy_context):
    """command_input thrusters: the simulator takes the allocator node's per-thruster
    forces (JointState effort) instead of a wrench, in lockstep: every odometry
    stamp answered with a wrench through allocator_node advances the plant, and
    the forces it integrates are the allocator's (after the dead band), B f =
    the applied wrench."""
    from sensor_msgs.msg import JointState

    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    got = {"thrust": [], "applied": [], "cmd": {}}
    # every odometry is answered, re-published ones too (the simulator drops a
    # command for a stamp it already applied): a wrench the allocator missed while
    # its subscription was still matching is sent again
    tester = GraphTester(rclpy_context,
                         answer=lambda ns, first: [wrench(ns, [20.0, -5.0, 10.0, 0.5, 0.0, 0.2])])
    tester.node.create_subscription(JointState, "/rov/thrusters", lambda m: got["thrust"].append(m),
                                    QOS)
    tester.node.create_subscription(JointState, "/rov/thrusters/command",
                                    lambda m: got["cmd"].setdefault(
                                        m.header.stamp.sec * NS + m.header.stamp.nanosec, m), QOS)
    tester.node.create_subscription(WrenchStamped, "/rov/applied_wrench",
                                    lambda m: got["applied"].append(m), QOS)
    try:
        alloc = procs.python("rov_control.allocator_node", "--ros-args", "-p", "voltage:=16.0")
        assert tester.spin_until(lambda: tester.pub.get_subscription_count() >= 1, 60)
        p = start_sim(procs, control_period=0.02, duration=0.2, **{
            "actuators.kind": "thrusters", "actuators.voltage": 16.0,
            "command_input": "thrusters"})
        assert tester.spin_until(lambda: p.poll() is not None, 60)
        rc, out = procs.stop(p)
        procs.stop(alloc)
    finally:
        tester.close()
    assert rc == 0, out
    assert sorted({s for s, *_ in tester.odom}) == [i * 20_000_000 for i in range(11)]
    model = ThrusterModel(load_vehicle(), voltage=16.0)
    assert len(got["thrust"]) == 10
    for m in got["thrust"]:
        ns = m.header.stamp.sec * NS + m.header.stamp.nanosec
        np.testing.assert_allclose(m.position, got["cmd"][ns].effort, atol=1e-12)  # no dead band hit
    f = np.array(got["thrust"][-1].effort)
    a = got["applied"][-1].wrench
    np.testing.assert_allclose(model.B @ f, [a.force.x, a.force.y, a.force.z, a.torque.x,
                                             a.torque.y, a.torque.z], atol=1e-9)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_once_after_the_start_stops_cleanly(procs, tmp_path, sig):
    """SIGINT or SIGTERM the moment the start-up line is out, six times: exit 0,
    no traceback, the stats written. With rclpy's own handler the context was
    shut down first (an RCLError from the spin, "publisher's context is
    invalid" in a timer) and the KeyboardInterrupt came a moment later, inside
    write_stats: a traceback and exit 1 (seen in the suite; 12 rounds beside two
    busy loops failed both signals on that code, pass on this)."""
    for i in range(6):
        stats = tmp_path / f"s{i}.json"
        p = procs.python("rov_sim.sim_node", "--ros-args", "-p", "lockstep:=false",
                         "-p", f"stats_file:={stats}", log=tmp_path / f"out{i}.log")
        assert procs.wait_output(p, "[sim_node]: "), procs.output(p)
        rc, out = procs.stop(p, sig=sig)
        assert rc == 0 and "Traceback" not in out, out
        assert json.loads(stats.read_text())["node"] == "sim_node"
