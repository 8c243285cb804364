"""robust_ptnftsmc's profile on its own clock, compiled: online time scaling of the
error profile under the thrust envelope (``_clock``), and the profile's duration
for the promised Tc (``_profile_duration``). robust_loop.robust_step calls both
(with the gain time_scaling 'envelope'); the slots are robust_kernel's. The design,
what it proves and what is only measured: docs/controllers.md, "The profile on its
own clock"; tests/test_robust_time_scaling.py holds the bound on the lost time, the
catch-up, the promise and a closed-loop draw kept off the limits."""
from __future__ import annotations

import math

from rov_description.kernels import njit

from .robust_kernel import K_TS_SHARE, S_LOST, S_SD, S_SDD, S_TAU, S_TAU_T, S_USHARE

#: the clock's rate s_dot stays in [SD_MIN, SD_MAX]; its acceleration s_ddot in
#: [-SD_RATE, SD_RATE] (1/s), reaching the rate it is asked for over SD_SMOOTH (s); a lag
#: behind the run's time is made up over SD_CATCH (s) where the thrusters have room
SD_MIN, SD_MAX, SD_RATE, SD_SMOOTH, SD_CATCH = 0.5, 1.5, 0.5, 0.5, 2.0
#: the share the clock reads is the commands' peak, held and let down by U_DECAY per s
#: (1/s): a single step's spike (the feedback on the odometry's noise, at 10 Hz about
#: 0.1 of a limit above the mean) keeps the clock slowed for a while, so the next spike
#: starts lower, instead of one step's reading and the next step's recovery
U_DECAY = 0.05


@njit
def _profile_duration(tc, T, m):
    """The profile's duration T_p for the promise T (the planned Tc) when the
    profile's clock may slow down (``_clock``): T_p = max(Tc, m), m = tc_margin x
    the smallest profile that fits within the cap, so the clock may lose T - T_p
    (b m when planned at the smallest feasible Tc, T = (1 + b) m; less where the
    experiment's Tc lies between m and (1 + b) m; none above it, where the plan has
    that room already); T when there is no finite m (the envelope exceeded)."""
    if not math.isfinite(m):
        return T
    return min(T, max(tc, m))


@njit
def _clock(ls, kv, t_rel, h, Tp):
    """The profile's time tau at the run's time t_rel since the plan, with its rate
    s_dot and acceleration s_ddot: online time scaling of the profile under the
    thrust envelope (Hollerbach 1984, "Dynamic scaling of manipulator
    trajectories", J. Dyn. Sys. Meas. Control 106(1); Dahl & Nielsen 1990,
    "Torque-limited path following by online trajectory time scaling", IEEE TRA
    6(5): the path's speed is reduced when an actuator nears its limit, and
    recovers when there is room).

    tau advances with the rate and acceleration of the last interval (exact for a
    constant s_ddot); then the new s_ddot, for the interval that starts now, from
    the largest share u of a thruster's limit the last command asked (the law's
    own allocation, its peak held and let down by U_DECAY per s, S_USHARE): the rate asked is min(1 + lag / SD_CATCH, SD_MAX,
    s_dot K_TS_SHARE / u) (lag = t_rel - tau: the time lost, made up where u leaves
    room; above the share, the rate that would bring the profile's part of the
    demand, which scales with s_dot to s_dot^2, back to it), at least SD_MIN,
    reached over SD_SMOOTH within +-SD_RATE. The loss is bounded: while s_dot < 1
    the clock must still be able to return to 1 at SD_RATE within the time it may
    lose (S_LOST), lag + (1 - s_dot) h + (1 - s_dot)^2 / (2 SD_RATE) <= S_LOST,
    else it accelerates back. So lag <= S_LOST (to within a step longer than h)
    and the profile, T_p long on its clock, ends by T_p + S_LOST = the promised
    T. Once tau >= T_p the profile is 0 and the clock no longer matters."""
    tau, sd, sdd = ls[S_TAU], ls[S_SD], ls[S_SDD]
    dt = t_rel - ls[S_TAU_T]
    if not dt > 0.0:
        return tau, sd, sdd
    tau += sd * dt + 0.5 * sdd * dt * dt
    sd = min(max(sd + sdd * dt, SD_MIN), SD_MAX)
    ls[S_TAU_T] = t_rel
    sdd = 0.0
    if tau < Tp:
        lag = t_rel - tau
        want = min(1.0 + lag / SD_CATCH, SD_MAX)
        u = ls[S_USHARE]
        if u > 0.0:
            want = min(want, sd * kv[K_TS_SHARE] / u)
        want = max(want, SD_MIN)
        sdd = min(max((want - sd) / SD_SMOOTH, -SD_RATE), SD_RATE)
        nxt = sd + sdd * h
        low = min(sd, nxt)
        if low < 1.0 and lag + (1.0 - low) * h + (1.0 - low) ** 2 / (2.0 * SD_RATE) > ls[S_LOST]:
            sdd = max(sdd, min(SD_RATE, (1.0 - sd) / h))   # back to 1 within the loss
    ls[S_TAU], ls[S_SD], ls[S_SDD] = tau, sd, sdd
    return tau, sd, sdd
