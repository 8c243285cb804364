"""robust_ptnftsmc's Kalman filter (controllers/robust_kalman.py) and the loop it
serves: the covariance steps are the textbook ones (the wave oscillator's the
exact discretisation), the noise, the wave frequency and the current come from
the run, the disturbance estimate finds a constant wrench on the delayed loop,
the wave oscillators and the current model hold the 0.5 m/s current with twice
the waves at 10 Hz / 150 ms, and the 10 Hz / 150 ms realistic run converges
within its Tc."""
import math

import numpy as np
import pytest

from rov_control.controllers import robust_kalman as rkf
from rov_control.controllers import robust_kernel as rk
from rov_control.controllers.robust_ptnftsmc import RobustPTNFTSMC

NAME = "robust_ptnftsmc"


def _spd(rng):
    a = rng.normal(size=(3, 3))
    return a @ a.T + 0.1 * np.eye(3)


def test_covariance_prediction_and_update_are_the_textbook_kalman_steps():
    """kf_predict_n (n = 3) is F P F^T + Q of the white-jerk model (Brown & Hwang),
    kf_update_n the update with H = [[1,0,0],[0,1,0]]: K = P H^T (H P H^T + R)^-1, the
    correction K y, P <- (I - K H) P, on random covariances."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        P0 = _spd(rng)
        dt, qb = rng.uniform(0.01, 0.2), rng.uniform(0.1, 10.0)
        F = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
        Q = qb * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                           [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                           [dt ** 3 / 6, dt ** 2 / 2, dt]])
        Pc = np.zeros(12)
        Pc[3:] = P0.ravel()
        rkf.kf_predict_n(Pc, 3, 3, dt, qb, 0.0, 0.0, 0.0, 0.0)
        Pp = F @ P0 @ F.T + Q
        assert np.allclose(Pc[3:].reshape(3, 3), Pp, rtol=1e-12, atol=1e-12)
        rx, rv = rng.uniform(1e-4, 1e-2, 2)
        y = rng.normal(size=2)
        k = np.empty(3)
        assert rkf.kf_update_n(Pc, 3, 3, rx, rv, y[0], y[1], k)
        H = np.array([[1.0, 0, 0], [0, 1.0, 0]])
        K = Pp @ H.T @ np.linalg.inv(H @ Pp @ H.T + np.diag([rx, rv]))
        assert np.allclose(k, K @ y, rtol=1e-10, atol=1e-12)
        assert np.allclose(Pc[3:].reshape(3, 3), (np.eye(3) - K @ H) @ Pp, rtol=1e-9, atol=1e-12)


def test_the_rotational_filter_with_its_effectiveness_state_is_the_textbook_one():
    """kf_predict_n / kf_update_n (n = 4) over (x, v, b, gamma) with v' = (1 + gamma) u + b:
    F = [[1, dt, dt^2/2, u dt^2/2], [0, 1, dt, u dt], [0, 0, 1, 0], [0, 0, 0, 1]],
    Q the white-jerk block plus qg dt on gamma, the same update with H = [I 0]."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        a = rng.normal(size=(4, 4))
        P0 = a @ a.T + 0.1 * np.eye(4)
        dt, qb, qg, u = rng.uniform(0.01, 0.2), rng.uniform(0.1, 10), rng.uniform(0, 1e-3), rng.normal()
        F = np.array([[1, dt, dt * dt / 2, u * dt * dt / 2], [0, 1, dt, u * dt],
                      [0, 0, 1, 0], [0, 0, 0, 1.0]])
        Q = np.zeros((4, 4))
        Q[:3, :3] = qb * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                                   [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                                   [dt ** 3 / 6, dt ** 2 / 2, dt]])
        Q[3, 3] = qg * dt
        Pc = P0.ravel().copy()
        rkf.kf_predict_n(Pc, 0, 4, dt, qb, qg, u, 0.0, 0.0)
        Pp = F @ P0 @ F.T + Q
        assert np.allclose(Pc.reshape(4, 4), Pp, rtol=1e-10, atol=1e-12)
        rx, rv = rng.uniform(1e-4, 1e-2, 2)
        y = rng.normal(size=2)
        k = np.empty(4)
        assert rkf.kf_update_n(Pc, 0, 4, rx, rv, y[0], y[1], k)
        H = np.hstack([np.eye(2), np.zeros((2, 2))])
        K = Pp @ H.T @ np.linalg.inv(H @ Pp @ H.T + np.diag([rx, rv]))
        assert np.allclose(k, K @ y, rtol=1e-9, atol=1e-12)
        assert np.allclose(Pc.reshape(4, 4), (np.eye(4) - K @ H) @ Pp, rtol=1e-9, atol=1e-12)


def test_the_wave_oscillator_is_the_exact_discretisation_of_its_model():
    """With the wave oscillator (n = 5: x, v, b, c1, c2; n = 6 with gamma before
    it), x' = v, v' = b [+ gamma u] + c1, c1' = om c2, c2' = -om c1: kf_predict_n's
    F is expm(A dt) of that model (scipy), Q the white-jerk block, qg dt on gamma
    and qs dt on each oscillator state; osc_advance carries the mean by F's
    oscillator block; om = 0 leaves the oscillator uncoupled and without noise."""
    from scipy.linalg import expm
    rng = np.random.default_rng(5)
    for n in (5, 6):
        for _ in range(10):
            a = rng.normal(size=(n, n))
            P0 = a @ a.T + 0.1 * np.eye(n)
            dt, qb, qg, u = rng.uniform(0.01, 0.2), rng.uniform(0.1, 10), rng.uniform(0, 1e-3), rng.normal()
            om, qs = rng.uniform(0.2, 3.0), rng.uniform(0.01, 1.0)
            c = n - 2
            A = np.zeros((n, n))
            A[0, 1], A[1, 2], A[1, c] = 1.0, 1.0, 1.0
            if n == 6:
                A[1, 3] = u
            A[c, c + 1], A[c + 1, c] = om, -om
            F = expm(A * dt)
            Q = np.zeros((n, n))
            Q[:3, :3] = qb * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                                       [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                                       [dt ** 3 / 6, dt ** 2 / 2, dt]])
            if n == 6:
                Q[3, 3] = qg * dt
            Q[c, c] = Q[c + 1, c + 1] = qs * dt
            Pc = P0.ravel().copy()
            rkf.kf_predict_n(Pc, 0, n, dt, qb, qg, u, om, qs)
            assert np.allclose(Pc.reshape(n, n), F @ P0 @ F.T + Q, rtol=1e-9, atol=1e-12)
            c1, c2 = rng.normal(size=2)
            assert np.allclose(rkf.osc_advance(c1, c2, om, dt), F[c:, c:] @ [c1, c2], rtol=1e-12)
        # om = 0: F without the oscillator's coupling, Q without its noise
        A0 = np.zeros((n, n))
        A0[0, 1], A0[1, 2] = 1.0, 1.0
        F0 = expm(A0 * 0.1)
        Q0 = np.zeros((n, n))
        Q0[:3, :3] = np.array([[0.1 ** 5 / 20, 0.1 ** 4 / 8, 0.1 ** 3 / 6],
                               [0.1 ** 4 / 8, 0.1 ** 3 / 3, 0.1 ** 2 / 2],
                               [0.1 ** 3 / 6, 0.1 ** 2 / 2, 0.1]])
        Pc = P0.ravel().copy()
        rkf.kf_predict_n(Pc, 0, n, 0.1, 1.0, 0.0, 0.0, 0.0, 0.5)
        assert np.allclose(Pc.reshape(n, n), F0 @ P0 @ F0.T + Q0, rtol=1e-9, atol=1e-12)


def test_the_wave_frequency_and_the_current_come_from_the_run():
    """gains_from_run gives the Kalman filter's wave oscillators the run's
    disturbance.frequency_hz where its amplitude is > 0 and the frequency below a
    quarter of the sampling rate (the NED force DOFs that of the strongest body
    force axis), and the model its water current (disturbance.current_ned); the
    experiment's own gains win."""
    from rov_bringup.experiment.record import resolved_gains
    exp = _realistic(10.0, 0.15)
    g = resolved_gains(exp)
    assert g["wave_frequency"] == [0.125] * 6
    assert g["water_current"] == exp["disturbance"]["current_ned"]
    d = dict(exp["disturbance"], amplitude=[1.0, 4.0, 0.0, 0.0, 0.3, 0.1],
             frequency_hz=[0.2, 0.5, 0.1, 0.1, 3.0, 1.0])
    g = resolved_gains(_realistic(10.0, 0.15, disturbance=d))
    # forces: the strongest (sway, 0.5 Hz); roll none (amplitude 0); pitch's 3 Hz is
    # above a quarter of the 10 Hz sampling
    assert g["wave_frequency"] == [0.5, 0.5, 0.5, 0.0, 0.0, 1.0]
    own = resolved_gains(_realistic(10.0, 0.15, gains={"wave_frequency": [0.0] * 6,
                                                      "water_current": [0.0] * 3}))
    assert own["wave_frequency"] == [0.0] * 6 and own["water_current"] == [0.0] * 3
    from rov_control.controllers import default_params
    from rov_description import load_vehicle
    from rov_description.model import VehicleModel
    c = RobustPTNFTSMC(VehicleModel(load_vehicle()), {**default_params(NAME), **g})
    assert np.allclose(c._kv[rk.K_OM:rk.K_OM + 6], 2 * np.pi * np.array(g["wave_frequency"]))
    assert c._kv[rk.K_HAS_VC] == 1.0


def test_a_set_wave_frequency_at_a_quarter_of_the_sampling_rate_is_refused():
    """The gain's own rule beside gains_from_run's filter: at 10 Hz sampling a wave
    of 2.5 Hz or more is one error naming the gain, the entry and the range, and
    the controller keeps its gains; 2.4 Hz and 0 are taken."""
    from rov_control.controllers import ControllerConfigError, default_params
    from rov_description import load_vehicle
    from rov_description.model import VehicleModel
    base = {**default_params(NAME), "control_period": 0.1}
    c = RobustPTNFTSMC(VehicleModel(load_vehicle()), {**base, "wave_frequency": [2.4] + [0.0] * 5})
    assert np.isclose(c._kv[rk.K_OM], 2 * np.pi * 2.4)
    for bad in (2.5, 4.0, 9.9):
        with pytest.raises(ControllerConfigError) as e:
            c.configure({"wave_frequency": [0.0, 0.0, 0.0, 0.0, bad, 0.0]})
        msg = str(e.value)
        assert "'wave_frequency'" in msg and "entry 4" in msg and "2.5 Hz" in msg, msg
        assert "control_period 0.1 s" in msg, msg
    assert np.isclose(c._kv[rk.K_OM], 2 * np.pi * 2.4) and c._kv[rk.K_OM + 4] == 0.0
    # the same frequency at a faster loop is taken; slowing the loop under it is refused
    c.configure({"control_period": 0.02, "wave_frequency": [4.0] + [0.0] * 5})
    with pytest.raises(ControllerConfigError, match="entry 0 = 4 Hz"):
        c.configure({"control_period": 0.1})
    assert c.params["control_period"] == 0.02


def _realistic(rate, latency, **over):
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    exp = load_experiment("realistic")
    sens = dict(exp["sensing"], rate_hz=rate, latency=latency)
    return with_overrides(exp, {"controller": NAME, "sensing": sens,
                                "control_period": round(1.0 / rate, 9), **over})


def test_the_measurement_noise_comes_from_the_run_and_is_floored():
    """gains_from_run fills the filter's noise from the experiment's sensing (its
    *_std fields), zeros without sensing; the law floors each at NOISE_FLOOR."""
    from rov_bringup.experiment.record import resolved_gains
    exp = _realistic(10.0, 0.15)
    g = resolved_gains(exp)
    s = exp["sensing"]
    assert g["position_noise"] == s["position_std"] and g["attitude_noise"] == s["attitude_std"]
    assert g["velocity_noise"] == s["linear_velocity_std"]
    assert g["rate_noise"] == s["angular_velocity_std"]
    off = resolved_gains(_realistic(10.0, 0.15, sensing={"enabled": False}))
    assert off["position_noise"] == [0.0] * 3 and off["rate_noise"] == [0.0] * 3
    from rov_control.controllers import default_params
    from rov_description import load_vehicle
    from rov_description.model import VehicleModel
    c = RobustPTNFTSMC(VehicleModel(load_vehicle()),
                       {**default_params(NAME), **{k: off[k] for k in
                                                    ("position_noise", "velocity_noise")}})
    assert (c._kv[rk.K_SX:rk.K_SX + 3] == rkf.NOISE_FLOOR).all()
    assert c._kv[rk.K_SX + 5] == pytest.approx(0.0175)   # the default yaw noise


def _run(exp):
    from rov_bringup.analysis.metrics import Settings, run_metrics
    from rov_bringup.experiment.record import resolved_gains, run_record
    from rov_bringup.step.loop import simulate
    from rov_bringup.step.memory import MemoryRows
    g = resolved_gains(exp)
    mem = MemoryRows(int(math.ceil(exp["duration"] / exp["control_period"])) + 1)
    msg, _ = simulate(exp, g, memory=mem)
    run = mem.to_run(run_record(exp, "t", "", "batch", g, {}), "t", "")
    return msg, run, run_metrics(run, Settings())


def test_the_disturbance_estimate_finds_a_constant_wrench_on_the_delayed_loop():
    """10 Hz odometry 200 ms old with the realistic noise, no model error, no waves
    or current, a constant body wrench: the filter's d_hat (the state row's
    d_hat.<dof>, the wrench the law compensates) averages within 0.6 N / 0.05 N m
    of it over the last 20 s, and the true error is inside the 0.05 m / 0.05 rad
    ball from Tc on."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    const = [8.0, -5.0, 3.0, 0.0, 0.3, -0.2]
    exp = _realistic(10.0, 0.15, uncertainty={"dM": 0.0, "dC": 0.0, "dD": 0.0, "dg": 0.0},
                     disturbance={"constant": const, "amplitude": [0.0] * 6,
                                  "current_ned": [0.0] * 3}, duration=40.0)
    msg, run, _m = _run(exp)
    assert msg == "duration reached"
    late = run.t >= 20.0
    dh = np.array([run.state[f"d_hat.{k}"][late].mean()
                   for k in ("x", "y", "z", "roll", "pitch", "yaw")])
    assert np.abs(dh[:3] - const[:3]).max() < 0.6, dh
    assert np.abs(dh[3:] - const[3:]).max() < 0.05, dh
    after = run.t >= exp["tc"]
    assert np.linalg.norm(run.e[after, :3], axis=1).max() <= 0.05
    assert attitude_error_angle(run.q, run.eta_d[:, 3:])[after].max() <= 0.05


def test_realistic_at_10_hz_with_150_ms_converges_within_tc_on_the_batch_engine():
    """The acceptance run: `realistic` (its +-20 % model error, 0.2 m/s current,
    waves, noise, eight T200 with lag and dead band) with 10 Hz odometry and 150 ms
    latency, robust_ptnftsmc, the batch engine: the true error is inside the 0.05 m
    ball and 0.05 rad (geodesic) from the planned T on (T = Tc = 20 s here), and
    the steady RMS over the last 15 s is within 4 cm / 0.03 rad."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    exp = _realistic(10.0, 0.15)
    msg, run, _m = _run(exp)
    assert msg == "duration reached"
    T = float(run.state["plan.tc"][-1])
    assert T == exp["tc"]
    after = run.t >= T
    ep = np.linalg.norm(run.e[:, :3], axis=1)
    ea = attitude_error_angle(run.q, run.eta_d[:, 3:])
    assert ep[after].max() <= 0.05 and ea[after].max() <= 0.05, (ep[after].max(), ea[after].max())
    last = run.t >= run.t[-1] - 15.0
    assert np.sqrt(np.mean(ep[last] ** 2)) <= 0.04 and np.sqrt(np.mean(ea[last] ** 2)) <= 0.03


def test_the_waves_and_the_current_predicted_over_the_delay_hold_the_strong_current():
    """`realistic` at 10 Hz / 150 ms (a 200 ms old sample) with a 0.5 m/s current
    and twice the waves (12 N surge at 0.125 Hz): with the wave oscillators and
    the current model from the run the true error is inside the 0.05 m ball and
    0.05 rad (geodesic) from Tc on; with both switched off (wave_frequency 0,
    water_current 0: the disturbance a random walk held over the delay) the
    same run leaves the ball after Tc. 120 s: against this current (0.7 m/s
    relative where the helix heads into it) the plan keeps the thrusters within
    its reserve with a Tc of about 90 s (robust_plan; without the current
    model it plans at the experiment's 20 s)."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    base = _realistic(10.0, 0.15)
    d = dict(base["disturbance"], amplitude=[2.0 * a for a in base["disturbance"]["amplitude"]],
             current_ned=[0.3536, 0.3536, 0.0])
    worst = {}
    for name, gains in (("on", {}), ("off", {"wave_frequency": [0.0] * 6,
                                             "water_current": [0.0] * 3})):
        msg, run, _m = _run(_realistic(10.0, 0.15, disturbance=d, gains=gains, duration=120.0))
        assert msg == "duration reached"
        after = run.t >= float(run.state["plan.tc"][-1])
        ep = np.linalg.norm(run.e[after, :3], axis=1).max()
        ea = attitude_error_angle(run.q, run.eta_d[:, 3:])[after].max()
        worst[name] = (ep, ea)
    assert worst["on"][0] <= 0.05 and worst["on"][1] <= 0.05, worst
    assert worst["off"][0] > 0.05 or worst["off"][1] > 0.05, worst


def test_the_translational_gains_are_scaled_to_the_loops_delay():
    """delay_scale: the translational slope lambda_p and in-layer gain sigma_gain_p +
    layer_gain_p each at most 1 / theta, theta = age + h/2 + T_a, from the run's
    period and latency (gains_from_run) and again from set_loop; unscaled at 50 Hz
    / 20 ms (theta 0.13 s); the attitude's gains are never scaled."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_control.controllers import default_params
    from rov_description import load_vehicle
    from rov_description.model import VehicleModel
    from rov_control.controllers.robust_ptnftsmc import delay_scale
    d = default_params(NAME)
    model = VehicleModel(load_vehicle())

    def law(rate, latency):
        g = resolved_gains(_realistic(rate, latency))
        return RobustPTNFTSMC(model, {**d, **{k: g[k] for k in (
            "control_period", "latency", "actuator_time_constant")}})

    def gains(c):
        kv = c._kv
        return [kv[o:o + 6].copy() for o in (rk.K_LAM, rk.K_K, rk.K_KPHI)]

    theta = 0.2 + 0.05 + 0.1          # 10 Hz / 150 ms: a 200 ms old sample, T_a 0.1 s
    inner = d["sigma_gain_p"] + d["layer_gain_p"]
    s = 1.0 / (inner * theta)
    assert s < 1.0 and d["lambda_p"] * theta < 1.0
    assert delay_scale(0.1, 0.2, 0.1, inner) == pytest.approx(s)
    assert delay_scale(0.1, 0.2, 0.1, d["lambda_p"]) == 1.0
    assert delay_scale(0.02, 0.02, 0.1, inner) == 1.0
    assert delay_scale(0.1, 0.2, 0.1, 10.0) == pytest.approx(1.0 / (10.0 * theta))
    fast, slow = law(50.0, 0.02), law(10.0, 0.15)
    names = (("lambda_p", "lambda_q"), ("sigma_gain_p", "sigma_gain_q"),
             ("layer_gain_p", "layer_gain_q"))
    for got, (p_, q_) in zip(gains(fast), names):
        assert (got[:3] == d[p_]).all() and (got[3:] == d[q_]).all()
    for got, (p_, q_), f in zip(gains(slow), names, (1.0, s, s)):
        assert got[:3] == pytest.approx([f * d[p_]] * 3) and (got[3:] == d[q_]).all()
    fast.set_loop(0.1, 0.2)     # the loop measured in real time: the same gains
    for a, b in zip(gains(fast), gains(slow)):
        assert a == pytest.approx(b)
    fast.set_loop(0.02, 0.02)
    for got, (p_, _q) in zip(gains(fast), names):
        assert got[:3] == pytest.approx([d[p_]] * 3)


def _worst_after_tc(exp):
    """The largest true position error norm (m) and geodesic attitude error (rad)
    from the run's planned Tc on, of ``exp`` run to its duration on the batch engine."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    msg, run, _m = _run(exp)
    assert msg == "duration reached"
    after = run.t >= float(run.state["plan.tc"][-1])
    return (np.linalg.norm(run.e[after, :3], axis=1).max(),
            attitude_error_angle(run.q, run.eta_d[:, 3:])[after].max())


def test_a_light_vehicle_at_10_hz_with_150_ms_needs_the_mass_estimate_not_the_scaled_gains(
        monkeypatch):
    """One of the benchmark's draws at 10 Hz / 150 ms (bench_robust_loop's draw 36:
    the plant's mass and inertia 29 % below the model's, its other model errors,
    start, current, wave phases and noise seed). With the translations' mass
    estimate the true error is inside the 0.05 m ball and 0.05 rad (geodesic) from
    Tc on, with the translational gains scaled to the delay and without
    (delay_scale 1: the gains as at 50 Hz). Without the estimate the attitude
    leaves the ball after Tc in the surge/heave/pitch mode, scaled or not.

    This test was "..._needs_the_gains_scaled_to_the_delay": its delay_scale 1 also
    turned the estimate off while effectiveness_on was delay_scale < 1, so what it
    showed was the estimate (docs/controllers.md, "The corners across the grid")."""
    from rov_control.controllers import robust_ptnftsmc as mod
    base = _realistic(10.0, 0.15)
    dist = dict(base["disturbance"], current_ned=[-0.126, 0.047, 0.0],
                phase=[4.4452, 4.5689, 0.7844, 2.4439, 4.8569, 3.4112])
    exp = _realistic(10.0, 0.15, uncertainty={"dM": -0.287, "dC": 0.146, "dD": -0.133,
                                              "dg": -0.053},
                     initial_state=[1.195, -0.78, -4.475, 0.07, -0.535, 1.395],
                     disturbance=dist, sensing=dict(base["sensing"], seed=935162))
    worst = {"scaled, estimated": _worst_after_tc(exp)}
    monkeypatch.setattr(mod, "delay_scale", lambda *a: 1.0)
    worst["unscaled, estimated"] = _worst_after_tc(exp)
    monkeypatch.setattr(mod, "effectiveness_on", lambda *a: False)
    worst["unscaled, left out"] = _worst_after_tc(exp)
    monkeypatch.undo()
    monkeypatch.setattr(mod, "effectiveness_on", lambda *a: False)
    worst["scaled, left out"] = _worst_after_tc(exp)
    for k in ("scaled, estimated", "unscaled, estimated"):
        assert worst[k][0] <= 0.05 and worst[k][1] <= 0.05, worst
    for k in ("scaled, left out", "unscaled, left out"):
        assert worst[k][1] > 0.05, worst


def test_the_translations_estimate_their_mass_where_the_delay_is_long():
    """effectiveness_on: the translations' gamma is estimated where the loop's delay
    is at least EFFECTIVENESS_AT (0.8) of the in-layer time constant (10 Hz / 150 ms,
    20 Hz / 80 ms, 50 Hz / 150 ms, where delay_scale acts, and 50 Hz / 80 ms and
    20 Hz / 20 ms, where it does not) and left out at 50 Hz / 20 and 40 ms (its
    initial std and random walk 0: kv's K_GP), from the run and again from
    set_loop."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_control.controllers import default_params
    from rov_control.controllers.robust_ptnftsmc import delay_scale, effectiveness_on
    from rov_description import load_vehicle
    from rov_description.model import VehicleModel
    d = default_params(NAME)
    inner = d["sigma_gain_p"] + d["layer_gain_p"]
    assert effectiveness_on(0.1, 0.2, 0.1, inner) and effectiveness_on(0.05, 0.1, 0.1, inner)
    assert effectiveness_on(0.02, 0.16, 0.1, inner)
    # 50 Hz / 80 ms and 20 Hz / 20 ms (the age rounded up to a period: 50 ms): the
    # gains are not scaled there (rate theta 0.95 and 0.875), the mass is estimated
    assert effectiveness_on(0.02, 0.08, 0.1, inner) and effectiveness_on(0.05, 0.05, 0.1, inner)
    assert delay_scale(0.02, 0.08, 0.1, inner) == 1.0 and delay_scale(0.05, 0.05, 0.1, inner) == 1.0
    assert not effectiveness_on(0.02, 0.02, 0.1, inner)
    assert not effectiveness_on(0.02, 0.04, 0.1, inner)
    model = VehicleModel(load_vehicle())

    def law(rate, latency):
        g = resolved_gains(_realistic(rate, latency))
        return RobustPTNFTSMC(model, {**d, **{k: g[k] for k in (
            "control_period", "latency", "actuator_time_constant")}})

    fast, slow = law(50.0, 0.02), law(10.0, 0.15)
    assert fast._kv[rk.K_GP] == 0.0 and slow._kv[rk.K_GP] == 1.0
    assert law(50.0, 0.08)._kv[rk.K_GP] == 1.0 and law(20.0, 0.02)._kv[rk.K_GP] == 1.0
    fast.set_loop(0.1, 0.2)
    assert fast._kv[rk.K_GP] == 1.0


def _strong_current_draw(current_ned, phase, uncertainty, initial_state, seed, rate=10.0,
                         latency=0.15):
    """One draw of bench_robust_loop's current0.5_waves2x_10Hz_150ms condition (its
    corners' too) as an experiment: `realistic` at ``rate`` / ``latency`` (10 Hz /
    150 ms), twice its waves, the draw's current, wave phases, model errors, start
    and noise seed."""
    base = _realistic(rate, latency)
    dist = dict(base["disturbance"], amplitude=[2.0 * a for a in base["disturbance"]["amplitude"]],
                current_ned=current_ned, phase=phase)
    return _realistic(rate, latency, uncertainty=uncertainty, initial_state=initial_state,
                      disturbance=dist, sensing=dict(base["sensing"], seed=seed))


def test_a_light_vehicle_with_the_strong_current_at_10_hz_needs_the_mass_estimate(monkeypatch):
    """One of the benchmark's strong-current draws at 10 Hz / 150 ms (bench_robust_loop's
    current0.5_waves2x_10Hz_150ms draw 56: the plant's mass and inertia 23 % below
    the model's, its other model errors, start, current, twice the waves, their
    phases and the noise seed): with the translations' effectiveness estimate the
    true error is inside the 0.05 m ball and 0.05 rad (geodesic) from Tc on; with
    it left out (effectiveness_on False: the NED gammas stay 0) heave and pitch
    settle into the limit cycle and the attitude leaves the ball after Tc."""
    from rov_control.controllers import robust_ptnftsmc as mod
    exp = _strong_current_draw(
        current_ned=[-0.059, -0.1346, 0.0],
        phase=[2.5529, 2.5596, 0.8705, 3.1831, 3.5653, 5.7065],
        uncertainty={"dM": -0.2295, "dC": 0.2861, "dD": -0.2214, "dg": -0.2627},
        initial_state=[3.8008, 3.3966, 1.9706, 0.4183, 0.0518, 1.0237], seed=288572)
    worst = {"estimated": _worst_after_tc(exp)}
    monkeypatch.setattr(mod, "effectiveness_on", lambda *a: False)
    worst["left out"] = _worst_after_tc(exp)
    assert worst["estimated"][0] <= 0.05 and worst["estimated"][1] <= 0.05, worst
    assert worst["left out"][1] > 0.05, worst


def test_a_light_vehicle_at_the_corners_at_50_hz_with_80_ms_needs_the_mass_estimate(monkeypatch):
    """A corner draw at 50 Hz / 80 ms (bench_robust_loop's corners_50Hz_80ms draw 64:
    the plant's mass and inertia and its damping 30 %
    below the model's, its Coriolis 30 % above, its restoring 30 % below, 8 m and
    1 rad off the start, 0.5 m/s of current, twice the waves): the loop's delay
    (rate theta 0.95) does not scale the gains; with the translations' mass estimate
    (on from rate theta 0.8) the true error is inside the 0.05 m ball and 0.05 rad
    (geodesic) from Tc on; with it left out (as it was below rate theta 1) the
    coupled surge/heave/pitch mode takes the attitude out of the ball after Tc."""
    from rov_control.controllers import robust_ptnftsmc as mod
    exp = _strong_current_draw(
        current_ned=[-0.3536, 0.3536, 0.0],
        phase=[4.487780, 4.002617, 2.207500, 5.093110, 4.075647, 5.691669],
        uncertainty={"dM": -0.3, "dC": 0.3, "dD": -0.3, "dg": -0.3},
        initial_state=[6.6, -4.6, -4.6, 0.577, 0.577, 2.147796], seed=149428,
        rate=50.0, latency=0.08)
    worst = {"estimated": _worst_after_tc(exp)}
    monkeypatch.setattr(mod, "effectiveness_on", lambda *a: False)
    worst["left out"] = _worst_after_tc(exp)
    assert worst["estimated"][0] <= 0.05 and worst["estimated"][1] <= 0.05, worst
    assert worst["left out"][1] > 0.05, worst


def test_the_damping_at_the_plans_velocity_holds_a_less_damped_vehicle_in_the_strong_current():
    """One of the benchmark's strong-current draws at 10 Hz / 150 ms
    (bench_robust_loop's current0.5_waves2x_10Hz_150ms draw 232: the plant's
    damping 21 % below the model's, its other model errors, start, 0.44 m/s of
    current, twice the waves, their phases and the noise seed): with the
    feed-forward's damping at the plan's velocity (damping_feedforward 'planned')
    the true error is inside the 0.05 m ball and 0.05 rad (geodesic) from Tc on;
    with it at the predicted estimate ('estimated': the model's damping cancelled,
    the plant's deficit left as negative damping) the pitch leaves the ball after Tc
    where the helix heads into the current."""
    exp = _strong_current_draw(
        current_ned=[-0.320964, -0.306506, 0.0],
        phase=[0.037448, 3.586262, 3.566442, 5.474750, 3.182005, 4.077357],
        uncertainty={"dM": -0.074398, "dC": 0.014939, "dD": -0.210460, "dg": -0.246952},
        initial_state=[6.492084, -3.280837, 2.759253, -0.515087, 0.010045, 1.789620],
        seed=277280)
    worst = {"planned": _worst_after_tc(exp)}
    worst["estimated"] = _worst_after_tc(dict(exp, gains={"damping_feedforward": "estimated"}))
    assert worst["planned"][0] <= 0.05 and worst["planned"][1] <= 0.05, worst
    assert worst["estimated"][1] > 0.05, worst
