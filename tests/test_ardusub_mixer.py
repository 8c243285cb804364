"""rov_ardusub.mixer: ArduSub's vectored-6DOF mixer against the double's own reading of
AP_Motors6DOF.cpp, the motor pairing, the inverse's residual, pass-through, the channels."""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from ardusub_double import _mix  # noqa: E402
from rov_ardusub import mixer  # noqa: E402
from rov_description.thrusters import ThrusterModel  # noqa: E402
from rov_description.vehicle import load_vehicle  # noqa: E402


@pytest.fixture(scope="module")
def tm():
    return ThrusterModel(load_vehicle("bluerov2_heavy"))


def test_mixer_matches_the_doubles_reading_with_normalisation():
    rng = np.random.default_rng(3)
    for directions in ([1] * 8, [1, -1, 1, -1, -1, 1, 1, -1]):
        for _ in range(300):
            ch = [int(c) for c in rng.integers(1100, 1901, 6)]
            p = mixer.channels_to_pilot(ch)
            got = mixer.motor_pwm(mixer.mix(p, directions))
            assert got.tolist() == _mix(ch, directions), ch


def test_normalisation_keeps_the_mix_direction_when_saturated():
    """Full forward and full lateral: yfl = +-2 on the horizontals, scaled by 1/2, not clipped."""
    u = mixer.mix([0, 0, 0, 0, 1.0, 1.0])      # yfl = [0, -2, 2, 0] -> / 2
    assert u[:4].tolist() == [0.0, -1.0, 1.0, 0.0]
    u = mixer.mix([0, 0, 0, 0, 1.0, 0.5])      # yfl = [-0.5, -1.5, 1.5, 0.5] -> / 1.5
    assert np.allclose(u[:4], [-1 / 3, -1.0, 1.0, 1 / 3])
    u = mixer.mix([1.0, 0, 0, 1.0, 0, 0])     # roll + throttle: |rpt| up to 2 -> / 2
    assert np.max(np.abs(u[4:])) == pytest.approx(1.0)
    assert np.all(np.abs(u[4:]) <= 1.0)


def test_motor_map_is_one_to_one_and_pushes_as_the_factors_say(tm):
    pairs = mixer.motor_map(tm.B)
    assert sorted(j for j, _ in pairs) == list(range(8))
    # full forward alone: every motor's force along its factor direction sums to +X
    inv = mixer.PilotInverse(tm)
    w = inv.realised(mixer.pilot_to_channels([0, 0, 0, 0, 0.5, 0]))
    assert w[0] > 10 and abs(w[1]) < 1e-6 and abs(w[5]) < 1e-6
    w = inv.realised(mixer.pilot_to_channels([0, 0, 0, 0.5, 0, 0]))   # throttle up
    assert w[2] < -10                                                  # -Z (NED) = up


def test_channel_map_is_ardusubs():
    ch = mixer.pilot_to_channels([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])   # roll pitch yaw thr fwd lat
    assert ch == [1580, 1540, 1660, 1620, 1700, 1740]               # 1 pitch 2 roll 3 thr 4 yaw ...
    assert np.allclose(mixer.channels_to_pilot(ch), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])


def test_pilot_inverse_realises_wrenches_inside_the_reachable_set(tm):
    """Random wrenches in half the inscribed box: realised within 2 % of each axis' reach
    (the channels are whole microseconds: 1 in 400 of the stick)."""
    inv = mixer.PilotInverse(tm)
    lim = tm.axis_limits()
    reach = np.minimum(-lim[:, 0], lim[:, 1])
    box = tm.inscribed_box()
    rng = np.random.default_rng(0)
    errs = []
    for _ in range(60):
        tau = rng.uniform(-0.5, 0.5, 6) * box
        ch, _, real = inv.solve(tau)
        assert real == pytest.approx(inv.realised(ch))
        errs.append(np.max(np.abs(real - tau) / reach))
    assert np.median(errs) < 0.01 and max(errs) < 0.02, (np.median(errs), max(errs))


def test_pilot_inverse_zero_is_neutral_and_nan_refused(tm):
    inv = mixer.PilotInverse(tm)
    ch, _, real = inv.solve(np.zeros(6))
    assert ch == [1500] * 6 and not np.any(real)
    with pytest.raises(ValueError, match="tau"):
        inv.solve([np.nan, 0, 0, 0, 0, 0])


@pytest.mark.parametrize("tau", [[1e5, 0, 0, 0, 0, 0], [1e300, 0, 0, 0, 0, 0],
                                 [-1e308, 0, 0, 0, 0, 0], [0, 0, 1e200, 0, 0, 0]])
def test_an_absurd_finite_command_is_the_saturated_one(tm, tau):
    """A finite but absurd wrench is scaled, its direction kept, to REACH_SCALE times
    the reach before the inverse: it realises what a just-saturating command does on
    its own axis (within 1 N or 1 N m on every other one), never an exception. Before,
    1e5 N of surge realised 80 N of heave, and 1e308 raised a LinAlgError."""
    inv = mixer.PilotInverse(tm)
    tau = np.array(tau, dtype=float)
    axis = int(np.argmax(np.abs(tau)))
    ch, _, real = inv.solve(tau)
    sat = np.zeros(6)
    sat[axis] = np.sign(tau[axis]) * mixer.REACH_SCALE * inv.axis_reach()[axis]
    ch_sat, _, real_sat = inv.solve(sat)
    assert ch == ch_sat and all(1100 <= c <= 1900 for c in ch), (ch, ch_sat)
    assert np.allclose(real, real_sat)
    others = np.delete(real, axis)
    assert np.max(np.abs(others)) < 1.0, real
    assert abs(real[axis]) > 0.9 * inv.axis_reach()[axis], real
    assert inv.solve_reference(tau)[0] == ch


def test_a_command_within_the_reach_scale_is_solved_as_given(tm):
    inv = mixer.PilotInverse(tm)
    rng = np.random.default_rng(5)
    for _ in range(20):
        tau = rng.uniform(-1, 1, 6) * inv.axis_reach() * mixer.REACH_SCALE
        assert np.array_equal(inv.within_reach(tau), tau)


def test_passthrough_realises_the_allocation(tm):
    pairs = mixer.motor_map(tm.B)
    box = tm.inscribed_box()
    rng = np.random.default_rng(1)
    for _ in range(30):
        tau = rng.uniform(-0.8, 0.8, 6) * box
        pwm = mixer.passthrough_pwm(tm, tau, pairs)
        real = mixer.passthrough_realised(tm, pwm, pairs)
        assert np.max(np.abs(real - tau)) < 1.0, (tau, real)


def test_neutral_override_values():
    assert mixer.neutral_override() == [1500] * 6 + [65535, 65535] + [0] * 10
    pt = mixer.neutral_override(passthrough=True)
    assert pt[8:16] == [1500] * 8 and pt[16:] == [0, 0]


def test_directions_must_be_plus_or_minus_one(tm):
    with pytest.raises(ValueError, match="MOT_n_DIRECTION"):
        mixer.PilotInverse(tm, [1, 0, 1, 1, 1, 1, 1, 1])


def test_reachable_box_is_what_the_mixer_realises_and_narrower_than_the_envelope(tmp_path,
                                                                                 monkeypatch):
    """The controller's output bound under the pilot method (reachable_box): random
    wrenches inside it and its 64 corners are realised within BOX_TOL (1 %) of each
    axis' reach; the corners of the allocation's inscribed box (the thrust envelope
    the controller otherwise bounds by) are not, by far; the cached answer is the
    computed one."""
    import itertools

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))   # an empty cache for the box
    inv = mixer.PilotInverse(ThrusterModel(load_vehicle("bluerov2_heavy"),
                                           voltage=mixer.DRIVER_VOLTAGE))
    box = inv.reachable_box()
    assert list(tmp_path.rglob("ardusub_box-*.json"))                 # kept
    assert np.array_equal(inv.reachable_box(), box)                   # and read back
    assert np.array_equal(inv.reachable_box(cache=False), box)        # the same answer
    rng = np.random.default_rng(7)
    pts = [rng.uniform(-1.0, 1.0, 6) * box for _ in range(200)]
    pts += [np.array(c) * box for c in itertools.product((-1.0, 1.0), repeat=6)]
    errs = [inv.realised_error(t) for t in pts]
    assert max(errs) <= mixer.BOX_TOL, max(errs)
    envelope = inv.tm.inscribed_box()
    assert np.all(box < envelope)
    worst = max(inv.realised_error(np.array(c) * envelope)
                for c in itertools.product((-1.0, 1.0), repeat=6))
    assert worst > 0.05, worst   # why the controller must not be bounded by the envelope


def test_compiled_solve_and_realised_equal_the_step_by_step_reference(tm):
    """PilotInverse.solve and .realised are one compiled call each (the driver's cost
    per command); they give the channels of the Python reference (start, _lm,
    pilot_to_channels) exactly and its realised wrench to rounding, for both
    directions, on wrenches inside and beyond the reachable range."""
    rng = np.random.default_rng(11)
    box = tm.inscribed_box()
    for directions in ([1] * 8, [1, -1, 1, -1, -1, 1, 1, -1]):
        inv = mixer.PilotInverse(tm, directions)
        for scale in (0.3, 1.0, 2.5):
            for _ in range(40):
                tau = rng.uniform(-scale, scale, 6) * box
                ch, p, real = inv.solve(tau)
                ch_ref, _, real_ref = inv.solve_reference(tau)
                assert ch == ch_ref, tau
                assert np.allclose(real, real_ref, rtol=1e-12, atol=1e-9), tau
                assert np.allclose(inv.realised(ch), inv.realised_reference(ch),
                                   rtol=1e-12, atol=1e-9)
                assert np.allclose(p, mixer.channels_to_pilot(ch))
