"""rov_ardusub.link (the driver's MAVLink side, ROS-free) against the ArduSub double over
loopback UDP: streams, arming, each fault by its name, the sysid gate, the override values,
pass-through and what a dead driver leaves in each method."""
from __future__ import annotations

import os
import socket
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from ardusub_double import STABILIZE, ArduSubDouble  # noqa: E402
from rov_ardusub.link import ArduSubLink  # noqa: E402
from rov_description.thrusters import ThrusterModel  # noqa: E402
from rov_description.vehicle import load_vehicle  # noqa: E402


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture(scope="module")
def tm():
    return ThrusterModel(load_vehicle("bluerov2_heavy"))


def wait_for(cond, timeout=5.0, period=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(period)
    return bool(cond())


class Pair:
    """A double and a link on one free port; odometry samples collected."""

    def __init__(self, tm, double_kw=None, **link_kw):
        port = free_udp_port()
        self.odom = []
        self.link = ArduSubLink(f"udpin:127.0.0.1:{port}", thrusters=tm,
                                on_odometry=lambda *a: self.odom.append((time.time(), a)),
                                **link_kw)
        self.double = ArduSubDouble(f"udpout:127.0.0.1:{port}", **(double_kw or {}))
        self.link.start()
        self.double.start()

    def armed(self):
        assert wait_for(lambda: self.link.position_ok(), 5.0), self.link.status()
        ok, text = self.link.arm()
        assert ok, text
        return self

    def feed(self, tau):
        """Commands at 50 Hz from a thread, as the controller sends them."""
        import threading
        self._feeding = threading.Event()

        def run():
            while not self._feeding.is_set():
                self.link.set_wrench(tau)
                time.sleep(0.02)
        threading.Thread(target=run, daemon=True).start()
        return self

    def close(self):
        if hasattr(self, "_feeding"):
            self._feeding.set()
        self.link.close(neutral_for=0.1)
        self.double.stop()


@pytest.fixture
def pair(tm):
    made = []

    def make(double_kw=None, **kw):
        p = Pair(tm, double_kw, **kw)
        made.append(p)
        return p
    yield make
    for p in made:
        p.close()


def test_streams_requested_and_odometry_stamped_on_the_local_clock(pair):
    p = pair()
    assert wait_for(lambda: len(p.odom) > 40, 6.0), p.link.status()
    rates = p.link.stream_rates()
    assert rates[31] > 35 and rates[32] > 35, rates          # asked 50 Hz
    recv, (stamp, pos, q, v, w) = p.odom[-1]
    assert 0.0 <= recv - stamp < 0.05                       # measured before it arrived
    assert np.allclose(pos, p.double.truth[-1][2][0:3], atol=0.05)
    st = p.link.status()
    assert st["link"] == "up" and st["mode"] == "MANUAL"
    assert wait_for(lambda: p.link.status()["time.source"] == "timesync", 2.5)


def test_odometry_position_at_the_attitudes_time(pair):
    """Each odometry sample's position is the vehicle's at the time of its attitude
    (the stamp), not the last LOCAL_POSITION_NED's (sent after the attitude in the
    same tick, or in another tick: each stream has its own schedule): with the vehicle
    moving at > 0.25 m/s and turning, the published position is within 1 mm of the
    truth of the tick whose attitude it carries (the position 10-20 ms old would be
    2.5 mm or more off)."""
    p = pair().armed().feed(np.array([40.0, 0.0, 0.0, 0.0, 0.0, 3.0]))   # surge and yaw
    assert wait_for(lambda: len(p.odom) > 200, 10.0), p.link.status()
    truth = list(p.double.truth)
    qs = np.array([x[3:7] for _m, _w, x, _pwm, _armed in truth])
    ps = np.array([x[0:3] for _m, _w, x, _pwm, _armed in truth])
    checked = 0
    for _recv, (_stamp, pos, q, _v, _w) in p.odom[-100:]:
        k = int(np.argmin(np.linalg.norm(qs - q, axis=1)))
        if np.linalg.norm(ps[k] - ps[k - 1]) < 2.5e-3:   # slower than 0.25 m/s: skipped
            continue
        checked += 1
        assert np.linalg.norm(pos - ps[k]) < 1e-3, (pos, ps[k], ps[k - 1])
    assert checked > 50, checked


def test_arm_confirmed_by_heartbeat_and_wrench_moves_the_vehicle(pair):
    p = pair().armed()
    assert p.double.armed
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    assert wait_for(lambda: p.double.servo[:4] != [1500] * 4, 1.0)
    assert p.link.status()["override"][4] > 1500            # channel 5, forward


def test_arming_refused_without_position(pair):
    p = pair(double_kw={"position": False})
    assert wait_for(lambda: p.link.rules.state == "disarmed", 3.0)
    time.sleep(0.5)
    ok, text = p.link.arm()
    assert not ok and "no position source" in text and not p.double.armed
    assert p.odom == []                                     # no position -> no odometry


def test_arming_refusal_carries_ardusubs_statustext(pair):
    p = pair(double_kw={})
    p.double.prearm_failure = "Compass not calibrated"
    assert wait_for(lambda: p.link.position_ok(), 5.0)
    ok, text = p.link.arm()
    assert not ok and "PreArm: Compass not calibrated" in text, text


def test_disarm_request(pair):
    p = pair().armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    time.sleep(0.2)
    p.link.disarm()
    assert wait_for(lambda: not p.double.armed and p.double.all_motors_neutral(), 1.0)


def test_shutdown(pair, tm):
    p = pair().armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    time.sleep(0.2)
    p.link.close(neutral_for=0.2)
    assert wait_for(lambda: not p.double.armed and p.double.all_motors_neutral(), 1.0)
    assert p.double.rc[:6] == [1500] * 6


def test_stale_command(pair):
    p = pair(cmd_timeout=0.3).armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    t0 = time.monotonic()
    assert wait_for(lambda: not p.double.armed and p.double.all_motors_neutral(), 2.0)
    assert time.monotonic() - t0 < 1.0
    assert "stale command" in p.link.rules.reason


def test_lost_link(pair):
    p = pair(link_timeout=1.5).armed()
    for _ in range(5):
        p.link.set_wrench([10.0, 0, 0, 0, 0, 0])
        time.sleep(0.05)
    p.double.pause_link(True)               # both ways: a cut tether
    assert wait_for(lambda: p.link.rules.state == "no_link", 3.0)
    assert "lost link" in p.link.rules.reason and not p.link.rules.driving
    assert p.link.status()["override"][:6] == [1500] * 6
    # the vehicle side: ArduSub's own pilot-input failsafe disarms it 3 s after the last input
    assert wait_for(lambda: not p.double.armed, 4.0) and p.double.all_motors_neutral()
    assert "Lost manual control" in p.double.statustexts


def test_mode_changed_by_pilot(pair):
    p = pair().armed().feed([10.0, 0, 0, 0, 0, 0])
    time.sleep(0.2)
    p.double.set_mode(STABILIZE)
    assert wait_for(lambda: p.link.rules.state == "failsafe", 2.5)
    assert "STABILIZE" in p.link.rules.reason
    assert wait_for(lambda: not p.double.armed, 1.5)


def test_autopilot_reboot(pair):
    p = pair().armed()
    p.link.set_wrench([10.0, 0, 0, 0, 0, 0])
    p.double.reboot()
    assert wait_for(lambda: p.link.bootclock.reboots == 1, 3.0), p.link.status()
    assert p.link.rules.state in ("failsafe", "disarmed") and not p.link.rules.driving
    # the streams are asked again after the reboot and odometry resumes on the new clock
    n = len(p.odom)
    assert wait_for(lambda: len(p.odom) > n + 20, 6.0)
    recv, (stamp, *_rest) = p.odom[-1]
    assert 0.0 <= recv - stamp < 0.05


def test_sysid_gate(pair):
    """Overrides from a sysid other than SYSID_MYGCS are dropped without a reply: the
    vehicle arms (commands are taken from anyone) but never moves."""
    p = pair(sysid=254).armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    time.sleep(0.5)
    assert p.double.overrides_dropped > 10 and p.double.overrides_taken == 0
    assert p.double.all_motors_neutral()


def test_override_values_zero_and_65535_leave_the_channel():
    """Channels 1-8: 65535 unchanged, 0 released (keeps its value: no RC receiver);
    9-18: 0 and 65535 leave, 65534 releases (GCS_Common.cpp)."""
    port = free_udp_port()
    d = ArduSubDouble(f"udpout:127.0.0.1:{port}").start()
    from pymavlink import mavutil
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    try:
        assert gcs.wait_heartbeat(timeout=3)
        vals = [1600, 1400, 1500, 1550, 1700, 1450, 1500, 1500] + [1600] * 10
        gcs.mav.rc_channels_override_send(1, 1, *vals)
        assert wait_for(lambda: d.rc[0] == 1600 and d.rc[8] == 1600, 1.0)
        gcs.mav.rc_channels_override_send(1, 1, 0, 65535, 1500, 1500, 1500, 1500, 1500, 1500,
                                          0, 65535, 65534, *[1600] * 7)
        time.sleep(0.3)
        assert d.rc[0] == 1600 and d.rc[1] == 1400            # released / unchanged: kept
        assert d.rc[8] == 1600 and d.rc[9] == 1600 and d.rc[10] == 1600
    finally:
        gcs.close()
        d.stop()


def test_kill9_pilot_method_stops_the_motors_through_ardusubs_failsafe(pair):
    """A driver that dies without a word (its threads stop, nothing more is sent):
    the pilot-input failsafe (3 s) disarms the vehicle and the mixer's motors go to 1500."""
    p = pair().armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    assert wait_for(lambda: p.double.servo[:4] != [1500] * 4, 1.0)
    p.link._stop.set()                      # as kill -9: no neutral, no disarm
    t0 = time.monotonic()
    assert wait_for(p.double.all_motors_neutral, 5.0)
    dt = time.monotonic() - t0
    assert 2.5 < dt < 3.6, dt


def test_kill9_passthrough_leaves_the_thrusters_running(pair):
    """What pass-through cannot rely on: after the same death the vehicle disarms, but
    the pass-through outputs keep the channels' last pulses (SRV_Channel_aux.cpp)."""
    p = pair(method="passthrough", double_kw={"passthrough": True}).armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    assert wait_for(lambda: p.double.servo[:8] != [1500] * 8, 1.0)
    held = list(p.double.servo[:8])
    p.link._stop.set()
    assert wait_for(lambda: not p.double.armed, 5.0)
    time.sleep(0.3)
    assert p.double.servo[:8] == held and not p.double.all_motors_neutral()


def test_passthrough_disarm_sends_explicit_neutral(pair):
    p = pair(method="passthrough", double_kw={"passthrough": True}).armed()
    p.link.set_wrench([20.0, 0, 0, 0, 0, 0])
    assert wait_for(lambda: p.double.servo[:8] != [1500] * 8, 1.0)
    p.link.disarm()
    assert wait_for(p.double.all_motors_neutral, 1.0)
