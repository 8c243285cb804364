"""Reference trajectories: eq. (36) as printed, the helix, the set-point."""
import math

import numpy as np
import pytest

from rov_control.reference import (Helix, SetPoint, Spiral36, TrajectoryConfigError,
                                   available_trajectories, make_trajectory)

TIMES = [0.0, 0.37, 1.5707963, 7.0, 19.9, 40.0, 123.4]


def fd_derivatives(traj, t, h=1e-4):
    """Central differences of eta_d and eta_d_dot (independent of the analytic forms)."""
    a, b = traj.sample(t - h), traj.sample(t + h)
    return (b.eta_d - a.eta_d) / (2 * h), (b.eta_d_dot - a.eta_d_dot) / (2 * h)


def test_spiral36_is_eq36_as_printed():
    tr = make_trajectory("spiral36")
    for t in TIMES:
        ref = tr.sample(t)
        w = 0.05 * math.pi
        expected = [5 * math.cos(w * t) + 5, 5 * math.sin(w * t) + 5, -0.25 * t, t, t, -0.25]
        np.testing.assert_allclose(ref.eta_d, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name,params", [
    ("spiral36", None),
    ("helix", None),
    ("helix", {"radius": 2.0, "angular_rate": -0.3, "depth_rate": 0.1, "center_x": -1.0,
               "center_y": 4.0, "z0": 3.0}),
])
def test_analytic_derivatives_match_finite_differences(name, params):
    tr = make_trajectory(name, params)
    for t in TIMES[1:]:
        ref = tr.sample(t)
        d1, d2 = fd_derivatives(tr, t)
        np.testing.assert_allclose(ref.eta_d_dot, d1, rtol=0, atol=1e-7)
        np.testing.assert_allclose(ref.eta_d_ddot, d2, rtol=0, atol=1e-7)


def test_helix_has_the_spiral_position_level_attitude_and_heading_along_the_path():
    spiral, helix = Spiral36(), Helix()
    prev = None
    for t in np.linspace(0.0, 80.0, 801):
        r, h = spiral.sample(t), helix.sample(t)
        np.testing.assert_allclose(h.eta_d[:3], r.eta_d[:3], atol=1e-12)
        np.testing.assert_allclose(h.eta_d_dot[:3], r.eta_d_dot[:3], atol=1e-12)
        assert h.eta_d[3] == 0.0 and h.eta_d[4] == 0.0
        vx, vy = h.eta_d_dot[0], h.eta_d_dot[1]
        heading = math.atan2(vy, vx)
        assert abs(math.remainder(h.eta_d[5] - heading, 2 * math.pi)) < 1e-9
        if prev is not None:  # unwrapped: no 2 pi jumps
            assert abs(h.eta_d[5] - prev) < 0.1
        prev = h.eta_d[5]


def test_helix_holds_the_start_pose_before_start_time():
    h = Helix({"start_time": 5.0})
    for t in (0.0, 2.0, 4.999):
        ref = h.sample(t)
        np.testing.assert_allclose(ref.eta_d, h.sample(5.0).eta_d, atol=1e-12)
        assert not ref.eta_d_dot.any() and not ref.eta_d_ddot.any()
    # from start_time on it is the default helix shifted in time
    np.testing.assert_allclose(h.sample(12.0).eta_d, Helix().sample(7.0).eta_d, atol=1e-12)


def test_setpoint_is_constant_with_zero_derivatives():
    eta = [1.0, -2.0, 3.0, 0.1, -0.2, 2.5]
    for sp in (SetPoint(eta), make_trajectory("setpoint", dict(zip(SetPoint.KEYS, eta)))):
        for t in (0.0, 10.0, 1e4):
            ref = sp.sample(t)
            np.testing.assert_array_equal(ref.eta_d, eta)
            assert not ref.eta_d_dot.any() and not ref.eta_d_ddot.any()


def test_bad_names_and_parameters_are_errors_naming_them():
    assert available_trajectories() == ["helix", "setpoint", "spiral36", "spiral36_slowed"]
    with pytest.raises(TrajectoryConfigError, match="'circle'.*helix, setpoint, spiral36"):
        make_trajectory("circle")
    with pytest.raises(TrajectoryConfigError, match="parameter 'radius' = -1.0.*0 <= value"):
        make_trajectory("helix", {"radius": -1.0})
    with pytest.raises(TrajectoryConfigError, match="parameter 'speed' is unknown"):
        make_trajectory("helix", {"speed": 1.0})
    with pytest.raises(TrajectoryConfigError, match="parameter 'x' = 'a'"):
        make_trajectory("setpoint", {"x": "a"})
    with pytest.raises(TrajectoryConfigError, match="6 entries"):
        SetPoint([1.0, 2.0])
    with pytest.raises(TrajectoryConfigError, match="unknown"):
        make_trajectory("spiral36", {"radius": 1.0})  # eq. (36) has no parameters
    with pytest.raises(ValueError, match="finite"):
        Spiral36().sample(float("nan"))


def test_spiral36_slowed_is_eq36_on_a_slower_clock():
    """time_scale s: eta_d(t) = eq36(s t), its rates s and s^2 times eq36's; s = 1 is eq. (36)."""
    from rov_control.reference import make_trajectory

    eq36 = make_trajectory("spiral36")
    one = make_trajectory("spiral36_slowed", {"time_scale": 1.0})
    quarter = make_trajectory("spiral36_slowed", {"time_scale": 0.25})
    for t in (0.0, 3.7, 18.85, 57.0):
        a, b, c = eq36.sample(t), one.sample(t), quarter.sample(4.0 * t)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_allclose(c.eta_d, a.eta_d, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.eta_d_dot, 0.25 * a.eta_d_dot, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c.eta_d_ddot, 0.0625 * a.eta_d_ddot, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="time_scale"):
        make_trajectory("spiral36_slowed", {"time_scale": 0.0})
