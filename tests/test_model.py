"""rov_description.model (the paper's eqs. 1-7) and rov_description.frames."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rov_description import frames, load_vehicle
from rov_description import model as mdl
from rov_description.model import VehicleModel

VEHICLES = ["bluerov2_heavy", "bluerov2_heavy_wu2018"]


@pytest.fixture(params=VEHICLES)
def vehicle(request):
    return load_vehicle(request.param)


def rand_eta(rng, theta_max=1.3):
    eta = rng.uniform(-3, 3, 6)
    eta[4] = rng.uniform(-theta_max, theta_max)
    return eta


# ---- eq. (2): C(nu) ---------------------------------------------------------------
def test_C_skew_symmetric_for_random_nu(vehicle):
    rng = np.random.default_rng(1)
    for _ in range(50):
        nu = rng.normal(scale=2.0, size=6)
        for M in (vehicle.M, vehicle.M_RB, vehicle.M_A):
            C = mdl.C_from_M(M, nu)
            np.testing.assert_allclose(C, -C.T, rtol=0, atol=0)
            assert abs(nu @ C @ nu) < 1e-12 * (1 + np.abs(M).max() * (nu @ nu) ** 1.5)


def test_C_is_C_RB_plus_C_A(vehicle):
    nu = np.array([0.3, -0.2, 0.5, 0.4, -0.1, 0.7])
    np.testing.assert_allclose(mdl.C_from_M(vehicle.M, nu),
                               mdl.C_from_M(vehicle.M_RB, nu) + mdl.C_from_M(vehicle.M_A, nu),
                               rtol=0, atol=1e-14)


def test_M_RB_symmetric_and_rigid_body_coupling():
    r_g = np.array([0.01, -0.02, 0.03])
    M = mdl.M_RB(10.0, r_g, np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(M, M.T)
    # the momentum of a pure rotation about CO: linear part m (omega x r_g)
    omega = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose((M @ np.r_[0, 0, 0, omega])[:3], 10.0 * np.cross(omega, r_g))


# ---- eq. (2): D, g ----------------------------------------------------------------
def test_damping_opposes_motion(vehicle):
    rng = np.random.default_rng(2)
    for _ in range(20):
        nu = rng.normal(size=6)
        Dnu = mdl.D(vehicle.D_lin, vehicle.D_quad, nu) @ nu
        assert np.all(Dnu * nu >= 0)
        np.testing.assert_allclose(VehicleModel(vehicle).damping(nu), Dnu, rtol=1e-15)


def test_restoring_forces_upright_and_righting():
    veh = load_vehicle("bluerov2_heavy")  # W > B, r_b 1 cm above r_g
    g0 = mdl.g_eta(veh.W, veh.B, veh.r_g, veh.r_b, np.zeros(6))
    # upright: net weight W - B pushes down (+z NED); g is on the left of eq. (2)
    np.testing.assert_allclose(g0, [0, 0, -(veh.W - veh.B), 0, 0, 0], atol=1e-12)
    # a small roll or pitch gives a righting moment (nu_dot = -M^-1 g opposes the angle)
    for i, eta in ((3, [0, 0, 0, 0.1, 0, 0]), (4, [0, 0, 0, 0, 0.1, 0])):
        gi = mdl.g_eta(veh.W, veh.B, veh.r_g, veh.r_b, np.array(eta, float))
        assert gi[i] > 0
    # neutral and r_g = r_b: no restoring forces in any attitude
    rng = np.random.default_rng(3)
    for _ in range(10):
        r = rng.normal(size=3) * 0.05
        np.testing.assert_allclose(mdl.g_eta(100.0, 100.0, r, r, rand_eta(rng)), 0, atol=1e-12)


def test_vehicle_model_terms_match_textbook(vehicle):
    vm = VehicleModel(vehicle)
    rng = np.random.default_rng(4)
    for _ in range(30):
        eta, nu, tau = rand_eta(rng), rng.normal(size=6), rng.normal(scale=10, size=6)
        R = mdl.Rzyx(*eta[3:])
        np.testing.assert_allclose(vm.coriolis(nu), mdl.C_from_M(vehicle.M, nu) @ nu, atol=1e-13)
        np.testing.assert_allclose(vm.restoring(R), mdl.g(vehicle.W, vehicle.B, vehicle.r_g,
                                                          vehicle.r_b, R), atol=1e-12)
        ref = np.linalg.solve(vehicle.M, tau - mdl.C_from_M(vehicle.M, nu) @ nu
                              - mdl.D(vehicle.D_lin, vehicle.D_quad, nu) @ nu
                              - mdl.g(vehicle.W, vehicle.B, vehicle.r_g, vehicle.r_b, R))
        np.testing.assert_allclose(vm.nu_dot(R, nu, tau), ref, rtol=0, atol=1e-11)
        fast = vm.nu_dot_f(*R[2], *nu, *tau)
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-11)


def test_vehicle_model_current_form_matches_textbook(vehicle):
    """nu_dot_current_f: Fossen's relative-velocity form with textbook matrices."""
    vm = VehicleModel(vehicle)
    rng = np.random.default_rng(5)
    for _ in range(30):
        eta, nu, tau = rand_eta(rng), rng.normal(size=6), rng.normal(scale=10, size=6)
        v_c = rng.normal(scale=0.5, size=3)
        R = mdl.Rzyx(*eta[3:])
        nu_c = np.r_[R.T @ v_c, 0, 0, 0]
        nu_r = nu - nu_c
        nu_c_dot = np.r_[-np.cross(nu[3:], R.T @ v_c), 0, 0, 0]
        rhs = (tau - mdl.C_from_M(vehicle.M_RB, nu) @ nu - mdl.C_from_M(vehicle.M_A, nu_r) @ nu_r
               - mdl.D(vehicle.D_lin, vehicle.D_quad, nu_r) @ nu_r
               - mdl.g(vehicle.W, vehicle.B, vehicle.r_g, vehicle.r_b, R)
               + vehicle.M_A @ nu_c_dot)
        ref = np.linalg.solve(vehicle.M, rhs)
        fast = vm.nu_dot_current_f(*R[2], *nu, *tau, *nu_c[:3])
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-11)
        # zero current: same as the plain form
        np.testing.assert_allclose(vm.nu_dot_current_f(*R[2], *nu, *tau, 0.0, 0.0, 0.0),
                                   vm.nu_dot_f(*R[2], *nu, *tau), rtol=0, atol=1e-13)


# ---- eq. (1), (3): J ----------------------------------------------------------------
def test_J_inverse_and_rotation(vehicle):
    rng = np.random.default_rng(6)
    for _ in range(30):
        eta = rand_eta(rng)
        np.testing.assert_allclose(mdl.J_inv(eta) @ mdl.J(eta), np.eye(6), atol=1e-12)
        R = mdl.Rzyx(*eta[3:])
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(R, frames.quat_to_R(frames.euler_to_quat(*eta[3:])),
                                   atol=1e-14)


def test_J_inv_dot_is_time_derivative_of_J_inv():
    rng = np.random.default_rng(7)
    for _ in range(10):
        eta0, eta_dot = rand_eta(rng), rng.normal(size=6)
        h = 1e-6
        fd = (mdl.J_inv(eta0 + h * eta_dot) - mdl.J_inv(eta0 - h * eta_dot)) / (2 * h)
        np.testing.assert_allclose(mdl.J_inv_dot(eta0, eta_dot), fd, atol=1e-7)


# ---- eqs. (4)-(7) ---------------------------------------------------------------------
def test_tau_earth_matches_textbook_MT_CT_DT(vehicle):
    vm = VehicleModel(vehicle)
    rng = np.random.default_rng(8)
    for _ in range(30):
        eta, eta_dot, eta_ddot = rand_eta(rng), rng.normal(size=6), rng.normal(size=6)
        ref = (mdl.M_T(vehicle.M, eta) @ eta_ddot + mdl.C_T(vehicle.M, eta, eta_dot) @ eta_dot
               + mdl.D_T(vehicle.D_lin, vehicle.D_quad, eta, eta_dot) @ eta_dot
               + mdl.g_eta(vehicle.W, vehicle.B, vehicle.r_g, vehicle.r_b, eta))
        np.testing.assert_allclose(vm.tau_earth(eta, eta_dot, eta_ddot), ref, rtol=0,
                                   atol=1e-11 * (1 + np.abs(ref).max()))


def test_earth_fixed_form_equals_body_form(vehicle):
    """Eq. (4) with eta_dot = J nu, eta_ddot = J nu_dot + J_dot nu (eq. 3) is eq. (2)."""
    vm = VehicleModel(vehicle)
    rng = np.random.default_rng(9)
    for _ in range(20):
        eta, nu, nu_dot = rand_eta(rng, 1.2), rng.normal(size=6), rng.normal(size=6)
        eta_dot = mdl.J(eta) @ nu
        h = 1e-6  # J_dot nu by a central difference along eta_dot
        J_dot = (mdl.J(eta + h * eta_dot) - mdl.J(eta - h * eta_dot)) / (2 * h)
        eta_ddot = mdl.J(eta) @ nu_dot + J_dot @ nu
        R = mdl.Rzyx(*eta[3:])
        body = (vehicle.M @ nu_dot + vm.coriolis(nu) + vm.damping(nu) + vm.restoring(R))
        np.testing.assert_allclose(vm.tau_earth(eta, eta_dot, eta_ddot), body, atol=1e-6)


@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2, 3 * math.pi / 2])
def test_MT_CT_DT_finite_at_gimbal_lock(vehicle, theta):
    eta = np.array([1.0, -2.0, 3.0, 0.4, theta, -0.7])
    eta_dot = np.array([0.1, 0.2, -0.3, 0.5, -0.6, 0.7])
    eta_ddot = np.array([0.3, -0.1, 0.2, -0.4, 0.2, 0.1])
    MT = mdl.M_T(vehicle.M, eta)
    CT = mdl.C_T(vehicle.M, eta, eta_dot)
    DT = mdl.D_T(vehicle.D_lin, vehicle.D_quad, eta, eta_dot)
    tau = VehicleModel(vehicle).tau_earth(eta, eta_dot, eta_ddot)
    for A in (MT, CT, DT, tau):
        assert np.all(np.isfinite(A))
    # bounded: continuous across the singular pitch (no 1/cos(theta) blow-up)
    for dth in (1e-4, -1e-4):
        e2 = eta.copy()
        e2[4] += dth
        assert np.abs(mdl.M_T(vehicle.M, e2) - MT).max() < 1e-2
        assert np.abs(mdl.C_T(vehicle.M, e2, eta_dot) - CT).max() < 1e-2
        assert np.abs(mdl.D_T(vehicle.D_lin, vehicle.D_quad, e2, eta_dot) - DT).max() < 1e-2
    # while J itself is singular there (its clamp is what keeps it finite)
    assert np.abs(mdl.J(eta)).max() > 1e6


# ---- frames -----------------------------------------------------------------------------
def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(10)
    for _ in range(50):
        phi, psi = rng.uniform(-math.pi + 1e-3, math.pi - 1e-3, 2)
        theta = rng.uniform(-1.5, 1.5)
        q = frames.euler_to_quat(phi, theta, psi)
        assert abs(np.linalg.norm(q) - 1) < 1e-15
        np.testing.assert_allclose(frames.quat_to_euler(q), (phi, theta, psi), atol=1e-12)


def test_euler_to_quat_unwrapped_angles():
    """Angles of any size (the paper's x0 has +-10 rad) give the same rotation."""
    eta2 = np.array([-10.0, 10.0, 10.0])
    R = frames.quat_to_R(frames.euler_to_quat(*eta2))
    np.testing.assert_allclose(R, mdl.Rzyx(*eta2), atol=1e-14)


def test_ned_frd_enu_flu_round_trip():
    rng = np.random.default_rng(11)
    for _ in range(30):
        q = frames.quat_normalize(rng.normal(size=4))
        p = rng.normal(size=3)
        twist = rng.normal(size=6)
        # vector maps are their own inverses and flip the expected axes
        np.testing.assert_array_equal(frames.ned_to_enu_vec(frames.ned_to_enu_vec(p)), p)
        np.testing.assert_array_equal(frames.ned_to_enu_vec([1, 2, 3]), [2, 1, -3])
        np.testing.assert_array_equal(frames.frd_to_flu_vec([1, 2, 3]), [1, -2, -3])
        np.testing.assert_array_equal(frames.twist_from_frd(frames.twist_to_frd(twist, "flu"),
                                                            "flu"), twist)
        # pose: NED/FRD -> ENU/FLU -> NED/FRD is the identity rotation
        p_e, q_e = frames.pose_from_ned_frd(p, q, "enu", "flu")
        p_n, q_n = frames.pose_to_ned_frd(p_e, q_e, "enu", "flu")
        np.testing.assert_allclose(p_n, p, atol=1e-15)
        assert frames.quat_angle_between(q_n, q) < 1e-7
        # the ENU/FLU quaternion rotates a FLU body vector to the ENU image of
        # the NED image of the same (FRD) body vector
        b_frd = rng.normal(size=3)
        w_ned = frames.quat_to_R(q) @ b_frd
        w_enu = frames.quat_to_R(q_e) @ frames.frd_to_flu_vec(b_frd)
        np.testing.assert_allclose(w_enu, frames.ned_to_enu_vec(w_ned), atol=1e-12)
        np.testing.assert_allclose(frames.quat_ned_frd_to_enu_flu(q), q_e, atol=1e-15)
        assert frames.quat_angle_between(
            frames.quat_enu_flu_to_ned_frd(frames.quat_ned_frd_to_enu_flu(q)), q) < 1e-7


def test_frame_conventions():
    assert frames.world_convention("odom_ned") == "ned"
    assert frames.world_convention("odom") == "enu"
    assert frames.body_convention("base_link_frd") == "frd"
    assert frames.body_convention("base_link") == "flu"
    with pytest.raises(ValueError, match="unknown world frame id 'bogus'"):
        frames.world_convention("bogus")
    with pytest.raises(ValueError, match="unknown body frame id"):
        frames.body_convention("odom")


# ---- the wrench a reference needs: reference_wrench (eqs. 1-2) -------------------------
def test_reference_wrench_straight_line_at_constant_velocity_is_damping_plus_restoring(vehicle):
    """Hand case: surge at u = 0.5 m/s along a heading of 0.7 rad, level, in
    still water: nu_dot = 0 and C(nu) nu = 0 (velocity along a body axis), so
    tau = D(nu) nu + g exactly: X = X_u u + X_u|u| u^2, Z = -(W - B)."""
    t = np.linspace(0.0, 4.0, 41)
    psi, u = 0.7, 0.5
    eta_d = np.zeros((t.size, 6))
    eta_d[:, 0] = 1.0 + u * math.cos(psi) * t
    eta_d[:, 1] = -2.0 + u * math.sin(psi) * t
    eta_d[:, 2] = 3.0
    eta_d[:, 5] = psi
    eta_d_dot = np.zeros_like(eta_d)
    eta_d_dot[:, 0], eta_d_dot[:, 1] = u * math.cos(psi), u * math.sin(psi)
    want = np.zeros(6)
    want[0] = vehicle.D_lin[0] * u + vehicle.D_quad[0] * u * u
    want[2] = -(vehicle.W - vehicle.B)
    # moments of g at level attitude: -(W r_g - B r_b) x [0 0 1]
    rW = vehicle.W * vehicle.r_g - vehicle.B * vehicle.r_b
    want[3:] = -np.cross(rW, [0.0, 0.0, 1.0])
    for tau in (mdl.reference_wrench(vehicle, eta_d, eta_d_dot, np.zeros_like(eta_d)),
                mdl.reference_wrench(vehicle, eta_d, eta_d_dot, t=t)):
        np.testing.assert_allclose(tau, np.tile(want, (t.size, 1)), rtol=0, atol=1e-12)
    if vehicle.name == "bluerov2_heavy":     # the numbers, by hand from the vehicle file
        assert want[0] == pytest.approx(13.7 * 0.5 + 141.0 * 0.25, abs=1e-12)
        assert want[2] == pytest.approx(-(13.5 * 9.82 - 1000.0 * 9.82 * 0.0134), abs=1e-9)


def test_reference_wrench_oblique_line_adds_only_the_munk_moment(vehicle):
    """The same straight line with the velocity off the body axes: nu_dot = 0
    still, and tau - D(nu) nu - g is C(nu) nu = [0; v x (M11 v)] (the Munk
    moment of unequal added masses), nonzero."""
    eta = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.3])
    v_ned = np.array([0.4, 0.3, 0.1])
    eta_dot = np.concatenate([v_ned, np.zeros(3)])
    tau = mdl.reference_wrench(vehicle, eta, eta_dot, np.zeros(6))[0]
    R = mdl.Rzyx(*eta[3:])
    nu = np.concatenate([R.T @ v_ned, np.zeros(3)])
    rest = tau - mdl.D(vehicle.D_lin, vehicle.D_quad, nu) @ nu - mdl.g_eta(
        vehicle.W, vehicle.B, vehicle.r_g, vehicle.r_b, eta)
    munk = np.cross(nu[:3], vehicle.M[:3, :3] @ nu[:3])
    np.testing.assert_allclose(rest, np.concatenate([np.zeros(3), munk]), rtol=0, atol=1e-12)
    assert np.abs(munk).max() > 1e-3


def test_reference_wrench_equals_eq4_solved_for_tau(vehicle):
    """Analytic form = VehicleModel.tau_earth (eq. 4) and the textbook
    M_T eta_ddot + C_T eta_dot + D_T eta_dot + g (eqs. 5-7), row by row,
    including attitudes near theta = +-pi/2."""
    rng = np.random.default_rng(7)
    eta = np.array([rand_eta(rng, theta_max=1.5707) for _ in range(40)])
    eta[0, 4] = math.pi / 2          # exactly at the Euler singularity: still bounded
    eta_dot = rng.normal(size=(40, 6))
    eta_ddot = rng.normal(size=(40, 6))
    tau = mdl.reference_wrench(vehicle, eta, eta_dot, eta_ddot)
    vm = VehicleModel(vehicle)
    for k in range(40):
        np.testing.assert_allclose(tau[k], vm.tau_earth(eta[k], eta_dot[k], eta_ddot[k]),
                                   rtol=1e-12, atol=1e-10)
        if abs(math.cos(eta[k, 4])) > 0.05:
            textbook = (mdl.M_T(vehicle.M, eta[k]) @ eta_ddot[k]
                        + mdl.C_T(vehicle.M, eta[k], eta_dot[k]) @ eta_dot[k]
                        + mdl.D_T(vehicle.D_lin, vehicle.D_quad, eta[k], eta_dot[k]) @ eta_dot[k]
                        + mdl.g_eta(vehicle.W, vehicle.B, vehicle.r_g, vehicle.r_b, eta[k]))
            np.testing.assert_allclose(tau[k], textbook, rtol=1e-9, atol=1e-9)


def test_reference_wrench_finite_differences_converge_to_the_analytic_form(vehicle):
    """Eq. (36)'s tumbling reference (theta_d = t crosses pi/2): the finite-
    difference nu_dot_d approaches the analytic one as O(dt^2) inside."""
    def eq36(t):
        w = 0.05 * math.pi
        c, s = np.cos(w * t), np.sin(w * t)
        z = np.zeros_like(t)
        o = np.ones_like(t)
        eta = np.stack([5 * c + 5, 5 * s + 5, -0.25 * t, t, t, -0.25 * o], axis=1)
        deta = np.stack([-5 * w * s, 5 * w * c, -0.25 * o, o, o, z], axis=1)
        dd = np.stack([-5 * w * w * c, -5 * w * w * s, z, z, z, z], axis=1)
        return eta, deta, dd
    errs = []
    for dt in (0.02, 0.01):
        t = np.arange(0.0, 3.0 + dt / 2, dt)
        eta, deta, dd = eq36(t)
        exact = mdl.reference_wrench(vehicle, eta, deta, dd)
        fd = mdl.reference_wrench(vehicle, eta, deta, t=t)
        errs.append(np.abs(fd - exact)[1:-1].max())
    assert errs[1] < 0.3 * errs[0] and errs[1] < 1e-2, errs


def test_reference_wrench_refuses_bad_input(vehicle):
    with pytest.raises(ValueError, match="eta_d_dot: must be an array of shape"):
        mdl.reference_wrench(vehicle, np.zeros((3, 6)), np.zeros((2, 6)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="eta_d: every entry must be finite"):
        mdl.reference_wrench(vehicle, np.full((1, 6), np.nan), np.zeros((1, 6)), np.zeros((1, 6)))
    with pytest.raises(ValueError, match="t: needed"):
        mdl.reference_wrench(vehicle, np.zeros((3, 6)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="t: must be 3 finite, strictly increasing"):
        mdl.reference_wrench(vehicle, np.zeros((3, 6)), np.zeros((3, 6)), t=[0.0, 0.0, 1.0])
