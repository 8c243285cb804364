"""rov_sim.plant: the true plant, RK4, uncertainty, disturbance, saturation."""
from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest
import yaml

from rov_description import load_vehicle
from rov_description import model as mdl
from rov_description.frames import euler_to_quat, quat_to_R
from rov_description.vehicle import vehicle_from_dict
from rov_sim.plant import Disturbance, Plant, PlantDiverged, ReferencePlant, Uncertainty

VEH_A = load_vehicle("bluerov2_heavy")
VEH_B = load_vehicle("bluerov2_heavy_wu2018")


def ideal_vehicle(damping=False, r=0.01, linear_damping=None):
    """Set A with W = B, r_g = r_b = (0, 0, r) (no restoring forces), optionally no damping."""
    d = VEH_A.to_dict()
    data = {
        "name": "ideal", "citation": "test", "mass": d["mass"], "gravity": d["gravity"],
        "rho": d["rho"], "buoyancy": d["weight"], "r_g": [0.0, 0.0, r],
        "r_b": [0.0, 0.0, r], "inertia": d["inertia"], "added_mass": d["added_mass"],
        "linear_damping": (linear_damping or d["linear_damping"]) if damping else [0.0] * 6,
        "quadratic_damping": d["quadratic_damping"] if damping else [0.0] * 6,
        "thrusters": {"max_forward": 50.0, "max_reverse": 40.0,
                      "positions": VEH_A.thrusters.positions.tolist(),
                      "directions": VEH_A.thrusters.directions.tolist()},
    }
    return vehicle_from_dict(data)


FULL_DIST = Disturbance(constant=[1, -2, 3, 0.1, -0.2, 0.3], amplitude=[2, 1, 0.5, 0.2, 0.1, 0.3],
                        frequency_hz=[0.5, 1, 0.2, 2, 0.1, 0.3], phase=[0, 1, 2, 3, 4, 5],
                        current_ned=[0.3, -0.2, 0.1])


@pytest.mark.parametrize("veh", [VEH_A, VEH_B], ids=["A", "B"])
@pytest.mark.parametrize("cfg", ["nominal", "uncertain", "disturbed", "all"])
def test_fast_plant_matches_reference(veh, cfg):
    kw = {}
    if cfg in ("uncertain", "all"):
        kw["uncertainty"] = Uncertainty(dM=0.2, dC=-0.3, dD=0.4, dg=-0.1)
    if cfg in ("disturbed", "all"):
        kw["disturbance"] = FULL_DIST
    if cfg == "all":
        kw["saturate"] = True
    a, b = Plant(veh, dt=0.002, **kw), ReferencePlant(veh, dt=0.002, **kw)
    eta0, nu0 = [1, -2, 3, -10, 10, 10], [0.3, -0.2, 0.1, 0.5, -0.4, 0.3]
    a.reset(eta0, nu0, t0=0.5)
    b.reset(eta0, nu0, t0=0.5)
    rng = np.random.default_rng(0)
    for _ in range(100):
        tau = rng.normal(scale=60, size=6)
        a.step(tau, 5)
        b.step(tau, 5)
    assert a.t == b.t == 0.5 + 500 * 0.002
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
    x = rng.normal(size=13)
    np.testing.assert_allclose(a.derivative(0.7, x, tau), b.derivative(0.7, x, tau),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(a.last_tau_applied, b.last_tau_applied)


def test_derivative_is_eq_2_and_quaternion_kinematics():
    p = Plant(VEH_B)
    eta = np.array([1, 2, 3, 0.3, -0.4, 0.5])
    nu = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.3])
    tau = np.array([5, -3, 2, 0.5, -0.2, 0.1])
    x = np.r_[eta[:3], euler_to_quat(*eta[3:]), nu]
    xd = p.derivative(0.0, x, tau)
    R = mdl.Rzyx(*eta[3:])
    np.testing.assert_allclose(xd[:3], R @ nu[:3], atol=1e-14)
    # eq. (1), angular part: the Euler rates from the quaternion rate equal T(eta) omega
    h = 1e-7
    from rov_description.frames import quat_to_euler
    e1 = np.array(quat_to_euler(x[3:7] + h * xd[3:7]))
    e0 = np.array(quat_to_euler(x[3:7] - h * xd[3:7]))
    np.testing.assert_allclose((e1 - e0) / (2 * h), mdl.Tzyx(*eta[3:5]) @ nu[3:], atol=1e-6)
    vm = mdl.VehicleModel(VEH_B)
    np.testing.assert_allclose(xd[7:], vm.nu_dot(R, nu, tau), atol=1e-12)


def test_kinetic_energy_conserved_without_damping_and_restoring():
    veh = ideal_vehicle(damping=False)
    p = Plant(veh, dt=0.001)
    p.reset([0, 0, 0, 0.2, -0.3, 0.4], [0.5, -0.3, 0.2, 0.8, -0.6, 0.7])
    E0 = p.kinetic_energy()
    worst = 0.0
    for _ in range(100):  # 10 s
        p.step(np.zeros(6), 100)
        worst = max(worst, abs(p.kinetic_energy() - E0) / E0)
    assert p.t == pytest.approx(10.0, abs=1e-12)
    assert worst < 1e-6
    # and the vehicle did move and rotate (not a trivial conservation)
    assert np.linalg.norm(p.position) > 1.0
    assert not np.allclose(p.nu, [0.5, -0.3, 0.2, 0.8, -0.6, 0.7], atol=1e-2)


@pytest.mark.parametrize("F", [20.0, -35.0, 80.0])
def test_surge_terminal_velocity(F):
    veh = VEH_A
    Xu, Xuu = veh.D_lin[0], veh.D_quad[0]
    # root of |F| = X_u u + X_u|u| u^2, signed
    u_star = math.copysign((-Xu + math.sqrt(Xu * Xu + 4 * Xuu * abs(F))) / (2 * Xuu), F)
    p = Plant(veh, dt=0.001)
    p.reset(np.zeros(6))
    tau = np.array([F, 0.0, -(veh.W - veh.B), 0.0, 0.0, 0.0])  # hold depth: cancel W - B
    p.step(tau, 10000)
    assert abs(p.nu[0] - u_star) < 1e-4 * abs(u_star)
    np.testing.assert_allclose(p.nu[1:], 0.0, atol=1e-9)
    assert abs(F - (Xu * p.nu[0] + Xuu * abs(p.nu[0]) * p.nu[0])) < 1e-4 * abs(F)


def _smooth_vehicle():
    """Set B with linear damping only: D(nu) nu is then smooth (|nu| nu is not
    at nu_i = 0, which would hide RK4's order behind a kink)."""
    data = yaml.safe_load((resources.files("rov_description") / "vehicles"
                           / "bluerov2_heavy_wu2018.yaml").read_text())
    data["linear_damping"] = [5.0, 6.0, 7.0, 0.5, 0.6, 0.7]
    data["quadratic_damping"] = [0.0] * 6
    return vehicle_from_dict(data)


SMOOTH = _smooth_vehicle()


def _run(dt, T=1.0):
    """A 6-DOF manoeuvre with a sinusoidal disturbance."""
    p = Plant(SMOOTH, dt=dt, disturbance=Disturbance(amplitude=[3, 2, 1, 0.2, 0.1, 0.2],
                                                   frequency_hz=[1, 0.5, 2, 1, 1, 0.5]))
    p.reset([0, 0, 0, 0.1, 0.2, 0.3], [0.4, 0.3, 0.35, 0.4, 0.45, 0.5])
    p.step([30, 25, 20, 1.0, 0.9, 0.8], round(T / dt))
    return p


def test_rk4_fourth_order_convergence():
    ref = _run(2.0 ** -12)
    errs = [np.abs(_run(2.0 ** -k).x - ref.x).max() for k in (6, 7, 8)]
    r1, r2 = errs[0] / errs[1], errs[1] / errs[2]
    assert 14 < r1 < 18.5 and 14 < r2 < 18.5, (errs, r1, r2)  # 2^4 = 16


def test_J_agrees_with_integrated_quaternion():
    """Integrate eta_dot = J(eta) nu (eq. 1) beside the plant; R(q) == Rzyx(eta)."""
    p = Plant(VEH_A, dt=0.001)
    eta0 = np.array([1.0, 2.0, 3.0, 0.2, -0.3, 0.4])
    p.reset(eta0, [0.2, 0.1, -0.1, 0.6, 0.4, -0.5])
    tau = np.array([10, -5, 3, 0.8, 0.5, -0.6])
    z = np.r_[p.x, eta0]
    h = p.dt

    def f(t, z):
        x, eta = z[:13], z[13:]
        return np.r_[p.derivative(t, x, tau), mdl.J(eta) @ x[7:]]

    t = 0.0
    for _ in range(1500):
        k1 = f(t, z)
        k2 = f(t + h / 2, z + h / 2 * k1)
        k3 = f(t + h / 2, z + h / 2 * k2)
        k4 = f(t + h, z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z[3:7] /= np.linalg.norm(z[3:7])
        t += h
        p.step(tau)
        assert abs(z[17]) < 1.4  # away from the Euler singularity
    np.testing.assert_allclose(z[:13], p.x, atol=1e-12)
    assert np.abs(z[13:16] - eta0[:3]).max() > 0.1 and np.abs(z[16:] - eta0[3:]).max() > 0.3
    np.testing.assert_allclose(quat_to_R(p.quaternion), mdl.Rzyx(*z[16:]), atol=1e-9)
    np.testing.assert_allclose(p.position, z[13:16], atol=1e-9)


def test_pitch_through_plus_minus_90_degrees():
    """Constant pitch rate of a neutral, undamped vehicle: theta = q0 t through +-pi/2."""
    p = Plant(ideal_vehicle(damping=False, r=0.0), dt=0.001)  # M diagonal: free rotation
    q0 = 1.0
    p.reset(np.zeros(6), [0, 0, 0, 0, q0, 0])
    for k in range(1, 51):
        p.step(np.zeros(6), 100)  # to theta = 5 rad: past pi/2 and 3 pi/2
        th = q0 * p.t
        Ry = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0],
                       [-math.sin(th), 0, math.cos(th)]])
        np.testing.assert_allclose(p.R, Ry, atol=1e-9)
        assert abs(np.linalg.norm(p.quaternion) - 1) < 1e-14
    np.testing.assert_allclose(p.nu, [0, 0, 0, 0, q0, 0], atol=1e-12)


def test_reset_with_large_angles_and_time_counter():
    p = Plant(VEH_A, dt=0.001)
    p.reset([20, 10, -10, -10, 10, 10], t0=5.0)  # the paper's x0 (experiment B)
    np.testing.assert_allclose(p.R, mdl.Rzyx(-10, 10, 10), atol=1e-14)
    np.testing.assert_array_equal(p.position, [20, 10, -10])
    for _ in range(1000):
        p.step(np.zeros(6))
    assert p.t == 5.0 + 1000 * 0.001  # integer step counter, no summed drift
    assert p.steps == 1000


def test_deterministic():
    runs = []
    for _ in range(2):
        p = Plant(VEH_B, uncertainty=Uncertainty(0.1, 0.2, 0.3, 0.4), disturbance=FULL_DIST,
                  saturate=True)
        p.reset([1, 2, 3, 4, 5, 6], [0.1] * 6)
        rng = np.random.default_rng(42)
        for _ in range(50):
            p.step(rng.normal(scale=100, size=6), 3)
        runs.append(p.x)
    np.testing.assert_array_equal(runs[0], runs[1])


def test_saturation_clips_per_axis():
    p = Plant(VEH_A, saturate=True)
    tau = np.array([1e3, -1e3, 10.0, -1e3, 0.5, 1e3])
    p.step(tau)
    tm = VEH_A.tau_max
    np.testing.assert_array_equal(p.last_tau_applied, np.clip(tau, -tm, tm))
    assert p.last_tau_applied[0] == tm[0] and p.last_tau_applied[2] == 10.0
    # derivative takes the commanded wrench and saturates it
    q = Plant(VEH_A, saturate=True)
    np.testing.assert_array_equal(q.derivative(0, q.x, tau), q.derivative(0, q.x, np.clip(tau, -tm, tm)))
    off = Plant(VEH_A)
    off.step(tau)
    np.testing.assert_array_equal(off.last_tau_applied, tau)
    assert not np.array_equal(off.x, p.x)


def test_constant_disturbance_adds_to_tau():
    c = np.array([3, -2, 1, 0.2, -0.1, 0.3])
    a = Plant(VEH_B, disturbance=Disturbance(constant=c))
    b = Plant(VEH_B)
    tau = np.array([5, 4, 3, 0.2, 0.1, 0.0])
    a.step(tau, 500)
    b.step(tau + c, 500)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-13)


def test_sinusoidal_disturbance_and_assumption_1_bounds():
    d = Disturbance(constant=[1, 0, 0, 0, 0, 0], amplitude=[2, 1, 0, 0, 0, 0.5],
                    frequency_hz=[0.5, 2, 0, 0, 0, 1], phase=[0, 1, 0, 0, 0, 0])
    ts = np.linspace(0, 10, 20001)
    taus = np.array([d.tau_d(t) for t in ts])
    np.testing.assert_allclose(taus[:, 0], 1 + 2 * np.sin(math.pi * ts))
    assert np.all(np.abs(taus) <= d.bound() + 1e-12)
    rates = np.abs(np.diff(taus, axis=0)) / (ts[1] - ts[0])
    assert np.all(rates <= d.rate_bound() + 1e-6)
    assert rates[:, 0].max() > 0.99 * d.rate_bound()[0]


def test_water_current_carries_the_vehicle():
    """Neutral vehicle, no thrust: it ends up drifting with the current (nu_r -> 0)."""
    v_c = np.array([0.3, -0.2, 0.1])
    veh = ideal_vehicle(damping=True, linear_damping=[13.7, 10.0, 33.0, 0.5, 0.8, 0.5])
    p = Plant(veh, dt=0.002, disturbance=Disturbance(current_ned=v_c))
    p.reset([0, 0, 0, 0.1, -0.1, 0.5])
    p.step(np.zeros(6), 20000)  # 40 s
    np.testing.assert_allclose(p.R @ p.nu[:3], v_c, atol=1e-5)
    np.testing.assert_allclose(p.nu[3:], 0, atol=1e-5)
    # drifting with the current is an equilibrium
    xd = p.derivative(p.t, p.x, np.zeros(6))
    np.testing.assert_allclose(xd[7:], 0, atol=1e-6)
    np.testing.assert_allclose(xd[:3], v_c, atol=1e-6)


def test_uncertainty_scales_the_true_plant():
    unc = Uncertainty(dM=0.5, dC=0.0, dD=1.0, dg=0.0)
    p = Plant(VEH_A, uncertainty=unc)
    nu = np.array([0.5, 0, 0, 0, 0, 0])  # pure surge: no Coriolis
    x = np.r_[0, 0, 0, 1, 0, 0, 0, nu]
    tau = np.array([10.0, 0, -(VEH_A.W - VEH_A.B), 0, 0, 0])
    ud = p.derivative(0, x, tau)[7]
    Dn = VEH_A.D_lin[0] + VEH_A.D_quad[0] * 0.5
    assert ud == pytest.approx((10.0 - 2.0 * Dn * 0.5) / (1.5 * VEH_A.M[0, 0]), rel=1e-12)
    np.testing.assert_allclose(p.model.M, 1.5 * VEH_A.M)


@pytest.mark.parametrize("field", ["dM", "dC", "dD", "dg"])
@pytest.mark.parametrize("value", [-1.0, -2.0, float("nan"), float("inf")])
def test_uncertainty_validation(field, value):
    with pytest.raises(ValueError, match=f"Uncertainty.{field}.*> -1"):
        Uncertainty(**{field: value})


def test_disturbance_validation():
    with pytest.raises(ValueError, match="Disturbance.constant"):
        Disturbance(constant=[1, 2, 3])
    with pytest.raises(ValueError, match="Disturbance.phase.*finite"):
        Disturbance(phase=[0, 0, float("nan"), 0, 0, 0])
    with pytest.raises(ValueError, match="Disturbance.frequency_hz.*>= 0"):
        Disturbance(frequency_hz=[-1, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="Disturbance.current_ned"):
        Disturbance(current_ned=[0, 0, 0, 0])


def test_bad_inputs_rejected():
    p = Plant(VEH_A)
    x0 = p.x
    for tau in ([float("nan"), 0, 0, 0, 0, 0], [0, 0, float("inf"), 0, 0, 0], [1, 2, 3]):
        with pytest.raises(ValueError, match="tau"):
            p.step(tau)
    np.testing.assert_array_equal(p.x, x0)
    with pytest.raises(ValueError, match="eta0"):
        p.reset([0, 0, 0, float("nan"), 0, 0])
    with pytest.raises(ValueError, match="nu0"):
        p.reset(np.zeros(6), [0] * 5)
    with pytest.raises(ValueError, match="dt"):
        Plant(VEH_A, dt=0.0)


def test_divergence_names_time_and_tau():
    p = Plant(VEH_A, dt=0.001)
    tau = np.array([1e300, 0, 0, 0, 0, 0])
    with pytest.raises(PlantDiverged) as ei:
        p.step(tau, 10)
    msg = str(ei.value)
    assert "t = 0.001000 s" in msg and "1e+300" in msg
    # huge but finite velocities count as diverged too
    q = Plant(VEH_A, dt=0.001)
    q.reset(np.zeros(6), [5e5, 0, 0, 0, 0, 0])
    with pytest.raises(PlantDiverged, match="last commanded tau"):
        q.step(np.array([1e12, 0, 0, 0, 0, 0]), 100)
