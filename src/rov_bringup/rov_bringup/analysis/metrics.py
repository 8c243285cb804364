"""Metrics of one run, pure numpy (no ROS, no bag).

Every metric is defined here once; report.py copies the definitions
(``DEFINITIONS``) into the report so the reader sees exactly what was
computed. Times are seconds from the run's first odometry sample.

Integration rules (stated because they change the last digits):
- integrals of the error (IAE) use the trapezoid rule, since e is a sampled
  continuous signal;
- integrals of the command (control energy, time in saturation) use a
  zero-order hold, ``sum_k f(tau_k) (t_{k+1} - t_k)``, since the wrench
  stamped t_k is what the actuators hold over [t_k, t_{k+1}) (the lockstep
  protocol, docs/architecture.md); the last sample is held for the median
  period.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from rov_description.contract import ATT_DOFS, DOFS, POS_DOFS  # noqa: F401
from rov_description.contract import TC_MIN_ENVELOPE, TC_MIN_NO_START

from .angles import (attitude_error_angle, euler_nearest, euler_to_quat_v,  # noqa: F401
                     quat_angle_between_v, quat_mul_v, quat_to_euler_v, wrap_angle)
from .series import AXES, FORCE_AXES, MOMENT_AXES, hold_dt, max_abs, rms  # noqa: F401
from .series import finite_or_none as _f

LATE_FROM = 2.0 / 3.0    # the late window starts at this fraction of the run
FLUCT_WIDTH_S = 2.0      # s, moving average that "fluctuation" is measured against
DOF_UNIT = {"x": "m", "y": "m", "z": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}
AXIS_UNIT = {"X": "N", "Y": "N", "Z": "N", "K": "N m", "M": "N m", "N": "N m"}


@dataclass(frozen=True)
class Settings:
    """What the metrics depend on besides the data (all written to the report)."""
    band_pos: float = 0.05      # m, convergence band of x, y, z
    band_att: float = 0.05      # rad, convergence band of the angles and the geodesic error
    f_hf: float = 10.0          # Hz, chattering: share of tau's power above this frequency
    coarse_factor: float = 10.0  # coarse band = coarse_factor x band (the paper's "smaller range")

    def __post_init__(self):
        for name in ("band_pos", "band_att", "f_hf", "coarse_factor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

    def band(self, dof: str) -> float:
        return self.band_pos if dof in POS_DOFS else self.band_att

    def to_dict(self) -> dict:
        return asdict(self)


# ---- time helpers -----------------------------------------------------------

def _window(t, t_from=None, t_to=None) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    m = np.ones(t.shape, dtype=bool)
    if t_from is not None:
        m &= t >= t_from
    if t_to is not None:
        m &= t <= t_to
    return m


# ---- error metrics ----------------------------------------------------------

def convergence_time(t, e, band: float):
    """First time after which |e| <= band for the rest of the run.

    Returns t[0] if |e| never leaves the band, None if |e| is outside the band
    at the last sample (never converged). NaN counts as outside the band.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.size == 0:
        return None
    inside = np.abs(e) <= band          # False for NaN
    if inside.all():
        return float(t[0])
    last_out = int(np.flatnonzero(~inside)[-1])
    if last_out == t.size - 1:
        return None
    return float(t[last_out + 1])


def latest(times):
    """Max of convergence times, None if any is None (the slowest one rules)."""
    times = list(times)
    if not times or any(v is None for v in times):
        return None
    return float(max(times))


def ratio(a, b):
    if a is None or b is None or b == 0:
        return None
    return float(a) / float(b)


def iae(t, e) -> float | None:
    """Integral of |e| dt over the run (trapezoid rule)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.size < 2:
        return None
    return _f(np.trapezoid(np.abs(e), t))


# ---- command metrics --------------------------------------------------------

def control_energy(t, tau) -> float | None:
    """Integral of ||tau||^2 dt (zero-order hold), units N^2 s (+ (N m)^2 s)."""
    tau = np.asarray(tau, dtype=float)
    if tau.shape[0] == 0:
        return None
    return _f(np.sum(np.sum(tau * tau, axis=1) * hold_dt(t)))


def peak_abs(t, x):
    """(max |x|, the time it happened) of a 1-D series; (None, None) if empty."""
    x = np.asarray(x, dtype=float)
    if x.size == 0 or not np.isfinite(x).any():
        return None, None
    k = int(np.nanargmax(np.abs(x)))
    return _f(abs(x[k])), _f(np.asarray(t, dtype=float)[k])


def total_variation_rate(t, x, t_from=None, t_to=None) -> float | None:
    """Total variation sum |x_{k+1} - x_k| over the window, per second of it."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    m = _window(t, t_from, t_to)
    tw, xw = t[m], x[m]
    if tw.size < 2 or tw[-1] <= tw[0]:
        return None
    return _f(np.sum(np.abs(np.diff(xw))) / (tw[-1] - tw[0]))


def _uniform(t, x):
    """Samples on a uniform grid (the median period) if t is not uniform."""
    d = np.diff(t)
    dt = float(np.median(d))
    if dt <= 0:
        return None, None
    if np.max(np.abs(d - dt)) <= 0.01 * dt:
        return x, dt
    n = int(math.floor((t[-1] - t[0]) / dt)) + 1
    tu = t[0] + dt * np.arange(n)
    return np.interp(tu, t, x), dt


def high_frequency_share(t, x, f_hf: float, t_from=None, t_to=None):
    """Share of the power of x above f_hf, and the RMS of that part.

    The window's samples (resampled to a uniform grid if needed) minus their
    least-squares line, times a Hann taper (so the slow, large motion of a
    tracking command does not leak into the high frequencies through the
    window's edges), are transformed (real FFT); share = power at f > f_hf /
    power at f > 0; hf_rms = sqrt(power at f > f_hf) in the units of x
    (Parseval, corrected for the taper's mean square). Returns (None, None)
    when the window is too short to resolve f_hf or the Nyquist frequency is
    not above it.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    m = _window(t, t_from, t_to)
    tw, xw = t[m], x[m]
    if tw.size < 8 or not np.isfinite(xw).all():
        return None, None
    xw, dt = _uniform(tw, xw)
    if xw is None or 0.5 / dt <= f_hf or xw.size * dt * f_hf < 2:
        return None, None
    n = xw.size
    k = np.arange(n, dtype=float)
    A = np.vstack([k, np.ones(n)]).T
    coef, *_ = np.linalg.lstsq(A, xw, rcond=None)
    w = np.hanning(n)
    r = (xw - A @ coef) * w
    X = np.fft.rfft(r)
    f = np.fft.rfftfreq(n, dt)
    # one-sided power, so that sum(P) = mean(r^2) (Parseval), then / mean(w^2)
    P = np.abs(X) ** 2 / n ** 2
    P[1:] *= 2
    if n % 2 == 0:
        P[-1] /= 2
    P /= float(np.mean(w * w))
    total = float(P[f > 0].sum())
    hf = float(P[f > f_hf].sum())
    if total <= 0:
        return 0.0, 0.0
    return _f(hf / total), _f(math.sqrt(hf))


def moving_mean(t, x, width_s: float) -> np.ndarray:
    """Centred moving average of x over width_s seconds (by sample count at
    the median period; near the ends, over the samples there are)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.size < 3:
        return x.copy()
    dt = float(np.median(np.diff(t)))
    h = max(1, int(round(0.5 * width_s / dt))) if dt > 0 else 1
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo = np.clip(i - h, 0, x.size)
    hi = np.clip(i + h + 1, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def fluctuation(t, x, t_from=None, width_s: float = FLUCT_WIDTH_S):
    """Largest |x - its centred moving average over width_s| from t_from on
    (to width_s/2 before the end), and when: a bump or burst, not a slow
    decay. (None, None) if empty."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.size == 0:
        return None, None
    d = x - moving_mean(t, x, width_s)
    # only where the whole averaging window fits (a one-sided average at the
    # ends would turn any trend into a "fluctuation")
    m = _window(t, t_from, t[-1] - 0.5 * width_s) & (t >= t[0] + 0.5 * width_s)
    return peak_abs(t[m], d[m])


def time_in(t, flag) -> float | None:
    """Time (zero-order hold) during which flag > 0.5."""
    flag = np.asarray(flag, dtype=float)
    if flag.size == 0:
        return None
    return _f(np.sum(hold_dt(t) * (flag > 0.5)))


# ---- all metrics of a run ---------------------------------------------------

def planned_tc(run, name: str = "plan.tc"):
    """The Tc the controller planned the run with (s), from its recorded state
    ``plan.tc`` (contract.PLAN_STATE_SCALARS; the first finite value, the plan is
    made once per run), None when the run has no such record."""
    st = getattr(run, "state", None) or {}
    v = st.get(name)
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    fin = v[np.isfinite(v)]
    return float(fin[0]) if fin.size else None


def run_metrics(run, s: Settings) -> dict:
    """Every metric of one run (see DEFINITIONS). ``run`` needs the arrays of
    load.Run: t, e (N, 6), q (N, 4), eta_d (N, 6), t_tau, tau (M, 6),
    t_state, state (name -> array), tc, duration. A run that diverged to
    absurd values gives inf or NaN metrics (reported as such), without
    numpy's overflow warnings on stderr."""
    with np.errstate(all="ignore"):
        return _run_metrics(run, s)


def _run_metrics(run, s: Settings) -> dict:
    t = run.t
    out: dict = {"duration_s": _f(t[-1] - t[0]) if t.size else None,
                 "samples": int(t.size),
                 "control_period_s": _f(np.median(np.diff(t))) if t.size > 1 else None}
    geo = attitude_error_angle(run.q, run.eta_d[:, 3:]) if t.size else np.zeros(0)
    series = {d: run.e[:, i] for i, d in enumerate(DOFS)}
    series["attitude"] = geo
    band = {d: s.band(d) for d in DOFS}
    band["attitude"] = s.band_att

    conv = {k: convergence_time(t, v, band[k]) for k, v in series.items()}
    conv["position"] = latest(conv[d] for d in POS_DOFS)
    conv["euler"] = latest(conv[d] for d in ATT_DOFS)
    conv["all"] = latest([conv["position"], conv["euler"]])
    # position and the geodesic attitude error: what "converged" means for a
    # tumbling reference, where the Euler errors are not defined at theta = +-pi/2
    conv["pose"] = latest([conv["position"], conv["attitude"]])
    # the ball criterion: ||e_xyz|| <= band_pos (a ball, where the per-axis box
    # above lets ||e|| reach sqrt(3) band_pos) and the geodesic attitude error <=
    # band_att; what the Monte Carlo success, T_conv/Tc and the targets use
    pos_norm = np.linalg.norm(run.e[:, :3], axis=1) if t.size else np.zeros(0)
    conv["position_ball"] = convergence_time(t, pos_norm, s.band_pos)
    conv["pose_ball"] = latest([conv["position_ball"], conv["attitude"]])
    out["convergence_s"] = conv
    # the Tc to divide by: the one the controller planned with when the run
    # recorded it (state 'plan.tc', robust_ptnftsmc with the core's extra_state),
    # else the configured one (rov_run 'tc')
    tc, planned = run.tc, planned_tc(run)
    if planned is not None:
        tc = planned
        tmin = planned_tc(run, "plan.tc_min")
        # the plan found no Tc (tc_min inf: robust_plan.tc_min, reported_tc_min), -1:
        # the thrusters cannot hold the reference against the run's current and
        # external wrench; -2: they can, but the start is beyond the plan's reserve
        out["tc_planned"] = {"value": planned, "tc_min": tmin, "configured": run.tc,
                             "envelope_exceeded": tmin == TC_MIN_ENVELOPE,
                             "no_feasible_start": tmin == TC_MIN_NO_START}
    out["convergence_over_tc"] = {k: ratio(v, tc) for k, v in conv.items()} if tc else None
    coarse = {k: convergence_time(t, v, band[k] * s.coarse_factor) for k, v in series.items()}
    coarse["position"] = latest(coarse[d] for d in POS_DOFS)
    coarse["euler"] = latest(coarse[d] for d in ATT_DOFS)
    coarse["all"] = latest([coarse["position"], coarse["euler"]])
    coarse["pose"] = latest([coarse["position"], coarse["attitude"]])
    coarse["position_ball"] = convergence_time(t, pos_norm, s.band_pos * s.coarse_factor)
    coarse["pose_ball"] = latest([coarse["position_ball"], coarse["attitude"]])
    out["coarse_convergence_s"] = coarse
    out["initial_error"] = {k: _f(v[0]) if v.size else None for k, v in series.items()}

    after_rms, after_max = {}, {}
    for k, v in series.items():
        c = conv[k]
        if c is None:
            after_rms[k] = after_max[k] = None
        else:
            m = t >= c
            after_rms[k], after_max[k] = rms(v[m]), max_abs(v[m])
    out["rms_after_convergence"] = after_rms
    out["max_after_convergence"] = after_max
    out["iae"] = {k: iae(t, v) for k, v in series.items()}

    # the steady error the way the issue states it: from the convergence of every
    # DOF to the end (a run whose planned Tc is long has its transient in the
    # last third); None when it never converges or converges in the last second
    c_all = conv["all"]
    if c_all is not None and t[-1] - c_all >= 1.0:
        m = t >= c_all
        out["after_convergence"] = {
            "from_s": _f(c_all), "to_s": _f(t[-1]),
            "rms": {"position_norm": rms(np.linalg.norm(run.e[m, :3], axis=1)),
                    "attitude": rms(geo[m])}}
    else:
        out["after_convergence"] = None
    # the same from the ball criterion's convergence (pose_ball)
    c_ball = conv["pose_ball"]
    if c_ball is not None and t[-1] - c_ball >= 1.0:
        m = t >= c_ball
        out["after_convergence_ball"] = {
            "from_s": _f(c_ball), "to_s": _f(t[-1]),
            "rms": {"position_norm": rms(pos_norm[m]), "attitude": rms(geo[m])}}
    else:
        out["after_convergence_ball"] = None

    # a window common to every run of a comparison: the last third (40-60 s
    # of the paper's 60 s runs, after every convergence time the paper states)
    t_late = t[0] + LATE_FROM * (t[-1] - t[0]) if t.size else 0.0
    late = {"position_norm": pos_norm, "attitude": geo}
    m = t >= t_late
    out["last_third"] = {
        "from_s": _f(t_late),
        "rms": {**{d: rms(series[d][m]) for d in DOFS},
                **{k: rms(v[m]) for k, v in late.items()}},
        "max": {**{d: max_abs(series[d][m]) for d in DOFS},
                **{k: max_abs(v[m]) for k, v in late.items()}},
        "t_of_max": {k: peak_abs(t[m], v[m])[1] for k, v in late.items()},
        "fluctuation": {k: dict(zip(("value", "t"), fluctuation(t, v, t_late)))
                        for k, v in late.items()},
    }

    # command
    tt, tau = run.t_tau, run.tau
    if tt.size:
        out["control_energy"] = {
            "total": control_energy(tt, tau),
            "force": control_energy(tt, tau[:, :3]),
            "moment": control_energy(tt, tau[:, 3:]),
        }
        peaks = {}
        for i, a in enumerate(AXES):
            v, tp = peak_abs(tt, tau[:, i])
            peaks[a] = {"value": v, "t": tp}
        out["peak_tau"] = peaks
        early = tt <= tt[0] + 0.3 if tt.size else np.zeros(0, bool)
        later = tt >= tt[0] + 1.0
        out["peak_tau_windows"] = {
            "first_0.3s": {a: max_abs(tau[early, i]) for i, a in enumerate(AXES)},
            "after_1s": {a: max_abs(tau[later, i]) for i, a in enumerate(AXES)},
        }
        c_all = conv["all"]
        if c_all is not None and tt[-1] - c_all >= 1.0:
            w0, basis = c_all, "after convergence (all DOFs)"
        else:
            w0 = tt[0] + LATE_FROM * (tt[-1] - tt[0])
            basis = "last third of the run (no convergence, or less than 1 s after it)"
        ch = {"from_s": _f(w0), "to_s": _f(tt[-1]), "basis": basis, "f_hf_hz": s.f_hf,
              "tv_per_s": {}, "hf_share": {}, "hf_rms": {}, "hf_rms_rel": {}}
        win = tt >= w0
        for i, a in enumerate(AXES):
            ch["tv_per_s"][a] = total_variation_rate(tt, tau[:, i], w0)
            share, hf_rms = high_frequency_share(tt, tau[:, i], s.f_hf, w0)
            ch["hf_share"][a] = share
            ch["hf_rms"][a] = hf_rms
            ch["hf_rms_rel"][a] = ratio(hf_rms, rms(tau[win, i])) if hf_rms is not None else None
        tv = ch["tv_per_s"]
        ch["tv_per_s_force_sum"] = (_f(sum(tv[a] for a in FORCE_AXES))
                                    if all(tv[a] is not None for a in FORCE_AXES) else None)
        ch["tv_per_s_moment_sum"] = (_f(sum(tv[a] for a in MOMENT_AXES))
                                     if all(tv[a] is not None for a in MOMENT_AXES) else None)
        out["chattering"] = ch
    else:
        out["control_energy"] = None
        out["peak_tau"] = None
        out["peak_tau_windows"] = None
        out["chattering"] = None

    st = run.state
    if "saturated" in st:
        ts = run.t_state
        tsat = time_in(ts, st["saturated"])
        span = float(np.sum(hold_dt(ts))) if ts.size else 0.0
        out["saturation"] = {"time_s": tsat, "fraction": ratio(tsat, span) if span else None}
    else:
        out["saturation"] = None
    out["rejected_by_controller"] = (int(np.nanmax(st["rejected"]))
                                     if "rejected" in st and np.isfinite(st["rejected"]).any()
                                     else None)
    if getattr(run, "actuation", None) is not None:
        # only runs with an actuator model get the key (the paper's runs are unchanged)
        from .actuators import actuator_metrics

        out["actuators"] = actuator_metrics(run)
    return out


#: (metric key, definition) as printed in the report.
DEFINITIONS = [
    ("convergence_s", "Convergence time of a DOF: the first time after which |e| stays "
     "within the band for the rest of the run (band {band_pos} m for x, y, z; {band_att} rad "
     "for roll, pitch, yaw and for the geodesic attitude error). 'never' if |e| is outside "
     "the band at the end. 'position' / 'euler' / 'all' = the latest of the DOFs they cover; "
     "'pose' = the latest of position and the geodesic attitude error (the measure for a "
     "tumbling reference, whose Euler errors are undefined at theta = +-pi/2); these "
     "judge position per axis, a box in which ||e_xyz|| may reach sqrt(3) x {band_pos} m. "
     "'position_ball' = ||e_xyz|| <= {band_pos} m (a ball); 'pose_ball' = the latest of "
     "position_ball and the geodesic attitude error: the criterion of the Monte Carlo "
     "success, T_conv/Tc and the targets. Time is from the run's first odometry sample."),
    ("convergence_over_tc", "Convergence time divided by the controller's predefined time Tc: "
     "the Tc it planned the run with when the run records it (robust_ptnftsmc's state "
     "'plan.tc'; then also 'tc_planned': value, tc_min, configured, envelope_exceeded: "
     "true when the plan found the reference unholdable at any Tc, the current or the "
     "external wrench beyond what the thrusters can give, tc_min then -1, and "
     "no_feasible_start: true when the reference is holdable but no profile from the "
     "start fits within the plan's reserve at any Tc, tc_min then -2; tc_policy "
     "'stretch' runs the configured Tc for the first, the least demanding profile's T "
     "for the second), else the configured one (rov_run 'tc'); only "
     "for controllers that have one."),
    ("after_convergence", "RMS of ||e_xyz|| (position_norm, m) and of the geodesic attitude "
     "error (rad) from the convergence of every DOF ('all') to the end; none when the run "
     "never converges or converges less than 1 s before its end. 'after_convergence_ball': "
     "the same from 'pose_ball'."),
    ("coarse_convergence_s", "The same with a band {coarse_factor} x wider ({coarse_pos} m / "
     "{coarse_att} rad): when the error has come 'within a smaller range' (the paper's words "
     "for FTSMC at ~3 s)."),
    ("attitude", "Attitude error as the geodesic angle 2 acos|<q, q_d>| between the measured "
     "orientation q (odometry, or the simulator's ground truth when the run has a sensing "
     "model) and q_d built from the reference Euler angles (ZYX); it has no Euler "
     "singularity and no 2 pi branches."),
    ("e", "Tracking error e = eta - eta_d (eq. 17), NED/FRD, of the odometry or, in a run "
     "with a sensing model, of the simulator's ground truth (/rov/ground_truth). Euler-angle "
     "errors are the controller's own (recorded 'e.<dof>' of /rov/controller/state, unwrapped angles) where "
     "recorded, else odometry vs reference on the 2 pi branch (and ZYX twin) nearest the "
     "reference."),
    ("rms_after_convergence / max_after_convergence", "RMS and max of |e| from the DOF's "
     "convergence time to the end."),
    ("last_third", "RMS and max of e over the last third of the run (40-60 s of a 60 s run, "
     "after every convergence time the paper states), and the largest fluctuation there, "
     "|x - its centred 2 s moving average| (a bump, not a slow decay), with its time; the "
     "same window for "
     "every controller (used to compare accuracy); position_norm = ||e_xyz||."),
    ("iae", "Integral of |e| dt over the whole run (trapezoid rule), m s or rad s."),
    ("control_energy", "Integral of ||tau||^2 dt over the run (zero-order hold of the "
     "commanded body wrench /rov/cmd_wrench); force part in N^2 s, moment part in (N m)^2 s, "
     "total = their sum."),
    ("peak_tau", "Largest |tau| per body axis X Y Z (N) and K M N (N m), and when."),
    ("chattering", "Total variation of tau per second, sum_k |tau_(k+1) - tau_k| / window "
     "length, in the window after convergence of every DOF (else the last third); and the "
     "share of tau's power (FFT of the window minus its linear trend, Hann taper) above "
     "{f_hf} Hz, with the RMS of that high-frequency part (also relative to the RMS of the "
     "component in the window)."),
    ("saturation", "Time during which the controller reported 'saturated' = 1 (its |tau| "
     "bound acted), and the fraction of the run."),
    ("rejected", "Samples the controller reported as rejected (largest 'rejected' count in "
     "/rov/controller/state), and per-node counts from rov_run 'node_stats_json'."),
]
