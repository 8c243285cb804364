"""The real-time policy of the cores, ROS-free: StampCheck,
ReferenceTrack, the envelope bound, SimCore's real-time command stamps."""
from __future__ import annotations

import numpy as np
import pytest

from rov_control.controllers import default_params, load_controller
from rov_control.controllers.base import Reference
from rov_control.core import ControllerCore, ReferenceTrack, StampCheck, clip_to_envelope
from rov_control.messages import MessageError, odometry_to_ned_frd
from rov_description.contract import STATE_NAMES
from rov_description.model import VehicleModel
from rov_description.vehicle import load_vehicle

NS = 1_000_000_000


def test_stamp_check_reasons():
    s = StampCheck(0.5, 0.05)
    now = 1_800_000_000 * NS
    assert s.check(0, now)[0] == "stale"                        # 1970
    assert s.check(now - 3600 * NS, now)[0] == "stale"          # 1 h old
    assert s.check(-5 * NS, now)[0] == "stale"                  # negative
    assert s.check(now + 3600 * NS, now)[0] == "future"         # 1 h ahead
    assert s.check(now + 40_000_000, now) is None               # within the tolerance
    assert s.check(now, now)[0] == "backwards"                  # older than the accepted one
    assert s.check(now + 40_000_000, now)[0] == "backwards"     # repeated
    assert s.check(now + 45_000_000, now) is None
    assert s.age_ns(now + 545_000_000) == 500_000_000
    s.set_timeout(0.1)
    assert s.check(now - 200_000_000, now)[0] == "stale"


def test_reference_track_carries_the_reference_to_the_stamp():
    tr = ReferenceTrack(size=4)
    r = Reference(np.array([1.0, 0, 0, 0, 0, 0]), np.array([2.0, 0, 0, 0, 0, 0]),
                  np.array([4.0, 0, 0, 0, 0, 0]))
    tr.add(10 * NS, r)
    got = tr.at(10 * NS + NS // 2, NS)
    assert got.eta_d[0] == pytest.approx(1.0 + 2.0 * 0.5 + 0.5 * 4.0 * 0.25)
    assert got.eta_d_dot[0] == pytest.approx(2.0 + 4.0 * 0.5)
    assert tr.at(10 * NS, NS) is r
    assert tr.at(12 * NS, NS) is None                          # gap beyond the limit
    tr.add(11 * NS, Reference(np.zeros(6), np.zeros(6), np.zeros(6)))
    assert tr.at(11 * NS + 1, NS).eta_d[0] == 0.0              # the nearest in time
    assert tr.at(10 * NS + 1, NS).eta_d[0] == pytest.approx(1.0, abs=1e-6)
    assert tr.at(10 * NS + 6 * NS // 10, NS).eta_d[0] == 0.0   # nearer to the later one
    for k in range(10):
        tr.add((20 + k) * NS, r)
    assert len(tr.items) == 4 and tr.newest_ns == 29 * NS


def test_envelope_bounds_the_command_and_flags_it():
    model = VehicleModel(load_vehicle("bluerov2_heavy"))
    env = model.vehicle.tau_max
    ctrl = load_controller("ptnftsmc")(model, default_params("ptnftsmc"))
    core = ControllerCore(ctrl, envelope=env)
    far = Reference(np.array([50.0, -40, 20, 0, 0, 1.0]), np.zeros(6), np.zeros(6))
    nu = np.array([2.0, -2.0, 1.0, 0.5, 0.5, 0.5])   # e_dot != 0 (docs/controllers.md)
    st = core.step(0, np.zeros(3), np.array([1.0, 0, 0, 0]), nu, "ned", "frd", far)
    assert st.reason is None
    assert np.all(np.abs(st.tau) <= env) and np.any(np.abs(st.tau) == env)
    assert st.state[STATE_NAMES.index("saturated")] == 1.0
    out, changed = clip_to_envelope(np.array([1.0, -1e9, 0, 0, 0, 0]), env)
    assert changed and out[1] == -env[1]


@pytest.mark.parametrize("s", [0.8, 1.3, 1.0011])
def test_non_unit_quaternion_refused(s):
    with pytest.raises(MessageError, match="unit quaternion"):
        odometry_to_ned_frd(np.zeros(3), np.array([s, 0, 0, 0]), np.zeros(6), "ned", "frd")


def test_sim_core_real_time_refuses_future_and_stale_commands_without_lock_out():
    from rov_sim.core import SimCore
    from rov_sim.plant import Plant
    plant = Plant(load_vehicle("bluerov2_heavy"), dt=0.001)
    plant.reset([0.0] * 6, [0.0] * 6)
    core = SimCore(plant, 10, 10_000_000)
    now = 1_800_000_000 * NS
    kw = dict(now_ns=now, future_tolerance_ns=50_000_000, timeout_ns=5 * NS)
    tau, reason, _ = core.check_command(now + 3600 * NS, "base_link_frd", [0.0] * 6, **kw)
    assert reason == "future"
    tau, reason, _ = core.check_command(now - 10 * NS, "base_link_frd", [0.0] * 6, **kw)
    assert reason == "stale"
    tau, reason, _ = core.check_command(now, "base_link_frd", [1.0] * 6, **kw)
    assert reason is None               # the future one locked nothing out
    core.accept(now, tau)


def test_sim_core_thruster_commands_follow_the_same_real_time_stamp_rules():
    from rov_description.stamps import clock_check
    now = 1_800_000_000 * NS
    assert clock_check(now + 3600 * NS, now, 5 * NS, 50_000_000)[0] == "future"
    assert clock_check(now - 10 * NS, now, 5 * NS, 50_000_000)[0] == "stale"
    assert clock_check(now, now, 5 * NS, 50_000_000) is None
    assert clock_check(now + 3600 * NS, None, None, 0) is None      # lockstep: no clock


def test_the_controller_and_the_simulator_judge_a_stamp_by_one_clock_rule():
    """StampCheck (odometry) and SimCore.check_command (commands) give the same
    reason and the same text for a stamp off the clock: one rule, written once."""
    from rov_sim.core import SimCore
    from rov_sim.plant import Plant
    now = 1_800_000_000 * NS
    sim = SimCore(Plant(load_vehicle("bluerov2_heavy")), 1, 1_000_000)
    for stamp in (now + 3600 * NS, now - 10 * NS, now + 60_000_000, now - 5 * NS - 1):
        odo = StampCheck(5.0, 0.05).check(stamp, now)
        _, reason, text = sim.check_command(stamp, "base_link_frd", [0.0] * 6, now_ns=now,
                                            future_tolerance_ns=50_000_000, timeout_ns=5 * NS)
        assert odo == (reason, text) and reason in ("future", "stale")


def test_the_thrust_envelope_projects_a_command_onto_what_the_thrusters_give():
    """The real-time default bound: B alloc(tau). Inside the envelope the command
    passes (to rounding), outside it comes back feasible and flagged."""
    from rov_control.core import ThrustEnvelope
    from rov_description.thrusters import ThrusterModel

    vehicle = load_vehicle("bluerov2_heavy")
    env = ThrustEnvelope(vehicle)
    model = ThrusterModel(vehicle)
    small = np.array([10.0, -5.0, 8.0, 0.5, -0.3, 0.2])
    out, changed = clip_to_envelope(small, env)
    assert not changed and np.allclose(out, small, atol=1e-9)
    big = np.array([500.0, 300.0, -400.0, 20.0, 10.0, 30.0])
    out, changed = clip_to_envelope(big, env)
    f = model.alloc(big)   # what the thrusters give for it: forces within their limits
    assert changed and np.all(f >= model.f_min) and np.all(f <= model.f_max)
    np.testing.assert_allclose(out, model.B @ f, atol=1e-12)
    assert np.all(np.abs(out) < np.abs(big))
    ctrl = load_controller("ptnftsmc")(VehicleModel(vehicle), default_params("ptnftsmc"))
    core = ControllerCore(ctrl, envelope=env)
    far = Reference(np.array([50.0, -40, 20, 0, 0, 1.0]), np.zeros(6), np.zeros(6))
    nu = np.array([2.0, -2.0, 1.0, 0.5, 0.5, 0.5])
    st = core.step(0, np.zeros(3), np.array([1.0, 0, 0, 0]), nu, "ned", "frd", far)
    np.testing.assert_allclose(st.tau, model.B @ model.alloc(st.tau), atol=1e-6)  # realisable
    assert st.state[STATE_NAMES.index("saturated")] == 1.0
