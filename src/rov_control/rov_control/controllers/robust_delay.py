"""robust_ptnftsmc's rules from the loop's delay (docs/controllers.md, "The
translational gains scaled to the delay", "The translations' mass estimate" and
"The corners across the grid"): the factor on the translational rates
(``delay_scale``) and where the translations estimate their mass
(``effectiveness_on``), both from theta = the sample's age + half a period + the
thrusters' lag. robust_ptnftsmc applies them at configuration and in set_loop."""
from __future__ import annotations


def loop_theta(h: float, age: float, ta: float) -> float:
    """The loop's effective delay theta (s): the sample's age, the hold's mean delay
    h/2 and the thrusters' lag, each taken as 0 when negative."""
    return max(age, 0.0) + 0.5 * max(h, 0.0) + max(ta, 0.0)


def delay_scale(h: float, age: float, ta: float, rate: float) -> float:
    """The factor on a translational rate of the loop (the surface's slope lambda_p,
    or the in-layer gain k + layer_gain, sigma_gain_p and layer_gain_p scaled
    together) that keeps its time constant at least the loop's effective delay
    theta = age + h/2 + ta (the sample's age, the hold's mean delay, the
    thrusters' lag): min(1, 1 / (rate theta)).

    Why (docs/controllers.md, "The translational gains scaled to the delay"): the
    state predictor removes the delay for the nominal model only; the part of the
    response a model error leaves unpredicted still arrives theta late. Without
    the translations' mass estimate (robust_kalman's gamma, ``effectiveness_on``)
    a mass error of up to 30 % passed the translational loop through theta: at
    10 Hz / 150 ms (theta 0.35 s, (k + layer_gain) theta =
    1.75 with the defaults) the draws with the plant 23-30 % lighter than the
    model settled into a coupled 1.2-1.4 Hz surge/heave/pitch limit cycle, with
    gamma held at its true value as well. The rule is Skogestad's (2003, "Simple
    analytic rules for model reduction and PID controller tuning", J. Process
    Control 13(4)): a closed-loop time constant equal to the effective delay,
    tau_c = theta, as the trade-off between speed and robustness to a gain
    error. Computed from the run's period and latency (gains_from_run, set_loop):
    1 where theta is short (50 Hz / 20-80 ms with the T200's 0.1 s lag)."""
    rt = rate * loop_theta(h, age, ta)
    return 1.0 if not rt > 1.0 else 1.0 / rt


#: (k_p + layer_gain_p) theta above which the translations estimate their mass
#: (``effectiveness_on``): 0.8, between 50 Hz / 20 ms (0.65, where the estimate is
#: biased by the noise: left out) and 50 Hz / 80 ms (0.95, where the lighter plants'
#: coupled surge/heave/pitch mode takes the attitude out of the ball without it)
EFFECTIVENESS_AT = 0.8


def effectiveness_on(h: float, age: float, ta: float, rate: float) -> bool:
    """Whether the translations estimate their control effectiveness (robust_kalman's
    gamma on the NED axes): where the loop's effective delay theta = age + h/2 + ta
    (``delay_scale``'s) is at least EFFECTIVENESS_AT of the in-layer time constant,
    rate theta > EFFECTIVENESS_AT (rate = sigma_gain_p + layer_gain_p; the gains
    are scaled to the delay only from rate theta > 1).

    Why (docs/controllers.md, "The translations' effectiveness estimate" and "The
    corners across the grid"): where theta is long the mass error's share of the
    response comes back a full theta late and the estimate removes it (measured at
    10 Hz / 150 ms with the 0.5 m/s current: the heave/pitch limit cycle of the
    light draws goes). It was on where delay_scale acts (rate theta > 1); at the
    stated ranges' corners at 50 Hz / 80 ms (rate theta 0.95, the gains unscaled)
    16 of 200 draws failed, 14 of them on the attitude: the plants 30 % lighter
    than the model in the coupled surge/heave/pitch mode (the largest attitude
    error after Tc 0.08-0.11 rad, with the estimate 0.015-0.017). Where theta is
    short the loop holds the mass error without it (50 Hz / 20 ms, rate theta
    0.65: 200 of 200 draws, and at the corners), and there the joint estimate is
    biased by the odometry's noise fed back through the high in-layer gain
    (measured with no model error at 50 Hz / 20 ms: gamma at its bound within 30 s;
    the extended Kalman filter's parameter bias, Ljung 1979), so it is left out."""
    return rate * loop_theta(h, age, ta) > EFFECTIVENESS_AT
