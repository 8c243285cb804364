"""The vehicle driver on hostile input: MAVLink messages from another component of
the vehicle's system, absurd finite values, boot-clock jumps, wrenches with stale,
future or no stamps, absurd parameters and connection strings. Each ends with
neutral overrides (1500) or a one-line refusal, and nothing absurd becomes
odometry. The rules are rov_ardusub.rules (sample_problem, command_problem,
connect_problem); the failure table of docs/interfaces.md lists each case."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from test_ardusub_link import pair, tm, wait_for  # noqa: E402,F401 (fixtures)
from rov_ardusub import rules  # noqa: E402


def _injector(double, compid):
    """A MAVLink encoder writing through the double's own socket as (1, compid): the
    link sees another component of the vehicle's system, from the vehicle's address."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    return mav.MAVLink(double.conn, srcSystem=1, srcComponent=compid)


def _spray(fn, seconds, period=0.01):
    stop = threading.Event()

    def run():
        while not stop.is_set():
            fn()
            time.sleep(period)
    th = threading.Thread(target=run, daemon=True)
    th.start()
    time.sleep(seconds)
    stop.set()
    th.join()


# ---- MAVLink from another component of system 1 --------------------------------------


def test_another_components_heartbeat_does_not_fail_safe_an_armed_vehicle(pair):
    """A camera's heartbeat (sysid 1, compid 100, MAV_TYPE_CAMERA, disarmed, custom
    mode 0) was taken as the autopilot's: 'the vehicle disarmed itself', failsafe,
    moments after arming on a vehicle with a camera manager. Only the autopilot
    (compid 1) is the vehicle now."""
    p = pair().armed().feed([10.0, 0, 0, 0, 0, 0])
    cam = _injector(p.double, 100)
    m = cam
    _spray(lambda: m.heartbeat_send(30, 8, 0, 0, 3), 1.5, 0.05)   # MAV_TYPE_CAMERA, INVALID
    assert p.link.rules.state == "armed", p.link.rules.events[-5:]
    assert p.double.armed


def test_another_components_attitude_is_not_odometry(pair):
    """A gimbal's ATTITUDE_QUATERNION (compid 154), upside down, was published as
    the vehicle's attitude."""
    p = pair()
    assert wait_for(lambda: len(p.odom) > 20, 6.0), p.link.status()
    gimbal = _injector(p.double, 154)
    n = len(p.odom)
    _spray(lambda: gimbal.attitude_quaternion_send(p.double.boot_ms(), 0.0, 1.0, 0.0, 0.0,
                                                   0.0, 0.0, 0.0, [0.0] * 4), 1.0)
    later = p.odom[n:]
    assert later, "no odometry while the gimbal spoke"
    assert all(abs(q[1]) < 0.5 for _, (_, _, q, _, _) in later), "the gimbal's attitude"


# ---- absurd finite values from the autopilot -------------------------------------------


@pytest.mark.parametrize("pos, vel", [((0.0, 0.0, 1e30), (0.0, 0.0, 0.0)),
                                      ((1e5, 0.0, 1.0), (0.0, 0.0, 0.0)),
                                      ((0.0, 0.0, 1.0), (0.0, 1e30, 0.0))])
def test_an_absurd_finite_position_or_velocity_is_never_odometry(pair, pos, vel):
    """LOCAL_POSITION_NED of 1e30 m (a diverged EKF, a bogus message) became
    odometry, and the controller would push the envelope towards it."""
    p = pair()
    assert wait_for(lambda: len(p.odom) > 20, 6.0), p.link.status()
    ap = _injector(p.double, 1)
    n = len(p.odom)
    _spray(lambda: ap.local_position_ned_send(p.double.boot_ms(), *pos, *vel), 1.0, 0.005)
    for _, (_, q_pos, _, v_body, _) in p.odom[n:]:
        assert np.abs(q_pos).max() <= rules.POSITION_MAX, q_pos
        assert np.abs(v_body).max() <= rules.SPEED_MAX, v_body
    assert p.link.counts["rejected_sample"] > 0, p.link.counts


def test_absurd_body_rates_are_never_odometry(pair):
    p = pair()
    assert wait_for(lambda: len(p.odom) > 20, 6.0), p.link.status()
    ap = _injector(p.double, 1)
    n = len(p.odom)
    _spray(lambda: ap.attitude_quaternion_send(p.double.boot_ms(), 1.0, 0.0, 0.0, 0.0,
                                               1e30, 0.0, 0.0, [0.0] * 4), 1.0)
    assert all(np.abs(w).max() <= rules.RATE_MAX for _, (*_, w) in p.odom[n:])
    assert p.link.counts["rejected_sample"] > 0, p.link.counts


def test_time_boot_ms_jumping_a_day_forward_then_back_fails_safe_to_neutral(pair):
    """One attitude stamped a day ahead, then the autopilot's clock as before: the
    boot clock went back by a day (a reboot, by the rule): failsafe, neutral, disarm."""
    p = pair().armed().feed([10.0, 0, 0, 0, 0, 0])
    time.sleep(0.3)
    ap = _injector(p.double, 1)
    ap.attitude_quaternion_send(p.double.boot_ms() + 86_400_000, 1.0, 0.0, 0.0, 0.0,
                                0.0, 0.0, 0.0, [0.0] * 4)
    assert wait_for(lambda: p.link.rules.state == "failsafe", 2.0), p.link.rules.events[-5:]
    assert wait_for(lambda: p.link.status()["override"][:6] == [1500] * 6, 0.5)
    assert wait_for(lambda: not p.double.armed, 2.0)


# ---- the UDP link: other senders on the driver's port ------------------------------------


def _datagrams():
    """Malformed and foreign datagrams: random bytes, a truncated heartbeat, a bad CRC,
    a MAVLink 1 frame, a 60 kB datagram of start markers, bad incompat flags, a wrong
    length, and a valid heartbeat of another system (a ground station)."""
    import random

    from pymavlink.dialects.v20 import ardupilotmega as mav

    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(enc.heartbeat_encode(12, 3, 0x81, 19, 4).pack(enc))
    gcs = mav.MAVLink(None, srcSystem=200, srcComponent=190)
    other = bytes(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
    rng = random.Random(7)
    out = []
    for i in range(400):
        k = i % 8
        if k == 0:
            b = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        elif k == 1:
            b = hb[:rng.randrange(1, len(hb))]
        elif k == 2:
            b = hb[:-1] + bytes([hb[-1] ^ 0xFF])
        elif k == 3:
            b = bytes([0xFE, 9, 0, 1, 1, 0]) + bytes(9) + b"\x00\x00"
        elif k == 4:
            b = bytes([0xFD]) * 60000
        elif k == 5:
            b = hb[:2] + b"\xff" + hb[3:]
        elif k == 6:
            b = hb[:1] + b"\xff" + hb[2:]
        else:
            b = other
        out.append(b)
    return out


def _link_port(p):
    return p.link.conn.port.getsockname()[1]


def test_datagrams_from_many_new_addresses_never_stop_the_link(pair):
    """Armed and driving, 400 malformed or foreign datagrams, each from a new address:
    pymavlink's UDP server added each address to the set its sending thread was
    iterating, and the send raised "Set changed size during iteration" out of
    set_wrench (in the driver: the ROS callback, which stopped the node) or the send
    thread. Now the link drives on: both threads alive, still armed, every command
    taken, nothing of it parsed as the vehicle's."""
    p = pair().armed()
    errors = []
    stop = threading.Event()

    def feed():
        while not stop.is_set():
            try:
                p.link.set_wrench([10.0, 0, 0, 0, 0, 0])
            except Exception as exc:  # noqa: BLE001
                errors.append(repr(exc))
            time.sleep(0.005)
    th = threading.Thread(target=feed, daemon=True)
    th.start()
    port = _link_port(p)
    try:
        for b in _datagrams():
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.sendto(b, ("127.0.0.1", port))
            s.close()
            time.sleep(0.002)
        time.sleep(0.5)
    finally:
        stop.set()
        th.join(timeout=5.0)
    assert not errors, errors[:3]
    assert all(t.is_alive() for t in p.link._threads), p.link.counts
    assert p.link.rules.state == "armed", p.link.rules.events[-5:]
    assert p.double.armed
    assert p.link.counts["bad_data"] > 0, p.link.counts
    assert p.link.counts.get("send_exception", 0) == 0, p.link.counts


def test_a_stray_sender_on_the_drivers_port_gets_no_override(pair):
    """One datagram from another address (a ground station, a second vehicle, anything
    sending to 14550) and pymavlink's UDP server sent it every override, heartbeat and
    command after it: 51 overrides in a second. Now the driver sends only to the
    address the vehicle speaks from."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    p = pair().armed().feed([10.0, 0, 0, 0, 0, 0])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.1)
    try:
        s.sendto(b"hello", ("127.0.0.1", _link_port(p)))
        parser = mav.MAVLink(None)
        got = []
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            try:
                data = s.recv(65535)
            except socket.timeout:
                continue
            got += [m.get_type() for m in parser.parse_buffer(data) or ()]
    finally:
        s.close()
    assert got == [], got[:10]
    assert p.link.rules.state == "armed", p.link.rules.events[-5:]
    assert p.double.overrides_taken > 0


def test_a_second_vehicle_with_the_same_sysid_fails_safe_and_arming_is_refused(pair):
    """A second vehicle at ArduSub's default sysid 1 sending to the driver's port (two
    BlueROV2s on one network): both were sent every override and the arm command, and
    their two streams were taken as one vehicle. Now two addresses speaking as the
    vehicle fail safe (neutral and disarm to both) and arming is refused, naming them."""
    from ardusub_double import ArduSubDouble

    p = pair().armed().feed([10.0, 0, 0, 0, 0, 0])
    port = _link_port(p)
    d2 = ArduSubDouble(f"udpout:127.0.0.1:{port}", boot_time=5000.0).start()
    try:
        assert wait_for(lambda: p.link.rules.state == "failsafe", 4.0), p.link.rules.events[-5:]
        assert "addresses" in p.link.rules.reason, p.link.rules.reason
        assert wait_for(lambda: not p.double.armed and p.double.all_motors_neutral(), 3.0)
        assert not d2.armed and d2.all_motors_neutral()
        ok, text = p.link.arm(timeout=1.0)
        assert not ok
        assert "2 addresses" in text and "arming refused" in text, text
        assert not p.double.armed and not d2.armed
    finally:
        d2.stop()


def test_an_error_in_the_send_thread_fails_safe_and_the_keepalive_goes_on(pair, monkeypatch):
    """Any exception in the send thread (there: a pymavlink RuntimeError) ended the
    thread: no more timeouts, keep-alive or disarm, while set_wrench kept driving from
    the ROS thread, and when the commands stopped nothing went neutral (in pass-through
    the thrusters would have run on). Now the thread fails safe and goes on."""
    p = pair(method="passthrough", double_kw={"passthrough": True}).armed().feed(
        [10.0, 0, 0, 0, 0, 0])
    assert wait_for(lambda: p.double.servo[:8] != [1500] * 8, 3.0), p.double.servo
    calls = []

    def broken(now):
        calls.append(now)
        raise RuntimeError("Set changed size during iteration")
    monkeypatch.setattr(p.link, "_request_streams", broken)
    p.link.last_stream_request = -1e9
    assert wait_for(lambda: calls, 3.0)
    assert wait_for(lambda: p.link.rules.state == "failsafe", 2.0), p.link.rules.events[-5:]
    p._feeding.set()
    assert wait_for(lambda: p.double.servo[:8] == [1500] * 8 and not p.double.armed, 3.0), \
        p.double.servo
    assert all(t.is_alive() for t in p.link._threads)
    n = p.link.counts["override"]
    assert wait_for(lambda: p.link.counts["override"] > n + 10, 3.0), p.link.counts


# ---- the rules, ROS-free ---------------------------------------------------------------


def test_sample_problem_names_each_absurd_value():
    ok = ((0.0, 0.0, 1.0), (0.1, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.1))
    assert rules.sample_problem(*ok) is None
    for i, bad in ((0, (0.0, 0.0, 1e30)), (1, (0.0, 1e30, 0.0)), (2, (2.0, 0.0, 0.0, 0.0)),
                   (2, (0.0, 0.0, 0.0, 0.0)), (3, (40.0, 0.0, 0.0)), (0, (np.nan, 0.0, 0.0)),
                   (3, (np.inf, 0.0, 0.0))):
        args = list(ok)
        args[i] = bad
        assert rules.sample_problem(*args), (i, bad)


def test_command_problem_refuses_unset_stale_and_future_stamps():
    now = 1.7e9
    assert rules.command_problem(now - 0.02, now) is None
    assert rules.command_problem(now - 1.0, now) is None        # a loaded machine's latency
    assert "not stamped" in rules.command_problem(0.0, now)
    assert "ago" in rules.command_problem(now - 3600.0, now)
    assert "ago" in rules.command_problem(now - rules.COMMAND_STALE - 0.01, now)
    assert "ahead" in rules.command_problem(now + 86400.0, now)
    assert rules.command_problem(float("nan"), now)


# ---- the node: wrenches, parameters, connection strings ----------------------------------


@pytest.mark.parametrize("age", [3600.0, -86400.0, None])
def test_a_wrench_with_a_stale_future_or_no_stamp_never_drives_and_fails_safe(
        procs, rclpy_context, tmp_path, age):
    """Armed, then only wrenches stamped an hour ago (a bag played on the topic), a
    day ahead, or unstamped: they drove the thrusters. Now none is a command, and
    the stale-command failsafe stops the vehicle."""
    from geometry_msgs.msg import WrenchStamped

    from test_ardusub_driver import Ros
    from test_ardusub_link import free_udp_port
    from ardusub_double import ArduSubDouble

    port = free_udp_port()
    d = ArduSubDouble(f"udpout:127.0.0.1:{port}").start()
    p = procs.start([sys.executable, "-m", "rov_ardusub.driver_node", "--ros-args",
                     "-p", f"connect:=udpin:127.0.0.1:{port}"], log=tmp_path / "driver.log",
                    fork=False)
    ros = Ros(rclpy_context)
    stop = threading.Event()
    feeder = None
    try:
        assert wait_for(lambda: len(ros.odom) > 10, 20.0), procs.output(p)
        r = ros.arm(True)
        assert r.success, r.message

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
        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        t_end = time.monotonic() + 4.0
        while time.monotonic() < t_end:
            assert d.all_motors_neutral(), (d.servo[:8], procs.output(p))
            time.sleep(0.02)
        assert wait_for(lambda: not d.armed, 3.0), procs.output(p)   # first-command failsafe
    finally:
        stop.set()
        if feeder is not None:   # before the publisher goes (it published into a destroyed one)
            feeder.join(timeout=5.0)
        ros.close()
        procs.stop(p)
        d.stop()


@pytest.mark.parametrize("param, words", [
    ("connect:=bogus", ["connect", "serial device"]),
    ("connect:=/dev/ttyACM_no_such_device", ["connect", "/dev/ttyACM_no_such_device",
                                             "does not exist"]),
    # opened by pyserial (requirements.txt), which refuses a device that is no tty
    ("connect:=/dev/null", ["connect", "/dev/null", "Could not configure port"]),
    ("connect:=udpin:0.0.0.0:99999", ["connect", "[1, 65535]"]),
    ("connect:=udpout:no.such.host.invalid:14550", ["connect", "does not resolve"]),
    ("sysid:=abc", ["sysid", "an integer"]),
    ("rate:=50", ["rate", "a float"]),
    ("odom_topic:=bad topic", ["odom_topic", "not a valid ROS topic name"]),
    ("cmd_topic:=/rov/odom", ["cmd_topic", "odom_topic"]),
    ("stats_file:=/nonexistent/x.json", ["stats_file", "does not exist"]),
])
def test_driver_refuses_an_absurd_parameter_in_one_line(param, words):
    """Each of these was a traceback (pyserial missing, OverflowError, rclpy's
    InvalidParameterTypeException, InvalidTopicNameException, RCLError, a
    FileNotFoundError at exit) or, for a host that does not resolve, a driver
    running with no link and no word."""
    r = subprocess.run([sys.executable, "-m", "rov_ardusub.driver_node", "--ros-args",
                        "-p", param], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("ardusub_driver: error:")]
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.mark.parametrize("param, words", [
    ("rate:=50", ["rate", "a float"]),
    ("cmd_topic:=bad topic", ["cmd_topic", "not a valid ROS topic name"]),
    ("odom_topic:=/rov/cmd_wrench", ["odom_topic", "cmd_topic"]),
])
def test_mavros_bridge_refuses_an_absurd_parameter_in_one_line(param, words):
    """The bridge's parameters as the driver's: tracebacks before (rclpy's
    InvalidParameterTypeException, InvalidTopicNameException)."""
    r = subprocess.run([sys.executable, "-m", "rov_ardusub.mavros_bridge", "--ros-args",
                        "-p", param], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("mavros_bridge: error:")]
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], lines[0]
