"""rov_ardusub.rules (the failure rules shared by the driver and the MAVROS bridge) and
rov_ardusub.clock (the boot clock on the ROS clock), each rule by its name."""
from __future__ import annotations

import pytest

from rov_ardusub.clock import BootClock
from rov_ardusub.rules import MANUAL, Rules

STABILIZE = 0


def armed_rules(t=0.0):
    r = Rules(cmd_timeout=0.5, link_timeout=2.5)
    r.heartbeat(t, MANUAL, False)
    assert r.request_arm(t) is None
    r.heartbeat(t + 0.1, MANUAL, True)
    assert r.state == "armed" and not r.driving     # neutral until the first command
    return r


def test_no_link_refuses_arming_and_never_drives():
    r = Rules()
    assert r.request_arm(0.0) is not None
    assert not r.driving


def test_arming_waits_for_the_heartbeat_in_manual():
    r = Rules()
    r.heartbeat(0.0, STABILIZE, False)
    r.request_arm(0.0)
    r.heartbeat(0.5, STABILIZE, True)
    assert r.state == "arming" and not r.driving
    r.heartbeat(1.0, MANUAL, True)
    assert r.state == "armed" and not r.driving
    r.command(1.05)
    assert r.driving


def test_disarm_request():
    r = armed_rules()
    r.command(0.5)
    r.request_disarm(1.0)
    assert not r.driving and r.disarm_pending and r.disarm_due(1.0)
    assert not r.disarm_due(1.1)          # repeated every disarm_repeat s, not every tick
    assert r.disarm_due(1.6)
    r.heartbeat(2.0, MANUAL, False)
    assert not r.disarm_pending


def test_shutdown():
    r = armed_rules()
    r.command(0.5)
    r.shutdown(1.0)
    assert not r.driving and r.disarm_pending and r.reason == "shutdown"


def test_no_command_after_arming():
    r = armed_rules()                      # armed at 0.1 s, no command since
    r.heartbeat(2.0, MANUAL, True)
    r.tick(3.0)
    assert r.state == "armed" and not r.driving      # neutral meanwhile
    r.tick(3.2)
    assert r.state == "failsafe" and "no command within" in r.reason


def test_a_command_from_before_arming_never_drives():
    """A wrench that came before the arming (the controller's last one before a
    disarm, a test publisher's, one from minutes ago) is no command: armed, the
    thrusters stay neutral until a command arrives after the arming."""
    r = Rules(cmd_timeout=0.5, link_timeout=2.5)
    r.heartbeat(0.0, MANUAL, False)
    r.command(0.05)                        # before the arm request
    assert r.request_arm(1.0) is None
    r.command(1.05)                        # between the request and the confirmation
    r.heartbeat(1.1, MANUAL, True)
    assert r.state == "armed" and not r.driving
    r.tick(1.5)
    assert r.state == "armed" and not r.driving
    r.command(1.6)
    assert r.driving
    r.tick(2.0)
    assert r.driving
    r.tick(2.15)                           # and the stale rule counts from that one
    assert r.state == "failsafe" and "stale command" in r.reason and not r.driving


def test_stale_command():
    r = armed_rules()
    r.command(0.2)
    r.tick(0.6)
    assert r.driving
    r.tick(0.75)
    assert r.state == "failsafe" and r.disarm_pending and "stale command" in r.reason


def test_lost_link():
    r = armed_rules()
    for k in range(1, 25):
        r.command(0.1 * k)
    r.tick(2.5)
    assert r.driving
    r.tick(2.7)
    assert r.state == "no_link" and r.disarm_pending and "lost link" in r.reason


def test_mode_changed_by_pilot():
    r = armed_rules()
    r.command(0.5)
    r.heartbeat(0.6, STABILIZE, True)
    assert r.state == "failsafe" and r.disarm_pending and "STABILIZE" in r.reason


def test_vehicle_disarmed_itself():
    r = armed_rules()
    r.heartbeat(0.6, MANUAL, False)
    assert r.state == "failsafe" and "disarmed itself" in r.reason


def test_autopilot_reboot():
    r = armed_rules()
    r.reboot(0.7)
    assert r.state == "failsafe" and r.disarm_pending and "rebooted" in r.reason


def test_failsafe_latches_until_the_next_arm():
    r = armed_rules()
    r.heartbeat(0.6, STABILIZE, True)
    r.heartbeat(1.6, MANUAL, True)       # back in MANUAL: still no driving without a new arm
    assert not r.driving
    assert r.request_arm(2.0) is None
    r.heartbeat(2.1, MANUAL, True)
    assert not r.driving
    r.command(2.15)
    assert r.driving


def test_clock_estimated_offset_is_the_least_latency():
    c = BootClock()
    for k, lat in enumerate([0.030, 0.012, 0.020, 0.050, 0.015]):
        c.observe(int((100.0 + 0.02 * k) * 1000), 5000.0 + 0.02 * k + lat)
    assert c.offset == pytest.approx(4900.0 + 0.012, abs=1e-6)
    assert c.source == "arrivals" and c.jitter > 0.005


def test_clock_timesync_takes_the_least_round_trip():
    c = BootClock()
    c.timesync(10.0, 10.040, int(5.030e9))    # rtt 40 ms, answer late
    c.timesync(11.0, 11.004, int(6.002e9))    # rtt 4 ms
    assert c.offset == pytest.approx(11.002 - 6.002, abs=1e-9)
    assert c.source == "timesync" and c.rtt == pytest.approx(0.004)


def test_clock_reboot_restarts_the_estimate():
    c = BootClock()
    c.observe(600_000, 1000.0)
    assert not c.observe(600_500, 1000.5)
    assert c.observe(1_200, 1001.0)            # time_boot_ms went back: a reboot
    assert c.reboots == 1 and c.offset == pytest.approx(1001.0 - 1.2)
