"""mavros_bridge against a MAVROS-like double (tests/mavros_double.py) in front of the ArduSub
double: arming through /mavros/cmd/arming and /mavros/set_mode, the wrench as
/mavros/rc/override, the shared failure rules, MAVROS's system_id pitfall, and a kill -9
of the bridge while MAVROS keeps heartbeating."""
from __future__ import annotations

import os
import signal
import sys
import time

import pytest
from std_srvs.srv import SetBool

from conftest import call_service, wait_for

sys.path.insert(0, os.path.dirname(__file__))
from ardusub_double import STABILIZE, ArduSubDouble  # noqa: E402
from mavros_double import MavrosDouble  # noqa: E402
from test_ardusub_driver import Ros, _neutral_while_armed, _second_controller  # noqa: E402
from test_ardusub_link import free_udp_port  # noqa: E402


@pytest.fixture
def rig(procs, rclpy_context, tmp_path):
    made = {}

    def make(system_id=255):
        port = free_udp_port()
        d = ArduSubDouble(f"udpout:127.0.0.1:{port}").start()
        mav = MavrosDouble(rclpy_context, f"udpin:127.0.0.1:{port}", system_id=system_id)
        p = procs.start([sys.executable, "-m", "rov_ardusub.mavros_bridge"],
                        log=tmp_path / "bridge.log", fork=False)
        ros = Ros(rclpy_context)
        ros.arm_client = ros.node.create_client(SetBool, "/mavros_bridge/arm")
        made.update(double=d, mavros=mav, ros=ros)
        return d, mav, p, ros
    yield make
    if made:
        made["ros"].close()
        made["mavros"].close()
        made["double"].stop()


def arm(ros, procs, p):
    assert ros.arm_client.wait_for_service(timeout_sec=20.0), procs.output(p)
    r = None
    for _ in range(10):                  # until MAVROS's state and odometry reached the bridge
        r = call_service(ros.arm_client, SetBool.Request(data=True), timeout=15.0,
                         resend_after=10.0)
        if r.success or not any(m in r.message for m in ("no position source", "no link")):
            break
        time.sleep(0.5)
    return r


def test_mavros_bridge_arms_and_drives_through_rc_override(rig, procs):
    d, mav, p, ros = rig()
    ros.feed(20.0)
    r = arm(ros, procs, p)
    assert r.success, (r.message, procs.output(p))
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0), procs.output(p)
    assert wait_for(lambda: mav.overrides > 50, 3.0)       # /mavros/rc/override at ~50 Hz


def test_mavros_bridge_publishes_diagnostics(rig, procs):
    """/diagnostics as the driver's: link, state, mode, armed, the override channels
    sent; and the last refusal (ArduSub's STATUSTEXT through MAVROS)."""
    import json

    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0)

    def bridge_diag():
        for m in reversed(ros.diag):
            st = m.status[0]
            if st.name == "mavros_bridge: vehicle":
                return st, {kv.key: kv.value for kv in st.values}
        return None, {}
    assert wait_for(lambda: bridge_diag()[1].get("state") == "armed"
                    and json.loads(bridge_diag()[1]["override"])[:6] != [1500] * 6, 3.0), \
        bridge_diag()
    st, kv = bridge_diag()
    assert kv["link"] == "up" and kv["mode"] == "MANUAL" and kv["armed"] == "True", kv
    assert kv["mavros.connected"] == "True" and kv["position"] == "True", kv
    assert ros.arm(False).success
    d.prearm_failure = "Hardware safety switch"
    r = arm(ros, procs, p)
    assert not r.success
    assert wait_for(lambda: "PreArm: Hardware safety switch" in bridge_diag()[1].get(
        "last_refusal", ""), 3.0), bridge_diag()


def test_mavros_bridge_stale_command(rig, procs):
    """Armed and driven, then no command: the bridge's stale-command rule (0.5 s)
    disarms with every motor neutral within 2 s. The motors move only on a command
    taken after the arming (rules.Rules.driving), so the 0.5 s rule, not the 3 s
    first-command rule, is the one that ends this run."""
    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0)
    ros.stop_feed()
    assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 2.0), procs.output(p)
    assert "stale command" in procs.output(p)


def test_mavros_bridge_a_wrench_from_before_arming_never_drives(rig, procs):
    """The driver's rule through MAVROS: a wrench that reached the bridge before the
    arming is no command, so every motor stays at 1500 after it, and with no command
    the first-command rule (3 s) disarms."""
    import json

    d, mav, p, ros = rig()
    assert ros.arm_client.wait_for_service(timeout_sec=20.0), procs.output(p)

    def commands_taken():
        for m in reversed(ros.diag):
            for kv in m.status[0].values:
                if m.status[0].name == "mavros_bridge: vehicle" and kv.key == "counts":
                    return json.loads(kv.value)["command"]
        return 0
    ros.feed(40.0)
    assert wait_for(lambda: commands_taken() > 10, 10.0), procs.output(p)
    ros.stop_feed()
    time.sleep(0.3)
    assert arm(ros, procs, p).success
    assert _neutral_while_armed(d, 0.5), d.servo[:8]
    assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 5.0), procs.output(p)
    assert "no command within" in procs.output(p)


@pytest.mark.parametrize("age", [3600.0, -86400.0, None])
def test_mavros_bridge_a_wrench_with_a_stale_future_or_no_stamp_ends_in_the_stale_command_failsafe(
        rig, procs, age):
    """Armed and driven, then only wrenches stamped an hour ago (a bag played on the
    topic), a day ahead, or unstamped (rules.command_problem, the driver's rule): none
    is a command, so the stale-command failsafe disarms and the motors go to 1500."""
    import threading

    from geometry_msgs.msg import WrenchStamped

    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0), procs.output(p)
    ros.stop_feed()
    stop = threading.Event()

    def feed():
        while not stop.is_set():
            m = WrenchStamped()
            if age is not None:
                t = ros.node.get_clock().now().nanoseconds * 1e-9 - age
                m.header.stamp.sec = int(t)
                m.header.stamp.nanosec = int((t - int(t)) * 1e9)
            m.header.frame_id = "base_link_frd"
            m.wrench.force.x = 40.0
            ros.cmd.publish(m)
            time.sleep(0.02)
    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 3.0), procs.output(p)
        assert "stale command" in procs.output(p)
        time.sleep(0.5)                          # the stream goes on: still neutral
        assert d.all_motors_neutral() and not d.armed, d.servo[:8]
    finally:
        stop.set()
        th.join(1.0)


def test_mavros_bridge_a_second_publisher_of_the_command_fails_safe_and_arming_is_refused(
        rig, procs):
    """The driver's rule in the bridge: a second publisher on /rov/cmd_wrench while
    armed drove the thrusters in turn with the first; now fail safe, arming refused."""
    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0), procs.output(p)
    pub, stop, th = _second_controller(ros, -20.0)
    try:
        assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 5.0), procs.output(p)
        r = call_service(ros.arm_client, SetBool.Request(data=True), timeout=15.0)
        assert not r.success and "2 publishers on /rov/cmd_wrench" in r.message, r.message
    finally:
        stop.set()
        th.join(5.0)
        ros.node.destroy_publisher(pub)


def test_mavros_bridge_mode_changed_by_pilot(rig, procs):
    d, mav, p, ros = rig()
    ros.feed(10.0)
    assert arm(ros, procs, p).success
    d.set_mode(STABILIZE)
    assert wait_for(lambda: not d.armed, 3.5), procs.output(p)
    assert "STABILIZE" in procs.output(p)


def test_mavros_bridge_shutdown(rig, procs):
    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0)
    rc, out = procs.stop(p, signal.SIGTERM)
    assert rc == 0, out
    assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 1.5)


def test_mavros_system_id_1_is_dropped_by_ardusub(rig, procs):
    """MAVROS's default system_id (1) is not SYSID_MYGCS: the vehicle arms, never moves."""
    d, mav, p, ros = rig(system_id=1)
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    time.sleep(1.0)
    assert d.overrides_dropped > 10 and d.overrides_taken == 0 and d.all_motors_neutral()


def test_kill9_of_the_bridge_all_motors_1500_while_mavros_heartbeats(rig, procs):
    """MAVROS keeps heartbeating (the GCS failsafe never fires) and never repeats an
    override; ArduSub's pilot-input failsafe stops the motors 3 s after the last one."""
    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0)
    os.killpg(p.pid, signal.SIGKILL)
    t0 = time.monotonic()
    assert wait_for(d.all_motors_neutral, 5.0)
    assert time.monotonic() - t0 < 3.5 and not d.armed


def test_mavros_gone_all_motors_1500_and_the_bridge_says_lost_link(rig, procs):
    """MAVROS itself dies while the bridge drives: no override reaches the vehicle any
    more, so ArduSub's pilot-input failsafe stops the motors 3 s after the last one,
    and the bridge, with no /mavros/state, goes to no link (2.5 s) and stays neutral."""
    d, mav, p, ros = rig()
    ros.feed(20.0)
    assert arm(ros, procs, p).success
    assert wait_for(lambda: d.servo[:4] != [1500] * 4, 2.0)
    mav.close()
    t0 = time.monotonic()
    assert wait_for(d.all_motors_neutral, 5.0)
    assert time.monotonic() - t0 < 3.5 and not d.armed
    assert wait_for(lambda: "lost link" in procs.output(p), 5.0), procs.output(p)
    assert d.all_motors_neutral() and not d.armed


@pytest.mark.slow
def test_rov_bringup_vehicle_driver_mavros_arms_and_drives(procs, rclpy_context, tmp_path):
    """`rov-bringup vehicle --driver mavros --arm`: the bridge beside the nodes, the
    controller on MAVROS's odometry, the vehicle armed through the bridge, driven, and
    disarmed at the end."""
    from pathlib import Path
    port = free_udp_port()
    d = ArduSubDouble(f"udpout:127.0.0.1:{port}", initial_eta=[2.0, 0.0, 1.0, 0.0, 0.0,
                                                               1.5707963267948966]).start()
    mav = MavrosDouble(rclpy_context, f"udpin:127.0.0.1:{port}", system_id=255)
    moved = []
    try:
        veh = procs.start([str(Path(sys.executable).parent / "rov-bringup"), "vehicle",
                           "--driver", "mavros", "--controller", "robust_ptnftsmc", "--arm",
                           "--duration", "20", "--out", str(tmp_path / "run")],
                          log=tmp_path / "vehicle.log", fork=False)
        while veh.poll() is None:
            if d.servo[:8] != [1500] * 8:
                moved.append(time.monotonic())
            time.sleep(0.05)
        text = procs.output(veh)
        assert veh.returncode == 0, text
        assert "vehicle armed: armed in MANUAL" in text and "vehicle disarmed" in text, text
        assert "/mavros/local_position/odom" in text and len(moved) > 20, text
        assert wait_for(lambda: not d.armed and d.all_motors_neutral(), 2.0)
    finally:
        mav.close()
        d.stop()
