"""A sweep's results (``results.jsonl``) as rov-analyze --montecarlo reads them:
the quantities of a run, its success, the summaries per controller; the
report itself is analysis/sweep_report.py, the claims and targets
analysis/sweep_claims.py.

The Monte Carlo report (``rov-analyze --montecarlo DIR``):

Input: the ``results.jsonl`` a sweep writes (one line per run, with the
run's metrics computed where it ran by ``metrics.run_metrics``, its seed
and its drawn values; rov_bringup/experiment/draws.py). No bag is read. Output,
into the report folder: ``montecarlo.md`` (per controller the success rate,
the distribution of each quantity below as quantiles, the worst runs with
their seeds and the command that re-runs each alone, and the claims in the
same table form as rov-analyze's), ``montecarlo_ecdf.png`` (empirical CDFs,
one line per controller), ``montecarlo_hist.png`` (histograms), and
``montecarlo.json`` (the same numbers).

Quantities: T_conv / Tc (controllers with a Tc) and T_conv (s); the steady
error (RMS of ||e_xyz|| over the last third, m); the peak thrust (with
thrusters the largest per-thruster force, else the largest |force| of the
commanded body wrench, N); the time in saturation (an actuator model's time
at a limit, else the controller's |tau| bound, s); the chattering (total
variation of the force per second after convergence, N/s).

Success of a run: it ended without an error (a run whose controller held a
step for a non-finite internal state ends with one, batch.simulate), and its pose converged into the ball
(||e_xyz|| <= band_pos and the geodesic attitude error <= band_att:
``convergence_s.pose_ball``; bands as in the run's metrics, ``Settings``) and
stayed there to the end, for at least ``STAY_S``. T_conv is the same
``pose_ball`` time; the per-axis box (``convergence_s.all``) stays in each
run's metrics, named as such. The errors are what rov-analyze measures from a bag:
the simulator's exact state when the run has a sensing model
(/rov/ground_truth), else the odometry.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .groups import PAPER_ORDER

TOOL = "rov-analyze --montecarlo"
WORST_N = 5


def metric(m, path):
    """The value at ``path`` (keys) in a metrics dict, None where missing."""
    for k in path:
        if not isinstance(m, dict):
            return None
        m = m.get(k)
    return m


def peak_force(m):
    """Largest |tau| over the force axes X, Y, Z (N), None without a wrench."""
    pk = metric(m, ("peak_tau",))
    if not pk:
        return None
    vals = [pk[a]["value"] for a in ("X", "Y", "Z") if pk[a]["value"] is not None]
    return max(vals) if vals else None


def t_conv_s(r):
    """T_conv (s): the pose's entry into the ball for good (CONV_KEY); inf =
    never; None without metrics."""
    m = r.get("metrics")
    if m is None:
        return None
    c = metric(m, ("convergence_s", CONV_KEY))
    return math.inf if c is None else c


def tc_of(r):
    """(Tc, source) a run's T_conv is divided by: the Tc the controller planned
    the run with when the run has it ('planned': the state's plan.tc in the
    metrics' tc_planned, or a results.jsonl's own tc_planned, which sweeps
    wrote before the state row carried the plan), else the
    configured one ('configured'); (None, None) for a controller without a Tc."""
    v = metric(r.get("metrics"), ("tc_planned", "value"))
    if v is None:
        v = r.get("tc_planned")
    if v:
        return float(v), "planned"
    if r.get("tc"):
        return float(r["tc"]), "configured"
    return None, None


def t_conv_rel(r):
    """T_conv / Tc (``tc_of``) for a controller with a Tc (inf = never), None for one
    without."""
    c = t_conv_s(r)
    tc, _src = tc_of(r)
    if c is None or not tc:
        return None
    return c / tc


def after_conv(r, key):
    """RMS of ||e_xyz|| ('position_norm', m) or of the geodesic attitude error
    ('attitude', rad) from the convergence of every DOF to the end (metrics
    after_convergence), None when the run did not converge."""
    return metric(r.get("metrics"), ("after_convergence_ball", "rms", key))


def peak_thrust(r):
    """The largest thrust of a run: with thrusters the largest per-thruster peak
    (N, actuators.thrusters.*.peak_N); otherwise the largest |force| of the
    commanded body wrench (X, Y, Z)."""
    m = r.get("metrics")
    thr = metric(m, ("actuators", "thrusters"))
    if isinstance(thr, dict) and thr:
        vals = [v.get("peak_N") for v in thr.values() if v.get("peak_N") is not None]
        return max(vals) if vals else None
    return peak_force(m)


def peak_share(r):
    """The largest thruster force of a run as a share of its limit on the same
    side (actuators.thrusters.*.peak_share), None without thrusters."""
    thr = metric(r.get("metrics"), ("actuators", "thrusters"))
    if isinstance(thr, dict) and thr:
        vals = [v.get("peak_share") for v in thr.values() if v.get("peak_share") is not None]
        return max(vals) if vals else None
    return None


def saturation_s(r):
    """Time in saturation (s): with an actuator model, the time any actuator was
    at its limit (actuators.any_saturated_s); otherwise the time the
    controller's |tau| bound acted (saturation.time_s)."""
    m = r.get("metrics")
    a = metric(m, ("actuators", "any_saturated_s"))
    return a if a is not None else metric(m, ("saturation", "time_s"))


#: (key, axis label, value of a result) of the distributions
QUANTITIES = (
    ("t_conv_over_tc", "T_conv / Tc (controllers with a Tc)", t_conv_rel),
    ("t_conv", "T_conv, ||e_xyz|| ball and geodesic attitude (s)", t_conv_s),
    ("steady_error", "steady error: RMS ||e_xyz||, last third (m)",
     lambda r: metric(r.get("metrics"), ("last_third", "rms", "position_norm"))),
    ("steady_pos_after", "steady error: RMS ||e_xyz|| from convergence to the end (m)",
     lambda r: after_conv(r, "position_norm")),
    ("steady_att_after", "steady error: RMS geodesic attitude error from convergence to the "
     "end (rad)", lambda r: after_conv(r, "attitude")),
    ("peak_thrust", "peak thrust (N): per thruster, else |force| commanded", peak_thrust),
    ("saturation", "time in saturation (s): actuators, else the |tau| bound", saturation_s),
    ("chattering", "chattering: TV of force per s (N/s)",
     lambda r: metric(r.get("metrics"), ("chattering", "tv_per_s_force_sum"))),
)


#: s: a run succeeds when it stays in the band for at least this long before it
#: ends ("converge ... and stay there": a run that enters the band in
#: its last seconds has not shown that it stays)
STAY_S = 10.0
#: the convergence criterion of success and T_conv: the ball ||e_xyz|| <= band_pos
#: with the geodesic attitude error <= band_att (metrics.run_metrics 'pose_ball'),
#: not the per-axis box 'all'
CONV_KEY = "pose_ball"


def envelope_exceeded(r) -> bool | None:
    """Whether the run's plan found the reference unholdable at any Tc: the
    current or external wrench beyond the thrust envelope (metrics
    tc_planned.envelope_exceeded; None for a run without a plan)."""
    return metric(r.get("metrics"), ("tc_planned", "envelope_exceeded"))


def no_feasible_start(r) -> bool | None:
    """Whether the run's plan found no Tc although the reference is holdable: no
    profile from the start fits within the plan's reserve at any T (metrics
    tc_planned.no_feasible_start; None for a run without a plan)."""
    return metric(r.get("metrics"), ("tc_planned", "no_feasible_start"))


def success(r) -> bool:
    """Ended without an error, and the pose converged into the ball (CONV_KEY:
    ||e_xyz|| <= band_pos, geodesic attitude error <= band_att) and stayed there
    to the end of the run, for at least STAY_S ("converge to the band and stay
    there", within the run: however long the run or its Tc; the sweep sizes the
    run so that a convergence at its Tc leaves that time)."""
    m = r.get("metrics")
    c = metric(m, ("convergence_s", CONV_KEY))
    d = metric(m, ("duration_s",))
    return bool(r.get("ok")) and c is not None and d is not None and d - c >= STAY_S


def group_of(r, points=None) -> str:
    """The name a run is reported under: its controller, and, when the rows hold
    that controller at several sweep points (e.g. robust_ptnftsmc at 1 x and 2 x
    its smallest feasible Tc), the point too: 'robust_ptnftsmc [tc=0.1,tc_margin=2,
    duration=150]' (the label's fields other than the controller and the draw)."""
    c = r["controller"]
    if not points or len(points.get(c, ())) < 2:
        return c
    return f"{c} [{_point(r)}]"


def _point(r) -> str:
    lab = r.get("label", "")
    lab = lab.split("/", 1)[-1]
    parts = [p for p in lab.split(",") if not p.startswith(("controller=", "draw="))]
    return ",".join(parts)


class ResultsError(ValueError):
    """A results.jsonl line that is not a run's result; the message names the line."""


#: what every result line has (batch.run.run_task writes them)
RESULT_KEYS = ("run_id", "label", "controller", "ok")


def read_results(folder) -> list[dict]:
    """results.jsonl of a sweep folder, ordered by run id (FileNotFoundError if
    none). A last line without its newline that does not parse is the line a
    killed sweep was writing: left out. Any other line that is not a result
    (JSON object with RESULT_KEYS, an integer run_id) is a ResultsError."""
    p = Path(folder) / "results.jsonl"
    if not p.is_file():
        raise FileNotFoundError(f"{folder}: no results.jsonl (not the output folder of a sweep)")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{p}: cannot be read ({exc})") from None
    lines = text.split("\n")
    rows = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
        except (ValueError, RecursionError) as exc:
            if n == len(lines):   # no newline after it: cut short when the sweep was killed
                continue
            why = "nested too deep to parse" if isinstance(exc, RecursionError) else exc
            raise ResultsError(f"{p}:{n}: not a JSON line ({why})") from None
        if not isinstance(r, dict) or any(k not in r for k in RESULT_KEYS) \
                or isinstance(r["run_id"], bool) or not isinstance(r["run_id"], int):
            raise ResultsError(f"{p}:{n}: not a run's result (a JSON object with "
                               f"{', '.join(RESULT_KEYS)}; run_id an integer)")
        rows.append(r)
    return sorted(rows, key=lambda r: r["run_id"])


def _order(names):
    return sorted(names, key=lambda n: (PAPER_ORDER.index(n) if n in PAPER_ORDER else 99, n))


def by_controller(rows) -> dict:
    """Rows by ``group_of`` (the controller, and its sweep point when it has several)."""
    points: dict = {}
    for r in rows:
        points.setdefault(r["controller"], set()).add(_point(r))
    out: dict = {}
    for r in rows:
        out.setdefault(group_of(r, points), []).append(r)
    return {k: out[k] for k in _order(out)}


def quantiles(vals):
    v = np.array([x for x in vals if x is not None], dtype=float)
    fin = v[np.isfinite(v)]
    if fin.size == 0:
        return {"n": int(v.size), "never": int(v.size - fin.size), "p05": None, "median": None,
                "p95": None, "max": None}
    q = np.quantile(fin, [0.05, 0.5, 0.95])
    return {"n": int(v.size), "never": int(v.size - fin.size), "p05": float(q[0]),
            "median": float(q[1]), "p95": float(q[2]), "max": float(fin.max())}


def summarise(rows) -> dict:
    """Per controller: runs, ok, successes, success rate, quantiles of each quantity."""
    out = {}
    for ctrl, rs in by_controller(rows).items():
        n = len(rs)
        ok = sum(bool(r.get("ok")) for r in rs)
        succ = sum(success(r) for r in rs)
        src = [tc_of(r)[1] for r in rs]
        exceeded = sum(bool(envelope_exceeded(r)) for r in rs)
        no_start = sum(bool(no_feasible_start(r)) for r in rs)
        out[ctrl] = {"runs": n, "ok": ok, "success": succ, "success_rate": succ / n if n else None,
                     "envelope_exceeded": exceeded, "no_feasible_start": no_start,
                     "tc": sorted({r.get("tc") for r in rs if r.get("tc")}),
                     "tc_source": {k: src.count(k) for k in ("planned", "configured")
                                   if src.count(k)},
                     "tc_planned": quantiles([tc_of(r)[0] for r in rs
                                               if tc_of(r)[1] == "planned"]),
                     "quantities": {k: quantiles([f(r) for r in rs]) for k, _, f in QUANTITIES}}
    return out


def worst(rows, key, n=WORST_N):
    """The n runs with the largest value of a quantity (never converged first,
    failed runs before everything)."""
    f = dict((k, fn) for k, _, fn in QUANTITIES)[key]

    def rank(r):
        if not r.get("ok"):
            return (2, 0.0)
        v = f(r)
        if v is None:
            return (-1, 0.0)
        return (1, 0.0) if math.isinf(v) else (0, v)
    return sorted(rows, key=rank, reverse=True)[:n]
