"""robust_ptnftsmc's planner (controllers/robust_plan.py): the smallest feasible Tc
on the thrust envelope, the tc_margin / tc_policy rules, the plan taken from the
run's current and external wrench, and an unholdable current flagged in the
result apart from a start no profile fits."""
import math

import numpy as np
import pytest

from rov_control.controllers import Reference
from rov_control.controllers import robust_plan as rp
from rov_control.controllers.robust_ptnftsmc import InfeasibleTcError, RobustPTNFTSMC

from test_robust_ptnftsmc import make, meas_of


def test_min_feasible_tc_grows_with_the_error_and_is_reported():
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    ctrl = make()
    t1 = ctrl.min_feasible_tc(meas_of([1, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    t5 = ctrl.min_feasible_tc(meas_of([5, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    t5a = ctrl.min_feasible_tc(meas_of([5, 0, 0, 0.5, 0, 0], np.zeros(6)), ref)
    assert 0 < t1 < t5 <= t5a < math.inf
    # stretch: planned with the smallest feasible Tc, reported in the output
    out = make(Tc=0.5).compute(meas_of([5, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    assert out.tc_min == pytest.approx(t5) and out.tc == out.tc_min
    # a feasible Tc is kept
    out = make(Tc=2 * t5).compute(meas_of([5, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    assert out.tc == 2 * t5 and out.tc_min == pytest.approx(t5)
    # error policy: refused at the first step, with the smallest feasible Tc in the message
    with pytest.raises(InfeasibleTcError, match=r"'Tc' = 0.5 s is infeasible.*must be >= "):
        make(Tc=0.5, tc_policy="error").compute(meas_of([5, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    # a reference beyond the envelope: inf
    fast = Reference(np.zeros(6), np.array([3.0, 0, 0, 0, 0, 0]), np.zeros(6))
    assert ctrl.min_feasible_tc(meas_of([1, 0, 0, 0, 0, 0], np.zeros(6)), fast) == math.inf


def test_tc_margin_plans_at_a_multiple_of_the_smallest_feasible_tc():
    """T = max(Tc, tc_margin x tc_min): with a Tc below tc_min, margin 1 plans at
    tc_min and margin 2 at twice it; a Tc above both is kept; with tc_policy
    'error' a feasible Tc below the margin is stretched, an infeasible one refused."""
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    m = meas_of([5, 0, 0, 0, 0, 0], np.zeros(6))
    t5 = make().min_feasible_tc(m, ref)
    one = make(Tc=0.1).compute(m, ref)
    two = make(Tc=0.1, tc_margin=2.0).compute(m, ref)
    assert one.tc == pytest.approx(t5) and two.tc == pytest.approx(2 * t5)
    assert two.tc_min == pytest.approx(t5)
    big = make(Tc=3 * t5, tc_margin=2.0).compute(m, ref)
    assert big.tc == 3 * t5
    mid = make(Tc=1.5 * t5, tc_margin=2.0, tc_policy="error").compute(m, ref)
    assert mid.tc == pytest.approx(2 * t5)
    with pytest.raises(InfeasibleTcError):
        make(Tc=0.5 * t5, tc_margin=2.0, tc_policy="error").compute(m, ref)


def test_smallest_feasible_tc_on_the_thrust_envelope():
    """With envelope 'thrusters' the smallest feasible profile is the one that
    asks at most (1 - the reserve) of a thruster's limit (time_scaling_reserve with
    the profile's clock on, feasibility_reserve with it off): at tc_min the
    estimated peak share is within 3 % below that, and 10 % shorter exceeds it;
    it grows with the error."""
    for scaling, reserve in (("envelope", "time_scaling_reserve"), ("none", "feasibility_reserve")):
        ctrl = make(time_scaling=scaling)
        _check_the_cap(ctrl, 1.0 - ctrl.params[reserve])


def _check_the_cap(ctrl, cap):
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    prev = 0.0
    for d in (1.0, 3.0, 8.0):
        xi, xi_dot, parts = ctrl._errors(meas_of([d, 0.5 * d, 0.2 * d, 0.3, -0.2, 0.5],
                                                 np.zeros(6)), ref)
        tmin = rp.tc_min(xi, xi_dot, parts, ctrl.model.P, ctrl._kv)
        share = [rp.peak_share(T, xi, xi_dot, parts, ctrl.model.P, ctrl._kv, np.inf)
                 for T in (tmin, 0.9 * tmin)]
        assert cap * 0.97 <= share[0] <= cap < share[1]
        assert tmin > prev
        prev = tmin


def test_the_plan_takes_the_runs_current_and_wrench_and_defaults_without_a_disturbance():
    """gains_from_run gives the plan the run's water as it is: the current as a
    vector (water_current, no current of unknown direction beside it:
    current_bound 0), the constant wrench signed, the waves' amplitude, frequency
    and phase; a run without a disturbance group leaves the gains' defaults
    (0.2 m/s of unknown direction, no wrench)."""
    run = {"control_period": 0.02,
           "disturbance": {"constant": [1.0, -2.0, 0.0, 0.0, 0.0, 0.0],
                           "amplitude": [6.0, 3.0, 5.0, 0.3, 0.6, 0.2],
                           "frequency_hz": [0.125] * 6,
                           "phase": [0.0, 1.0, 1.57, 0.5, 2.0, 3.0],
                           "current_ned": [0.3, -0.4, 0.0]}}
    g = RobustPTNFTSMC.gains_from_run(run)
    assert g["current_bound"] == 0.0 and g["water_current"] == [0.3, -0.4, 0.0]
    assert g["plan_wrench_constant"] == [1.0, -2.0, 0.0, 0.0, 0.0, 0.0]
    assert g["plan_wave_amplitude"] == [6.0, 3.0, 5.0, 0.3, 0.6, 0.2]
    assert g["plan_wave_frequency"] == [0.125] * 6
    assert g["plan_wave_phase"] == [0.0, 1.0, 1.57, 0.5, 2.0, 3.0]
    assert "plan_wrench_bound" not in g
    g0 = RobustPTNFTSMC.gains_from_run({"control_period": 0.02})
    assert not {"current_bound", "plan_wrench_constant", "plan_wave_amplitude"} & set(g0)
    d = make().params
    assert d["current_bound"] == 0.2 and d["plan_wrench_bound"] == [0.0] * 6
    assert d["plan_wave_amplitude"] == [0.0] * 6 and d["plan_wrench_constant"] == [0.0] * 6


def _plan(ref, m, **gains):
    """(hold_share, tc_min, peak share at T = 10 s) of the plan from m to ref."""
    ctrl = make(**gains)
    xi, xi_dot, parts = ctrl._errors(m, ref)
    P, kv = ctrl.model.P, ctrl._kv
    return (rp.hold_share(parts, P, kv), rp.tc_min(xi, xi_dot, parts, P, kv),
            rp.peak_share(10.0, xi, xi_dot, parts, P, kv, np.inf))


def test_a_current_across_the_motion_costs_the_plan_less_than_one_against_it():
    """The plan holds the current in its own direction (water_current, NED): on a
    straight reference at 0.2 m/s north, 0.4 m/s from the side (relative speed
    0.45 m/s) asks less of the thrusters, in the hold and in the transient, and
    gives a shorter tc_min than 0.4 m/s head-on (0.6 m/s), which asks what the
    same speed of unknown direction along the motion (current_bound) asks; on
    a reference that turns (a helix's 0.1 rad/s) the current meets every
    heading, so the hold is the head-on one whichever way it flows."""
    m = meas_of([-2.0, 1.0, 0.5, 0.0, 0.0, 0.0], [0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    straight = Reference(np.zeros(6), np.array([0.2, 0, 0, 0, 0, 0.0]), np.zeros(6))
    none = _plan(straight, m, current_bound=0.0)
    side = _plan(straight, m, current_bound=0.0, water_current=[0.0, 0.4, 0.0])
    head = _plan(straight, m, current_bound=0.0, water_current=[-0.4, 0.0, 0.0])
    along = _plan(straight, m, current_bound=0.4)
    assert none[0] < side[0] < head[0]
    assert none[2] < side[2] < head[2]
    assert none[1] < side[1] < head[1] < math.inf
    assert head[0] == pytest.approx(along[0], rel=0.02)
    # turning at 0.1 rad/s (the helix's heading rate), the vehicle heading the
    # same way at the plan's start
    turning = Reference(np.zeros(6), np.array([0.2, 0, 0, 0, 0, 0.1]), np.zeros(6))
    m_t = meas_of([-2.0, 1.0, 0.5, 0.0, 0.0, 0.0], [0.2, 0.0, 0.0, 0.0, 0.0, 0.1])
    side_t = _plan(turning, m_t, current_bound=0.0, water_current=[0.0, 0.4, 0.0])
    head_t = _plan(turning, m_t, current_bound=0.0, water_current=[-0.4, 0.0, 0.0])
    assert side_t[0] == pytest.approx(head_t[0], rel=0.03)
    assert side_t[0] > side[0]


def test_the_waves_hold_is_their_combined_amplitude_not_the_per_axis_sum():
    """Each thruster keeps room for the amplitude the run's waves really have at
    it: the axes of one frequency add as phasors (robust_plan.wave_amplitudes),
    which matches the largest force of the sampled sum and is below the
    per-axis worst case sum |B^+| a (realistic's phases), equal to it when the
    phases line up with B^+'s signs; so the plan with the run's waves is
    shorter than the one that keeps room for the per-axis worst case
    (plan_wrench_bound, the wrench of unknown phase)."""
    amp = np.array([12.0, 6.0, 10.0, 0.6, 1.2, 0.4])   # twice realistic's waves
    phase = np.array([0.0, 1.0, 1.57, 0.5, 2.0, 3.0])
    freq = np.full(6, 0.125)
    Bp = np.linalg.pinv(make()._thr.B)
    got, const = rp.wave_amplitudes(Bp, amp, freq, phase)
    t = np.linspace(0.0, 8.0, 8001)
    sampled = np.abs(Bp @ (amp[:, None] * np.sin(2 * np.pi * 0.125 * t + phase[:, None])))
    assert got == pytest.approx(sampled.max(axis=1), rel=1e-3)
    worst = np.abs(Bp) @ amp
    assert np.all(got < 0.9 * worst) and np.all(const == 0.0)
    lined = np.where(Bp[0] >= 0.0, 0.3, 0.3 + np.pi)   # thruster 1's signs
    assert rp.wave_amplitudes(Bp, amp, freq, lined)[0][0] == pytest.approx(worst[0])
    # a wave of frequency 0 is the constant a sin(phase)
    _a, c0 = rp.wave_amplitudes(Bp, amp, np.zeros(6), phase)
    assert np.allclose(c0, amp * np.sin(phase)) and np.allclose(_a, 0.0)
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    m = meas_of([3.0, 1.5, 0.6, 0.3, -0.2, 0.5], np.zeros(6))
    waves = _plan(ref, m, current_bound=0.0, plan_wave_amplitude=list(amp),
                  plan_wave_frequency=list(freq), plan_wave_phase=list(phase))
    per_axis = _plan(ref, m, current_bound=0.0, plan_wrench_bound=list(amp))
    none = _plan(ref, m, current_bound=0.0)
    assert none[0] < waves[0] < per_axis[0]
    assert none[1] < waves[1] < per_axis[1]


def test_the_plans_room_for_the_runs_wrench_and_current_lengthens_tc_min():
    """The external wrench the plan keeps room for raises the predicted peak at
    a given T by the worst case |B^+| w of some thruster, so tc_min grows; a
    stronger current does too; without either the plan is the shortest."""
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    m = meas_of([3.0, 1.5, 0.6, 0.3, -0.2, 0.5], np.zeros(6))
    out = {}
    for name, gains in (("none", {"current_bound": 0.0}),
                        ("wrench", {"current_bound": 0.0,
                                    "plan_wrench_bound": [6.0, 3.0, 5.0, 0.3, 0.6, 0.2]}),
                        ("current", {"current_bound": 0.3})):
        ctrl = make(**gains)
        xi, xi_dot, parts = ctrl._errors(m, ref)
        out[name] = (rp.tc_min(xi, xi_dot, parts, ctrl.model.P, ctrl._kv),
                     rp.peak_share(10.0, xi, xi_dot, parts, ctrl.model.P, ctrl._kv, np.inf))
    thr = make()._thr
    room = (np.abs(np.linalg.pinv(thr.B)) @ np.array([6.0, 3.0, 5.0, 0.3, 0.6, 0.2]))
    assert out["wrench"][1] - out["none"][1] == pytest.approx(
        room.max() / 40.0, rel=0.5)   # the worst thruster's room, within its lo/hi
    assert out["wrench"][1] > out["none"][1] and out["current"][1] > out["none"][1]
    assert out["none"][0] < out["wrench"][0] and out["none"][0] < out["current"][0]


@pytest.mark.parametrize("speed, exceeded", [(2.0, True), (0.5, False)])
def test_a_current_beyond_the_envelope_is_flagged_in_the_result(tmp_path, capfd, speed,
                                                                 exceeded):
    """realistic with a 2 m/s current: no Tc holds the reference (tc_min inf), the
    run's metrics (tc_planned.envelope_exceeded), its result row and the Monte
    Carlo summary say so, a warning line names the run, and the law's output
    stays finite and inside the envelope; 0.5 m/s is holdable and not flagged."""
    from rov_bringup.analysis.montecarlo import summarise
    from rov_bringup.batch.driver import run_batch
    from rov_bringup.batch.results import read_results
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    base = load_experiment("realistic")
    exp = with_overrides(base, {"duration": 4.0, "disturbance": dict(
        base["disturbance"], current_ned=[speed, 0.0, 0.0])})
    exp["name"] = f"cur{speed:g}"
    res = run_batch([(exp["name"], exp)], tmp_path / "out", jobs=1, bags="none",
                    stream=open("/dev/null", "w"))
    r = res[0]
    assert r.ok, r.message
    assert r.metrics["tc_planned"]["envelope_exceeded"] is exceeded
    assert r.metrics["tc_planned"]["no_feasible_start"] is False
    assert (r.metrics["tc_planned"]["tc_min"] == -1.0) is exceeded
    assert r.info["envelope_exceeded"] is exceeded and r.info["no_feasible_start"] is False
    rows = read_results(tmp_path / "out")
    assert rows[0]["envelope_exceeded"] is exceeded and rows[0]["no_feasible_start"] is False
    summary = summarise(rows)["robust_ptnftsmc"]
    assert summary["envelope_exceeded"] == int(exceeded) and summary["no_feasible_start"] == 0
    err = capfd.readouterr().err
    assert ("cannot be held within the thrust envelope" in err) is exceeded
    assert "the start, not the reference" not in err
    def numbers(v):
        return [y for x in v.values() for y in numbers(x)] if isinstance(v, dict) else [v]
    assert all(math.isfinite(x) for x in numbers(r.metrics["peak_tau"]))
    thr = r.metrics["actuators"]["thrusters"]
    assert max(v["peak_N"] for v in thr.values()) <= 50.0 + 1e-6


def test_a_profile_that_fits_only_between_short_and_long_gives_a_finite_tc_min():
    """Fitting is not monotonic in T (robust_plan._tc_min_at): bench_robust_loop's
    corner draw 1349 (model errors +-30 %, roll 0.577 / pitch -0.577 rad off, a
    0.5 m/s current that takes 0.99 of the envelope to hold, twice the waves, 10 Hz
    / 150 ms) fits at T = 40 s but neither at 30 s nor at 60 s and longer (the
    tilted start held against g(q) while the turning reference brings the current
    to every heading). Before, TC_GRID_HI (2000 s) not fitting gave tc_min = inf:
    the run was flagged 'the reference cannot be held at any Tc' and ran the
    configured Tc 20 s, whose profile asks 1.8 of the envelope."""
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.step.loop import make_cores

    base = load_experiment("realistic")
    dist = dict(base["disturbance"], amplitude=[2 * a for a in base["disturbance"]["amplitude"]],
                phase=[5.5686, 1.2290, 6.2730, 0.7313, 0.2827, 4.2032],
                current_ned=[-0.3536, -0.3536, 0.0])
    exp = with_overrides(base, {
        "uncertainty": {"dM": 0.3, "dC": -0.3, "dD": 0.3, "dg": -0.3},
        "initial_state": [-2.6, -4.6, 4.6, 0.577, -0.577, 2.1478], "disturbance": dist,
        "sensing": dict(base["sensing"], rate_hz=10.0, latency=0.15), "control_period": 0.1})
    _sim, core, traj = make_cores(exp)
    ctrl, r = core.ctrl, traj.sample(0.0)
    xi, xi_dot, pa = ctrl._errors(meas_of(exp["initial_state"], np.zeros(6)),
                                  Reference(r.eta_d, r.eta_d_dot, r.eta_d_ddot))
    P, kv = ctrl.model.P, ctrl._kv
    cap = 1.0 - kv[rp.K_RESERVE]
    assert rp.hold_share(pa, P, kv) <= 1.0
    fits = {T: rp._fits(T, xi, xi_dot, pa, P, kv, cap) for T in (30.0, 40.0, 60.0, rp.TC_GRID_HI)}
    assert fits == {30.0: False, 40.0: True, 60.0: False, rp.TC_GRID_HI: False}, fits
    tcm = rp.tc_min(xi, xi_dot, pa, P, kv)
    assert 30.0 < tcm <= 40.0 and rp._fits(tcm, xi, xi_dot, pa, P, kv, cap), tcm
    assert math.isfinite(ctrl.min_feasible_tc(meas_of(exp["initial_state"], np.zeros(6)),
                                              Reference(r.eta_d, r.eta_d_dot, r.eta_d_ddot)))


def test_the_plan_turns_the_vehicle_to_the_reference_along_the_profile():
    """The plan's attitude at profile time t is the reference's start attitude
    turned by the profile's attitude error eps(t) (robust_plan._attitude): the
    hold, the reference alone with no error, is the same from a start tilted in
    roll and pitch as from a level one; the tilt is charged where the profile
    has it (t = 0) and is gone where eps is. Before, the plan held the start's
    tilt throughout, so the hold from a tilted start was that of the tilt (here
    4-16 % off the level one's)."""
    ctrl = make(current_bound=0.0)
    ref = Reference(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.3]), np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0]),
                    np.zeros(6))
    P, kv = ctrl.model.P, ctrl._kv
    level = ctrl._errors(meas_of([1.0, 0.5, 1.5, 0.0, 0.0, 0.3], np.zeros(6)), ref)
    h_level = rp.hold_share(level[2], P, kv)
    assert h_level > 0.0
    for tilt in ([0.5, -0.5], [0.8, 0.0], [0.0, 0.8], [0.5, 0.5]):
        xi, _xi_dot, pa = ctrl._errors(meas_of([1.0, 0.5, 1.5, *tilt, 0.3], np.zeros(6)), ref)
        assert rp.hold_share(pa, P, kv) == pytest.approx(h_level, rel=1e-9), tilt
        dw, vc, ax, om, buf, att, zero = rp._frame(pa, kv)
        at_tilt = rp._share(0.0, xi, zero, zero, pa, P, kv, dw, vc, ax, om, buf, att)
        assert abs(at_tilt / h_level - 1.0) > 0.03, tilt     # the tilt is charged at t = 0
        gone = rp._share(0.0, 1e-9 * xi, zero, zero, pa, P, kv, dw, vc, ax, om, buf, att)
        assert gone == pytest.approx(h_level, rel=1e-6), tilt


def _corner_1396():
    """bench_robust_loop's corner draw 1396 at 50 Hz / 20 ms (draws 1200-1399 of
    --parts corners): model errors +-30 %, roll 0.577 / pitch -0.577 rad off, a
    0.5 m/s current, twice the waves; its numbers, literally."""
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    base = load_experiment("realistic")
    dist = dict(base["disturbance"], amplitude=[2 * a for a in base["disturbance"]["amplitude"]],
                phase=[4.0113452059756876, 1.7594835954458907, 0.18556579293061304,
                       4.416924265278256, 1.573476915975686, 1.3738008428986088],
                current_ned=[0.3536, -0.3536, 0.0])
    exp = with_overrides(base, {
        "uncertainty": {"dM": 0.3, "dC": -0.3, "dD": 0.3, "dg": 0.3},
        "initial_state": [6.6, -4.6, 4.6, 0.577, -0.577, 2.1477963267948965],
        "disturbance": dist, "control_period": 0.02, "duration": 4.0,
        "sensing": dict(base["sensing"], rate_hz=50.0, latency=0.02, seed=987274)})
    exp["name"] = "corner1396"
    return exp


@pytest.mark.parametrize("step", ["compiled", "python"])
def test_a_start_no_profile_fits_is_flagged_apart_from_an_unholdable_reference(tmp_path, capfd,
                                                                               step):
    """tc_min is inf for two reasons (robust_plan.tc_min): the reference alone asks
    more than the envelope (hold_share > 1: tc_planned.envelope_exceeded, above), or
    it is holdable but no profile from this start fits within the reserve at any T
    of the grid. Corner draw 1396 at 50 Hz / 20 ms is the second at its first
    sample (hold 0.81 of the envelope, the reserve leaving 0.85): the tilted start,
    held against g(q) while the turning reference brings the current to every
    heading, asks 0.94-1.07 of the envelope from T = 80 s to 2000 s, and more
    below. (At 10 Hz / 150 ms the same draw now plans 435 s: the planner turns
    the vehicle's attitude towards the reference's along the profile, where it
    held the start's tilt throughout and so saw a hold of 0.99.) Its run plans at the
    profile that asks the least of the thrusters (robust_plan.least_demanding_t: a
    point of the plan's grid, with the time-scaling budget; no longer the configured
    20 s) and reports plan.tc_min -2 (the compiled loop's law_rows and the plugin's
    state_extra alike), tc_planned.no_feasible_start (not envelope_exceeded), in the
    result row and the Monte Carlo summary, with a warning that says the start, not
    the reference, is beyond the reserve. Before, it was flagged envelope_exceeded
    ('the reference cannot be held ... at any Tc')."""
    from rov_bringup.analysis.montecarlo import summarise
    from rov_bringup.batch.driver import run_batch
    from rov_bringup.batch.results import read_results

    exp = _corner_1396()
    res = run_batch([(exp["name"], exp)], tmp_path / "out", jobs=1, bags="none",
                    stream=open("/dev/null", "w"), step=step)
    r = res[0]
    assert r.ok, r.message
    assert r.info["step"] == step
    plan = r.metrics["tc_planned"]
    assert plan["tc_min"] == -2.0 and plan["value"] > 20.0
    grid = [rp._grid_t(i) * 1.1 for i in range(rp.TC_GRID_N)]   # time_scaling_budget 0.1
    assert min(abs(plan["value"] / g - 1.0) for g in grid) < 1e-9, plan
    assert plan["no_feasible_start"] is True and plan["envelope_exceeded"] is False
    assert r.info["no_feasible_start"] is True and r.info["envelope_exceeded"] is False
    rows = read_results(tmp_path / "out")
    assert rows[0]["no_feasible_start"] is True and rows[0]["envelope_exceeded"] is False
    summary = summarise(rows)["robust_ptnftsmc"]
    assert summary["no_feasible_start"] == 1 and summary["envelope_exceeded"] == 0
    err = capfd.readouterr().err
    assert "the start, not the reference, is beyond the plan's reserve" in err
    assert "asks the least of the thrusters" in err and "cannot be held" not in err


def test_a_start_no_profile_fits_plans_the_shortest_profile_within_the_least_share():
    """robust_plan.least_demanding_t on corner draw 1396's first sample (no profile
    fits within the reserve at any T: plan_tc inf with the hold inside the envelope):
    a point of the plan's grid whose peak share is within LEAST_TOL of the least
    any grid point asks, and no shorter grid point is; longer than the configured
    20 s, whose profile asks more than that."""
    from rov_bringup.step.loop import make_cores
    exp = _corner_1396()
    _sim, core, traj = make_cores(exp)
    ctrl, r = core.ctrl, traj.sample(0.0)
    xi, xi_dot, pa = ctrl._errors(meas_of(exp["initial_state"], np.zeros(6)),
                                  Reference(r.eta_d, r.eta_d_dot, r.eta_d_ddot))
    P, kv = ctrl.model.P, ctrl._kv
    tcm, hold = rp.plan_tc(xi, xi_dot, pa, P, kv)
    assert tcm == math.inf and hold <= 1.0
    grid = [rp._grid_t(i) for i in range(rp.TC_GRID_N)]
    share = [rp.peak_share(T, xi, xi_dot, pa, P, kv, np.inf) for T in grid]
    T = rp.least_demanding_t(xi, xi_dot, pa, P, kv)
    k = grid.index(T)
    assert share[k] <= min(share) + rp.LEAST_TOL
    assert all(sh > min(share) + rp.LEAST_TOL for sh in share[:k])
    assert T > 20.0 and rp.peak_share(20.0, xi, xi_dot, pa, P, kv, np.inf) > share[k]


def test_the_reported_tc_min_codes():
    """plan.tc_min of the state row (robust_plan.reported_tc_min): tc_min when
    finite; for inf, -1 when the hold exceeds the envelope (or is not known), -2
    when it fits."""
    assert rp.reported_tc_min(12.5, 2.0) == 12.5
    assert rp.reported_tc_min(math.inf, 1.01) == -1.0
    assert rp.reported_tc_min(math.inf, math.nan) == -1.0
    assert rp.reported_tc_min(math.inf, 1.0) == -2.0
    assert rp.reported_tc_min(math.inf, 0.5) == -2.0
    # tc_policy 'error' names the reason too
    from rov_control.controllers import robust_kernel as rk
    ctrl = make()
    ctrl.law_state[rk.S_TCMIN], ctrl.law_state[rk.S_HOLD] = math.inf, 1.01
    assert "the reference alone exceeds the thrust envelope" in ctrl.infeasible_message()
    ctrl.law_state[rk.S_HOLD] = 0.99
    assert "no profile from this start fits at any Tc" in ctrl.infeasible_message()
