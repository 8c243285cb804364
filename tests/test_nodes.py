"""controller_node and trajectory_node through a real graph.

Each test starts the node processes it needs in its own ROS domain and stops
them; an in-process node plays the vehicle driver."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.serialization import serialize_message
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from conftest import call_service, stop_spinning, wait_for
from rov_control.messages import reference_to_msg
from rov_control.reference import make_trajectory
from rov_description import frames

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
BIN = Path(sys.executable).parent


class Driver:
    """An in-process node: publishes odometry and reference, collects commands."""

    def __init__(self, ctx, name="fake_driver", reference=True):
        self.node = rclpy.create_node(name, context=ctx)
        self.pub_odom = self.node.create_publisher(Odometry, "/rov/odom", QOS)
        self.pub_ref = (self.node.create_publisher(JointTrajectory, "/rov/reference", QOS)
                        if reference else None)
        self.cmds: list[tuple[float, WrenchStamped]] = []
        self.lock = threading.Lock()
        self.node.create_subscription(WrenchStamped, "/rov/cmd_wrench", self._on_cmd, QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self.ex.spin, daemon=True)
        self.thread.start()

    def _on_cmd(self, msg):
        with self.lock:
            self.cmds.append((time.monotonic(), msg))

    def commands(self):
        with self.lock:
            return list(self.cmds)

    def matched(self):
        return (self.pub_odom.get_subscription_count() >= 1 and self.pub_ref.get_subscription_count() >= 1
                and self.node.count_publishers("/rov/cmd_wrench") >= 1)

    def close(self):
        stop_spinning(self.ex, [self.thread], self.node)


def odom_msg(stamp, pos, quat_wxyz, nu, world="odom_ned", body="base_link_frd"):
    m = Odometry()
    m.header.stamp = stamp
    m.header.frame_id, m.child_frame_id = world, body
    p, o = m.pose.pose.position, m.pose.pose.orientation
    p.x, p.y, p.z = (float(v) for v in pos)
    o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
    t, w = m.twist.twist.linear, m.twist.twist.angular
    t.x, t.y, t.z, w.x, w.y, w.z = (float(v) for v in nu)
    return m


def wrench(msg):
    f, t = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z])


def controller_args(*extra, lockstep="false", stats=None):
    args = [str(BIN / "controller_node"), "--ros-args", "-p", f"lockstep:={lockstep}",
            "-p", "timeout:=0.4", *extra]
    if stats:
        args += ["-p", f"stats_file:={stats}"]
    return args


@pytest.fixture
def driver(rclpy_context):
    d = Driver(rclpy_context)
    yield d
    d.close()


# ---- start/stop ----------------------------------------------------------------------
@pytest.mark.parametrize("exe", ["controller_node", "trajectory_node", "sim_node"])
def test_console_script_starts_and_stops_on_sigint(procs, exe, tmp_path):
    """The node comes up (its start-up line), keeps running, and exits 0 on SIGINT."""
    p = procs.start([str(BIN / exe)], log=tmp_path / "out.log", fork=False)  # the script itself
    assert procs.wait_output(p, f"[{exe}]: "), procs.output(p)
    time.sleep(0.5)
    assert p.poll() is None, procs.output(p)
    rc, out = procs.stop(p)
    assert rc == 0, out
    assert "Traceback" not in out, out


@pytest.mark.parametrize("exe, given, declared", [
    ("controller_node", "Tc:=5.0", "ptnftsmc.Tc"),      # the plugin prefix forgotten
    ("trajectory_node", "rat:=20.0", "rate"),           # a typo
    ("sim_node", "initial_state:=[1.0]", "initial_eta"),
])
def test_parameters_a_node_does_not_have_are_named_at_start(procs, exe, given, declared, tmp_path):
    """ROS ignores them; the node says so and names the nearest parameter."""
    log = tmp_path / "out.log"
    with open(log, "w") as fh:
        p = subprocess.Popen([str(BIN / exe), "--ros-args", "-p", given], env=procs.env,
                             stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert wait_for(lambda: "was given" in log.read_text() or p.poll() is not None, 30.0)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
        p.wait(timeout=10)
    out = log.read_text()
    name = given.split(":=")[0]
    assert f"parameter '{name}' was given but this node has no such parameter: ignored" in out, out
    assert declared in out.split(f"parameter '{name}'")[1].splitlines()[0], out


@pytest.mark.slow
def test_colcon_executables_start(procs, colcon_install, tmp_path):
    env = dict(procs.env)
    sp = [str(p) for p in colcon_install.glob("*/lib/python3*/site-packages")]
    env["PYTHONPATH"] = ":".join(sp + [env.get("PYTHONPATH", "")])
    # one at a time: the three together would make a lockstep graph and run it
    # (and numba would compile the install space's copy of every kernel first)
    for pkg, exe in (("rov_control", "controller_node"), ("rov_control", "trajectory_node"),
                     ("rov_sim", "sim_node")):
        path = colcon_install / pkg / "lib" / pkg / exe
        p = procs.start([str(path)], env=env, log=tmp_path / f"{exe}.log")
        assert procs.wait_output(p, f"[{exe}]: "), procs.output(p)  # it comes up
        time.sleep(0.5)
        assert p.poll() is None, procs.output(p)                  # and keeps running
        rc, out = procs.stop(p)
        assert rc == 0, out
        assert "Traceback" not in out, out


# ---- parameters ------------------------------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["-p", "ptnftsmc.p1:=0.5"], ["p1", "0.5"]),
    (["-p", "ptnftsmc.Tc:=-1.0"], ["Tc", "-1"]),
    (["-p", "controller:=pid"], ["pid", "ptnftsmc", "nftsmc", "ftsmc", "ptsmc"]),
    (["-p", "controller:=ftsmc", "-p", "ftsmc.q:=1.5"], ["q", "1.5"]),
    (["-p", "timeout:=-1.0"], ["timeout", "0.001"]),
])
def test_startup_refuses_bad_parameters(procs, args, words):
    p = procs.start(controller_args(*args))
    try:
        out, _ = p.communicate(timeout=30)
    except Exception:
        pytest.fail("controller_node did not exit on a bad parameter")
    assert p.returncode == 2, out
    for w in words:
        assert w in out, out
    assert "Traceback" not in out


def _param_client(node, srv_type, name):
    c = node.create_client(srv_type, f"/controller_node/{name}")
    assert c.wait_for_service(timeout_sec=20.0)
    return c


def _call(node, client, req):
    return call_service(client, req)


def test_runtime_parameter_changes(procs, driver):
    p = procs.start(controller_args("-p", "controller:=ptsmc"))
    node = driver.node
    setp = _param_client(node, SetParameters, "set_parameters")
    getp = _param_client(node, GetParameters, "get_parameters")

    def set_one(name, value):
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        return _call(node, setp, SetParameters.Request(parameters=[ParameterMsg(name=name, value=v)])).results[0]

    bad = set_one("ptsmc.Tc", -2.0)
    assert not bad.successful
    assert "Tc" in bad.reason and "-2" in bad.reason
    good = set_one("ptsmc.Tc", 4.0)
    assert good.successful, good.reason
    got = _call(node, getp, GetParameters.Request(names=["ptsmc.Tc"])).values[0].double_value
    assert got == 4.0
    assert p.poll() is None


def test_unknown_plugin_refused_and_each_plugin_selected_by_name(procs, tmp_path):
    # the four at once (one after the other, 4 s each, was the suite's slowest test)
    names = ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc")
    ps = {name: procs.start(controller_args("-p", f"controller:={name}"),
                            log=tmp_path / f"{name}.log") for name in names}
    for name, p in ps.items():
        # up: its start line (start-up ~2 s alone, the real-time warm-up step included)
        assert wait_for(lambda: f"controller '{name}'" in procs.output(p) or p.poll() is not None,
                        60.0)
    time.sleep(0.5)  # and still running a while later
    for name, p in ps.items():
        assert p.poll() is None, procs.output(p)
        rc, out = procs.stop(p)
        assert rc == 0 and f"controller '{name}'" in out, out


# ---- safety: NaN, unknown frame, stale --------------------------------------------------
def test_nan_unknown_frame_and_stale_odometry(procs, driver, tmp_path):
    stats = tmp_path / "ctrl.json"
    p = procs.start(controller_args(stats=stats))
    assert wait_for(driver.matched, 20.0), "controller did not connect"
    time.sleep(0.5)
    traj = make_trajectory("setpoint", {"x": 1.0, "y": 0.0, "z": 0.5, "roll": 0.0, "pitch": 0.0, "yaw": 0.3})
    clock = driver.node.get_clock()

    nu = np.array([0.1, -0.05, 0.02, 0.01, 0.01, -0.02])  # e_dot != 0: see docs/controllers.md

    def send(pos=(0, 0, 0), quat=(1, 0, 0, 0), world="odom_ned", body="base_link_frd"):
        now = clock.now()
        r = traj.sample(0.0)
        driver.pub_ref.publish(reference_to_msg(now.nanoseconds, r.eta_d, r.eta_d_dot, r.eta_d_ddot))
        driver.pub_odom.publish(odom_msg(now.to_msg(), pos, quat, nu, world, body))

    def computed():
        return [wrench(m) for _, m in driver.commands() if wrench(m).any()]

    _arm(driver, send)   # real time: nothing but zero before the arm service
    for _ in range(5):
        send()
        time.sleep(0.05)
    # (until both odometry and reference have arrived the watchdog may send zeros)
    assert wait_for(lambda: len(computed()) >= 3, 5.0)
    good = computed()[-1]
    assert np.all(np.isfinite(good)) and np.linalg.norm(good) > 0
    time.sleep(0.05)
    n0 = len(driver.commands())
    last = wrench(driver.commands()[-1][1])
    send(pos=(math.nan, 0, 0))                        # NaN: rejected, last safe output held
    assert wait_for(lambda: len(driver.commands()) > n0, 3.0)
    time.sleep(0.15)
    held = wrench(driver.commands()[n0][1])
    assert np.array_equal(held, last)
    send(world="map_enu_typo")                        # unknown frame: refused, never guessed
    time.sleep(0.15)  # (real time keeps only the newest odometry sample)
    send(body="base_footprint")
    time.sleep(0.2)
    # stale: stop publishing -> zero wrench within the timeout (0.4 s) plus a watchdog period
    t_stop = time.monotonic()
    assert wait_for(lambda: any(t > t_stop and not wrench(m).any() for t, m in driver.commands()), 3.0)
    t_zero = min(t for t, m in driver.commands() if t > t_stop and not wrench(m).any())
    assert t_zero - t_stop < 0.4 + 0.3
    for _, m in driver.commands():
        assert np.all(np.isfinite(wrench(m)))
    send()                                            # fresh data: resumes
    time.sleep(0.05)
    send()
    assert wait_for(lambda: np.linalg.norm(wrench(driver.commands()[-1][1])) > 0, 3.0)
    rc, out = procs.stop(p)
    assert rc == 0, out
    st = json.loads(stats.read_text())
    assert st["rejected"].get("odometry", 0) == 1
    assert st["rejected"].get("frame_id", 0) == 2


@pytest.mark.parametrize("lockstep", ["true", "false"])
def test_malformed_cdr_is_rejected_and_counted(procs, driver, tmp_path, lockstep):
    """The nodes read raw CDR: bytes that do not hold the type (truncated,
    garbage) are rejected and counted, never crash the node or reach tau.
    Lockstep's odometry subscription is reliable with a queue: all 3 samples are
    taken. Real time's (realtime.py, its own read) is best effort and keeps only
    the newest: a loaded CI machine took 2 of 3 sent 0.15 s apart, so there every
    sample taken must have been rejected, and at least one taken."""
    stats = tmp_path / "ctrl.json"
    p = procs.start(controller_args(stats=stats, lockstep=lockstep))
    assert wait_for(driver.matched, 20.0), "controller did not connect"
    time.sleep(0.5)
    good = serialize_message(odom_msg(driver.node.get_clock().now().to_msg(), (0, 0, 0),
                                      (1, 0, 0, 0), np.zeros(6)))
    for data in (good[:60], b"\x00\x01\x00\x00" + b"\xff" * 40, b"\x00\x01"):
        driver.pub_odom.publish(data)
        time.sleep(0.15)
    driver.pub_ref.publish(b"\x00\x01\x00\x00\x01\x00")
    time.sleep(1.0)
    assert p.poll() is None
    rc, out = procs.stop(p)
    assert rc == 0 and "Traceback" not in out, out
    st = json.loads(stats.read_text())
    taken = st["received"]["/rov/odom"]
    assert (taken == 3) if lockstep == "true" else (1 <= taken <= 3), st
    assert st["rejected"].get("odometry", 0) == taken, st
    assert st["rejected"].get("reference", 0) == 1, st
    assert st["published"]["/rov/cmd_wrench"] == 0, st      # nothing reached tau


# ---- a real driver in place of the simulator ------------------------------------------------
def test_no_command_before_the_first_odometry(procs, driver):
    """Real time, a reference but no odometry yet: the vehicle's body frame is
    unknown and nothing was ever commanded, so the watchdog stays silent (it
    used to send zeros stamped in the default frame, base_link_frd, which a
    driver in base_link received first)."""
    ctrl = procs.start(controller_args("-p", "timeout:=0.2"))
    traj = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "lockstep:=false",
                        "-p", "rate:=50.0"])
    node = driver.node
    assert wait_for(lambda: node.count_publishers("/rov/cmd_wrench") >= 1
                    and node.count_publishers("/rov/reference") >= 1
                    and driver.pub_odom.get_subscription_count() >= 1, 20.0)
    time.sleep(1.5)  # > 7 timeouts with the reference flowing
    assert driver.commands() == []
    for p in (ctrl, traj):
        rc, out = procs.stop(p)
        assert rc == 0, out


def test_held_command_is_stamped_in_the_rejected_messages_frame(procs, driver):
    """The first odometry ever is NaN, from a base_link (FLU) vehicle: the held
    (zero) command is stamped base_link, not the default base_link_frd."""
    ctrl = procs.start(controller_args())
    assert wait_for(driver.matched, 20.0), "controller did not connect"
    time.sleep(0.5)
    nu = np.full(6, np.nan)
    driver.pub_odom.publish(odom_msg(driver.node.get_clock().now().to_msg(), (0, 0, 0),
                                     (1, 0, 0, 0), nu, "odom", "base_link"))
    assert wait_for(lambda: len(driver.commands()) >= 1, 5.0)
    time.sleep(0.3)
    cmds = driver.commands()
    assert [m.header.frame_id for _, m in cmds] == ["base_link"]
    assert not wrench(cmds[0][1]).any()
    rc, out = procs.stop(ctrl)
    assert rc == 0, out


def test_real_driver_enu_flu_50hz(procs, rclpy_context):
    """ENU/FLU odometry at 50 Hz with noise, no /clock; commands come back in
    base_link, finite; stopping the driver sends the commands to zero."""
    driver = Driver(rclpy_context, reference=False)
    try:
        _real_driver_checks(procs, driver)
    finally:
        driver.close()


def _real_driver_checks(procs, driver):
    ctrl = procs.start(controller_args("-p", "controller:=ptnftsmc", "-p", "ptnftsmc.output_saturation:=true"))
    traj = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "lockstep:=false",
                        "-p", "trajectory:=helix", "-p", "rate:=50.0"])
    node = driver.node
    assert wait_for(lambda: driver.pub_odom.get_subscription_count() >= 1
                    and node.count_publishers("/rov/cmd_wrench") >= 1
                    and node.count_publishers("/rov/reference") >= 1, 20.0)
    rng = np.random.default_rng(1)
    pos_ned = np.array([10.0, 5.0, 0.5])
    q_ned = frames.euler_to_quat(0.0, 0.0, 0.3)

    def one():
        p_enu, q_enu = frames.pose_from_ned_frd(pos_ned + rng.normal(0, 0.01, 3), q_ned, "enu", "flu")
        nu = frames.twist_from_frd(rng.normal(0, 0.01, 6), "flu")
        driver.pub_odom.publish(odom_msg(node.get_clock().now().to_msg(), p_enu, q_enu, nu,
                                         "odom", "base_link"))

    _arm(driver, one)
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        one()
        time.sleep(0.02)
    cmds = driver.commands()
    assert len(cmds) >= 50, len(cmds)
    assert {m.header.frame_id for _, m in cmds} == {"base_link"}
    assert all(np.all(np.isfinite(wrench(m))) for _, m in cmds)
    assert any(np.linalg.norm(wrench(m)) > 0 for _, m in cmds)
    t_stop = time.monotonic()
    assert wait_for(lambda: any(t > t_stop and not wrench(m).any() for t, m in driver.commands()), 3.0)
    for p in (ctrl, traj):
        rc, out = procs.stop(p)
        assert rc == 0, out


def _arm(driver, send):
    from std_srvs.srv import SetBool
    c = driver.node.create_client(SetBool, "/controller_node/arm")
    assert c.wait_for_service(timeout_sec=20.0)
    for _ in range(40):
        send()
        time.sleep(0.05)
        r = _call(driver.node, c, SetBool.Request(data=True))
        if r.success:
            return
    pytest.fail(f"not armed: {r.message}")


def test_trajectory_lockstep_one_tick_ahead_and_no_double_answers(procs, rclpy_context):
    """Each /clock tick t_k is answered with the samples for t_k and t_k + period
    (lookahead 1), a re-published tick is not answered again, and the values
    are eq. (36) at the stamped times."""
    from rosgraph_msgs.msg import Clock

    from rov_control.messages import ns_to_time, reference_from_msg

    node = rclpy.create_node("fake_sim", context=rclpy_context)
    pub = node.create_publisher(Clock, "/clock", QOS)
    got = []
    lock = threading.Lock()

    def on_ref(m):
        with lock:
            got.append(reference_from_msg(m))

    node.create_subscription(JointTrajectory, "/rov/reference", on_ref, QOS)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    p = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "period:=0.001"])
    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 1
                        and node.count_publishers("/rov/reference") >= 1, 20.0)
        time.sleep(0.5)
        for k in (0, 1, 1, 2):          # tick 1 re-published once
            pub.publish(Clock(clock=ns_to_time(k * 1_000_000)))
            time.sleep(0.05)
        assert wait_for(lambda: len(got) >= 4, 5.0)
        time.sleep(0.3)
        with lock:
            stamps = [s for s, *_ in got]
        assert stamps == [0, 1_000_000, 2_000_000, 3_000_000], stamps
        traj = make_trajectory("spiral36")
        for s, eta_d, eta_d_dot, eta_d_ddot in got:
            r = traj.sample(s * 1e-9)
            assert np.array_equal(eta_d, r.eta_d) and np.array_equal(eta_d_ddot, r.eta_d_ddot)
    finally:
        rc, out = procs.stop(p)
        stop_spinning(ex, [th], node)
    assert rc == 0, out
