"""Hostile inputs, round 10, at the controller: one test named after each defect
found, each failing on the code before its fix (the vehicle driver's are in
tests/test_ardusub_hostile.py, tests/test_ardusub_driver.py and
tests/test_mavros_bridge.py)."""
from __future__ import annotations

import time

import numpy as np
import pytest

from conftest import wait_for
from test_nodes import Driver, driver, odom_msg, wrench  # noqa: F401 (fixture)
from test_vehicle_path import GAP, NU, _time, arm, armed, sender, set_param, stats_of  # noqa: F401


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


# ---- every gain at absurd finite values (generated from each controller's PARAMS) -------

ABSURD = (1e308, -1e308, 1e-308, -1e-308, 1e15, -1e15, 0.0, 2 ** 53 + 1)


def _absurd_cases():
    from rov_control.controllers import available_controllers, load_controller

    for name in available_controllers():
        for gain, par in load_controller(name).PARAMS.items():
            if par.kind in ("float", "int") or hasattr(par, "n"):
                yield name, gain


@pytest.mark.parametrize("name, gain", list(_absurd_cases()))
def test_every_gain_at_absurd_finite_values_is_refused_naming_it_or_steps_finite(name, gain):
    """Each numeric gain of each controller at 1e308, -1e308, 1e-308, 1e15, 0, 2^53 + 1:
    either ControllerConfigError naming the gain, or accepted and 20 real-time steps
    (the thrust envelope on) that each answer a finite command. Before: ftsmc p,
    ptnftsmc k2 / p2 / q2, ptsmc beta / p / q, robust_ptnftsmc disturbance_rate_p
    raised OverflowError or ZeroDivisionError out of configure (a traceback at start,
    and out of the node's parameter callback at run time), and robust_ptnftsmc Tc or
    wave_frequency = 1e-308 were accepted, then ZeroDivisionError out of the step
    (out of the node's odometry callback: the controller stopped)."""
    from rov_control.controllers import default_params, load_controller
    from rov_control.controllers.base import ControllerConfigError, Reference
    from rov_control.core import ControllerCore, ThrustEnvelope
    from rov_control.reference import make_trajectory
    from rov_description import load_vehicle
    from rov_description.model import VehicleModel

    vehicle = load_vehicle("bluerov2_heavy")
    model, env = VehicleModel(vehicle), ThrustEnvelope(vehicle)
    cls, par = load_controller(name), load_controller(name).PARAMS[gain]
    traj = make_trajectory("helix")
    q = np.array([0.99, 0.05, 0.05, 0.1])
    q /= np.linalg.norm(q)
    for v in ABSURD:
        value = [v] * par.n if hasattr(par, "n") else (
            int(v) if par.kind == "int" and abs(v) < 1e300 else v)
        ctrl = cls(model, default_params(name))
        try:
            ctrl.configure({gain: value})
        except ControllerConfigError as exc:
            assert f"'{gain}'" in str(exc), (v, str(exc))
            continue
        core = ControllerCore(ctrl, envelope=env)
        for k in range(20):
            r = traj.sample(0.02 * k)
            st = core.step(20_000_000 * k + 1, np.array([0.3, -0.2, 0.5]), q,
                           np.array([0.1, 0, 0, 0, 0, 0.1]), "ned", "frd",
                           Reference(r.eta_d, r.eta_d_dot, r.eta_d_ddot))
            assert np.all(np.isfinite(st.tau_out)), (v, k, st.tau_out)


def test_a_gain_whose_constants_overflow_set_at_run_time_is_refused_and_the_node_runs(
        procs, driver):
    """set_parameters ftsmc.p = 1e15 on a running controller: OverflowError out of the
    parameter callback. Now refused with the gain named; the node goes on."""
    from test_nodes import controller_args

    p = procs.start(controller_args("-p", "controller:=ftsmc"))
    assert wait_for(driver.matched, 20.0), "controller did not connect"
    r = set_param(driver, "ftsmc.p", 1e15)
    assert not r.successful
    assert "'p' = 1000000000000000.0" in r.reason and "1 < value" in r.reason, r.reason
    assert set_param(driver, "ftsmc.p", 1.5).successful
    assert p.poll() is None
    procs.stop(p)
