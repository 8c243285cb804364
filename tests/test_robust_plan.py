"""robust_ptnftsmc's planner (controllers/robust_plan.py): the smallest feasible Tc
on the thrust envelope, the tc_margin / tc_policy rules, the plan taken from the
run's current and external wrench, and an unholdable current flagged in the
result."""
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
    """With envelope 'thrusters' the smallest feasible Tc is the one whose profile
    asks at most (1 - feasibility_reserve) of a thruster's limit: at tc_min the
    estimated peak share is within 3 % below that, and 10 % shorter exceeds it;
    it grows with the error."""
    ctrl = make()
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    cap = 1.0 - ctrl.params["feasibility_reserve"]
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
    """gains_from_run fills the plan's current (|disturbance.current_ned|) and
    external wrench (|constant| + amplitude, per axis) from the run; a run
    without a disturbance group leaves the gains' defaults (0.2 m/s, none)."""
    run = {"control_period": 0.02,
           "disturbance": {"constant": [1.0, -2.0, 0.0, 0.0, 0.0, 0.0],
                           "amplitude": [6.0, 3.0, 5.0, 0.3, 0.6, 0.2],
                           "current_ned": [0.3, -0.4, 0.0]}}
    g = RobustPTNFTSMC.gains_from_run(run)
    assert g["current_bound"] == pytest.approx(0.5)
    assert g["plan_wrench_bound"] == pytest.approx([7.0, 5.0, 5.0, 0.3, 0.6, 0.2])
    g0 = RobustPTNFTSMC.gains_from_run({"control_period": 0.02})
    assert "current_bound" not in g0 and "plan_wrench_bound" not in g0
    assert make().params["current_bound"] == 0.2
    assert make().params["plan_wrench_bound"] == [0.0] * 6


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
    assert (r.metrics["tc_planned"]["tc_min"] == -1.0) is exceeded
    assert r.info["envelope_exceeded"] is exceeded
    rows = read_results(tmp_path / "out")
    assert rows[0]["envelope_exceeded"] is exceeded
    assert summarise(rows)["robust_ptnftsmc"]["envelope_exceeded"] == int(exceeded)
    err = capfd.readouterr().err
    assert ("cannot be held within the thrust envelope" in err) is exceeded
    def numbers(v):
        return [y for x in v.values() for y in numbers(x)] if isinstance(v, dict) else [v]
    assert all(math.isfinite(x) for x in numbers(r.metrics["peak_tau"]))
    thr = r.metrics["actuators"]["thrusters"]
    assert max(v["peak_N"] for v in thr.values()) <= 50.0 + 1e-6
