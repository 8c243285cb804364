"""Hostile inputs, round 10, at the controller: one test named after each defect
found, each failing on the code before its fix (the vehicle driver's are in
tests/test_ardusub_hostile.py, tests/test_ardusub_driver.py and
tests/test_mavros_bridge.py)."""
from __future__ import annotations

import time

from conftest import wait_for
from test_nodes import Driver, driver, odom_msg, wrench  # noqa: F401 (fixture)
from test_vehicle_path import GAP, NU, _time, arm, armed, sender, stats_of  # noqa: F401


def test_a_second_odometry_publisher_disarms_the_controller_and_arming_is_refused(
        procs, driver, armed, rclpy_context):
    """Armed on one odometry stream, a second publisher on /rov/odom (a simulator
    left running beside the vehicle's driver) sends another vehicle's state: the
    controller answered both in turn. Now it disarms (zero wrench, /rov/armed
    disarmed, which disarms the vehicle's driver) and refuses to arm, naming the count."""
    p, send, stats = armed
    for _ in range(3):
        send()
        time.sleep(GAP)
    assert any(wrench(m).any() for _, m in driver.commands()), "nothing non-zero commanded"
    other = Driver(rclpy_context, name="stray_simulator", reference=False)
    clock = other.node.get_clock()
    try:
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            other.pub_odom.publish(odom_msg(_time(clock.now().nanoseconds), (5.0, -3.0, 2.0),
                                            (1, 0, 0, 0), NU))
            send()
            time.sleep(0.05)
        t_check = time.monotonic()
        while time.monotonic() < t_check + 1.0:
            other.pub_odom.publish(odom_msg(_time(clock.now().nanoseconds), (5.0, -3.0, 2.0),
                                            (1, 0, 0, 0), NU))
            send()
            time.sleep(0.05)
        late = [m for t, m in driver.commands() if t > t_check + 0.2]
        assert late, "no command while both streams came"
        assert all(not wrench(m).any() for m in late), [wrench(m) for m in late][:3]
        r = arm(driver, send=send, tries=3)
        assert not r.success and "2 publishers on /rov/odom" in r.message, r.message
    finally:
        other.close()
    _st, out = stats_of(procs, p, stats)
    assert "2 publishers on /rov/odom" in out, out
