"""robust_ptnftsmc: predefined time under bounded thrust, robust, on SO(3), sampled.

Not a law of the paper: a new plugin for the realistic conditions of suite R
(thrust envelope, model error, current, noisy odometry at 10-50 Hz that is
20-150 ms old, thruster lag, tumbling references). The four paper plugins stay as
printed. The derivation, the Lyapunov argument and what is proven vs only
measured are in docs/controllers.md, section "robust_ptnftsmc"; the symbols
below are the ones used there.

Errors (no Euler angles in the loop; the reference's Euler angles are
converted once per step with the bounded map T^-1, so3.py):

    e_p = p - p_d (NED),  e_p_dot = R v - p_d_dot
    q_e = q_d^* (x) q, sign with eta >= 0,  e_q = eps (vector part)
    omega_e = omega - R_e^T omega_d,  e_q_dot = G(q_e) omega_e
    xi = [e_p; e_q],  xi_dot = [e_p_dot; e_q_dot]

Predefined time with bounded inputs (instead of the paper's reaching law on s(e, e_dot),
whose time bound needs unbounded inputs): at the first step (after ``reset``) an error
profile xi*(t) is planned per coordinate from the measured (xi, xi_dot, xi_ddot = 0) to
(0, 0, 0) at t = T (``_profile_eval``: the velocity error decays monotonically over min(T,
velocity_horizon), the position error follows a quintic blended with a quartic over T,
``profile_end_blend``), T = max(Tc, tc_margin x tc_min), tc_min the smallest T the thrust
envelope allows (``min_feasible_tc``) (``tc_policy``: 'stretch' uses it and reports it,
'error' raises InfeasibleTcError at that first step when Tc < tc_min). The law then keeps
the deviation delta = xi - xi* on a sliding surface:

    sigma = delta_dot + Lambda delta                                  (sliding variable)
    xi_ddot_cmd = xi*_ddot - Lambda delta_dot - k sigma - K sat(sigma / phi)
    K = ||M^-1|| (rho ||tau_nom|| + d_bar) + eta_K     (robust gain from the stated bounds)
    phi = max(boundary_layer, K / layer_gain)

sigma(0) = 0 by construction, and |sigma| <= phi is invariant under the
stated bounds, so |xi(t) - xi*(t)| stays below (K - eta_K)/(lambda (k + layer_gain))
for all t and xi*(T) = 0: the error is in that ball by T (the docs give the
argument and its assumptions). A Kalman filter's disturbance estimate removes
the slowly varying part of the lumped disturbance, so the ball is in
practice much smaller than its proven radius.

The wrench is formed in the body frame (no J, no 1/cos theta):

    nu_dot_cmd = [R^T (p_d_ddot + e_p_ddot_cmd) - omega x v;
                  G^-1 (e_q_ddot_cmd - G_dot omega_e) + R_e^T omega_d_dot - omega_e x R_e^T omega_d]
    tau = M nu_dot_cmd + C(nu) nu + D(nu) nu + g(q) - d_hat            (eq. 2 solved for tau)

then bounded by the vehicle's thrust envelope (``envelope`` 'thrusters':
projected onto what the thrusters can give, B alloc(tau) of
rov_description.thrusters; 'box': clipped to tau_limit), the common |tau|
bound; a non-finite value anywhere inside raises LawNonFinite (held by the
core, counted; the Kalman filter restarts).

The sampled, delayed loop (docs/controllers.md, "The loop a real vehicle
gives"; outside the proof, measured):

* The run gives the loop: ``gains_from_run`` fills control_period (the odometry period),
  latency (the sample's age at the step), the thrusters' lag and voltage, the odometry's
  noise, the waves' frequency and the water current from the experiment, unless it sets
  them.
* State predictor (Smith 1957; for nonlinear plants Kravaris & Wright 1989, AIChE J.
  35(9), and Krstic 2009, "Delay Compensation for Nonlinear, Adaptive, and PDE Systems"):
  the Kalman filter runs at the sample's time t - latency with the wrench the thrusters
  gave then (the commands sent, through their first-order lag); the state is then carried
  to t + control_period/2 by the nominal model of eq. (2) with d_hat and its wave
  oscillators carried over the horizon, driven by the commands already sent
  (``robust_predict._predict``); the errors are formed there and the reference taken at
  the same time. With a water current (gain water_current) the model is the relative-
  velocity one, damping and added-mass Coriolis on nu - nu_c (Fossen 2011 sec. 10.3,
  ``kernels.nu_dot_current``, the plant's own form), in the predictor and in the feed-
  forward n(nu).
* The feed-forward's damping at the plan's velocity (robust_loop._damping_at_plan).
* The profile on its own clock (``time_scaling``; online time scaling, Hollerbach 1984,
  Dahl & Nielsen 1990; robust_clock._clock): slowed near the thrusters' limits, its
  loss bounded so the profile ends by the promised Tc (docs: what "predefined" means).
* Discrete-time reaching (Gao, Wang & Homaifa 1995, IEEE TIE 42(2); Su, Drakunov & Ozguner
  2000, IEEE TAC 45(3)): the boundary layer is at least K h / (1 - k h), the band of the
  discrete reaching law for period h, so the in-layer gain stays below 1/h; the law
  compensates the disturbance predicted at the step's time + h/2 from the filter's
  estimate at the sample (Su et al.'s O(h^2) layer rests on compensating the disturbance
  with its estimate; prediction of the disturbance over the delay: Lechappe, Moulay,
  Plestan, Glumineau & Chriette 2015, "New predictive scheme for the control of LTI
  systems with input delay and unknown disturbances", Automatica 52).
* The translational gains scaled to the delay (``delay_scale``; Skogestad 2003's tau_c =
  theta): lambda_p and the in-layer gain sigma_gain_p + layer_gain_p each at most 1 /
  theta, theta = latency + control_period/2 + the thrusters' lag, from the run's loop (and
  set_loop's). The predictor removes the delay for the nominal model only; a model error's
  share of the response passes through theta (measured: a 1.2-1.4 Hz surge/heave/pitch
  limit cycle at 10 Hz / 150 ms with the plant 23-30 % lighter than the model).
* One Kalman filter per DOF over position, velocity, the lumped disturbance, the control
  effectiveness and the waves' oscillator, on the delayed samples at their own times, its
  noise from the run's sensing (robust_kalman.py: the model, the discretisation and the
  sources). The translations' effectiveness (their mass error, per NED axis) is estimated
  where the loop's delay is at least EFFECTIVENESS_AT of their in-layer time constant
  (``effectiveness_on``), the rotations' always (Ljung 1979; Simon 2006 ch. 13.4).

State row extras (opt-in, ``ControllerCore(extra_state=True)``): STATE_EXTRA =
plan.tc, plan.tc_min, plan.t, d_hat.<dof> (``state_extra``).

The law is one compiled function (robust_loop.robust_step) over two float arrays: ``_kv``
(the gains and the thrusters' matrices, built by ``_apply``) and ``law_state`` (what the
law remembers: the plan, the Kalman filter, the commands sent). ``compute`` calls it for a
caller that has a Measurement; ControllerCore and the batch engine's compiled loop call it
through rov_control.step.control_step on the same arrays.

Interface notes (for the core): the plugin needs the time between steps; it
takes ``compute(meas, ref, t=None)``: with t it uses the differences of t,
without it counts steps of ``control_period``. The measured attitude is taken
from ``meas.q`` (w, x, y, z, body FRD -> NED; rov_control.measurement fills
it), or from eta's Euler angles when it is None (``_measured_quaternion``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rov_description.contract import ROBUST_STATE_EXTRA
from rov_description.frames import euler_to_quat
from rov_description.stamps import sample_age

from . import robust_kalman as rkf, robust_kernel as rk, robust_loop as rl
from . import robust_plan as rp, robust_predict as rpred
from .base import SWITCHING, ControlOutput, Controller, ControllerConfigError, LawNonFinite, _inputs
# the rules from the loop's delay, called through this module (tests patch them here)
from .robust_delay import EFFECTIVENESS_AT, delay_scale, effectiveness_on  # noqa: F401
from .robust_params import PARAMS, ArrayParam  # noqa: F401  (ArrayParam: part of the API)
from .robust_parts import _axis_reach, _profile_eval  # noqa: F401  (_profile_eval: the API)


#: the Kalman filter's noise gains and the sensing fields that fill them (gains_from_run)
NOISE_FIELDS = (("position_noise", "position_std"), ("attitude_noise", "attitude_std"),
                ("velocity_noise", "linear_velocity_std"),
                ("rate_noise", "angular_velocity_std"))


class InfeasibleTcError(ControllerConfigError):
    """Tc is shorter than the thrust envelope allows from the current error
    (tc_policy 'error'); the message gives the smallest feasible Tc."""
    #: how rov_control.core counts the held step
    reason = "infeasible_tc"


@dataclass
class RobustControlOutput(ControlOutput):
    """ControlOutput plus what this plugin reports (the controller state):

    tc      the time T the running profile was planned with (s)
    tc_min  the smallest feasible Tc from the state at the planning step (s; inf
            if none: ``hold`` > 1, or no profile from the start within the reserve)
    hold    the share of the envelope the reference alone asked at planning (held)
    t       time since the profile was planned (s)
    d_hat   the Kalman filter's disturbance estimate (body wrench, N, N m)
    phi     the boundary layer per coordinate (units of s)
    """
    tc: float = math.nan
    tc_min: float = math.nan
    hold: float = math.nan
    t: float = 0.0
    d_hat: np.ndarray = field(default_factory=lambda: np.zeros(6))
    phi: np.ndarray = field(default_factory=lambda: np.zeros(6))


class RobustPTNFTSMC(Controller):
    name = "robust_ptnftsmc"
    #: what this plugin adds to the controller-state row when the core is asked
    #: for it (``ControllerCore(extra_state=True)``; contract.ROBUST_STATE_EXTRA):
    #: plan.tc, plan.tc_min, plan.t, d_hat.<dof>; ``state_extra`` gives the values
    STATE_EXTRA = ROBUST_STATE_EXTRA
    PARAMS = PARAMS
    #: the compiled law of rov_control.step (``control_step`` calls robust_step)
    COMPILED_LAW = "robust_ptnftsmc"

    # ---- configuration --------------------------------------------------------
    def _check_combined(self, params: dict) -> None:
        """A wave oscillator at or above a quarter of the sampling rate is refused,
        naming the entry, the sampling period and the allowed range: at four samples
        a period it is barely observable, at two not at all (Nyquist). It is the
        rule gains_from_run applies to the run's own frequencies (it leaves such a
        wave out); an experiment or an operator that sets the gain gets the error
        (tests/test_robust_kalman.py). A loop measured slower in real time
        (set_loop) does not re-check: the gains stay as configured."""
        h = float(params["control_period"])
        top = 0.25 / h
        for j, f in enumerate(params["wave_frequency"]):
            if f > 0.0 and not f < top:
                raise ControllerConfigError(
                    f"gain 'wave_frequency' = {list(params['wave_frequency'])!r} is "
                    f"invalid: entry {j} = {f:g} Hz must be 0 (no oscillator) or below "
                    f"a quarter of the sampling rate, 1/(4 control_period) = {top:g} Hz "
                    f"with control_period {h:g} s")

    def _apply(self):
        p = self.params
        veh = self.model.vehicle
        tau_max = np.array(veh.tau_max, dtype=float)
        lim = np.array(p["tau_limit"], dtype=float)
        self.tau_limit = np.where(lim > 0.0, lim, p["tau_limit_fraction"] * tau_max)
        M = self.model.M
        Minv = self.model.M_inv
        # the thrust envelope (ThrusterModel: allocation and per-thruster limits),
        # or the box; the filter's d_hat is bounded by each axis' reach alone
        self._thr = None
        if p["envelope"] == "thrusters" and getattr(veh, "thrusters", None) is not None:
            from rov_description.thrusters import ThrusterModel
            self._thr = ThrusterModel(veh, voltage=p["thruster_voltage"] or None)
            dlim = _axis_reach(self._thr)
        else:
            dlim = self.tau_limit
        n = self._thr.n if self._thr is not None else 0
        kv = np.zeros(rk.kv_size(n))
        kv[rk.K_TC], kv[rk.K_TC_MARGIN] = p["Tc"], p["tc_margin"]
        kv[rk.K_POLICY] = 1.0 if p["tc_policy"] == "error" else 0.0
        kv[rk.K_RHO] = p["model_uncertainty"]
        kv[rk.K_DBAR_F], kv[rk.K_DBAR_M] = p["force_bound"], p["moment_bound"]
        kv[rk.K_ETAK] = p["robust_margin"]
        h = p["control_period"]
        kv[rk.K_H] = h
        # prediction: the measurement is latency old; the command acts on average
        # lead = half a period after the step (the hold), so the errors are formed
        # at t + lead. (Adding the thrusters' T_a to the lead was measured worse on
        # the realistic experiment: 1.9-2.1 cm RMS against 1.5 cm without.)
        kv[rk.K_TA] = p["actuator_time_constant"]
        kv[rk.K_LEAD] = 0.5 * h
        kv[rk.K_AGE] = p["latency"]
        kv[rk.K_LAT] = p["latency"] + 0.5 * h
        kv[rk.K_PRED_MODEL] = 1.0 if p["predictor"] == "model" else 0.0
        kv[rk.K_DPLAN] = 1.0 if p["damping_feedforward"] == "planned" else 0.0
        # the Kalman filter (robust_kalman): the odometry's noise from the run
        # (gains_from_run fills it from sensing), the disturbance's stated rate of
        # change as the random walk's intensity, its stated bound as the initial std
        Md = np.diag(M)
        mt = float(np.mean(Md[:3]))
        kv[rk.K_SX:rk.K_SX + 6] = [rkf.noise_floor(x) for x in
                                   list(p["position_noise"]) + list(p["attitude_noise"])]
        kv[rk.K_SV:rk.K_SV + 6] = [rkf.noise_floor(x) for x in
                                   list(p["velocity_noise"]) + list(p["rate_noise"])]
        kv[rk.K_QB:rk.K_QB + 6] = ([(p["disturbance_rate_p"] / mt) ** 2] * 3
                                   + [(p["disturbance_rate_q"] / Md[3 + j]) ** 2 for j in range(3)])
        vc = [float(x) for x in p["water_current"]]
        kv[rk.K_HAS_VC] = 1.0 if any(x != 0.0 for x in vc) else 0.0
        kv[rk.K_VC:rk.K_VC + 3] = vc
        kv[rk.K_OM:rk.K_OM + 6] = [2.0 * math.pi * f for f in p["wave_frequency"]]
        kv[rk.K_QS:rk.K_QS + 6] = ([(p["wave_rate_p"] / mt) ** 2] * 3
                                   + [(p["wave_rate_q"] / Md[3 + j]) ** 2 for j in range(3)])
        kv[rk.K_SG0] = p["effectiveness_std"]
        kv[rk.K_QG] = p["effectiveness_rate"] ** 2
        kv[rk.K_GMIN], kv[rk.K_GMAXE] = rkf.GAMMA_MIN, rkf.GAMMA_MAX
        kv[rk.K_SB0:rk.K_SB0 + 6] = ([max(p["force_bound"], 1.0) / mt] * 3
                                     + [max(p["moment_bound"], 0.1) / Md[3 + j] for j in range(3)])
        kv[rk.K_BLEND] = p["profile_end_blend"]
        kv[rk.K_TV] = p["velocity_horizon"]
        kv[rk.K_CUR] = p["current_bound"]
        # the plan's external wrench (robust_plan.peak_share): on the thrusters, the
        # constant signed, the waves as their amplitude at each thruster (filled below),
        # the unknown-sign bound per axis; on the box every part at its worst per axis
        wamp = np.asarray(p["plan_wave_amplitude"], float)
        still = np.asarray(p["plan_wave_frequency"], float) == 0.0   # a constant a sin(phi)
        wconst = np.where(still, wamp * np.sin(np.asarray(p["plan_wave_phase"], float)), 0.0)
        if self._thr is not None:
            kv[rk.K_DW:rk.K_DW + 6] = p["plan_wrench_bound"]
            kv[rk.K_DC:rk.K_DC + 6] = np.asarray(p["plan_wrench_constant"], float)
        else:
            kv[rk.K_DW:rk.K_DW + 6] = (np.asarray(p["plan_wrench_bound"], float)
                                       + np.abs(np.asarray(p["plan_wrench_constant"], float) + wconst)
                                       + np.where(still, 0.0, wamp))
        on = p["time_scaling"] == "envelope"   # the profile's clock (robust_clock)
        kv[rk.K_TS], kv[rk.K_TS_SHARE] = float(on), p["time_scaling_share"]
        kv[rk.K_TS_BUDGET] = p["time_scaling_budget"] if on else 0.0
        kv[rk.K_RESERVE] = p["time_scaling_reserve"] if on else p["feasibility_reserve"]
        kv[rk.K_SW] = (rk.SW_SIGN, rk.SW_SAT, rk.SW_TANH)[SWITCHING.index(p["switching"])]
        kv[rk.K_PHI0] = p["boundary_layer"]
        # ||M^-1|| blocks (spectral norms) for the robust gain
        kv[rk.K_NMTT] = np.linalg.norm(Minv[:3, :3], 2)
        kv[rk.K_NMTR] = np.linalg.norm(Minv[:3, 3:], 2)
        kv[rk.K_NMRT] = np.linalg.norm(Minv[3:, :3], 2)
        kv[rk.K_NMRR] = np.linalg.norm(Minv[3:, 3:], 2)
        for off, val in ((rk.K_LAM, [p["lambda_q"]] * 6),
                         (rk.K_K, [p["sigma_gain_q"]] * 6),
                         (rk.K_KPHI, [p["layer_gain_q"]] * 6),
                         # restoring wrench bound over all attitudes: |g_t| <= |W - B|,
                         # |g_r| <= |W r_g - B r_b|
                         (rk.K_GMAX, [abs(self.model._WB)] * 3
                          + [float(np.linalg.norm(self.model._rW))] * 3),
                         (rk.K_DLIM, dlim), (rk.K_TLIM, self.tau_limit),
                         (rk.K_MD, np.abs(M).sum(axis=1))):
            kv[off:off + 6] = val
        if self._thr is not None:
            al = self._thr.allocator
            a, b, w, lo, hi, bp = rk._arr_slots(n)
            kv[rk.K_THR], kv[rk.K_NTHR] = 1.0, n
            kv[rk.K_TOL], kv[rk.K_MAXIT] = al.tol, al.maxit
            kv[a:b] = al.A.ravel()
            kv[b:w] = al.B.ravel()
            kv[w:lo] = al.weights
            kv[lo:hi] = al.lower
            kv[hi:bp] = al.upper
            Bp = np.linalg.pinv(self._thr.B)
            kv[bp:bp + 6 * n] = Bp.ravel()
            amp, const = rp.wave_amplitudes(Bp, p["plan_wave_amplitude"],
                                            p["plan_wave_frequency"], p["plan_wave_phase"])
            kv[bp + 6 * n:bp + 7 * n] = amp
            kv[rk.K_DC:rk.K_DC + 6] += const
        self._kv = kv
        self._translation_gains(h, p["latency"])
        self._h = h
        self._cap = rk.hist_cap(p["latency"], h)

    @staticmethod
    def gains_from_run(run: dict) -> dict:
        """The gains the loop sets, from a run's experiment fields (the batch
        engine and the graph launcher fill each one the experiment's ``gains``
        leave unset; docs/controllers.md):

        control_period          the experiment's control_period (the odometry
                                period: the law steps once per sample)
        latency                 the sample's age at the step: sensing.latency
                                rounded up to whole odometry periods (the newest
                                sample at t_k was taken at the last sampling
                                instant <= t_k - latency), sensing.latency itself
                                with sensing.timing 'arrival'; 0 without sensing
        actuator_time_constant  actuators.time_constant for kind thrusters, else 0
        thruster_voltage        actuators.voltage (0 = the vehicle file's)
        position_noise, attitude_noise, velocity_noise, rate_noise
                                the Kalman filter's measurement noise: sensing's
                                position_std, attitude_std, linear_velocity_std,
                                angular_velocity_std (0 without sensing)
        water_current           the model's water current (NED, m/s):
                                disturbance.current_ned
        wave_frequency          the Kalman filter's wave oscillators (Hz):
                                disturbance.frequency_hz where its amplitude is
                                > 0 and the frequency below a quarter of the
                                sampling rate, else 0; the three NED force DOFs take the
                                frequency of the body force axis with the largest
                                amplitude (the waves' wrench is in the body frame,
                                the translational filter in NED: with one wave
                                frequency on every axis, as in ``realistic``, this
                                is exact up to the vehicle's turning)
        current_bound           0: the plan's current is water_current, in
                                its own direction (no current of unknown
                                direction beside it)
        plan_wrench_constant    disturbance.constant (signed)
        plan_wave_amplitude, plan_wave_frequency, plan_wave_phase
                                disturbance.amplitude, frequency_hz, phase: the
                                waves the plan holds against
                                (these four only with a disturbance group:
                                without one, the gains' defaults, 0.2 m/s of
                                unknown direction and no wrench)

        A mapping without control_period (replay's: the recorded gains already
        carry them) gives nothing."""
        if run.get("control_period") is None:
            return {}
        h = float(run["control_period"])
        sens = run.get("sensing") or {}
        lat = float(sens.get("latency", 0.0)) if sens.get("enabled") else 0.0
        age = sample_age(lat, h, sens.get("timing", "grid"))   # the sensor's own rule
        act = run.get("actuators") or {}
        thr = act.get("kind") == "thrusters"
        noise = {g: [float(x) for x in sens.get(f, [0.0] * 3)] if sens.get("enabled")
                 else [0.0] * 3 for g, f in NOISE_FIELDS}
        dist = run.get("disturbance") or {}
        amp = [float(x) for x in dist.get("amplitude", [0.0] * 6)]
        frq = [float(x) for x in dist.get("frequency_hz", [0.0] * 6)]
        # a wave above a quarter of the sampling rate is left out (0): at 4 samples
        # a period the oscillator is barely observable, at 2 not at all (Nyquist)
        wave = [f if a > 0.0 and f < 0.25 / h else 0.0 for a, f in zip(amp, frq)]
        k = max(range(3), key=lambda i: amp[i])
        wave = [wave[k]] * 3 + wave[3:6]
        cur = [float(x) for x in dist.get("current_ned", [0.0] * 3)]
        plan = {}
        if dist:
            plan = {"current_bound": 0.0,
                    "plan_wrench_constant": [float(c) for c in dist.get("constant", [0.0] * 6)],
                    "plan_wave_amplitude": amp, "plan_wave_frequency": frq,
                    "plan_wave_phase": [float(x) for x in dist.get("phase", [0.0] * 6)]}
        return {"control_period": h, "latency": float(f"{age:.9g}"),
                "wave_frequency": wave, "water_current": cur,
                "actuator_time_constant": float(act.get("time_constant", 0.0)) if thr else 0.0,
                "thruster_voltage": float(act.get("voltage") or 0.0) if thr else 0.0,
                **noise, **plan}

    def set_loop(self, period: float, latency: float) -> None:
        """The loop measured in real time (rov_control.realtime.LoopTiming: the
        odometry's period and age from its stamps against the node clock) in place
        of the control_period and latency gains: the law's period, lead, the age it
        predicts over follow; the plan, the Kalman filter and the commands sent
        stay. Clipped to the gains' ranges (period in [1e-4, 1] s,
        latency in [0, 1] s)."""
        h = min(max(float(period), 1e-4), 1.0)
        age = min(max(float(latency), 0.0), 1.0)
        kv = self._kv
        kv[rk.K_H], kv[rk.K_LEAD], kv[rk.K_AGE], kv[rk.K_LAT] = h, 0.5 * h, age, age + 0.5 * h
        self._translation_gains(h, age)

    def _translation_gains(self, h: float, age: float) -> None:
        """The translational surface, reaching and layer gains in kv, scaled to the
        loop (``delay_scale``: the period h, the sample's age, the thrusters' lag):
        lambda_p and the in-layer gain sigma_gain_p + layer_gain_p each at most
        1 / theta."""
        p = self.params
        ta = p["actuator_time_constant"]
        s_lam = delay_scale(h, age, ta, p["lambda_p"])
        s_in = delay_scale(h, age, ta, p["sigma_gain_p"] + p["layer_gain_p"])
        kv = self._kv
        kv[rk.K_LAM:rk.K_LAM + 3] = s_lam * p["lambda_p"]
        kv[rk.K_K:rk.K_K + 3] = s_in * p["sigma_gain_p"]
        kv[rk.K_KPHI:rk.K_KPHI + 3] = s_in * p["layer_gain_p"]
        kv[rk.K_GP] = 1.0 if effectiveness_on(h, age, ta, p["sigma_gain_p"] + p["layer_gain_p"]) else 0.0

    @property
    def loop(self) -> tuple[float, float]:
        """(period, latency) the law runs with (s): the gains, or ``set_loop``'s."""
        return float(self._kv[rk.K_H]), float(self._kv[rk.K_AGE])

    @staticmethod
    def state_extra(out) -> np.ndarray:
        """The STATE_EXTRA values of one RobustControlOutput, in that order: the
        planned T (s), the smallest feasible Tc at planning (s; -1 or -2 where
        RobustControlOutput.tc_min is inf: robust_plan.reported_tc_min; a state row
        is finite), the time since planning (s), the Kalman filter's d_hat (body
        wrench, N, N m). rov_control.step writes the same values for the compiled step."""
        tc_min = rp.reported_tc_min(out.tc_min, out.hold)
        return np.concatenate(([out.tc, tc_min, out.t], out.d_hat))

    def _after_configure(self):
        # a new gain set: plan again at the next step (and room for the commands
        # the new latency and period look back on)
        ls = getattr(self, "law_state", None)
        if ls is None or ls.shape[0] != rk.ls_size(self._cap):
            self.law_state = np.zeros(rk.ls_size(self._cap))
            rl.reset(self.law_state, self._cap)
        else:
            self.law_state[rk.S_PLANNED] = 0.0

    def convergence_estimate(self) -> float:
        """The T of the running profile once planned (Tc, or the smallest feasible
        Tc with tc_policy 'stretch'), else Tc."""
        ls = self.law_state
        return float(ls[rk.S_T]) if ls[rk.S_PLANNED] else self.params["Tc"]

    def reset(self) -> None:
        """A fresh run: no plan, no history (the law state is reset in place, so a
        ControllerCore holding it sees the same array)."""
        rl.reset(self.law_state, self._cap)

    # ---- the law state, read ------------------------------------------------------
    def _count(slot):
        def get(self):
            return int(self.law_state[slot])

        def set_(self, v):
            self.law_state[slot] = v
        return property(get, set_)

    n_steps = _count(rk.S_NSTEPS)
    n_bounded = _count(rk.S_NBOUNDED)
    #: steps the non-finite guard held (LawNonFinite raised)
    n_nonfinite = _count(rk.S_NNONFINITE)
    del _count

    @property
    def tc(self) -> float:
        """The T the running profile was planned with (nan before the first step)."""
        return float(self.law_state[rk.S_T])

    @property
    def tc_min(self) -> float:
        """The smallest feasible Tc at the planning step (nan before it)."""
        return float(self.law_state[rk.S_TCMIN])

    @property
    def d_hat(self) -> np.ndarray:
        """The Kalman filter's last disturbance estimate (body wrench, N, N m)."""
        return self.law_state[rk.S_DHAT:rk.S_DHAT + 6].copy()

    @property
    def restarted(self) -> bool:
        """Whether the Kalman filter is waiting to start again (a fresh run, or
        after the non-finite guard acted)."""
        return not self.law_state[rk.S_HAS_F]

    # ---- helpers ---------------------------------------------------------------
    @staticmethod
    def _measured_quaternion(meas, eta):
        """Body FRD -> NED unit quaternion of the measurement: meas.q once the
        Measurement carries it, else from eta's Euler angles."""
        q = getattr(meas, "q", None)
        if q is not None:
            q = np.asarray(q, dtype=float)
            n = math.sqrt(float(q @ q)) if q.shape == (4,) else 0.0
            if not (math.isfinite(n) and n > 0.5):
                raise ValueError(f"measurement.q: must be 4 finite entries of a unit quaternion, got {q.tolist()}")
            return q / n
        return euler_to_quat(eta[3], eta[4], eta[5])

    def infeasible_message(self, xi=None) -> str:
        """The InfeasibleTcError text for the smallest feasible Tc in the law state."""
        tc, tc_min = self.params["Tc"], self.tc_min
        return (f"gain 'Tc' = {tc:g} s is infeasible from the current error: "
                + (f"must be >= {tc_min:.3g} s (the smallest feasible Tc for the thrust "
                   f"envelope)" if math.isfinite(tc_min) else
                   "the reference alone exceeds the thrust envelope" if not self.law_state[
                       rk.S_HOLD] <= 1.0 else "no profile from this start fits at any Tc"))

    def min_feasible_tc(self, meas, ref) -> float:
        """The smallest Tc (s) the plan would promise from this measured error: the
        smallest profile within the reserve (every thruster within 1 - the reserve of
        its limit, time_scaling_reserve with the profile's clock, else
        feasibility_reserve; with envelope 'box' the per-axis demand within that share
        of tau_limit), times 1 + time_scaling_budget with the clock; inf if no T
        fits (robust_plan.tc_min: a log grid of T from 0.05 s to 2000 s, then
        bisection to 1 %)."""
        (xi, xi_dot, pa), kv = self._errors(meas, ref), self._kv
        return float(rp.tc_min(xi, xi_dot, pa, self.model.P, kv) * (1.0 + kv[rk.K_TS_BUDGET]))

    def _errors(self, meas, ref):
        """(xi, xi_dot, parts) of a sample, the pose carried kinematically by the
        odometry's age + lead (robust_predict.robust_errors)."""
        eta, nu, _ed, eta_d, eta_d_dot, eta_d_ddot = _inputs(meas, ref)
        q = self._measured_quaternion(meas, eta)
        xi, xi_dot, pa = np.empty(6), np.empty(6), np.empty(rk.PA_SIZE)
        rpred.robust_errors(eta[:3].copy(), q, nu.copy(), eta_d, eta_d_dot, eta_d_ddot, self._kv,
                         self.law_state, xi, xi_dot, pa)
        return xi, xi_dot, pa

    # ---- the step -----------------------------------------------------------------
    def compute(self, meas, ref, t: float | None = None) -> RobustControlOutput:
        """The body wrench for the measured state and the reference; ``t`` (s), if
        given, is the time of this step (else steps of control_period are
        counted). Raises ValueError for non-finite or mis-shaped inputs or a t
        that goes back, LawNonFinite (the internal state restarted, counted) and
        InfeasibleTcError (tc_policy 'error'); tau is always finite."""
        eta, nu, _ed, eta_d, eta_d_dot, eta_d_ddot = _inputs(meas, ref)
        q = self._measured_quaternion(meas, eta)
        use_t = t is not None
        if use_t:
            t = float(t)
            if not math.isfinite(t):
                raise ValueError(f"t = {t}: must be finite")
        tau_raw, tau, o6 = np.empty(6), np.empty(6), np.empty((6, 6))
        ls = self.law_state
        last = float(ls[rk.S_TLAST])
        code = rl.robust_step(t if use_t else 0.0, use_t, eta[:3].copy(), q, nu.copy(), eta_d,
                              eta_d_dot, eta_d_ddot, self.model.P, self._kv, ls, self._bound,
                              self._sat_out, self.tau_max, tau_raw, tau, o6)
        return self._answer(code, tau, tau_raw, o6, t, last)

    def _answer(self, code, tau, tau_raw, o6, t=None, last=None) -> RobustControlOutput:
        ls = self.law_state
        if code == rl.R_BAD_TIME:
            raise ValueError(f"t = {t}: must not decrease (last step at {last})")
        if code == rl.R_NON_FINITE:
            raise LawNonFinite(f"{self.name}: non-finite internal state (held; "
                               f"{self.n_nonfinite} so far)")
        if code == rl.R_INFEASIBLE:
            raise InfeasibleTcError(self.infeasible_message())
        return RobustControlOutput(tau, tau_raw, o6[0].copy(), o6[1].copy(), o6[2].copy(),
                                   o6[3].copy(), np.zeros(6), o6[4].copy(),
                                   bool(ls[rk.S_ACTED]), tc=self.tc, tc_min=self.tc_min,
                                   hold=float(ls[rk.S_HOLD]), t=float(ls[rk.S_TREL]),
                                   d_hat=o6[5].copy(), phi=ls[rk.S_PHI:rk.S_PHI + 6].copy())
