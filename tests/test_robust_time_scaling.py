"""robust_ptnftsmc's profile on its own clock (online time scaling under the thrust
envelope, robust_clock._clock; docs/controllers.md, "The profile's clock"): the
time it loses is bounded by its budget, so the profile still ends by the planned
Tc; it makes the time up where the thrusters have room; the plan promises
(1 + time_scaling_budget) x the smallest profile that fits; and on a closed loop
it keeps a draw off the thrusters' limits that the same plan without the slow-down
drives onto them."""
import math

import numpy as np
import pytest

from rov_control.controllers import Reference
from rov_control.controllers import robust_kernel as rk
from rov_control.controllers import robust_clock as rc
from rov_control.controllers import robust_plan as rp

from test_robust_ptnftsmc import make, meas_of


def _drive(share_of_t, Tp, lost, h=0.1, t_end=None, threshold=0.8):
    """Run the clock alone at period h with the share the commands ask given by
    share_of_t(t); -> (t, tau, s_dot) per step."""
    kv = np.zeros(rk.kv_size(0))
    kv[rk.K_TS], kv[rk.K_TS_SHARE] = 1.0, threshold
    ls = np.zeros(rk.ls_size(64))
    ls[rk.S_LOST], ls[rk.S_SD] = lost, 1.0
    out = []
    t = 0.0
    for k in range(int(round((t_end or Tp + lost + 2.0) / h)) + 1):
        t = k * h
        tau, sd, _sdd = rc._clock(ls, kv, t, h, Tp)
        out.append((t, tau, sd))
        ls[rk.S_USHARE] = share_of_t(t)   # what the step's allocation writes
    return np.array(out)


def test_the_clock_loses_at_most_its_budget_so_the_profile_ends_by_the_planned_tc():
    """With the commands at a thruster's limit all the time (share 1 > the
    threshold) the clock slows to its floor, then must turn back to the run's
    rate: the lag t - tau never exceeds the budget (S_LOST, to within one step's
    rounding), and the profile's time reaches its duration T_p by T_p + the
    budget, the promised Tc. Without the bound the lag would reach (1 - SD_MIN) x
    T_p = 5 s here, 5x the budget."""
    Tp, lost = 10.0, 1.0
    r = _drive(lambda t: 1.0, Tp, lost)
    lag = r[:, 0] - r[:, 1]
    assert r[:, 2].min() < 0.7          # it did slow down
    assert lag.max() <= lost + 1e-9, lag.max()
    assert lag.max() > 0.8 * lost       # and used most of its budget
    done = r[r[:, 1] >= Tp, 0]
    assert done.size and done[0] <= Tp + lost + 1e-9


def test_the_clock_makes_up_the_lost_time_where_there_is_room():
    """Slowed for 3 s (share 1), then with room (share 0.3): the clock runs faster
    than the run (s_dot > 1) until the lag is made up, so the profile ends within
    a step of T_p, not T_p + the lag; at a share just under the threshold it
    stays at the run's rate."""
    Tp, lost = 20.0, 2.0
    r = _drive(lambda t: 1.0 if t < 3.0 else 0.3, Tp, lost)
    lag = r[:, 0] - r[:, 1]
    i3 = int(round(3.0 / 0.1))
    assert lag[i3] > 0.2 and r[:, 2].max() > 1.05
    assert abs(lag[r[:, 1] < Tp][-1]) < 0.15
    steady = _drive(lambda t: 0.79, Tp, lost)
    assert np.all(steady[:, 2] == 1.0) and np.allclose(steady[:, 0], steady[:, 1], atol=1e-9)


def test_the_plan_promises_the_profile_and_its_budget():
    """Planned at the smallest feasible Tc (Tc below it) the promise, plan.tc and
    tc_min, is (1 + time_scaling_budget) x the smallest profile that fits within
    1 - time_scaling_reserve of the limits; with time_scaling 'none' it is the
    smallest profile within 1 - feasibility_reserve, as the law without the clock."""
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    m = meas_of([5, 2, 1, 0.3, 0, 0], np.zeros(6))
    for scaling in ("envelope", "none"):
        ctrl = make(Tc=0.1, time_scaling=scaling)
        xi, xi_dot, pa = ctrl._errors(m, ref)
        prof = rp.tc_min(xi, xi_dot, pa, ctrl.model.P, ctrl._kv)
        b = ctrl.params["time_scaling_budget"] if scaling == "envelope" else 0.0
        out = ctrl.compute(m, ref)
        assert out.tc == pytest.approx((1.0 + b) * prof) and out.tc == out.tc_min
        assert ctrl.law_state[rk.S_TP] == pytest.approx(prof)
    # a Tc with the room already (above (1 + b) x the profile's) is kept, no budget
    ctrl = make(Tc=100.0)
    ctrl.compute(m, ref)
    assert ctrl.tc == 100.0 and ctrl.law_state[rk.S_TP] == 100.0
    assert ctrl.law_state[rk.S_LOST] == 0.0
    assert math.isfinite(ctrl.tc_min)


def _at_a_limit_s(run):
    """The time (s) the allocation of the commanded wrench has some thruster at its
    limit (within SAT_TOL_N: the metrics' actuators.any_saturated_s, the benchmark's
    "at a limit"), and the largest realised thruster force as a share of its limit
    on its side."""
    from rov_bringup.analysis.actuators import SAT_TOL_N, saturation, thruster_context
    from rov_bringup.analysis.series import hold_dt
    act = run.actuation
    tm = thruster_context(act)[0].model
    sat = saturation(act.t_thr, act.f_alloc, tm.f_min, tm.f_max, tol=SAT_TOL_N)
    fr = np.asarray(act.f_real)
    share = np.where(fr >= 0.0, fr / tm.f_max, fr / tm.f_min).max()
    return float(hold_dt(act.t_thr) @ sat["any"].any(axis=1)), float(share)


def test_the_clock_keeps_a_draw_off_the_limits_that_the_same_plan_drives_onto_them():
    """bench_robust_loop's tc_min_50Hz_20ms draw 4 (`realistic` at 50 Hz / 20 ms,
    Tc 0.1 s, so planned at the smallest feasible Tc; the plant's damping 27 %
    above the model's, its other model errors, start, current, wave phases and
    noise seed): with the profile's clock (the shipped gains) no thruster's
    allocation reaches a limit and the realised peak stays below 0.9 of it, and
    the error is in the ball (0.05 m, 0.05 rad geodesic) before the planned Tc;
    with time_scaling_share 1 (the same plan, but the clock never slows: a share
    above 1 is never asked) the allocation sits at a limit for over 0.3 s."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    from test_robust_kalman import _realistic, _run
    base = _realistic(50.0, 0.02)
    dist = dict(base["disturbance"], current_ned=[-0.0807035, 0.0910639, 0.0],
                phase=[4.178392, 2.131711, 2.829577, 1.035331, 3.163973, 4.958050])
    exp = _realistic(50.0, 0.02, tc=0.1, duration=30.0,
                     uncertainty={"dM": 0.018306, "dC": -0.175887, "dD": 0.270701,
                                  "dg": -0.070779},
                     initial_state=[-0.275610, -4.143836, -2.153074, 0.405546, 0.274487,
                                    1.616252],
                     disturbance=dist, sensing=dict(base["sensing"], seed=887447))
    got = {}
    for name, gains in (("clock", {}), ("no slow-down", {"time_scaling_share": 1.0})):
        msg, run, m = _run(dict(exp, gains=gains))
        assert msg == "duration reached"
        tc = float(run.state["plan.tc"][-1])
        after = run.t >= tc
        worst = (np.linalg.norm(run.e[after, :3], axis=1).max(),
                 attitude_error_angle(run.q, run.eta_d[:, 3:])[after].max())
        got[name] = _at_a_limit_s(run) + worst + (tc,)
    assert got["clock"][4] == pytest.approx(got["no slow-down"][4])   # the same plan
    assert got["clock"][0] == 0.0 and got["clock"][1] < 0.9, got
    assert got["clock"][2] <= 0.05 and got["clock"][3] <= 0.05, got
    assert got["no slow-down"][0] > 0.3, got
