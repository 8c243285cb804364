"""robust_ptnftsmc: the envelope bound, the predefined time under the
stated bounds, no Euler singularity, sampled-data stability with noise and
latency, the smallest feasible Tc, finite output."""
import itertools
import math
from collections import namedtuple

import numpy as np
import pytest

from rov_description import load_vehicle
from rov_description import model as M
from rov_description.frames import euler_to_quat, quat_angle_between, quat_mul
from rov_description.kernels import P_DL
from rov_description.model import VehicleModel
from rov_control.controllers import (ControllerConfigError, Measurement, Reference,
                                     available_controllers, default_params, load_controller)
from rov_control.controllers import so3
from rov_control.controllers.robust_ptnftsmc import RobustPTNFTSMC
from rov_control.measurement import AttitudeUnwrapper, measurement_from_state
from rov_control.reference import make_trajectory
from rov_sim.plant import Disturbance, Plant, Uncertainty

VEH = load_vehicle()
MODEL = VehicleModel(VEH)
NAME = "robust_ptnftsmc"


def make(**gains):
    return load_controller(NAME)(MODEL, {**default_params(NAME), **gains})


def make_inst(**gains):
    """For the closed loops below, whose plant takes the wrench at once (no
    thruster lag): actuator_time_constant 0."""
    return make(actuator_time_constant=0.0, **gains)


def meas_of(eta, nu):
    eta = np.asarray(eta, float)
    nu = np.asarray(nu, float)
    return Measurement(eta, nu, M.J(eta) @ nu if abs(math.cos(eta[4])) > 1e-3 else nu.copy())


# ---- registration and defaults ------------------------------------------------------------
def test_registered_with_defaults_equal_to_the_class():
    assert NAME in available_controllers()
    cls = load_controller(NAME)
    assert cls is RobustPTNFTSMC
    gains = default_params(NAME)
    assert set(gains) == set(cls.PARAMS)
    for k, v in gains.items():
        assert cls.PARAMS[k].default == v, k
        if cls.PARAMS[k].kind == "float":
            assert isinstance(v, float), k
    cls(MODEL, gains)


@pytest.mark.parametrize("gain, value, rule", [
    ("tau_limit", [1.0, 2.0], "a list of 6 floats"),
    ("tau_limit", [1.0] * 5 + [-1.0], "each a finite float, 0 <= value"),
    ("tau_limit", [1.0] * 5 + [math.nan], "a list of 6 floats"),
    ("model_uncertainty", 1.0, "value < 1"),
    ("tc_policy", "maybe", "one of: stretch, error"),
    ("tc_margin", 0.5, "1 <= value"),
    ("position_noise", [0.01, -0.01, 0.0], "each a finite float, 0 <= value"),
    ("position_noise", [0.01, 0.01], "a list of 3 floats"),
])
def test_bad_gain_is_an_error_naming_it(gain, value, rule):
    with pytest.raises(ControllerConfigError, match=f"'{gain}'.*{rule}"):
        make(**{gain: value})


def test_default_box_is_inscribed_in_the_thruster_envelope():
    """Every corner of the default tau_limit box is reachable by the eight T200s at
    16 V (rov_description.thrusters.ThrusterModel: its linear program max_scale >= 1
    on each of the 64 corners); a box 10 % larger in the forces is not."""
    from rov_description.thrusters import ThrusterModel
    tm = ThrusterModel(VEH, voltage=16.0)
    lim = np.array(make().tau_limit)
    signs = [np.array(s) for s in itertools.product((-1.0, 1.0), repeat=6)]
    assert min(tm.max_scale(s * lim) for s in signs) >= 1.0
    big = lim * np.array([1.1] * 3 + [1.0] * 3)
    assert min(tm.max_scale(s * big) for s in signs) < 1.0


# ---- SO(3) pieces ----------------------------------------------------------------------------
def test_G_inverse_and_desired_body_rates_match_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q *= np.sign(q[0])
        eta, eps = q[0], q[1:]
        assert np.allclose(so3.G_inv(eta, eps) @ so3.G(eta, eps), np.eye(3), atol=1e-12) or eta < so3.ETA_MIN
    traj = make_trajectory("spiral36")
    for t in (0.3, 1.5707, 1.5708, 4.712, 7.0):   # through theta_d = pi/2 and 3 pi/2
        h = 1e-6
        r0, r1, rm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
        q0, w0, dw0 = so3.desired_attitude(r0.eta_d[3:], r0.eta_d_dot[3:], r0.eta_d_ddot[3:])
        q1 = so3.desired_attitude(r1.eta_d[3:], r1.eta_d_dot[3:], r1.eta_d_ddot[3:])[0]
        qm = so3.desired_attitude(rm.eta_d[3:], rm.eta_d_dot[3:], rm.eta_d_ddot[3:])[0]
        qdot = (q1 - qm) / (2 * h)
        w_fd = 2.0 * quat_mul(so3.quat_conj(q0), qdot)[1:]   # q_dot = 1/2 q (x) (0, omega)
        assert np.allclose(w0, w_fd, atol=1e-6)
        w1 = so3.desired_attitude(r1.eta_d[3:], r1.eta_d_dot[3:], r1.eta_d_ddot[3:])[1]
        wm = so3.desired_attitude(rm.eta_d[3:], rm.eta_d_dot[3:], rm.eta_d_ddot[3:])[1]
        assert np.allclose(dw0, (w1 - wm) / (2 * h), atol=1e-5)


# ---- the bound, finite output, input errors ----------------------------------------------------
@pytest.mark.parametrize("envelope", ["thrusters", "box"])
def test_tau_is_inside_the_envelope_for_random_and_absurd_states(envelope):
    """The wrench is finite and inside the thrust envelope (envelope 'thrusters':
    the eight thrusters can give it, ThrusterModel.max_scale) or the box
    (envelope 'box'), for states up to 1e300; ``saturated`` says exactly whether
    the bound changed the law's wrench. Where the law overflows (absurd states)
    it raises LawNonFinite instead of answering."""
    from rov_control.controllers.base import LawNonFinite
    from rov_description.thrusters import ThrusterModel
    thr = ThrusterModel(VEH)
    rng = np.random.default_rng(0)
    lim = np.array(make().tau_limit)
    for scale in (0.1, 1.0, 10.0, 1e3, 1e8, 1e150, 1e300):
        for _ in range(30 if envelope == "box" else 8):
            ctrl = make(envelope=envelope)
            eta = rng.normal(size=6) * scale
            nu = rng.normal(size=6) * scale
            ref = Reference(rng.normal(size=6) * scale, rng.normal(size=6) * scale,
                            rng.normal(size=6) * scale)
            for k in range(3):   # the first step plans, later ones run the Kalman filter
                try:
                    out = ctrl.compute(Measurement(eta, nu, nu), ref)
                except LawNonFinite:
                    # absurd states overflow inside the law: refused, never a wrench
                    # (the core holds the last safe command), and only there
                    assert scale >= 1e3
                    continue
                assert np.isfinite(out.tau).all()
                if envelope == "box":
                    assert (np.abs(out.tau) <= lim).all()
                else:
                    # B f for thrusts within their limits: the linear program's
                    # largest scale of tau is >= 1 (to 1e-6 on the envelope's boundary)
                    assert not np.any(out.tau) or thr.max_scale(out.tau) >= 1.0 - 1e-6
                assert out.saturated == bool(np.any(out.tau != out.tau_raw))


def test_the_common_tau_bound_and_output_saturation_act_too():
    out = make(tau_bound=1.0).compute(meas_of([5, 0, 0, 0, 0, 0], np.zeros(6)),
                                      Reference(np.zeros(6), np.zeros(6), np.zeros(6)))
    assert np.abs(out.tau).max() <= 1.0


@pytest.mark.parametrize("field", ["eta", "nu", "eta_dot"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_is_an_error_naming_the_field(field, bad):
    m = meas_of(np.zeros(6), np.zeros(6))._asdict()
    m[field] = m[field].copy()
    m[field][2] = bad
    with pytest.raises(ValueError, match=f"measurement.{field}"):
        make().compute(Measurement(**m), Reference(np.zeros(6), np.zeros(6), np.zeros(6)))


def test_measured_quaternion_is_used_when_the_measurement_carries_it():
    MeasQ = namedtuple("MeasQ", "eta nu eta_dot q")
    eta = np.array([1.0, 2.0, 3.0, 0.3, 1.2, -0.4])
    nu = np.array([0.1, 0.0, 0.2, 0.1, -0.1, 0.05])
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    a = make().compute(meas_of(eta, nu), ref)
    b = make().compute(MeasQ(eta, nu, nu, euler_to_quat(*eta[3:])), ref)
    assert np.allclose(a.tau, b.tau, atol=1e-12)
    c = make().compute(MeasQ(eta, nu, nu, euler_to_quat(*(eta[3:] + [0.0, 0.0, 0.5]))), ref)
    assert not np.allclose(a.tau, c.tau)
    with pytest.raises(ValueError, match="measurement.q"):
        make().compute(MeasQ(eta, nu, nu, np.array([math.nan, 0, 0, 0])), ref)


def test_profile_blend_starts_at_the_state_ends_at_zero_and_enters_a_band_later():
    """The error profile with profile_end_blend w: xi*(0) = A, xi*_dot(0) = V,
    xi*_ddot(0) = 0, zero with zero rate and acceleration from T on, its
    derivatives those of xi* (finite differences); w = 0 is the quintic; with
    w = 0.4 an error 20 x the band enters it later than with the quintic, and
    before T."""
    from rov_control.controllers.robust_ptnftsmc import _profile_eval
    A, V, T, Tv = np.array([2.0, -0.5, 0.3]), np.array([0.1, 0.0, -0.2]), 10.0, 3.0
    for w in (0.0, 0.4, 1.0):
        x, xd, xdd = _profile_eval(A, V, T, Tv, 0.0, w)
        assert np.allclose(x, A) and np.allclose(xd, V) and np.allclose(xdd, 0.0)
        for t in (T, T + 0.5, 3 * T):
            x, xd, xdd = _profile_eval(A, V, T, Tv, t, w)
            assert np.allclose(x, 0.0, atol=1e-12) and np.allclose(xd, 0.0, atol=1e-12)
            assert np.all(xdd == 0.0)
        for t in (0.7, 2.9, 4.0, 8.5, 9.9):
            h = 1e-5
            xp, xdp, _ = _profile_eval(A, V, T, Tv, t + h, w)
            xm, xdm, _ = _profile_eval(A, V, T, Tv, t - h, w)
            _, xd, xdd = _profile_eval(A, V, T, Tv, t, w)
            assert np.allclose(xd, (xp - xm) / (2 * h), atol=1e-6)
            assert np.allclose(xdd, (xdp - xdm) / (2 * h), atol=1e-5)
    t = np.linspace(0.0, T, 10001)
    one = np.ones(1)

    def entry(w):
        x = _profile_eval(one, 0 * one, T, Tv, t[:, None], w)[0][:, 0]
        return t[np.argmax(np.abs(x) <= 0.05)] / T
    assert 0.80 < entry(0.0) < 0.82 and 0.85 < entry(0.4) < 0.87 < 1.0


# ---- the state row's extras (opt-in) ------------------------------------------------------
def test_state_extras_are_opt_in_and_carry_the_plan():
    """ControllerCore(extra_state=True) appends the plugin's STATE_EXTRA (plan.tc,
    plan.tc_min, plan.t, d_hat.<dof>) to the row, with the values of its output;
    without it, and for a paper plugin either way, the row is STATE_NAMES as before."""
    from rov_description import contract
    from rov_control.core import ControllerCore
    ref = Reference(np.array([0.0, 0, 0, 0, 0, 0.2]), np.zeros(6), np.zeros(6))
    pos, q, nu = np.array([3.0, 1.0, 0.5]), euler_to_quat(0.1, 0.0, 0.3), np.zeros(6)
    plain = ControllerCore(make(Tc=0.1))
    extra = ControllerCore(make(Tc=0.1), extra_state=True)
    assert plain.state_names == contract.STATE_NAMES
    assert extra.state_names == contract.STATE_NAMES + contract.ROBUST_STATE_EXTRA
    for k in range(3):
        t_ns = k * 20_000_000
        a = plain.step(t_ns, pos, q, nu, "ned", "frd", ref)
        b = extra.step(t_ns, pos, q, nu, "ned", "frd", ref)
        assert a.state.size == 44 and b.state.size == 44 + 9
        assert np.array_equal(a.state, b.state[:44]) and np.array_equal(a.tau, b.tau)
        row = dict(zip(extra.state_names, b.state))
        assert row["plan.tc"] == extra.ctrl.tc and row["plan.tc_min"] == extra.ctrl.tc_min
        assert row["plan.tc"] >= row["plan.tc_min"] > 0.1
        assert row["plan.t"] == pytest.approx(0.02 * k)
        assert [row[f"d_hat.{d}"] for d in contract.DOFS] == extra.ctrl.d_hat.tolist()
    for name in ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc"):
        cls = load_controller(name)
        c1 = ControllerCore(cls(MODEL, default_params(name)))
        c2 = ControllerCore(cls(MODEL, default_params(name)), extra_state=True)
        assert c2.state_names == contract.STATE_NAMES
        s1 = c1.step(0, pos, q, nu, "ned", "frd", ref)
        s2 = c2.step(0, pos, q, nu, "ned", "frd", ref)
        assert np.array_equal(s1.state, s2.state)
    with pytest.raises(ValueError, match="unique and not in STATE_NAMES"):
        contract.state_names(("e.x",))


def test_batch_and_sweep_runs_record_the_plan_of_the_run_itself():
    """The batch engine builds its core with extra_state=True: a robust run's rows
    carry plan.tc / plan.tc_min, constant over the run and equal to the plan the
    controller made (tc_margin 2: twice tc_min), and a sweep's metrics divide by
    it; a paper law's rows are the 44 STATE_NAMES, as before."""
    from types import SimpleNamespace
    from rov_bringup.analysis.metrics import Settings, run_metrics
    from rov_bringup.analysis.metrics import planned_tc as recorded
    from rov_bringup.step.memory import MemoryRows
    from rov_bringup.step.loop import simulate
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.experiment.record import resolved_gains, run_record
    from rov_description import contract
    exp = with_overrides(load_experiment("realistic"),
                         {"tc": 0.1, "gains": {"tc_margin": 2.0}, "duration": 0.5})
    gains = resolved_gains(exp)
    mem = MemoryRows(26)
    assert simulate(exp, gains, memory=mem)[0] == "duration reached"
    assert mem.state_names == contract.STATE_NAMES + contract.ROBUST_STATE_EXTRA
    run = mem.to_run(run_record(exp, "t", "", "batch", gains, {}), "t")
    st = run.state
    assert run.t_state.size > 10 and np.all(st["plan.tc"] == st["plan.tc"][0])
    assert st["plan.tc"][0] == pytest.approx(2 * st["plan.tc_min"][0])
    assert st["plan.tc_min"][0] > 0.1
    assert recorded(run) == st["plan.tc"][0] and recorded(run, "plan.tc_min") == st["plan.tc_min"][0]
    assert run_metrics(run, Settings())["tc_planned"]["value"] == st["plan.tc"][0]
    assert recorded(SimpleNamespace(state={"e.x": np.zeros(3)})) is None
    pt = with_overrides(load_experiment("realistic"),
                        {"controller": "ptnftsmc", "tc": 2.5, "duration": 0.1})
    m2 = MemoryRows(6)
    simulate(pt, resolved_gains(pt), memory=m2)
    assert m2.state_names == contract.STATE_NAMES and m2.V.shape[1] == 37 + 44


# ---- closed loops --------------------------------------------------------------------------
def rotvec_quat(r):
    return so3.rotvec_quat(np.asarray(r, float))


def closed_loop(ctrl, traj, eta0, duration, period, latency=0.0, noise=(0, 0, 0, 0),
                unc=None, dist=None, seed=0, clip=True):
    """The plant at 1 ms, the controller every ``period`` on the true state of
    ``latency`` ago plus Gaussian noise (sigma: position m, attitude rad, linear
    m/s, angular rad/s), the wrench held and clipped to Vehicle.tau_max (if clip).
    -> (t, position error, geodesic attitude error, outputs) at the control steps."""
    plant = Plant(VEH, dt=0.001, uncertainty=unc, disturbance=dist, saturate=clip)
    plant.reset(eta0)
    rng = np.random.default_rng(seed)
    unwrap = AttitudeUnwrapper(seed=np.asarray(eta0[3:], float))
    h_ms, lat_ms = int(round(period * 1000)), int(round(latency * 1000))
    states = [plant.state_array.copy()]
    t_l, ep, ea, outs = [], [], [], []
    for k in range(int(round(duration / period))):
        t_ms = k * h_ms
        x = states[max(0, t_ms - lat_ms)]
        p = x[0:3] + rng.normal(scale=noise[0], size=3)
        q = quat_mul(x[3:7], rotvec_quat(rng.normal(scale=noise[1], size=3)))
        nu = x[7:13] + np.concatenate((rng.normal(scale=noise[2], size=3),
                                       rng.normal(scale=noise[3], size=3)))
        ref = traj.sample(t_ms / 1000.0)
        out = ctrl.compute(measurement_from_state(p, q, nu, unwrap), ref, t=t_ms / 1000.0)
        xs = plant.state_array
        t_l.append(t_ms / 1000.0)
        ep.append(float(np.linalg.norm(xs[0:3] - ref.eta_d[:3])))
        ea.append(quat_angle_between(xs[3:7], euler_to_quat(*ref.eta_d[3:])))
        outs.append(out)
        for _ in range(h_ms):
            plant.step(out.tau, 1)
            states.append(plant.state_array.copy())
    return np.array(t_l), np.array(ep), np.array(ea), outs


@pytest.mark.slow
def test_predefined_time_under_the_stated_bounds_1ms():
    """Model error at the stated rho on every term, a disturbance at the stated
    force / moment bounds (constant plus a sinusoid, norms within the bounds),
    control every 1 ms on the exact state: the sliding variable stays in its boundary
    layer (the invariance the time bound rests on), the error is inside 0.05 m /
    0.05 rad by the planned T and stays there."""
    ctrl = make_inst(control_period=0.001, latency=0.0, Tc=12.0)
    fb, mb = ctrl.params["force_bound"], ctrl.params["moment_bound"]
    dist = Disturbance(constant=np.array([0.4, -0.3, 0.3, 0.3, -0.3, 0.3]) * np.array([fb] * 3 + [mb] * 3) / math.sqrt(3) * 1.0,
                       amplitude=np.array([0.5] * 3 + [0.5] * 3) * np.array([fb] * 3 + [mb] * 3) / math.sqrt(3),
                       frequency_hz=np.full(6, 0.1), phase=np.arange(6.0))
    assert np.linalg.norm(dist.bound()[:3]) <= fb and np.linalg.norm(dist.bound()[3:]) <= mb
    unc = Uncertainty(dM=0.2, dC=-0.2, dD=-0.2, dg=0.2)
    traj = make_trajectory("setpoint", {"x": 0.0, "y": 0.0, "z": 0.0})
    eta0 = np.array([2.0, -1.0, 1.0, 0.2, -0.2, 0.3])
    t, ep, ea, outs = closed_loop(ctrl, traj, eta0, 25.0, 0.001, unc=unc, dist=dist)
    T = outs[0].tc
    assert T >= 12.0 and T == ctrl.convergence_estimate()
    s = np.array([o.s for o in outs])
    phi = np.array([o.phi for o in outs])
    assert (np.abs(s) <= phi).all()                       # never left the layer
    after = t >= T
    assert ep[after].max() <= 0.05 and ea[after].max() <= 0.05
    # ... and not long before T: the time is predefined, not just bounded
    inside = (ep <= 0.05) & (ea <= 0.05)
    t_conv = t[np.nonzero(~inside)[0][-1] + 1]
    assert 0.6 * T <= t_conv <= T
    assert ctrl.n_bounded == 0                            # inside the envelope throughout


def test_tumbling_eq36_attitude_is_tracked_through_theta_pi_over_2():
    """Eq. (36)'s phi_d = theta_d = t crosses theta = +-pi/2 every pi s. Tracked at
    50 Hz from the reference's own start pose with ideal actuators (eq. 36 needs
    up to 156 N, beyond the thrusters): the geodesic attitude error stays small
    through all the crossings; no Euler chart in the loop."""
    traj = make_trajectory("spiral36")
    ctrl = make_inst(latency=0.0, control_period=0.02, Tc=2.0, envelope="box",
                     tau_limit=[2000.0] * 3 + [200.0] * 3)
    eta0 = traj.sample(0.0).eta_d
    t, ep, ea, outs = closed_loop(ctrl, traj, eta0, 14.0, 0.02, clip=False)
    assert t[-1] > 4.0 * math.pi / 2.0 * 2                 # crossings at pi/2, 3pi/2, 5pi/2, 7pi/2
    T = outs[0].tc
    assert T == 2.0
    assert ea[t >= T].max() < 0.02, ea[t >= T].max()
    assert ep[t >= T].max() < 0.02
    assert all(np.isfinite(o.tau).all() for o in outs)


@pytest.mark.parametrize("period", [0.02, 0.05])
def test_sampled_loop_with_noise_latency_and_model_error_converges(period):
    """20 ms and 50 ms control periods, 20 ms odometry latency, noise (1 cm, 5 mrad,
    1 cm/s, 5 mrad/s), model error, a 0.2 m/s current, a wave-like disturbance: the
    true error reaches 0.05 m / 0.05 rad by the planned T and stays there."""
    ctrl = make_inst(control_period=period)
    traj = make_trajectory("helix", {"radius": 5.0, "angular_rate": 0.03, "depth_rate": -0.05,
                                     "center_x": 0.0, "center_y": 0.0, "z0": 5.0})
    r0 = traj.sample(0.0)
    eta0 = r0.eta_d + np.array([2.5, -2.0, 1.0, 0.2, -0.15, 0.25])
    dist = Disturbance(amplitude=[5, 5, 5, 0.5, 0.5, 0.5], frequency_hz=np.full(6, 0.125),
                       phase=np.arange(6.0), current_ned=[0.12, -0.1, 0.05])
    unc = Uncertainty(dM=-0.2, dC=0.2, dD=0.2, dg=-0.2)
    t, ep, ea, outs = closed_loop(ctrl, traj, eta0, 50.0, period, latency=0.02,
                                  noise=(0.01, 0.005, 0.01, 0.005), unc=unc, dist=dist, seed=1)
    T = outs[0].tc
    assert T < 35.0
    after = t >= T
    assert ep[after].max() <= 0.05 and ea[after].max() <= 0.05
    assert np.sqrt(np.mean(ep[t > T + 5] ** 2)) < 0.02
    assert all(np.isfinite(o.tau).all() for o in outs)


def test_reset_plans_again():
    ctrl = make()
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    a = ctrl.compute(meas_of([1, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    ctrl.compute(meas_of([1, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    ctrl.reset()
    b = ctrl.compute(meas_of([4, 0, 0, 0, 0, 0], np.zeros(6)), ref)
    assert b.tc_min > a.tc_min and b.t == 0.0


def test_realistic_experiment_on_the_batch_engine_converges_within_tc():
    """The shipped 'realistic' experiment (eight T200 at 16 V with 0.1 s lag, 50 Hz
    odometry with noise and 20 ms latency, +-20 % model error, current, waves) with
    this plugin on the batch engine: the true error is inside 0.05 m / 0.05 rad
    from before Tc to the end, and the steady RMS is within the issue's targets."""
    from rov_bringup.step.rows import Trace
    from rov_bringup.step.loop import simulate
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    exp = with_overrides(load_experiment("realistic"), {"controller": NAME, "gains": {}})
    tr = Trace()
    msg, t_end = simulate(exp, trace=tr)
    assert msg == "duration reached"
    x, ed = np.array(tr.x), np.array(tr.eta_d)
    t = np.array(tr.t_ns) * 1e-9
    ep = np.linalg.norm(x[:, :3] - ed[:, :3], axis=1)
    ea = np.array([quat_angle_between(a[3:7], euler_to_quat(*b[3:])) for a, b in zip(x, ed)])
    tc = exp["tc"]
    after = t >= tc
    assert ep[after].max() <= 0.05 and ea[after].max() <= 0.05
    last = t >= t[-1] - 15.0
    assert np.sqrt(np.mean(ep[last] ** 2)) <= 0.02
    assert np.sqrt(np.mean(ea[last] ** 2)) <= 0.02


def test_metrics_divide_t_conv_by_the_recorded_plan():
    """A run whose state has plan.tc (the robust plugin's rows) gets T_conv/Tc
    against it, with tc_planned (value, tc_min, configured) beside; without it,
    against the configured Tc, and no tc_planned key (the paper's runs unchanged)."""
    from rov_bringup.analysis.metrics import Settings, run_metrics
    from rov_bringup.step.memory import MemoryRows
    from rov_bringup.step.loop import simulate
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.experiment.record import resolved_gains, run_record
    exp = with_overrides(load_experiment("realistic"), {"tc": 0.1, "duration": 40.0})
    gains = resolved_gains(exp)
    mem = MemoryRows(2001)
    assert simulate(exp, gains, memory=mem)[0] == "duration reached"
    rec = run_record(exp, "t", "", "batch", gains, {})
    run = mem.to_run(rec, "t")
    plan = {"tc_planned": float(run.state["plan.tc"][0]),
            "tc_min": float(run.state["plan.tc_min"][0])}
    m = run_metrics(run, Settings())
    plain_run = mem.to_run(rec, "t")
    for k in ("plan.tc", "plan.tc_min"):
        del plain_run.state[k]
    plain = run_metrics(plain_run, Settings())
    c = m["convergence_s"]["all"]
    assert c is not None and 0.8 <= c / plan["tc_planned"] <= 1.0
    assert m["convergence_over_tc"]["all"] == pytest.approx(c / plan["tc_planned"])
    assert m["tc_planned"] == {"value": plan["tc_planned"], "tc_min": plan["tc_min"],
                               "configured": 0.1, "envelope_exceeded": False,
                               "no_feasible_start": False}
    assert "tc_planned" not in plain
    assert plain["convergence_over_tc"]["all"] == pytest.approx(c / 0.1)
    assert m["after_convergence"]["rms"]["position_norm"] <= 0.02


# ---- the loop a real vehicle gives: period, latency, lag from the run -----------------------
def _realistic(rate, latency, noise=True, **over):
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    exp = load_experiment("realistic")
    sens = dict(exp["sensing"], rate_hz=rate, latency=latency)
    if not noise:
        for k in ("position_std", "attitude_std", "linear_velocity_std", "angular_velocity_std"):
            sens[k] = [0.0] * 3
    return with_overrides(exp, {"controller": NAME, "sensing": sens,
                                "control_period": round(1.0 / rate, 9), **over})


def test_period_latency_and_lag_come_from_the_run_unless_the_experiment_sets_them():
    """resolved_gains fills control_period, latency (the sample's age: 150 ms at
    10 Hz is the sample of 200 ms ago), the thrusters' lag and voltage from the
    experiment; a gain the experiment sets is kept; no sensing: no latency."""
    from rov_bringup.experiment.record import resolved_gains
    g = resolved_gains(_realistic(10.0, 0.15))
    assert (g["control_period"], g["latency"]) == (0.1, 0.2)
    assert (g["actuator_time_constant"], g["thruster_voltage"]) == (0.1, 16.0)
    assert resolved_gains(_realistic(50.0, 0.02))["latency"] == 0.02
    assert resolved_gains(_realistic(20.0, 0.08))["latency"] == 0.1
    assert resolved_gains(_realistic(10.0, 0.15, gains={"latency": 0.05}))["latency"] == 0.05
    assert resolved_gains(_realistic(10.0, 0.15, sensing={"enabled": False}))["latency"] == 0.0


def test_arrival_timing_gives_the_law_the_latency_and_the_nominal_delayed_loop_is_exact():
    """sensing.timing 'arrival' at 10 Hz / 150 ms: each sample arrives at a control
    step, 150 ms old, and gains_from_run tells the law 0.15 s (grid timing: 0.2 s).
    With no noise, model error or disturbance the model predictor makes the loop
    exact on both timings (1.4 and 1.6 mm from 20 s on, measured); the law told
    the other timing's age is not (15 cm / 0.52 rad and 4.9 m measured)."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import with_overrides
    calm = {"uncertainty": {"dM": 0.0, "dC": 0.0, "dD": 0.0, "dg": 0.0},
            "disturbance": {"amplitude": [0.0] * 6, "current_ned": [0.0] * 3},
            "duration": 40.0}
    sens = _realistic(10.0, 0.15, noise=False)["sensing"]
    for timing, age, told in (("arrival", 0.15, 0.2), ("grid", 0.2, 0.15)):
        exp = _realistic(10.0, 0.15, noise=False, sensing=dict(sens, timing=timing), **calm)
        assert resolved_gains(exp)["latency"] == pytest.approx(age)
        for gains, good in (({}, True), ({"latency": told}, False)):
            msg, run, _m = _run(with_overrides(exp, {"gains": gains}))
            late = run.t >= 20.0
            ep = np.linalg.norm(run.e[late, :3], axis=1).max()
            ea = attitude_error_angle(run.q, run.eta_d[:, 3:])[late].max()
            if good:
                assert msg == "duration reached" and ep < 3e-3 and ea < 1e-3, (timing, ep, ea)
            else:
                assert ep > 0.05 or ea > 0.05, (timing, told, ep, ea)


def _run(exp):
    from rov_bringup.analysis.metrics import Settings, run_metrics
    from rov_bringup.step.loop import simulate
    from rov_bringup.step.memory import MemoryRows
    from rov_bringup.experiment.record import resolved_gains, run_record
    g = resolved_gains(exp)
    mem = MemoryRows(int(math.ceil(exp["duration"] / exp["control_period"])) + 1)
    msg, _ = simulate(exp, g, memory=mem)
    run = mem.to_run(run_record(exp, "t", "", "batch", g, {}), "t", "")
    return msg, run, run_metrics(run, Settings())


@pytest.mark.slow
def test_model_predictor_makes_the_delayed_nominal_loop_exact_and_the_kinematic_one_is_not():
    """10 Hz odometry 200 ms old (150 ms latency), the thrusters' 0.1 s lag, no noise,
    no model error, no disturbance: with the model predictor (the commands sent,
    through the lag) the true error is below 5 mm from 20 s on (what is left is
    the thrusters' dead band against the translational gains, scaled to the
    delay here: 3.0 mm measured); the kinematic
    predictor (constant velocity) leaves a limit cycle above 1 cm / 0.01 rad."""
    from rov_bringup.analysis.metrics import attitude_error_angle
    calm = {"uncertainty": {"dM": 0.0, "dC": 0.0, "dD": 0.0, "dg": 0.0},
            "disturbance": {"amplitude": [0.0] * 6, "current_ned": [0.0] * 3},
            "duration": 40.0}
    for pred, lim in (("model", 5e-3), ("kinematic", None)):
        msg, run, m = _run(_realistic(10.0, 0.15, noise=False, gains={"predictor": pred}, **calm))
        late = run.t >= 20.0
        ep = np.linalg.norm(run.e[late, :3], axis=1).max()
        ea = attitude_error_angle(run.q, run.eta_d[:, 3:])[late].max()
        if lim is not None:
            assert msg == "duration reached" and ep < lim and ea < lim, (ep, ea)
        else:
            assert msg.startswith("error") or ep > 0.01 or ea > 0.01, (ep, ea)


def test_non_finite_internal_state_is_held_counted_and_fails_the_run(monkeypatch):
    """An internal value that goes non-finite (here the nominal model's damping,
    forced to inf from the 20th step) is held: the core answers with the last safe
    command, counts it, the law restarts its Kalman filter; a batch run whose
    law is non-finite (the damping inf from the start) ends as an error naming the
    held steps, on both step loops; NaN never reaches the plant."""
    from rov_control.controllers.base import LawNonFinite
    from rov_control.core import ControllerCore
    ctrl = make()
    core = ControllerCore(ctrl)
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    q = np.array([1.0, 0.0, 0.0, 0.0])
    last = None
    bad_P = ctrl.model.P.copy()
    bad_P[P_DL:P_DL + 6] = np.inf
    bad_P.setflags(write=False)
    for k in range(40):
        if k == 20:
            monkeypatch.setattr(ctrl.model, "P", bad_P)
        st = core.step(k * 20_000_000, [1.0, 0.0, 0.0], q, np.zeros(6), "odom_ned",
                       "base_link_frd", ref)
        assert np.isfinite(st.tau).all()
        if k >= 20:
            assert st.reason == LawNonFinite.reason and np.array_equal(st.tau, last)
        else:
            last = st.tau
    assert core.rejected == {"law_non_finite": 20} and ctrl.n_nonfinite == 20
    assert ctrl.restarted                             # the Kalman filter restarts
    from rov_bringup.step import loop as batch
    monkeypatch.undo()
    exp = _realistic(50.0, 0.02, duration=1.0)
    real = batch.make_cores

    def cores(exp, gains=None):
        sim, core, traj = real(exp, gains)
        core.ctrl.model.P = bad_P
        return sim, core, traj
    monkeypatch.setattr(batch, "make_cores", cores)
    for step in ("python", "compiled"):
        msg, _ = batch.simulate(exp, step=step)
        assert msg.startswith("error: the controller's law was non-finite at "), (step, msg)


def test_sweep_grid_sets_nested_sensing_and_actuator_fields_and_couples_the_rate(tmp_path):
    """A sweep grid over sensing.rate_hz x sensing.latency x actuators.time_constant:
    every run has the values, and control_period = 1 / rate_hz (the controller steps
    once per odometry sample); a draw of sensing.latency works the same way."""
    from rov_bringup.experiment.sweep import expand_sweep
    f = tmp_path / "s.yaml"
    f.write_text("base: realistic\nsweep:\n  sensing.rate_hz: [10.0, 20.0, 50.0]\n"
                 "  sensing.latency: [0.02, 0.15]\n  actuators.time_constant: [0.1]\n")
    runs = expand_sweep(f)
    assert len(runs) == 6
    for _label, exp in runs:
        assert exp["control_period"] == pytest.approx(1.0 / exp["sensing"]["rate_hz"])
        assert exp["actuators"]["time_constant"] == 0.1 and exp["sensing"]["enabled"]
    assert {(e["sensing"]["rate_hz"], e["sensing"]["latency"]) for _, e in runs} == \
        {(r, lat) for r in (10.0, 20.0, 50.0) for lat in (0.02, 0.15)}
    g = tmp_path / "d.yaml"
    g.write_text("base: realistic\nruns: 3\nseed: 1\ndraws:\n"
                 "  sensing.rate_hz: {choice: [10.0, 20.0]}\n"
                 "  sensing.latency: {choice: [0.02, 0.08, 0.15]}\n")
    for _label, exp in expand_sweep(g):
        assert exp["control_period"] == pytest.approx(1.0 / exp["sensing"]["rate_hz"])
