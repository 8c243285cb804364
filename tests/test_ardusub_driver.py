"""ardusub_driver (the ROS node) against the ArduSub double: odometry on the contract's
topic, diagnostics, the arm service, and the faults that involve the process: shutdown by
SIGTERM, a kill -9 of the driver, the controller's disarm, arming refused without position."""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Header
from std_srvs.srv import SetBool

from conftest import call_service, stop_spinning, wait_for
from rov_description.ros_params import armed_qos, topic_qos

sys.path.insert(0, os.path.dirname(__file__))
from ardusub_double import ArduSubDouble  # noqa: E402
from test_ardusub_link import free_udp_port  # noqa: E402


class Ros:
    """An in-process node: collects odometry and diagnostics, publishes wrenches."""

    def __init__(self, ctx):
        import rclpy
        self.node = rclpy.create_node("ardusub_test", context=ctx)
        self.odom, self.diag = [], []
        self.node.create_subscription(Odometry, "/rov/odom", lambda m: self.odom.append(
            (time.time(), m)), qos_profile_sensor_data)
        self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m: self.diag.append(m), 10)
        self.cmd = self.node.create_publisher(WrenchStamped, "/rov/cmd_wrench", topic_qos())
        self.armed_pub = self.node.create_publisher(Header, "/rov/armed", armed_qos())
        self.arm_client = self.node.create_client(SetBool, "/ardusub_driver/arm")
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.th = threading.Thread(target=self.ex.spin, daemon=True)
        self.th.start()
        self._feeding = None
        self._feeders: list[threading.Thread] = []

    def feed(self, fx):
        self._feeding = threading.Event()
        feeding = self._feeding

        self._feeders.append(threading.Thread(
            target=_publish_wrenches, args=(self.node, self.cmd, fx, feeding), daemon=True))
        self._feeders[-1].start()

    def stop_feed(self):
        if self._feeding is not None:
            self._feeding.set()
        for th in self._feeders:
            th.join(5.0)
        self._feeders = []

    def arm(self, data=True):
        assert self.arm_client.wait_for_service(timeout_sec=10.0)
        return call_service(self.arm_client, SetBool.Request(data=data), timeout=10.0,
                            resend_after=6.0)

    def last_diag(self):
        d = self.diag[-1].status[0]
        return d, {kv.key: kv.value for kv in d.values}

    def close(self):
        self.stop_feed()
        stop_spinning(self.ex, [self.th], self.node)


@pytest.fixture
def rig(procs, rclpy_context, tmp_path):
    made = {}

    def make(position=True, method="pilot"):
        port = free_udp_port()
        d = ArduSubDouble(f"udpout:127.0.0.1:{port}", position=position,
                          passthrough=method == "passthrough").start()
        p = procs.start([sys.executable, "-m", "rov_ardusub.driver_node", "--ros-args",
                         "-p", f"connect:=udpin:127.0.0.1:{port}", "-p", f"method:={method}"],
                        log=tmp_path / "driver.log", fork=False)
        made.update(double=d, proc=p, ros=Ros(rclpy_context))
        return d, p, made["ros"]
    yield make
    if made:
        made["ros"].close()
        made["double"].stop()


def test_driver_publishes_odometry_on_the_contract_and_diagnostics(rig, procs):
    d, p, ros = rig()
    assert wait_for(lambda: len(ros.odom) > 30, 15.0), procs.output(p)
    recv, m = ros.odom[-1]
    assert (m.header.frame_id, m.child_frame_id) == ("odom_ned", "base_link_frd")
    stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    assert 0.0 <= recv - stamp < 0.1                  # the measurement's time, on the ROS clock
    truth = d.truth[-1][2]
    assert abs(m.pose.pose.position.x - truth[0]) < 0.05
    assert wait_for(lambda: ros.diag and ros.last_diag()[1]["position"] == "True", 3.0)
    status, kv = ros.last_diag()
    assert kv["link"] == "up" and kv["mode"] == "MANUAL" and kv["position"] == "True"
    assert "time.offset" in kv
    assert wait_for(lambda: float(ros.last_diag()[1]["rate.ATTITUDE_QUATERNION"]) > 35, 4.0)
    assert "servo_output_raw" in kv and "override" in kv


def _armed_and_driven(rig, procs):
    """The rig with odometry flowing, fed a 20 N surge at 50 Hz and armed through the
    service, the motors off neutral; -> (double, driver process, Ros)."""
    d, p, ros = rig()
    assert wait_for(lambda: len(ros.odom) > 10, 15.0), procs.output(p)
    ros.feed(20.0)
    r = ros.arm(True)
    assert r.success, r.message
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0), procs.output(p)
    return d, p, ros


def test_arm_service_drives_then_shutdown_stops_and_disarms(rig, procs):
    d, p, ros = _armed_and_driven(rig, procs)
    rc, out = procs.stop(p, signal.SIGTERM)
    assert rc == 0, out
    assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 1.0)


def test_a_wrench_from_before_arming_never_drives(rig, procs):
    """A wrench that reached the driver before the arming is no command: armed, every
    motor stays at 1500 until a command comes after the arming, and with none the
    first-command rule (3 s) disarms (rules.Rules.driving)."""
    d, p, ros = rig()
    assert wait_for(lambda: len(ros.odom) > 10, 15.0), procs.output(p)
    ros.feed(40.0)
    time.sleep(1.0)
    ros.stop_feed()
    time.sleep(0.3)
    assert ros.arm(True).success
    assert _neutral_while_armed(d, 0.5), d.servo[:8]
    assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 5.0), procs.output(p)
    assert "no command within" in procs.output(p)


def _neutral_while_armed(d, seconds):
    """Every motor at 1500 at each sample over ``seconds`` (and armed at the first)."""
    end, first = time.monotonic() + seconds, True
    while time.monotonic() < end:
        if (first and not d.armed) or not d.all_motors_neutral():
            return False
        first = False
        time.sleep(0.01)
    return True


def test_kill9_of_the_driver_leaves_all_motors_1500_within_bound(rig, procs):
    """No neutral and no disarm come from a killed driver: ArduSub's pilot-input failsafe
    (FS_PILOT_TIMEOUT 3 s, ArduSub/failsafe.cpp) disarms it; motors at 1500 within 3.5 s."""
    d, p, ros = _armed_and_driven(rig, procs)
    os.killpg(p.pid, signal.SIGKILL)
    t0 = time.monotonic()
    assert wait_for(d.all_motors_neutral, 5.0)
    assert time.monotonic() - t0 < 3.5
    assert not d.armed and "Lost manual control" in d.statustexts


def test_controller_disarm_disarms_the_vehicle(rig, procs):
    d, p, ros = rig()
    assert wait_for(lambda: len(ros.odom) > 10, 15.0), procs.output(p)
    ros.feed(10.0)
    assert ros.arm(True).success
    ros.armed_pub.publish(Header(frame_id="armed"))
    time.sleep(0.3)
    assert d.armed
    ros.armed_pub.publish(Header(frame_id="disarmed"))
    assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 2.0)


def test_arming_refused_without_position_reported_by_the_service(rig, procs):
    d, p, ros = rig(position=False)
    assert wait_for(lambda: ros.diag and ros.last_diag()[1]["link"] == "up", 15.0), \
        procs.output(p)
    r = ros.arm(True)
    assert not r.success and "no position source" in r.message
    assert ros.odom == [] and not d.armed
    assert wait_for(lambda: "no position source" in ros.last_diag()[0].message, 3.0)


def _publish_wrenches(node, pub, fx, stop):
    """Fresh wrenches (surge fx, FRD, stamped now) on ``pub`` at 50 Hz until ``stop``."""
    while not stop.is_set():
        m = WrenchStamped()
        m.header.stamp = node.get_clock().now().to_msg()
        m.header.frame_id = "base_link_frd"
        m.wrench.force.x = fx
        pub.publish(m)
        time.sleep(0.02)


def _second_controller(ros, fx):
    """A second publisher on /rov/cmd_wrench (a second controller, a 'ros2 topic pub'),
    fresh wrenches of its own at 50 Hz; -> (publisher, stop event)."""
    pub = ros.node.create_publisher(WrenchStamped, "/rov/cmd_wrench", topic_qos())
    stop = threading.Event()
    th = threading.Thread(target=_publish_wrenches, args=(ros.node, pub, fx, stop), daemon=True)
    th.start()
    return pub, stop, th


def test_a_second_publisher_of_the_command_fails_safe_and_arming_is_refused(rig, procs):
    """Armed and driven by one publisher, a second starts commanding the opposite
    surge: the driver took the newest of each, the thrusters following two
    controllers in turn. Now it fails safe (neutral, disarm) and refuses to arm,
    naming the count, until one publisher is left."""
    d, p, ros = _armed_and_driven(rig, procs)
    pub, stop, th = _second_controller(ros, -20.0)
    try:
        assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 5.0), procs.output(p)
        r = ros.arm(True)
        assert not r.success and "2 publishers on /rov/cmd_wrench" in r.message, r.message
        assert not d.armed
    finally:
        stop.set()
        th.join(5.0)
        ros.node.destroy_publisher(pub)
    assert wait_for(lambda: ros.node.count_publishers("/rov/cmd_wrench") == 1, 10.0)
    for _ in range(5):          # once the driver's graph, too, has one publisher left
        r = ros.arm(True)
        if r.success:
            break
        time.sleep(1.0)
    assert r.success, r.message
    assert "2 publishers" in procs.output(p)
