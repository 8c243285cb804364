"""Closed-loop runs of the pure controllers against the pure plant, in one process.

Plant = nominal model (rov_sim.plant.Plant, RK4, no uncertainty, no
disturbance), 1 ms control period with the wrench held over the period,
attitude measured from the plant's quaternion through the unwrapper. The
horizons are trimmed to what each assertion needs (e.g. 1.1 Tc + 1.5 s), the
assertions are not. The measured figures are printed (pytest -s) and
discussed in docs/controllers.md.
"""
import math

import numpy as np
import pytest

from rov_description import load_vehicle, model as M
from rov_description.frames import euler_to_quat, quat_angle_between
from rov_description.model import VehicleModel
from rov_control.controllers import default_params, load_controller
from rov_control.controllers import predefined_time as pt
from rov_control.measurement import AttitudeUnwrapper, measurement_from_state
from rov_control.reference import make_trajectory
from rov_sim.plant import Plant, PlantDiverged

VEH = load_vehicle()
MODEL = VehicleModel(VEH)
DT = 1e-3
X0 = (20.0, 10.0, -10.0, -10.0, 10.0, 10.0)   # experiment B
TOL_POS, TOL_ATT = 0.05, 0.05                # m, rad (geodesic)
SPIRAL_T = 40.0                              # one turn of eq. (36) (x_d, y_d have period 40 s)
ETA_D0 = np.array([10.0, 5.0, 0.0])          # eq. (36) position at t = 0
# five initial states at Tc = 10 s: position errors between 5 and 15 m on every axis
STATES = [
    ((15.0, -15.0, 15.0), (0.5, -0.3, 2.0)),
    ((-5.0, 5.0, -5.0), (-2.0, 1.0, -1.0)),
    ((10.0, -7.0, 12.0), (3.0, -0.5, 0.2)),
    ((-12.0, 14.0, -9.0), (0.0, 0.0, 0.0)),
    ((6.0, 11.0, -14.0), (-10.0, 10.0, 10.0)),
]


def simulate(name, gains=None, eta0=X0, T=10.0, probe=None):
    """Run controller ``name`` on the spiral from eta0 (nu0 = 0) for T seconds.

    Returns t, e (n, 6), geodesic attitude error (n,), tau (n, 6), and the
    controller. ``probe(k, t, plant, meas, ref, out)`` is called every step.
    """
    ctrl = load_controller(name)(MODEL, {**default_params(name), **(gains or {})})
    traj = make_trajectory("spiral36")
    plant = Plant(VEH, dt=DT)
    plant.reset(np.array(eta0, dtype=float))
    unw = AttitudeUnwrapper(seed=eta0[3:])
    n = int(round(T / DT))
    e = np.empty((n + 1, 6))
    geo = np.empty(n + 1)
    tau = np.empty((n + 1, 6))
    for k in range(n + 1):
        t = k * DT
        meas = measurement_from_state(plant.position, plant.quaternion, plant.nu, unw)
        ref = traj.sample(t)
        out = ctrl.compute(meas, ref)
        e[k], tau[k] = out.e, out.tau
        geo[k] = quat_angle_between(plant.quaternion, euler_to_quat(*ref.eta_d[3:]))
        if probe is not None:
            probe(k, t, plant, meas, ref, out)
        if k < n:
            plant.step(out.tau)
    return np.arange(n + 1) * DT, e, geo, tau, ctrl


def convergence_time(t, err, tol):
    """First time after which |err| stays below tol until the end of the run
    (inf if it is not below tol at the end)."""
    bad = np.nonzero(np.abs(err) >= tol)[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(t) - 1:
        return math.inf
    return float(t[bad[-1] + 1])


def position_ratios(Tc, mode, eta0, T):
    t, e, geo, tau, ctrl = simulate("ptnftsmc", {"Tc": float(Tc), "cv_mode": mode}, eta0, T)
    assert np.isfinite(tau).all() and ctrl.n_bounded == 0
    return [convergence_time(t, e[:, i], TOL_POS) / Tc for i in range(3)], np.abs(tau).max()


def initial_state(pos_err, angles):
    return tuple((ETA_D0 + np.array(pos_err)).tolist()) + tuple(angles)


# ---- every controller, the paper's spiral -----------------------------------------
@pytest.mark.parametrize("name", ["ptnftsmc", "nftsmc", "ftsmc", "ptsmc"])
def test_each_controller_converges_and_stays_bounded_through_the_spiral(name):
    t, e, geo, tau, ctrl = simulate(name, T=SPIRAL_T)
    assert np.isfinite(e).all() and np.isfinite(tau).all() and np.isfinite(geo).all()
    t_pos = [convergence_time(t, e[:, i], TOL_POS) for i in range(3)]
    t_att = convergence_time(t, geo, TOL_ATT)
    late = t > SPIRAL_T - 10.0
    print(f"\n{name}: converged x,y,z at {np.round(t_pos, 2).tolist()} s, attitude (geodesic) at "
          f"{t_att:.2f} s; last 10 s: max |e_pos| {np.abs(e[late, :3]).max():.2e} m, "
          f"max attitude error {geo[late].max():.2e} rad; peak |tau| {np.abs(tau).max():.3g}; "
          f"|tau| bound acted in {ctrl.n_bounded} steps")
    # converged within the bands and stayed there for at least the last 10 s of the turn
    assert max(t_pos) < SPIRAL_T - 10.0 and t_att < SPIRAL_T - 10.0
    assert ctrl.n_bounded == 0


# ---- PTNFTSMC: the convergence time follows Tc ---------------------------------------
TCS = [1.0, 5.0, 10.0, 15.0, 20.0, 30.0]


@pytest.mark.parametrize("Tc", TCS)
def test_ptnftsmc_tight_convergence_time_follows_Tc(Tc):
    ratios, peak = position_ratios(Tc, "tight", X0, T=1.10 * Tc + 1.5)
    print(f"\ntight Tc={Tc:g}: T_conv/Tc x,y,z = {np.round(ratios, 3).tolist()}, peak |tau| {peak:.3g}")
    for r in ratios:
        assert 0.85 <= r <= 1.10


@pytest.mark.parametrize("pos_err,angles", STATES)
def test_ptnftsmc_tight_from_five_initial_states_at_Tc_10(pos_err, angles):
    assert all(5.0 <= abs(v) <= 15.0 for v in pos_err)
    ratios, peak = position_ratios(10.0, "tight", initial_state(pos_err, angles), T=12.5)
    print(f"\ntight e0={pos_err}: T_conv/Tc x,y,z = {np.round(ratios, 3).tolist()}, peak |tau| {peak:.3g}")
    for r in ratios:
        assert 0.85 <= r <= 1.10


# 'paper' mode: eq. (16) as printed. Each phase is bounded by Tc on its own, so
# the reaching time may exceed Tc: sup = pt.paper_bound(...) = 1.21 Tc for the
# paper's gains. Measured (docs/controllers.md): 1.04 - 1.25 Tc. The test records
# the ratios and holds them to what was measured: above Tc, at most 1.3 Tc.
PAPER_LOW, PAPER_HIGH = 1.0, 1.3


@pytest.mark.parametrize("Tc", TCS)
def test_ptnftsmc_paper_mode_ratios(Tc):
    ratios, peak = position_ratios(Tc, "paper", X0, T=PAPER_HIGH * Tc + 1.5)
    print(f"\npaper Tc={Tc:g}: T_conv/Tc x,y,z = {np.round(ratios, 3).tolist()}, peak |tau| {peak:.3g}"
          f" (reaching-time bound of the printed law {pt.paper_bound(0.4, 0.1, 1.5, 0.5):.3f} Tc)")
    for r in ratios:
        assert PAPER_LOW < r <= PAPER_HIGH


@pytest.mark.parametrize("pos_err,angles", STATES)
def test_ptnftsmc_paper_mode_from_five_initial_states(pos_err, angles):
    ratios, peak = position_ratios(10.0, "paper", initial_state(pos_err, angles),
                                   T=PAPER_HIGH * 10.0 + 1.5)
    print(f"\npaper e0={pos_err}: T_conv/Tc x,y,z = {np.round(ratios, 3).tolist()}, peak |tau| {peak:.3g}")
    for r in ratios:
        assert PAPER_LOW < r <= PAPER_HIGH


# ---- the reaching law, from the plant's state derivative -------------------------------
@pytest.mark.parametrize("mode", ["paper", "tight"])
def test_reaching_law_holds_at_states_of_a_closed_loop_run(mode):
    """V_dot_i = s_i s_dot_i from the plant's derivative under the commanded tau
    equals -(Cv/Tc)(k1 V^p2 + k2 V^q2) to 1e-9 relative (eqs. 21, 25)."""
    Tc = 5.0
    k1, k2, p2, q2, alpha, beta, p1, q1 = 0.4, 0.1, 1.5, 0.5, 76.0, 11.5, 3.0, 0.5
    cv1, cv2 = pt.cv_paper(k1, k2, p2, q2)
    cv_t = pt.cv_tight(k1, k2, p2, q2)
    checked = []

    def probe(k, t, plant, meas, ref, out):
        if k % 7 or k == 0:
            return
        eta, eta_dot = meas.eta, meas.eta_dot
        if abs(math.cos(eta[4])) < 0.05:  # the Euler kinematics are near-singular there
            return
        xdot = plant.derivative(t, plant.x, out.tau)     # the plant's eq. (2)
        nu_dot = xdot[7:]
        # eta_ddot = J (nu_dot - d(J^-1)/dt eta_dot), from eq. (3)
        eta_ddot = M.J(eta) @ (nu_dot - M.J_inv_dot(eta, eta_dot) @ eta_dot)
        e = eta - ref.eta_d
        ed = eta_dot - ref.eta_d_dot
        edd = eta_ddot - ref.eta_d_ddot
        s = e + np.sign(e) * np.abs(e) ** p1 / alpha + np.sign(ed) * np.abs(ed) ** q1 / beta  # (20)
        for i in range(6):
            if abs(s[i]) < 1e-6 or abs(ed[i]) < 1e-6:
                continue  # s = 0, or e_dot = 0 where (22) has no reaching action
            s_dot = ed[i] + p1 / alpha * abs(e[i]) ** (p1 - 1) * ed[i] + q1 / beta * abs(ed[i]) ** (q1 - 1) * edd[i]  # (21)
            V = s[i] ** 2 / 2
            cv = cv_t if mode == "tight" else (cv1 if V > 1 else cv2)  # (16)
            law = -(cv / Tc) * (k1 * V ** p2 + k2 * V ** q2)            # (25)
            checked.append((s[i] * s_dot, law, V))

    simulate("ptnftsmc", {"Tc": Tc, "cv_mode": mode}, T=6.0, probe=probe)
    got = np.array([c[0] for c in checked])
    want = np.array([c[1] for c in checked])
    V = np.array([c[2] for c in checked])
    rel = np.abs(got - want) / np.abs(want)
    print(f"\n{mode}: {len(checked)} (state, DOF) pairs, V from {V.min():.1e} to {V.max():.1e}; "
          f"max relative deviation {rel.max():.1e}")
    assert len(checked) > 2000 and (V > 1).any() and (V < 1e-4).any()  # both phases covered
    assert rel.max() < 1e-9


# ---- large initial errors: the sampled loop diverges, the outputs stay finite ---------------
def test_too_large_initial_error_diverges_in_the_plant_with_finite_bounded_commands():
    """From 30 m errors on every axis the paper's gains (Tc = 10 s) demand more
    than 10 MN within two periods and the 1 ms loop is unstable: the controller
    keeps tau finite and within tau_bound (and says so), the plant stops the run
    with PlantDiverged."""
    taus, flags = [], []

    def probe(k, t, plant, meas, ref, out):
        taus.append(out.tau.copy())
        flags.append(out.saturated)

    eta0 = initial_state((30.0, 30.0, 30.0), (0.0, 0.0, 0.0))
    with pytest.raises(PlantDiverged, match="diverged"):
        simulate("ptnftsmc", {}, eta0, T=1.0, probe=probe)
    taus = np.array(taus)
    assert np.isfinite(taus).all()
    assert np.abs(taus).max() <= default_params("ptnftsmc").get("tau_bound", 1e7)
    assert any(flags)  # the bound acted and was reported


# ---- a trajectory a real ROV can follow, within the thrusters' limits -------------------
@pytest.mark.parametrize("name", ["ptnftsmc", "nftsmc", "ftsmc", "ptsmc"])
def test_helix_is_tracked_with_output_saturation_at_the_thruster_limits(name):
    ctrl = load_controller(name)(MODEL, {**default_params(name), "output_saturation": True})
    traj = make_trajectory("helix")
    eta0 = traj.sample(0.0).eta_d            # at rest at the start point; the helix moves off at once
    plant = Plant(VEH, dt=DT)
    plant.reset(eta0)
    unw = AttitudeUnwrapper(seed=eta0[3:])
    T = 12.0
    n = int(round(T / DT))
    e = np.empty((n + 1, 6))
    geo = np.empty(n + 1)
    saturated = 0
    for k in range(n + 1):
        ref = traj.sample(k * DT)
        out = ctrl.compute(measurement_from_state(plant.position, plant.quaternion, plant.nu, unw), ref)
        assert (np.abs(out.tau) <= VEH.tau_max).all()
        saturated += out.saturated
        e[k] = out.e
        geo[k] = quat_angle_between(plant.quaternion, euler_to_quat(*ref.eta_d[3:]))
        if k < n:
            plant.step(out.tau)
    t = np.arange(n + 1) * DT
    t_pos = max(convergence_time(t, e[:, i], TOL_POS) for i in range(3))
    print(f"\n{name} on the helix, thruster limits: max |e_pos| {np.abs(e[:, :3]).max():.3f} m, "
          f"within 0.05 m from {t_pos:.2f} s, max attitude error {geo.max():.3f} rad, "
          f"saturated in {saturated} steps")
    assert t_pos < 5.0 and geo.max() < TOL_ATT and np.abs(e[:, :3]).max() < 0.25
    assert np.abs(e[t > T - 2.0, :3]).max() < 1e-3
