"""The real-vehicle path at the nodes: each way the path can fail (QoS, time,
stamps, absurd inputs, frames, parameters, start-up errors) has a test named after
it. ``rov-bringup vehicle`` as a process (kills, Ctrl-C, the MAVROS-like driver
tracked, the README's commands) is tests/test_vehicle_bringup.py."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data
from std_srvs.srv import SetBool

from conftest import call_service, wait_for
from test_nodes import BIN, controller_args, driver, odom_msg, wrench  # noqa: F401 (fixture)
from rov_control.messages import reference_to_msg
from rov_control.reference import make_trajectory
from rov_description import frames

HERE = Path(__file__).resolve().parent
NS = 1_000_000_000
REF = make_trajectory("setpoint", {"x": 1.0, "y": 0.0, "z": 0.5, "roll": 0.0, "pitch": 0.0,
                                   "yaw": 0.3})
#: s between odometry samples a test needs each answered (the real-time
#: subscription keeps only the newest: a burst is answered once)
GAP = 0.15
NU = np.array([0.1, -0.05, 0.02, 0.01, 0.01, -0.02])


def _time(ns):
    return Time(sec=int(ns // NS), nanosec=int(ns % NS))


def _call(node, client, req, timeout=10.0):
    return call_service(client, req, timeout)


def arm(driver, data=True, send=None, tries=40):
    """Call /controller_node/arm (feeding odometry and reference with ``send``
    until it accepts); -> the response."""
    c = driver.node.create_client(SetBool, "/controller_node/arm")
    r = None
    for _ in range(tries):
        if send is not None:
            send()
        r = _call(driver.node, c, SetBool.Request(data=data))
        if r.success:
            return r
        time.sleep(0.05)
    return r


def set_param(driver, name, value, kind=ParameterType.PARAMETER_DOUBLE, node="controller_node"):
    c = driver.node.create_client(SetParameters, f"/{node}/set_parameters")
    v = ParameterValue(type=kind)
    if kind == ParameterType.PARAMETER_DOUBLE:
        v.double_value = value
    elif kind == ParameterType.PARAMETER_BOOL:
        v.bool_value = value
    return _call(driver.node, c, SetParameters.Request(
        parameters=[ParameterMsg(name=name, value=v)])).results[0]


def sender(driver, ref=REF):
    clock = driver.node.get_clock()

    def send(stamp_ns=None, pos=(0, 0, 0), quat=(1, 0, 0, 0), nu=NU, world="odom_ned",
             body="base_link_frd", ref_stamp_ns=None, r=None, ref_frame="odom_ned"):
        now = clock.now().nanoseconds
        rr = r or ref.sample(0.0)
        driver.pub_ref.publish(reference_to_msg(now if ref_stamp_ns is None else ref_stamp_ns,
                                                rr.eta_d, rr.eta_d_dot, rr.eta_d_ddot, ref_frame))
        time.sleep(0.02)   # the reference first (two topics: no order across them)
        driver.pub_odom.publish(odom_msg(_time(now if stamp_ns is None else stamp_ns), pos, quat,
                                         nu, world, body))
    return send


def stats_of(procs, p, path):
    rc, out = procs.stop(p)
    assert rc == 0 and "Traceback" not in out, out
    return json.loads(Path(path).read_text()), out


@pytest.fixture
def armed(procs, driver, tmp_path):
    """A real-time controller, armed, fed by the in-process driver."""
    return _armed(procs, driver, tmp_path)


@pytest.fixture
def armed_patient(procs, driver, tmp_path):
    """``armed`` with a 3 s timeout: a good sample is stale only if it is taken
    over 3 s after its stamp (with 0.4 s, a loaded CI machine took one of them
    late and counted it stale)."""
    return _armed(procs, driver, tmp_path, "-p", "timeout:=3.0")


def _armed(procs, driver, tmp_path, *extra):
    stats = tmp_path / "ctrl.json"
    p = procs.start(controller_args(*extra, stats=stats))
    assert wait_for(driver.matched, 20.0), "controller did not connect"
    send = sender(driver)
    r = arm(driver, send=send)
    assert r.success, r.message
    for _ in range(3):
        send()
        time.sleep(GAP)
    return p, send, stats


# ---- 1. QoS --------------------------------------------------------------------------
def _spinner(node, ctx):
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    return lambda timeout_sec=0.05: ex.spin_once(timeout_sec=timeout_sec)


def test_best_effort_odometry_is_answered_and_qos_overrides_are_honoured(procs, rclpy_context):
    import rclpy
    node = rclpy.create_node("be_driver", context=rclpy_context)
    spin_once = _spinner(node, rclpy_context)
    pub = node.create_publisher(Odometry, "/rov/odom", qos_profile_sensor_data)
    got = []
    from geometry_msgs.msg import WrenchStamped
    node.create_subscription(WrenchStamped, "/rov/cmd_wrench", got.append,
                             qos_profile_sensor_data)
    p = procs.start(controller_args(
        "-p", "qos_overrides./rov/cmd_wrench.publisher.reliability:=best_effort",
))
    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 1, 20.0), \
            "a best-effort odometry publisher did not match"
        info = wait_for(lambda: node.get_publishers_info_by_topic("/rov/cmd_wrench"), 10.0)
        assert info[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        sub = node.get_subscriptions_info_by_topic("/rov/odom")[0]
        assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        # (depth is not carried by discovery: keep_last 1 is checked by the burst test)
        end = time.monotonic() + 8.0
        while not got and time.monotonic() < end:
            pub.publish(odom_msg(node.get_clock().now().to_msg(), (0, 0, 0), (1, 0, 0, 0),
                                 np.zeros(6)))
            spin_once()
        assert got, "no answer to best-effort odometry"
        assert not any(wrench(m).any() for m in got)   # disarmed: zero
    finally:
        node.destroy_node()
    rc, out = procs.stop(p)
    assert rc == 0, out


# ---- 2. time: t = 0 at arming ---------------------------------------------------------
def test_reference_starts_at_arming_not_the_epoch(procs, rclpy_context):
    import rclpy
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory

    from rov_control.messages import reference_from_msg
    from rov_description.ros_params import armed_qos

    node = rclpy.create_node("armer", context=rclpy_context)
    pub = node.create_publisher(Header, "/rov/armed", armed_qos())
    got = []
    node.create_subscription(JointTrajectory, "/rov/reference",
                             lambda m: got.append(reference_from_msg(m)), 100)
    spin_once = _spinner(node, rclpy_context)
    p = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "lockstep:=false"])
    try:
        end = time.monotonic() + 20
        while len(got) < 5 and time.monotonic() < end:
            spin_once()
        assert len(got) >= 5
        spiral = make_trajectory("spiral36")
        for _, eta_d, *_ in got:          # disarmed: eq. (36) at t = 0, never at Unix time
            assert np.allclose(eta_d, spiral.sample(0.0).eta_d)
        t_arm = node.get_clock().now().nanoseconds
        pub.publish(Header(stamp=_time(t_arm), frame_id="armed"))
        n0 = len(got)
        end = time.monotonic() + 10

        def later():   # the queue (depth 100) can still hold a second of pre-arm samples
            return [g for g in got[n0:] if g[0] > t_arm + 100_000_000]
        while len(later()) < 10 and time.monotonic() < end:
            spin_once()
        later = later()
        assert len(later) >= 10, [(g[0] - t_arm) * 1e-9 for g in got[n0:]][-5:]
        for stamp, eta_d, *_ in later:
            assert np.allclose(eta_d, spiral.sample((stamp - t_arm) * 1e-9).eta_d)
            assert abs(eta_d[2]) < 10.0 and abs(eta_d[3]) < 100.0
    finally:
        node.destroy_node()
    rc, out = procs.stop(p)
    assert rc == 0, out


def test_no_non_zero_command_before_arming_and_zero_on_disarm(procs, driver, tmp_path):
    p = procs.start(controller_args())
    assert wait_for(driver.matched, 20.0)
    send = sender(driver)
    for _ in range(20):
        send()
        time.sleep(0.02)
    assert wait_for(lambda: len(driver.commands()) >= 5, 5.0)
    assert not any(wrench(m).any() for _, m in driver.commands())
    assert arm(driver, send=send).success
    for _ in range(10):
        send()
        time.sleep(0.02)
    assert wait_for(lambda: any(wrench(m).any() for _, m in driver.commands()), 5.0)
    r = arm(driver, data=False)
    assert r.success
    t_dis = time.monotonic()
    time.sleep(0.1)
    for _ in range(5):
        send()
        time.sleep(0.02)
    after = [m for t, m in driver.commands() if t > t_dis + 0.05]
    assert after and not any(wrench(m).any() for m in after)
    procs.stop(p)


def test_shutdown_commands_zero(procs, driver, armed):
    p, send, _ = armed
    for _ in range(10):
        send()
        time.sleep(0.02)
    assert wait_for(lambda: any(wrench(m).any() for _, m in driver.commands()), 5.0)
    rc, out = procs.stop(p)
    assert rc == 0, out
    time.sleep(0.3)
    assert not wrench(driver.commands()[-1][1]).any(), "the last command before exit is not zero"


def test_reference_for_the_odometry_stamp(procs, driver, armed, tmp_path):
    """The reference is carried to the odometry's stamp (core.ReferenceTrack):
    a ramp x_d = t sent at one stamp, odometry 0.2 s later -> e.x = -(x_d + 0.2)."""
    from rov_control.controllers.base import Reference
    from sensor_msgs.msg import JointState
    p, send, _ = armed
    states = []
    driver.node.create_subscription(JointState, "/rov/controller/state", states.append, 100)
    time.sleep(0.5)     # the references sent while arming are older than the ramp's
    now = driver.node.get_clock().now().nanoseconds
    ramp = Reference(np.array([1.0, 0, 0.5, 0, 0, 0.3]), np.array([1.0, 0, 0, 0, 0, 0]),
                     np.zeros(6))
    driver.pub_ref.publish(reference_to_msg(now - 200_000_000, ramp.eta_d, ramp.eta_d_dot,
                                            ramp.eta_d_ddot))
    time.sleep(0.1)
    driver.pub_odom.publish(odom_msg(_time(now), (0, 0, 0), (1, 0, 0, 0), NU))
    assert wait_for(lambda: states, 5.0)
    e_x = states[-1].position[states[-1].name.index("e.x")]
    assert e_x == pytest.approx(0.0 - (1.0 + 0.2), abs=1e-6)
    procs.stop(p)


# ---- 3. stamps ----------------------------------------------------------------------------
def test_stale_future_backwards_odometry_refused_and_counted_per_reason(procs, driver,
                                                                        armed_patient):
    p, send, stats = armed_patient
    now = driver.node.get_clock().now().nanoseconds
    for _ in range(3):
        send()
        time.sleep(0.03)
    # (spaced: the subscription keeps only the newest sample; 0.5 s, not GAP: under
    # load a sample not yet taken when the next comes is lost and its count with it)
    send(stamp_ns=0)                               # 1970
    time.sleep(0.5)
    send(stamp_ns=now - 3600 * NS)                 # 1 h old
    time.sleep(0.5)
    send(stamp_ns=driver.node.get_clock().now().nanoseconds + 3600 * NS)  # 1 h ahead
    time.sleep(0.5)
    good = driver.node.get_clock().now().nanoseconds
    send(stamp_ns=good)
    time.sleep(0.5)
    send(stamp_ns=good - 50_000_000)               # backwards
    time.sleep(0.5)
    send(ref_stamp_ns=driver.node.get_clock().now().nanoseconds + 3600 * NS)  # reference 1 h ahead
    time.sleep(0.5)
    st, out = stats_of(procs, p, stats)
    assert st["rejected"].get("stale") == 2, st
    assert st["rejected"].get("future") == 1, st
    assert st["rejected"].get("backwards") == 1, st
    assert st["rejected"].get("reference_future") == 1, st
    # each reason on its own log throttle: all four named in the log
    for reason in ("stale", "future", "backwards", "reference_future"):
        assert f"rejected input ({reason})" in out, out


def test_queued_odometry_burst_is_not_answered_later(procs, driver, armed):
    """10,000 samples at once: only the newest is kept (depth 1); nothing is
    answered once the burst is over beyond the timeout's zeros."""
    p, send, _ = armed
    clock = driver.node.get_clock()
    for _ in range(10_000):
        driver.pub_odom.publish(odom_msg(clock.now().to_msg(), (0, 0, 0), (1, 0, 0, 0), NU))
    t_end = time.monotonic()
    time.sleep(2.0)
    late = [m for t, m in driver.commands() if t > t_end + 1.0]
    assert all(not wrench(m).any() for m in late), "computed commands for queued odometry"
    n = len([1 for t, m in driver.commands() if wrench(m).any()])
    assert n < 5000, n
    procs.stop(p)


# ---- 4, 5. overflow and absurd finite inputs (the core's hold path, at the node) ---------
def test_overflowing_odometry_answered_with_last_safe_command_not_a_traceback(procs, driver,
                                                                              armed):
    p, send, stats = armed
    q45 = frames.euler_to_quat(0.0, 0.0, math.pi / 4)
    q15 = frames.euler_to_quat(0.0, 1.5, 0.0)
    send(quat=q45, nu=(1.7e308, -1.7e308, 0, 0, 0, 0))
    time.sleep(GAP)
    send(quat=q15, nu=(0, 0, 0, 0, 0, 1.7e308))
    time.sleep(0.5)
    assert p.poll() is None
    assert all(np.all(np.isfinite(wrench(m))) for _, m in driver.commands())
    st, out = stats_of(procs, p, stats)
    assert st["rejected"].get("odometry") == 2, st   # eta_dot = J(eta) nu overflows: held


def test_absurd_finite_inputs_are_held_and_counted(procs, driver, armed):
    from rov_control.controllers.base import Reference
    from sensor_msgs.msg import JointState
    p, send, stats = armed
    states = []
    driver.node.create_subscription(JointState, "/rov/controller/state", states.append, 100)
    send(pos=(1e300, 0, 0))
    time.sleep(GAP)
    send(nu=(1e300, 0, 0, 0, 0, 0))
    time.sleep(GAP)
    big = Reference(np.full(6, 1e300), np.zeros(6), np.zeros(6))
    send(r=big)
    time.sleep(GAP)
    send(quat=(1e-320, 0, 0, 0))
    time.sleep(0.5)
    assert all(np.all(np.isfinite(wrench(m))) for _, m in driver.commands())
    assert all(np.all(np.isfinite(s.position)) for s in states)
    st, _ = stats_of(procs, p, stats)
    # |p|, the twist and the reference 1e300 overflow the law, q1 = 1e-320 is no unit
    # quaternion: each held and counted
    assert st["rejected"].get("law_non_finite", 0) + st["rejected"].get("odometry", 0) == 4, st


# ---- 6. reference frame ----------------------------------------------------------------
def test_reference_frame_id_is_checked(procs, driver, armed):
    p, send, stats = armed
    send(ref_frame="odom")                       # ENU: refused, never used as NED
    time.sleep(0.3)
    st, _ = stats_of(procs, p, stats)
    assert st["rejected"].get("reference_frame") == 1, st
    t = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "frame_id:=odom"])
    out, _ = t.communicate(timeout=30)
    assert t.returncode == 2 and "frame_id" in out and "NED" in out and "Traceback" not in out


# ---- 7. timeout change and use_sim_time flip -------------------------------------------------
def test_runtime_timeout_change_is_honoured_and_use_sim_time_flip_refused(procs, driver):
    p = procs.start(controller_args("-p", "timeout:=5.0"))
    assert wait_for(driver.matched, 20.0)
    send = sender(driver)
    assert arm(driver, send=send).success
    assert set_param(driver, "timeout", 0.3).successful
    r = set_param(driver, "use_sim_time", True, ParameterType.PARAMETER_BOOL)
    assert not r.successful and "use_sim_time" in r.reason
    for _ in range(10):
        send()
        time.sleep(0.02)
    t_stop = time.monotonic()
    assert wait_for(lambda: any(t > t_stop and not wrench(m).any()
                                for t, m in driver.commands()), 5.0)
    t_zero = min(t for t, m in driver.commands() if t > t_stop and not wrench(m).any())
    print(f"zero {t_zero - t_stop:.3f} s after the last odometry (timeout 0.3 s)")
    assert t_zero - t_stop < 1.5, t_zero - t_stop   # not the start-up 5 s
    procs.stop(p)


# ---- 8. sim_node lock-out --------------------------------------------------------------
def test_sim_node_future_command_does_not_lock_out(procs, rclpy_context, tmp_path):
    import rclpy
    from geometry_msgs.msg import WrenchStamped

    from rov_control.messages import wrench_to_msg
    stats = tmp_path / "sim.json"
    node = rclpy.create_node("cmd_src", context=rclpy_context)
    pub = node.create_publisher(WrenchStamped, "/rov/cmd_wrench", 10)
    odoms = []
    node.create_subscription(Odometry, "/rov/odom", odoms.append, 10)
    spin_once = _spinner(node, rclpy_context)
    p = procs.start([str(BIN / "sim_node"), "--ros-args", "-p", "lockstep:=false",
                     "-p", "control_period:=0.01", "-p", "dt:=0.001",
                     "-p", f"stats_file:={stats}"])
    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 1, 20.0)
        # the simulator's odometry here too: both participants have matched each
        # other's endpoints, so the one future-stamped command is not sent before
        # the simulator's reader knows this writer (then repaired late, it came in
        # with the commands below and its depth-1 queue kept only the newest: seen
        # once, 'future' 0)
        end = time.monotonic() + 20.0
        while not odoms and time.monotonic() < end:
            spin_once(0.02)
        assert odoms, "no odometry from the simulator"
        time.sleep(0.3)
        now = node.get_clock().now().nanoseconds
        pub.publish(wrench_to_msg(now + 3600 * NS, [0.0] * 6, "base_link_frd"))
        time.sleep(0.3)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            pub.publish(wrench_to_msg(node.get_clock().now().nanoseconds, [50.0, 0, 0, 0, 0, 0],
                                      "base_link_frd"))
            spin_once(0.02)
        assert odoms and odoms[-1].twist.twist.linear.x > 0.05, "later commands were locked out"
    finally:
        node.destroy_node()
    rc, out = procs.stop(p)
    st = json.loads(stats.read_text())
    assert st["rejected"].get("future") == 1, st


# ---- 9. start-up errors -----------------------------------------------------------------
@pytest.mark.parametrize("arg, words", [
    ("lockstep:=maybe", ["lockstep", "true or false"]),
    ("odom_topic:=bad_topic!", ["odom_topic", "bad_topic!"]),
    ("controller:=", ["controller"]),
    ("euler_seed:=[.nan,0.0,0.0]", ["euler_seed", "finite"]),
    ("use_sim_time:=true", ["use_sim_time", "wall clock"]),
])
def test_controller_startup_errors_are_one_line(procs, arg, words):
    extra = [] if arg.startswith("lockstep") else ["-p", "lockstep:=false"]
    p = procs.start([str(BIN / "controller_node"), "--ros-args", *extra, "-p", arg])
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    line = [ln for ln in out.splitlines() if ln.startswith("controller_node: error:")]
    assert len(line) == 1, out
    for w in words:
        assert w in line[0], out


def test_euler_seed_empty_means_none(procs, tmp_path):
    p = procs.start([str(BIN / "controller_node"), "--ros-args", "-p", "euler_seed:=[]"],
                    log=tmp_path / "out.log")
    assert procs.wait_output(p, "[controller_node]: controller "), procs.output(p)
    time.sleep(0.5)
    assert p.poll() is None, procs.output(p)
    rc, out = procs.stop(p)
    assert rc == 0 and "Traceback" not in out, out


# ---- 11. quaternion, unknown parameter --------------------------------------------------
def test_non_unit_quaternions_are_rejected(procs, driver, armed):
    p, send, stats = armed
    for s in (0.8, 1.3, 1.01):                        # |q|^2 0.64, 1.69; |q| 1.01
        send(quat=(s, 0, 0, 0))
        time.sleep(GAP)
    send(quat=(1.0 + 5e-4, 0, 0, 0))                  # within the 1e-3 tolerance: used
    time.sleep(0.3)
    st, _ = stats_of(procs, p, stats)
    assert st["rejected"].get("odometry") == 3, st


@pytest.mark.parametrize("exe, given, near", [
    ("controller_node", "timout", "timeout"),
    ("trajectory_node", "rat", "rate"),
    ("sim_node", "duraton", "duration"),
])
def test_unknown_parameter_is_refused_naming_it(procs, driver, exe, given, near):
    p = procs.start([str(BIN / exe), "--ros-args", "-p", "lockstep:=false"])
    r = set_param(driver, given, 1.0, node=exe)
    assert not r.successful
    assert f"'{given}'" in r.reason and near in r.reason, r.reason
    procs.stop(p)
