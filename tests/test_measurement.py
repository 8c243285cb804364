"""Measurement: continuous (unwrapped) Euler angles and eta_dot = J(eta) nu."""
import math

import numpy as np
import pytest

from rov_description import model
from rov_description.frames import euler_to_quat, quat_to_R, quat_to_euler
from rov_control.measurement import COS_THETA_MIN_MEAS, AttitudeUnwrapper, measurement_from_state


def same_rotation(eul, q, tol=1e-9):
    """Rotation matrices agree (a quaternion-angle metric resolves only ~3e-8)."""
    return np.abs(model.Rzyx(*eul) - quat_to_R(q)).max() < tol


def test_seed_gives_the_paper_initial_angles_as_an_unwrapped_vector():
    x0 = (-10.0, 10.0, 10.0)  # experiment B: angles of +-10 rad
    q = euler_to_quat(*x0)
    principal = quat_to_euler(q)
    assert max(abs(a) for a in principal) < math.pi  # the quaternion forgot the turns
    out = AttitudeUnwrapper(seed=x0).update(q)
    np.testing.assert_allclose(out, x0, atol=1e-9)
    # no seed: the principal triple
    np.testing.assert_allclose(AttitudeUnwrapper().update(q), principal, atol=0)


def test_spiral_attitude_is_tracked_without_jumps_through_gimbal_lock():
    """phi = theta = t, psi = -0.25 (eq. 36), 1 ms samples for 10 s: theta passes
    pi/2 + k pi three times; the output is the input path itself."""
    unw = AttitudeUnwrapper(seed=(0.0, 0.0, -0.25))
    ts = np.arange(0.0, 10.0, 1e-3)
    out = np.array([unw.update(euler_to_quat(t, t, -0.25)) for t in ts])
    expected = np.stack([ts, ts, np.full_like(ts, -0.25)], axis=1)
    # away from the lock the angles are exact; within 1e-3 rad of it, phi and
    # psi are ill-conditioned (error ~ 1e-16/|cos theta|), still small here
    np.testing.assert_allclose(out, expected, atol=1e-9)
    assert np.abs(np.diff(out, axis=0)).max() < 2e-3


def test_exactly_at_gimbal_lock_the_output_is_equivalent_and_continuous():
    for theta in (math.pi / 2, -math.pi / 2, 5 * math.pi / 2):
        # seeded so the family of the first sample is the given one
        unw = AttitudeUnwrapper(seed=(0.3, theta - 2e-3, -0.7))
        prev = None
        for d in (-2e-3, -1e-3, 0.0, 1e-3, 2e-3):
            eul = (0.3 + d, theta + d, -0.7 + 0.5 * d)
            q = euler_to_quat(*eul)
            out = unw.update(q)
            # the same rotation
            assert same_rotation(out, q)
            if prev is not None:
                assert max(abs(a - b) for a, b in zip(out, prev)) < 5e-3
            prev = out
        np.testing.assert_allclose(out[1], theta + 2e-3, atol=1e-9)


def test_the_gimbal_branch_keeps_the_defined_combination_closest_to_the_previous_output():
    unw = AttitudeUnwrapper(seed=(1.0, 1.5, 0.2))
    q = euler_to_quat(1.1, math.pi / 2, 0.2)  # at the lock only phi - psi = 0.9 is defined
    out = unw.update(q)
    assert same_rotation(out, q)
    assert abs((out[0] - out[2]) - 0.9) < 1e-9
    # the change of phi - psi (0.1) is split equally: closest to (1.0, 0.2)
    np.testing.assert_allclose([out[0], out[2]], [1.05, 0.15], atol=1e-9)


def test_other_branch_chosen_when_it_is_closer():
    # pitch beyond pi/2: principal is (phi+pi, pi-theta, psi+pi) -> must come back as given
    eul = (0.2, 2.0, -0.4)
    out = AttitudeUnwrapper(seed=(0.0, 1.9, 0.0)).update(euler_to_quat(*eul))
    np.testing.assert_allclose(out, eul, atol=1e-12)


def test_measurement_eta_dot_is_J_eta_nu():
    rng = np.random.default_rng(4)
    for _ in range(20):
        eul = rng.uniform(-3, 3, 3)
        eul[1] = rng.uniform(-1.5, 1.5)
        q = euler_to_quat(*eul)
        p = rng.normal(size=3)
        nu = rng.normal(size=6)
        unw = AttitudeUnwrapper(seed=eul)
        m = measurement_from_state(p, q, nu, unw)
        np.testing.assert_allclose(m.eta[:3], p)
        np.testing.assert_allclose(m.eta[3:], eul, atol=1e-9)
        np.testing.assert_array_equal(m.nu, nu)
        np.testing.assert_allclose(m.eta_dot, model.J(m.eta) @ nu, rtol=1e-12, atol=1e-12)
        # the clamp does not act here (|cos theta| > 0.07)


def test_measurement_near_gimbal_lock_clamps_cos_theta_at_1e_2():
    nu = np.array([0.1, 0.2, 0.3, 0.01, 0.02, 0.03])
    for theta in (math.pi / 2, math.pi / 2 - 0.005, -math.pi / 2 + 0.003):
        eul = (0.4, theta, -0.3)
        q = euler_to_quat(*eul)
        m = measurement_from_state(np.zeros(3), q, nu, AttitudeUnwrapper(seed=eul))
        assert np.isfinite(m.eta_dot).all()
        # expected: T(phi, theta) nu2 with cos(theta) replaced by +-1e-2
        phi, th = m.eta[3], m.eta[4]
        c = math.copysign(COS_THETA_MIN_MEAS, math.cos(th))
        sf, cf, st = math.sin(phi), math.cos(phi), math.sin(th)
        T = np.array([[1, sf * st / c, cf * st / c], [0, cf, -sf], [0, sf / c, cf / c]])
        np.testing.assert_allclose(m.eta_dot[3:], T @ nu[3:], rtol=1e-12)
        np.testing.assert_allclose(m.eta_dot[:3], quat_to_R(q) @ nu[:3], rtol=1e-12)
        # with rov_description's clamp it is J(eta) nu itself (huge at the pole, finite)
        m9 = measurement_from_state(np.zeros(3), q, nu, AttitudeUnwrapper(seed=eul),
                                    cos_theta_min=model.COS_THETA_MIN)
        np.testing.assert_allclose(m9.eta_dot, model.J(m9.eta) @ nu, rtol=1e-9)


def test_bad_inputs_are_errors():
    unw = AttitudeUnwrapper()
    with pytest.raises(ValueError, match="quaternion"):
        unw.update([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="quaternion"):
        unw.update([1.0, float("nan"), 0.0, 0.0])
    with pytest.raises(ValueError, match="seed"):
        AttitudeUnwrapper(seed=[1.0, 2.0])
    with pytest.raises(ValueError, match="nu_frd"):
        measurement_from_state(np.zeros(3), [1, 0, 0, 0], [0.0] * 5, unw)
    with pytest.raises(ValueError, match="position_ned"):
        measurement_from_state([0.0, float("inf"), 0.0], [1, 0, 0, 0], np.zeros(6), unw)
