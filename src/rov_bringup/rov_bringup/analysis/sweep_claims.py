"""The paper's claims and the robust law's targets judged over every run of a
sweep (the criteria of analysis/claims.py, per run; the quantities of
analysis/montecarlo.py)."""
from __future__ import annotations

import math

import numpy as np

from .claims import (ABOUT, MARGIN_S, NOT_COMPARABLE, NOT_REPRODUCED, REPRODUCED, STEADY_S, judge,
                     make_claim)
from .montecarlo import (CONV_KEY, PAPER_ORDER, QUANTITIES, STAY_S, by_controller, metric,
                         quantiles, success, t_conv_rel, tc_of)


# ---- claims -----------------------------------------------------------------------
def claims(rows) -> list[dict]:
    """The paper's claims that a distribution can be held against, judged over
    every run of the sweep (the criteria of analysis/claims.py, per run)."""
    groups = by_controller(rows)
    out = []
    text = ("PTNFTSMC: every DOF converges in about Tc, whatever the conditions (the predefined-"
            "time property, Fig. 3), here under the sweep's drawn conditions.")
    crit = (f"Every PTNFTSMC run ends without error and its convergence time (the ||e_xyz|| ball "
            f"and the geodesic attitude error) is at "
            f"most {1 + ABOUT:.2f} x Tc (analysis/claims.py 'about', upper end; a run shorter "
            f"than {1 + ABOUT:.2f} Tc + {MARGIN_S:g} s decides only a convergence already past it).")
    pt = [r for r in groups.get("ptnftsmc", []) if r.get("tc")]
    if not pt:
        out.append(make_claim("MC1", text, crit, NOT_COMPARABLE, "—", "no PTNFTSMC run with a Tc"))
    else:
        bad, open_ = [], []
        for r in pt:
            if not r.get("ok"):
                bad.append(r)
                continue
            c = metric(r["metrics"], ("convergence_s", CONV_KEY))
            j = judge(c, metric(r["metrics"], ("duration_s",)) or 0.0, 0.0,
                      (1 + ABOUT) * tc_of(r)[0])
            (bad if j == "out" else open_ if j == "open" else []).append(r)
        rel = [t_conv_rel(r) for r in pt if r.get("ok")]
        fin = [v for v in rel if v is not None and math.isfinite(v)]
        meas = (f"{len(pt)} runs; T_conv/Tc median {np.median(fin):.3g}, max {max(fin):.3g}"
                if fin else f"{len(pt)} runs; none converged")
        meas += f"; {len(rel) - len(fin)} never converged" if len(rel) > len(fin) else ""
        if bad:
            out.append(make_claim("MC1", text, crit, NOT_REPRODUCED, meas,
                              f"{len(bad)} of {len(pt)} runs failed or exceeded {1 + ABOUT:.2f} Tc "
                              f"(e.g. run {bad[0]['run_id']}, seed {bad[0].get('seed')})"))
        elif open_:
            out.append(make_claim("MC1", text, crit, NOT_COMPARABLE, meas,
                              f"{len(open_)} run(s) too short to decide (run "
                              f"{open_[0]['run_id']} lasts "
                              f"{metric(open_[0]['metrics'], ('duration_s',)):.3g} s)"))
        else:
            out.append(make_claim("MC1", text, crit, REPRODUCED, meas,
                              f"every one of {len(pt)} runs within {1 + ABOUT:.2f} Tc"))
    for cid, key, what, text in (
            ("MC2", "steady_error", "median steady error (RMS of ||e_xyz|| over the last third)",
             "NFTSMC: the worst accuracy of the four (Fig. 7), over the drawn conditions."),
            ("MC3", "chattering", "median total variation of the force per second after "
             "convergence", "NFTSMC: the strongest chattering of the four (Fig. 8), over the "
             "drawn conditions.")):
        crit = f"NFTSMC's {what} is the largest of the controllers in the sweep."
        f = dict((k, fn) for k, _, fn in QUANTITIES)[key]
        med = {}
        for ctrl, rs in groups.items():
            v = [f(r) for r in rs if r.get("ok") and f(r) is not None]
            if v:
                med[ctrl] = float(np.median(v))
        if "nftsmc" not in med or len(med) < 2:
            out.append(make_claim(cid, text, crit, NOT_COMPARABLE, "—",
                              "needs NFTSMC and another controller with the quantity measured"))
            continue
        short = [r for r in rows if (metric(r.get("metrics"), ("duration_s",)) or 0) < STEADY_S]
        meas = ", ".join(f"{c.upper()} {v:.3g}" for c, v in med.items())
        if short:
            out.append(make_claim(cid, text, crit, NOT_COMPARABLE, meas,
                              f"{len(short)} run(s) shorter than {STEADY_S:g} s: no steady state"))
            continue
        top = max(med, key=med.get)
        out.append(make_claim(cid, text, crit, REPRODUCED if top == "nftsmc" else NOT_REPRODUCED,
                          meas, "NFTSMC's is the largest" if top == "nftsmc"
                          else f"{top.upper()}'s is larger"))
    return out


# ---- the targets of robust_ptnftsmc ------------------------------------------------
ROBUST = "robust_ptnftsmc"
#: the targets' figures (docs/montecarlo.md)
TARGET_SUCCESS = 0.99
TARGET_TCONV = (0.8, 1.0)
TARGET_POS_RMS = 0.02
TARGET_ATT_RMS = 0.02
TARGET_TV_RATIO = 0.1
MET, NOT_MET, NO_DATA = "met", "not met", "no data"

#: (quantity key, what, unit, lower is better) of the comparison with the paper's laws
_COMPARE = (("success", "success rate", "", False),
            ("steady_pos_after", "steady RMS position (median)", "m", True),
            ("steady_att_after", "steady RMS attitude (median)", "rad", True),
            ("chattering", "TV of force per s (median)", "N/s", True),
            ("peak_thrust", "peak thrust (median)", "N", True),
            ("t_conv", "T_conv (median, s)", "s", True))


def _median_of(rs, key):
    if key == "success":
        return sum(success(r) for r in rs) / len(rs) if rs else None
    f = dict((k, fn) for k, _, fn in QUANTITIES)[key]
    v = [f(r) for r in rs if r.get("ok") and f(r) is not None]
    v = [math.inf if x is None else x for x in v]
    if not v:
        return None
    return float(np.median(v))


def _paired_medians(rs, prs, key):
    """Medians of a quantity over the draws where both groups have it: (ours,
    theirs, number of draws)."""
    f = dict((k, fn) for k, _, fn in QUANTITIES)[key]
    # a steady error only where both reached a steady state (succeeded: in the band
    # for STAY_S at least); a run that enters the band in its last seconds has an
    # "after convergence" window made of the samples that happen to be inside it
    keep = success if key in ("steady_pos_after", "steady_att_after") else \
        (lambda r: bool(r.get("ok")))
    theirs = {r.get("draw"): f(r) for r in prs if keep(r) and f(r) is not None}
    pairs = [(f(r), theirs[r.get("draw")]) for r in rs
             if keep(r) and f(r) is not None and r.get("draw") in theirs]
    if not pairs:
        return None, None, 0
    a, b = np.array(pairs, dtype=float).T
    return float(np.median(a)), float(np.median(b)), len(pairs)


def targets(rows) -> list[dict]:
    """The robust law's targets, per robust_ptnftsmc group of the sweep, measured:
    R1 success, R2 T_conv/Tc (against the planned Tc), R3 steady RMS, R4 TV
    against PTNFTSMC with 'sign' on the same draws, R5 better than each paper law
    on each figure (where not, the row says so). Each a dict: id, group, target,
    measured, verdict (met / not met / no data), note."""
    groups = by_controller(rows)
    rob = {g: rs for g, rs in groups.items() if g.split(" ")[0] == ROBUST}
    paper = {g: rs for g, rs in groups.items() if g in PAPER_ORDER}
    out = []

    def add(cid, g, target, measured, verdict, note=""):
        out.append({"id": cid, "group": g, "target": target, "measured": measured,
                    "verdict": verdict, "note": note})
    for g, rs in rob.items():
        n = len(rs)
        k = sum(success(r) for r in rs)
        add("R1", g, f">= {TARGET_SUCCESS:.0%} of runs converge to the ball and stay there "
            f"(>= {STAY_S:g} s, within the run)", f"{k}/{n} = {k / n:.1%}",
            MET if k / n >= TARGET_SUCCESS else NOT_MET)
        rel = [t_conv_rel(r) for r in rs if r.get("ok")]
        rel = [x for x in rel if x is not None]
        src = {tc_of(r)[1] for r in rs}
        lo, hi = TARGET_TCONV
        if rel:
            fin = np.array([x for x in rel if math.isfinite(x)])
            inside = int(((fin >= lo) & (fin <= hi)).sum())
            q = np.quantile(fin, [0.0, 0.05, 0.5, 0.95, 1.0]) if fin.size else [math.nan] * 5
            meas = (f"{inside}/{len(rel)} in [{lo:g}, {hi:g}]; min {q[0]:.3g}, p05 {q[1]:.3g}, "
                    f"median {q[2]:.3g}, p95 {q[3]:.3g}, max {q[4]:.3g}"
                    + (f"; {len(rel) - fin.size} never" if len(rel) > fin.size else ""))
            add("R2", g, f"T_conv/Tc within [{lo:g}, {hi:g}] (Tc: {', '.join(sorted(src))})",
                meas, MET if inside / len(rel) >= TARGET_SUCCESS else NOT_MET,
                f"judged like R1: >= {TARGET_SUCCESS:.0%} of the runs in the range")
        else:
            add("R2", g, f"T_conv/Tc within [{lo:g}, {hi:g}]", "—", NO_DATA)
        for cid, key, lim, unit in (("R3a", "steady_pos_after", TARGET_POS_RMS, "m"),
                                    ("R3b", "steady_att_after", TARGET_ATT_RMS, "rad")):
            q = quantiles([dict((kk, fn) for kk, _, fn in QUANTITIES)[key](r) for r in rs])
            if q["median"] is None:
                add(cid, g, f"steady RMS <= {lim:g} {unit}", "—", NO_DATA)
                continue
            add(cid, g, f"steady RMS <= {lim:g} {unit} (median over the runs, from "
                "convergence to the end, true state)",
                f"median {q['median']:.3g}, p95 {q['p95']:.3g}, max {q['max']:.3g} {unit}",
                MET if q["median"] <= lim else NOT_MET,
                "p95 within too" if q["p95"] <= lim else f"p95 above {lim:g} {unit}")
        pt = {r.get("draw"): r for r in paper.get("ptnftsmc", []) if r.get("ok")}
        tv = dict((kk, fn) for kk, _, fn in QUANTITIES)["chattering"]
        ratios = [tv(r) / tv(pt[r.get("draw")]) for r in rs
                  if r.get("ok") and r.get("draw") in pt and tv(r) is not None
                  and tv(pt[r.get("draw")])]
        if ratios:
            q = np.quantile(ratios, [0.5, 0.95, 1.0])
            add("R4", g, f"TV of the thruster forces per s <= {TARGET_TV_RATIO:g} x PTNFTSMC "
                "('sign') on the same draws (median of the per-draw ratio)",
                f"median {q[0]:.3g}, p95 {q[1]:.3g}, max {q[2]:.3g} ({len(ratios)} pairs)",
                MET if q[0] <= TARGET_TV_RATIO else NOT_MET,
                "every pair within too" if q[2] <= TARGET_TV_RATIO else
                f"{sum(x > TARGET_TV_RATIO for x in ratios)} pair(s) above")
        else:
            add("R4", g, f"TV <= {TARGET_TV_RATIO:g} x PTNFTSMC", "—", NO_DATA,
                "needs PTNFTSMC on the same draws")
        for p, prs in paper.items():
            worse, few = [], []
            for key, what, unit, lower in _COMPARE:
                if key == "success":
                    a, b, n = _median_of(rs, key), _median_of(prs, key), len(rs)
                else:
                    # on the draws where both have the figure (a steady error exists only
                    # for a run that converged: the paper laws' few converged runs are not
                    # compared with all of ours)
                    a, b, n = _paired_medians(rs, prs, key)
                if a is None or b is None:
                    continue
                if (a > b) if lower else (a < b):
                    worse.append(f"{what}: {a:.3g} vs {b:.3g} {unit}".rstrip()
                                 + (f" (on the {n} draws both succeeded)"
                                    if key in ("steady_pos_after", "steady_att_after") else ""))
                if n < 10:
                    few.append(f"{what}: compared on {n} draw(s) only")
            add("R5", g, f"better than {p.upper()} on each figure",
                "better on every figure" if not worse else "; ".join(worse),
                MET if not worse else NOT_MET, "; ".join(few))
    return out
