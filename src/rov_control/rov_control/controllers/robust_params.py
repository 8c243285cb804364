"""robust_ptnftsmc's gains (``PARAMS``) and the list-of-floats gain kind
(``ArrayParam``); the law is in robust_ptnftsmc.py, docs/controllers.md
section "robust_ptnftsmc" explains each gain."""
from __future__ import annotations

from dataclasses import dataclass

from .base import COMMON_PARAMS, ControllerConfigError, Param


@dataclass(frozen=True)
class ArrayParam(Param):
    """A gain that is a list of ``n`` floats (ROS: double array), each checked
    against lo / hi like a float gain (rov_control.param_descriptors declares kind
    'float_array' as a ROS double array)."""
    kind: str = "float_array"
    n: int = 6

    def rule(self) -> str:
        one = Param(0.0, "", lo=self.lo, hi=self.hi, lo_open=self.lo_open,
                    hi_open=self.hi_open).rule().replace("a finite float", "each a finite float")
        return f"a list of {self.n} floats, {one}"

    def check(self, name, value, what="gain"):
        def bad():   # the message only when it is raised (a list's repr costs ~30 us)
            return ControllerConfigError(
                f"{what} '{name}' = {value!r} is invalid: must be {self.rule()}")
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != self.n:
            raise bad()
        one = Param(0.0, "", lo=self.lo, hi=self.hi, lo_open=self.lo_open, hi_open=self.hi_open)
        out = []
        for v in value:
            try:
                out.append(one.check(name, v, what))
            except ControllerConfigError:
                raise bad() from None
        return out



PARAMS = {
    "Tc": Param(20.0, "predefined time: the error profile reaches zero at Tc after the "
                "first step (or at the smallest feasible time if Tc is shorter, see "
                "tc_policy)", lo=0.0, lo_open=True, unit="s"),
    "tc_margin": Param(1.0, "factor on the smallest feasible Tc: the profile is planned "
                       "with T = max(Tc, tc_margin x tc_min) (tc_policy 'stretch'), so "
                       "a Tc below tc_min (e.g. 0.1 s) and tc_margin 1 or 2 run at the smallest feasible "
                       "Tc or at twice it; 1 = the smallest feasible Tc "
                       "itself when Tc is shorter", lo=1.0, hi=100.0),
    "tc_policy": Param("stretch", "when Tc is shorter than the thrust envelope allows from "
                       "the first step's error: 'stretch' = plan with the smallest feasible "
                       "Tc and report it (RobustControlOutput.tc, .tc_min); 'error' = raise "
                       "InfeasibleTcError at that step", kind="str",
                       choices=("stretch", "error")),
    "lambda_p": Param(2.2, "slope Lambda of the sliding surface, position (1/s); at "
                      "most 1 / theta, the loop's effective delay "
                      "(robust_delay.delay_scale)",
                      lo=0.0, lo_open=True, unit="1/s"),
    "lambda_q": Param(6.0, "slope Lambda of the sliding surface, attitude (1/s)",
                      lo=0.0, lo_open=True, unit="1/s"),
    "sigma_gain_p": Param(1.5, "k: linear reaching gain on sigma, position (1/s); with "
                          "layer_gain_p scaled so that their sum is at most 1 / theta "
                          "(robust_delay.delay_scale)", lo=0.0,
                          unit="1/s"),
    "sigma_gain_q": Param(4.0, "k: linear reaching gain on sigma, attitude (1/s)", lo=0.0,
                          unit="1/s"),
    "layer_gain_p": Param(3.5, "K/phi: gain of the robust term inside its boundary layer, "
                          "position (1/s); phi = max(boundary_layer, K / layer_gain). With "
                          "sigma_gain it sets the loop bandwidth the sampled loop must "
                          "support", lo=0.0, lo_open=True, unit="1/s"),
    "layer_gain_q": Param(8.0, "K/phi inside the boundary layer, attitude (1/s)",
                          lo=0.0, lo_open=True, unit="1/s"),
    "model_uncertainty": Param(0.2, "rho: stated relative bound of the model error on "
                               "M, C, D, g (the robust gain covers rho |tau_nom|)",
                               lo=0.0, hi=1.0, hi_open=True),
    "force_bound": Param(20.0, "d_bar: stated bound of the external force disturbance "
                         "|tau_d,force| (N, Euclidean norm)", lo=0.0, unit="N"),
    "moment_bound": Param(1.0, "d_bar: stated bound of the external moment disturbance "
                          "|tau_d,moment| (N m, Euclidean norm)", lo=0.0, unit="N m"),
    "robust_margin": Param(0.02, "eta_K > 0 added to the robust gain K (units of "
                           "xi_ddot: m/s^2 and 1/s^2)", lo=0.0, lo_open=True),
    "disturbance_rate_p": Param(10.0, "the Kalman filter's disturbance model: how fast the "
                                "lumped force disturbance (external force and model error) "
                                "is stated to change (N/s): its random walk's intensity is "
                                "(rate / mass)^2 (robust_kalman)", lo=0.0, lo_open=True,
                                unit="N/s"),
    "disturbance_rate_q": Param(0.6, "the same for the moments (N m/s; / the inertia per "
                                "axis)", lo=0.0, lo_open=True, unit="N m/s"),
    "effectiveness_std": Param(0.3, "the Kalman filter's initial std of gamma, the relative "
                               "error of each DOF's control effectiveness (the plant's "
                               "M^-1 against the model's), estimated online: the "
                               "rotations' always, the translations' (per NED axis) where "
                               "the loop's delay is long against their in-layer gain "
                               "(robust_delay.effectiveness_on); 0 = the model's mass "
                               "and inertia as they are", lo=0.0, hi=1.0),
    "effectiveness_rate": Param(0.01, "how fast gamma is stated to change (1/sqrt(s): its "
                                "random walk's intensity is rate^2)", lo=0.0, hi=1.0,
                                unit="1/sqrt(s)"),
    "wave_frequency": ArrayParam([0.0] * 6, "the frequency of the waves' wrench per DOF (Hz; "
                                 "[N E D] for the forces, the body axes for the moments), "
                                 "the Kalman filter's wave oscillator on that DOF (a "
                                 "harmonic state the predictor carries over the delay; 0 = "
                                 "none; each below a quarter of the sampling rate, "
                                 "1/(4 control_period)). Filled from the run "
                                 "(disturbance.frequency_hz where its amplitude is > 0) "
                                 "unless the experiment sets it",
                                 lo=0.0, hi=10.0, unit="Hz", n=6),
    "water_current": ArrayParam([0.0] * 3, "the water current the model has (NED, m/s): "
                                "the predictor and the feed-forward use the relative-"
                                "velocity model of eq. (2) (damping and added-mass Coriolis "
                                "on nu - nu_c). Filled from the run (disturbance.current_ned) "
                                "unless the experiment sets it; 0 = none",
                                lo=-10.0, hi=10.0, unit="m/s", n=3),
    "wave_rate_p": Param(10.0, "the Kalman filter's wave oscillators: how fast the waves' "
                         "force is stated to change beyond its sinusoid (N/s): the random "
                         "walk on each oscillator state has intensity (rate / mass)^2",
                         lo=0.0, lo_open=True, hi=1e4, unit="N/s"),
    "wave_rate_q": Param(0.1, "the same for the waves' moments (N m/s; / the inertia per "
                         "axis)", lo=0.0, lo_open=True, hi=1e3, unit="N m/s"),
    "position_noise": ArrayParam([0.02, 0.02, 0.002], "the odometry's position noise std "
                                 "[N E D] (m), the Kalman filter's measurement noise. Filled "
                                 "from the run (sensing.position_std) unless the experiment "
                                 "sets it", lo=0.0, unit="m", n=3),
    "attitude_noise": ArrayParam([0.0087, 0.0087, 0.0175], "the odometry's attitude noise std "
                                 "[roll pitch yaw] (rad), taken per body axis. Filled from "
                                 "the run (sensing.attitude_std)", lo=0.0, unit="rad", n=3),
    "velocity_noise": ArrayParam([0.01, 0.01, 0.01], "the odometry's body velocity noise std "
                                 "(m/s). Filled from the run (sensing.linear_velocity_std)",
                                 lo=0.0, unit="m/s", n=3),
    "rate_noise": ArrayParam([0.005, 0.005, 0.005], "the odometry's body rate noise std "
                             "(rad/s). Filled from the run (sensing.angular_velocity_std)",
                             lo=0.0, unit="rad/s", n=3),
    "control_period": Param(0.02, "time between steps when compute() is not given t (s)",
                            lo=0.0, lo_open=True, hi=1.0, unit="s"),
    "latency": Param(0.02, "age of the odometry sample when the step runs (s): the "
                     "Kalman filter runs at the sample's time, and the "
                     "predictor carries the state from there to the step's time + "
                     "control_period/2 (the hold's mean delay). Filled from the run "
                     "(gains_from_run: the experiment's sensing latency rounded up to "
                     "whole odometry periods, or as it is with sensing.timing 'arrival') "
                     "unless the experiment sets it",
                     lo=0.0, hi=1.0, unit="s"),
    "loop_max_period": Param(0.125, "on a vehicle (real time): the slowest odometry period "
                             "the law is run at (s; the median of the measured stamps' "
                             "differences, rov_control.realtime.LoopTiming). Slower, the "
                             "controller commands the zero wrench until the loop is back "
                             "(docs/controllers.md, 'Where the loop stops'; 8 Hz: 94 % "
                             "success measured, 5 Hz: 0 %, the thrusters at a limit)",
                             lo=0.0, lo_open=True, hi=1.0, unit="s"),
    "loop_max_age": Param(0.3, "on a vehicle (real time): the oldest odometry, at its "
                          "arrival, the law is run on (s; the median of the measured ages). "
                          "Older, the zero wrench until the loop is back (0.3 s: 96 % "
                          "success measured at 10 Hz, 0.4 s: 84 %)",
                          lo=0.0, lo_open=True, hi=1.0, unit="s"),
    "predictor": Param("model", "how the state is carried over the odometry's age: "
                       "'model' = the nominal model driven by the commands already sent "
                       "through the thrusters' lag and the Kalman filter's d_hat (a state "
                       "predictor, docs); 'kinematic' = constant velocity and the last "
                       "commanded acceleration", kind="str",
                       choices=("model", "kinematic")),
    "damping_feedforward": Param("planned", "where the law's feed-forward n(nu) takes the "
                                 "damping D(nu_r) nu_r: 'planned' = at the plan's velocity "
                                 "(the reference's carried by the error profile; the "
                                 "plant's own damping acts on the deviation from it), "
                                 "'estimated' = at the predicted estimate's (cancelled "
                                 "with the model's; docs)", kind="str",
                                 choices=("planned", "estimated")),
    "time_scaling": Param("envelope", "the profile's clock: 'envelope' = its own clock, "
                          "slowed when the law's allocation asks more than "
                          "time_scaling_share of a thruster's limit and made up when there "
                          "is room, the loss bounded by time_scaling_budget so the profile "
                          "still ends by the planned Tc (online time scaling, Hollerbach "
                          "1984, Dahl & Nielsen 1990; robust_clock._clock), the plan sized "
                          "with time_scaling_reserve; 'none' = the run's time, the plan "
                          "with feasibility_reserve", kind="str", choices=("envelope", "none")),
    "time_scaling_share": Param(0.8, "the share of a thruster's limit (of tau_limit with "
                                "envelope 'box') above which the profile's clock slows: "
                                "the commands' peak, held (robust_clock.U_DECAY), so it "
                                "leaves room for a step's spike on the odometry's noise "
                                "(0.1-0.2 of a limit at 10 Hz / 150 ms; 0.8, 0.85 and 0.9 "
                                "measured, docs)",
                                lo=0.0, lo_open=True, hi=1.0),
    "time_scaling_budget": Param(0.1, "b: the time the profile's clock may lose, as a share "
                                 "of the smallest profile that fits: planned at the smallest "
                                 "feasible Tc the profile lasts Tc / (1 + b)", lo=0.0, hi=1.0),
    "time_scaling_reserve": Param(0.15, "feasibility_reserve with time_scaling 'envelope': "
                                  "the share of each thruster's limit the plan keeps free "
                                  "when the clock can slow the profile", lo=0.0, hi=1.0,
                                  hi_open=True),
    "envelope": Param("thrusters", "the output bound and the feasibility test: "
                      "'thrusters' = the vehicle's thrust envelope (the wrench is "
                      "projected onto what the eight thrusters can give, through "
                      "rov_description.thrusters.ThrusterModel's allocation, and the "
                      "smallest feasible Tc is the one whose profile keeps every "
                      "thruster within (1 - feasibility_reserve) of its limit); 'box' = "
                      "the per-axis box tau_limit", kind="str",
                      choices=("thrusters", "box")),
    "thruster_voltage": Param(0.0, "supply voltage of the thrusters for the envelope (V; 0 "
                              "= the vehicle file's). Filled from the run (actuators."
                              "voltage)", lo=0.0, hi=20.0, unit="V"),
    "actuator_time_constant": Param(0.1, "T_a of the thrusters' first-order response (s): "
                                    "the Kalman filter models the wrench actually "
                                    "given (default: the T200's ~0.1 s, suite R's "
                                    "value); 0 = instantaneous",
                                    lo=0.0, hi=1.0, unit="s"),
    "tau_limit": ArrayParam([62.0, 62.0, 87.0, 8.9, 5.7, 6.0],
                            "per-axis envelope box |tau_i| <= tau_limit_i [X Y Z K M N] "
                            "(N, N m), the output bound with envelope 'box' (and the "
                            "vehicles without thrusters); an entry 0 = tau_limit_fraction x "
                            "Vehicle.tau_max. Default: a box inscribed in the eight T200s' "
                            "envelope of the BlueROV2 Heavy files (every corner reachable "
                            "with thrusts in [-40, 50] N; docs/controllers.md)", lo=0.0,
                            unit="N"),
    "tau_limit_fraction": Param(0.3, "fraction of Vehicle.tau_max used where tau_limit is 0 "
                                "(the uniform box inscribed in the BlueROV2 Heavy's thruster "
                                "envelope is 0.317 x tau_max)", lo=0.0, hi=1.0, lo_open=True),
    "profile_end_blend": Param(0.4, "w: share of the quartic 4s^3 - 3s^4 in the position "
                               "profile (0 = the quintic alone): a less flat end, so the "
                               "error enters a band closer to T (target: T_conv/Tc in "
                               "[0.8, 1]; with the quintic 0.75-0.95 measured, docs)",
                               lo=0.0, hi=1.0),
    "velocity_horizon": Param(3.0, "Tv: the initial velocity error is removed over "
                              "min(T, Tv) (s), the initial position error over T",
                              lo=0.0, lo_open=True, unit="s"),
    "current_bound": Param(0.2, "speed of a water current of unknown direction the plan "
                           "(min_feasible_tc) keeps room for, on top of water_current, "
                           "taken along the relative motion, its worst direction (m/s). "
                           "0 from a run with a disturbance group (its current is "
                           "water_current, known in direction) unless the experiment "
                           "sets it; the default 0.2 on a vehicle",
                           lo=0.0, hi=10.0, unit="m/s"),
    "plan_wrench_bound": ArrayParam([0.0] * 6, "external wrench of unknown sign and phase "
                                    "per body axis [X Y Z K M N] the plan (min_feasible_tc) "
                                    "keeps room for on every thruster at its worst, |B^+| "
                                    "w (N, N m); the run's own waves and constant wrench "
                                    "are plan_wave_* and plan_wrench_constant", lo=0.0,
                                    hi=1e4, unit="N"),
    "plan_wrench_constant": ArrayParam([0.0] * 6, "constant external wrench the plan holds "
                                       "against, signed, body axes [X Y Z K M N] (N, N m). "
                                       "Filled from the run (disturbance.constant) unless "
                                       "the experiment sets it", lo=-1e4, hi=1e4, unit="N",
                                       n=6),
    "plan_wave_amplitude": ArrayParam([0.0] * 6, "the waves' wrench the plan holds against: "
                                      "a_j of a_j sin(2 pi f_j t + phi_j) per body axis (N, "
                                      "N m; rov_sim's disturbance model); each thruster "
                                      "keeps room for their sum's amplitude at it "
                                      "(robust_plan.wave_amplitudes). Filled from the run "
                                      "(disturbance.amplitude)", lo=0.0, hi=1e4, unit="N",
                                      n=6),
    "plan_wave_frequency": ArrayParam([0.0] * 6, "f_j of the plan's waves (Hz; axes of one "
                                      "frequency add as phasors, 0 = a constant a_j sin "
                                      "phi_j). Filled from the run (disturbance."
                                      "frequency_hz)", lo=0.0, hi=1e3, unit="Hz", n=6),
    "plan_wave_phase": ArrayParam([0.0] * 6, "phi_j of the plan's waves (rad): the "
                                  "direction of the waves' wrench. Filled from the run "
                                  "(disturbance.phase)", lo=-1e4, hi=1e4, unit="rad", n=6),
    "feasibility_reserve": Param(0.3, "share of each thruster's limit (envelope "
                                 "'thrusters'; of each tau_limit with 'box') that "
                                 "min_feasible_tc keeps free for what the plan cannot "
                                 "know: the model error (+-30 %), the thrusters' lag, the "
                                 "feedback. 0.3: the realised peak over the predicted one "
                                 "measured up to 1.43 (docs/controllers.md); where the "
                                 "hold (the reference alone against the run's current and "
                                 "wrench, at that time) takes more, the transient gets "
                                 "half of what the hold leaves (robust_plan.tc_min)",
                                 lo=0.0, hi=1.0, hi_open=True),
    **COMMON_PARAMS,
    "switching": Param("sat", "robust term's switching function of sigma/phi: 'sat' "
                       "(default), 'tanh', or 'sign' (no boundary layer: chatters)",
                       kind="str", choices=("sign", "sat", "tanh")),
    "boundary_layer": Param(0.02, "smallest boundary layer phi (units of sigma)",
                            lo=0.0, lo_open=True),
}
