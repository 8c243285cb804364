"""The paper's claims, held against measured metrics.

The claims are copied from the project's reading notes of Yu et al. 2022
(Section IV-C, "Claims the paper makes"); the paper gives them in words and
figures only, so each needs a criterion, written here once and printed in the
report next to the verdict. Verdicts: "reproduced", "not reproduced" (the
runs needed are present and the criterion fails), "not comparable" (the runs
needed are not present, or a needed quantity could not be measured).

Criteria (the numbers in them are this project's reading of the paper's
"about"):
- "about T" for a time read off the paper's plots: within +-20 % of T, except
  FTSMC's "about 3 s" (+-50 %, the band of its "smaller range" is not given)
  and "about 40 s" (+-25 %);
- "two orders of magnitude": a ratio between 10^1.5 and 10^2.5;
- "near 55 s": within 50..60 s;
- "large control peak in the first 0.3 s": the largest force in [0, 0.3] s is
  at least twice the largest force after 1 s, and the largest such early peak
  among the compared controllers;
- "chatters": after convergence, the part of a wrench component above the
  stated frequency (f_hf) has an RMS of at least 1 % of that component's RMS
  (a power share would be dominated by the slow, large tracking command: 0.5 N
  of 200 Hz switching on a 50 N sinusoid is 0.02 % of the power but 1.4 % in
  RMS, and clearly visible in a plot like Fig. 8);
- "strongest chattering": the largest total variation per second, summed
  over the force axes and over the moment axes, both.

A run too short to show what a claim is about (shorter than the upper end of
the claim's range plus MARGIN_S, or than 20 s for claims about the steady
state, 59 s for "near 55 s") makes the claim "not comparable": a 2 s run
cannot refute a 14 s convergence time. The one exception is a convergence
time already past the range (or no convergence by then): a measured
convergence time is a lower bound of what a longer run would give, so that
outcome is final ("not reproduced"); see ``judge``.
"""
from __future__ import annotations

import math

from .groups import group_runs
from .metrics import DOFS, FORCE_AXES
from .text import fmt

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_COMPARABLE = "not comparable"

ABOUT = 0.20           # "about T": +-20 %
FTSMC_EARLY = 3.0      # s
FTSMC_EARLY_TOL = 0.5
FTSMC_LATE = 40.0      # s
FTSMC_LATE_TOL = 0.25
PTSMC_T = 14.0         # s, for Tc = 10 s
ORDERS_LO, ORDERS_HI = 10 ** 1.5, 10 ** 2.5
NEAR_55 = (50.0, 60.0)
PEAK_WINDOW = 0.3      # s
PEAK_FACTOR = 2.0
CHATTER_REL_RMS = 0.01
MARGIN_S = 1.0         # s a run must last beyond the latest time a claim allows
STEADY_S = 20.0        # s a run must last for claims about the steady state


def judge(c, duration, lo, hi):
    """'in', 'out' or 'open': a convergence time c (None = never) measured in
    a run of the given duration, against the range [lo, hi].

    A convergence time measured in a run is a lower bound of what a longer run
    would give (the error may still leave the band later), and 'never' means
    'later than the run's end'. So a run shorter than hi + MARGIN_S decides
    only when that lower bound is already past hi ('out'); otherwise it is
    'open' (not comparable)."""
    bound = c if c is not None else duration
    long_enough = duration >= hi + MARGIN_S
    if bound > hi:
        return "out"
    if not long_enough:
        return "open"
    return "in" if (c is not None and lo <= c) else "out"


def _too_short(rs, need_s):
    """The note for runs shorter than need_s, or None."""
    short = [r for r in rs if r.duration < need_s]
    if not short:
        return None
    return ("run(s) too short for this claim: " + ", ".join(f"{r.label} lasts {r.duration:.3g} s"
                                                          for r in short)
            + f" (needs at least {need_s:.3g} s)")


def _fmt(v, unit="", nd=3):
    """A measured value in a claim's sentence: None is "never" for a time, else "n/a"."""
    return fmt(v, nd, unit, missing="never" if unit == "s" else "n/a", infinite="n/a",
               scientific=False)


def make_claim(cid, text, criterion, verdict, measured, why):
    """One judged claim as the reports list it."""
    return {"id": cid, "claim": text, "criterion": criterion, "verdict": verdict,
            "measured": measured, "why": why}


def _comparison_group(runs):
    """The runs of the first group comparing controllers (suite C), or None."""
    for g in group_runs(runs):
        if g.kind == "controllers":
            return g.runs
    return None


def _preferred(runs, kind):
    """The runs of the groups of that kind (suite A for 'initial_states', B
    for 'tc'), so that runs of other experiments do not join in; all runs if
    there is no such group."""
    rs = [r for g in group_runs(runs) if g.kind == kind for r in g.runs]
    return rs or runs


def _by_controller(rs, name):
    return [r for r in rs if (r.controller or "").lower() == name]


def _eq(a, b, tol=1e-9):
    return a is not None and b is not None and abs(a - b) <= tol


def ftsmc_estimate(gains: dict):
    """Eq. (38): T = 2/(p - 1) + 2/(1 - q), from the run's recorded gains."""
    try:
        p, q = float(gains["p"]), float(gains["q"])
    except (KeyError, TypeError, ValueError):
        return None
    if p <= 1 or not 0 < q < 1:
        return None
    return 2.0 / (p - 1.0) + 2.0 / (1.0 - q)


def evaluate(runs, M: dict, settings) -> list[dict]:
    """All claims; M maps id(run) -> its metrics (metrics.run_metrics)."""
    out = []
    out.append(_c1_initial_states(runs, M, settings))
    out.append(_c1_sweep(runs, M))
    comp = _comparison_group(runs)
    out.append(_c2_ptsmc(runs, comp, M))
    out.extend(_c3_ftsmc(runs, comp, M))
    out.extend(_c4_nftsmc(runs, comp, M, settings))
    out.append(_c5_chatter(runs, comp, M, settings))
    return out


# ---- PTNFTSMC ----------------------------------------------------------------

def _c1_initial_states(runs, M, s):
    text = "PTNFTSMC: every DOF converges in about Tc from every initial state (Fig. 3)."
    crit = (f"At one Tc, at least two PTNFTSMC runs from different initial states; every DOF's "
            f"convergence time (band {s.band_pos} m / {s.band_att} rad) within "
            f"{1 - ABOUT:.2f}..{1 + ABOUT:.2f} x Tc in every run (DOFs that start inside the band "
            "are left out).")
    pt = [r for r in _by_controller(_preferred(runs, "initial_states"), "ptnftsmc") if r.tc]
    by_tc: dict = {}
    for r in pt:
        by_tc.setdefault(r.tc, []).append(r)
    best = None
    for tc, rs in by_tc.items():
        x0s = {tuple(r.initial_state or ()) for r in rs}
        if len(x0s) >= 2 and (best is None or len(rs) > len(best[1])):
            best = (tc, rs)
    if best is None:
        return make_claim("C1a", text, crit, NOT_COMPARABLE, "—",
                      "no Tc with PTNFTSMC runs from two or more initial states (suite A)")
    tc, rs = best
    lo, hi = (1 - ABOUT) * tc, (1 + ABOUT) * tc
    bad, open_, lines, worst = [], [], [], (math.inf, -math.inf)
    for r in rs:
        m = M[id(r)]
        parts = []
        for d in DOFS:
            band = s.band(d)
            e0 = m["initial_error"][d]
            if e0 is not None and abs(e0) <= band:
                parts.append(f"{d} –")
                continue
            c = m["convergence_s"][d]
            rt = None if c is None else c / tc
            parts.append(f"{d} {_fmt(rt)}")
            j = judge(c, r.duration, lo, hi)
            if j == "out":
                bad.append(f"{r.label} {d}: {_fmt(c, 's')}")
            elif j == "open":
                open_.append(r)
            if rt is not None:
                worst = (min(worst[0], rt), max(worst[1], rt))
        lines.append(f"{r.label}: t/Tc = " + ", ".join(parts))
    measured = (f"Tc = {tc:g} s, {len(rs)} runs; t/Tc range {_fmt(worst[0])}..{_fmt(worst[1])}. "
                + "; ".join(lines))
    if bad:
        return make_claim("C1a", text, crit, NOT_REPRODUCED, measured,
                      f"{len(bad)} DOF(s) outside the range: " + ", ".join(bad[:8])
                      + (" …" if len(bad) > 8 else ""))
    if open_:
        return make_claim("C1a", text, crit, NOT_COMPARABLE, measured,
                      _too_short(open_, hi + MARGIN_S))
    return make_claim("C1a", text, crit, REPRODUCED, measured,
                  "every DOF of every initial state converged within the range")


def _c1_sweep(runs, M):
    text = "PTNFTSMC: the convergence time follows Tc across the sweep (Figs. 4, 5)."
    crit = (f"From one initial state, PTNFTSMC runs at two or more Tc; each run's convergence "
            f"time (latest DOF) within {1 - ABOUT:.2f}..{1 + ABOUT:.2f} x Tc. The least-squares "
            "slope of t_conv against Tc (through the origin) is reported.")
    pt = [r for r in _by_controller(_preferred(runs, "tc"), "ptnftsmc") if r.tc]
    by_x0: dict = {}
    for r in pt:
        by_x0.setdefault(tuple(r.initial_state or ()), []).append(r)
    best = None
    for x0, rs in by_x0.items():
        if len({r.tc for r in rs}) >= 2 and (best is None or len({r.tc for r in rs}) > len({r.tc for r in best})):
            best = rs
    if best is None:
        return make_claim("C1b", text, crit, NOT_COMPARABLE, "—",
                      "no initial state with PTNFTSMC runs at two or more Tc (suite B)")
    rs = sorted(best, key=lambda r: r.tc)
    pairs, bad, open_ = [], [], []
    for r in rs:
        c = M[id(r)]["convergence_s"]["all"]
        pairs.append((r.tc, c))
        j = judge(c, r.duration, (1 - ABOUT) * r.tc, (1 + ABOUT) * r.tc)
        if j == "out":
            bad.append(f"Tc = {r.tc:g} s: {_fmt(c, 's')}")
        elif j == "open":
            open_.append(r)
    ok = [(a, b) for a, b in pairs if b is not None]
    slope = (sum(a * b for a, b in ok) / sum(a * a for a, _ in ok)) if ok else None
    measured = ("; ".join(f"Tc {a:g} s → {_fmt(b, 's')}" + (f" ({b / a:.2f} Tc)" if b else "")
                          for a, b in pairs) + f". Slope {_fmt(slope)}.")
    if bad:
        return make_claim("C1b", text, crit, NOT_REPRODUCED, measured,
                      "outside the range: " + ", ".join(bad))
    if open_:
        return make_claim("C1b", text, crit, NOT_COMPARABLE, measured,
                      "run(s) shorter than 1.2 Tc + 1 s: " + ", ".join(
                          f"{r.label} ({r.duration:.3g} s for Tc = {r.tc:g} s)" for r in open_))
    return make_claim("C1b", text, crit, REPRODUCED, measured, "every Tc within the range")


# ---- PTSMC -------------------------------------------------------------------

def _c2_ptsmc(runs, comp, M):
    text = "PTSMC: converges in about 14 s for Tc = 10 s, slower than its own bound (Fig. 7)."
    lo, hi = PTSMC_T * (1 - ABOUT), PTSMC_T * (1 + ABOUT)
    crit = f"A PTSMC run at Tc = 10 s; convergence time (latest DOF) within {lo:g}..{hi:g} s."
    pool = comp if comp else runs
    rs = [r for r in _by_controller(pool, "ptsmc") if _eq(r.tc, 10.0)]
    if not rs:
        return make_claim("C2", text, crit, NOT_COMPARABLE, "—", "no PTSMC run at Tc = 10 s")
    r = rs[0]
    c = M[id(r)]["convergence_s"]["all"]
    measured = f"{r.label}: {_fmt(c, 's')}"
    j = judge(c, r.duration, lo, hi)
    if j == "open":
        return make_claim("C2", text, crit, NOT_COMPARABLE, measured, _too_short([r], hi + MARGIN_S))
    if c is None:
        return make_claim("C2", text, crit, NOT_REPRODUCED, measured,
                      f"PTSMC never stayed within the band in {r.duration:.3g} s")
    if j == "in":
        return make_claim("C2", text, crit, REPRODUCED, measured,
                      f"{c:.3g} s is within {lo:g}..{hi:g} s and above Tc")
    side = "slower than Tc as the paper says, but" if c > 10.0 else "faster than Tc, and"
    return make_claim("C2", text, crit, NOT_REPRODUCED, measured,
                  f"{side} {c:.3g} s instead of about 14 s")


# ---- FTSMC -------------------------------------------------------------------

def _c3_ftsmc(runs, comp, M):
    pool = comp if comp else runs
    rs = _by_controller(pool, "ftsmc")
    out = []
    text_a = ("FTSMC: the estimate of eq. (38) is 8 s, the actual convergence about 3 s "
              "(the estimate is conservative) (Fig. 7).")
    lo, hi = FTSMC_EARLY * (1 - FTSMC_EARLY_TOL), FTSMC_EARLY * (1 + FTSMC_EARLY_TOL)
    crit_a = (f"An FTSMC run; its coarse convergence time (band 10 x the fine one, the paper's "
              f"'smaller range') within {lo:g}..{hi:g} s and below the eq. (38) estimate from its "
              "recorded gains p, q.")
    text_b = "FTSMC: a large control peak within the first 0.3 s (Figs. 7, 8)."
    crit_b = (f"Largest |force| (X, Y, Z) in [0, {PEAK_WINDOW}] s at least {PEAK_FACTOR:g} x the "
              "largest after 1 s, and the largest early force peak among the compared "
              "controllers.")
    lo_c, hi_c = FTSMC_LATE * (1 - FTSMC_LATE_TOL), FTSMC_LATE * (1 + FTSMC_LATE_TOL)
    text_c = "FTSMC: about 40 s to a 'desirable' error (Fig. 7)."
    crit_c = f"FTSMC's convergence time (fine band, latest DOF) within {lo_c:g}..{hi_c:g} s."
    if not rs:
        for cid, t, c in (("C3a", text_a, crit_a), ("C3b", text_b, crit_b), ("C3c", text_c, crit_c)):
            out.append(make_claim(cid, t, c, NOT_COMPARABLE, "—", "no FTSMC run"))
        return out
    r = rs[0]
    m = M[id(r)]
    est = ftsmc_estimate(r.gains)
    coarse = m["coarse_convergence_s"]["all"]
    fine = m["convergence_s"]["all"]
    meas = (f"{r.label}: coarse {_fmt(coarse, 's')}, fine {_fmt(fine, 's')}, eq. (38) estimate "
            f"{_fmt(est, 's')}" + ("" if est is None else f" (p = {r.gains.get('p')}, q = {r.gains.get('q')})"))
    j = judge(coarse, r.duration, lo, hi)
    if j == "open":
        out.append(make_claim("C3a", text_a, crit_a, NOT_COMPARABLE, meas,
                          _too_short([r], hi + MARGIN_S)))
    elif coarse is None:
        out.append(make_claim("C3a", text_a, crit_a, NOT_REPRODUCED, meas,
                          "the error never stayed within the coarse band"))
    elif est is None:
        out.append(make_claim("C3a", text_a, crit_a, NOT_COMPARABLE, meas,
                          "gains p, q not in the run record: no eq. (38) estimate"))
    elif j == "in" and coarse < est:
        out.append(make_claim("C3a", text_a, crit_a, REPRODUCED, meas,
                          f"{coarse:.3g} s within {lo:g}..{hi:g} s, below the {est:.3g} s estimate"))
    else:
        why = []
        if not lo <= coarse <= hi:
            why.append(f"{coarse:.3g} s is outside {lo:g}..{hi:g} s")
        if coarse >= est:
            why.append(f"not below the {est:.3g} s estimate")
        out.append(make_claim("C3a", text_a, crit_a, NOT_REPRODUCED, meas, "; ".join(why)))

    pw = m["peak_tau_windows"]
    short_b = _too_short([r], 1.0 + MARGIN_S)
    if short_b:
        out.append(make_claim("C3b", text_b, crit_b, NOT_COMPARABLE, "—", short_b))
    elif pw is None:
        out.append(make_claim("C3b", text_b, crit_b, NOT_COMPARABLE, "—", "no wrench recorded"))
    else:
        early = max(pw["first_0.3s"][a] or 0.0 for a in FORCE_AXES)
        late = max(pw["after_1s"][a] or 0.0 for a in FORCE_AXES)
        others = []
        for o in (comp or []):
            if o is r or M[id(o)]["peak_tau_windows"] is None:
                continue
            others.append((o.controller.upper(),
                           max(M[id(o)]["peak_tau_windows"]["first_0.3s"][a] or 0.0 for a in FORCE_AXES)))
        meas_b = (f"largest |force| in the first {PEAK_WINDOW} s {_fmt(early, 'N')}, after 1 s "
                  f"{_fmt(late, 'N')}" + ("; early peaks of the others: "
                                          + ", ".join(f"{n} {_fmt(v, 'N')}" for n, v in others)
                                          if others else ""))
        fails = []
        if early < PEAK_FACTOR * late:
            fails.append(f"early peak is {early / late:.2g} x the later one (< {PEAK_FACTOR:g})"
                         if late > 0 else "no force after 1 s to compare")
        if others and early < max(v for _, v in others):
            fails.append("another controller has a larger early peak")
        if fails:
            out.append(make_claim("C3b", text_b, crit_b, NOT_REPRODUCED, meas_b, "; ".join(fails)))
        else:
            out.append(make_claim("C3b", text_b, crit_b, REPRODUCED, meas_b,
                              "a distinct initial peak" + (", the largest of the controllers"
                                                           if others else
                                                           " (no other controller to compare)")))
    meas_c = f"{r.label}: {_fmt(fine, 's')}"
    j = judge(fine, r.duration, lo_c, hi_c)
    if j == "open":
        out.append(make_claim("C3c", text_c, crit_c, NOT_COMPARABLE, meas_c,
                          _too_short([r], hi_c + MARGIN_S)))
    elif j == "in":
        out.append(make_claim("C3c", text_c, crit_c, REPRODUCED, meas_c,
                          f"within {lo_c:g}..{hi_c:g} s"))
    else:
        out.append(make_claim("C3c", text_c, crit_c, NOT_REPRODUCED, meas_c,
                          "never within the band" if fine is None
                          else f"{fine:.3g} s is outside {lo_c:g}..{hi_c:g} s"))
    return out


# ---- NFTSMC ------------------------------------------------------------------

def _c4_nftsmc(runs, comp, M, s):
    out = []
    text_a = ("NFTSMC: the worst accuracy of the four, about two orders of magnitude worse "
              "than PTNFTSMC (Fig. 7).")
    crit_a = (f"In the comparison (suite C), the RMS over the last third of the run of the "
              f"position error norm and of the geodesic attitude error: NFTSMC's is the largest "
              f"of the controllers and NFTSMC / PTNFTSMC lies in {ORDERS_LO:.3g}..{ORDERS_HI:.3g}, "
              "for both.")
    text_b = "NFTSMC: the largest error fluctuation of the four, near 55 s (Fig. 7)."
    crit_b = (f"In the comparison, the largest fluctuation of the position error norm over the "
              f"last third (|‖e_xyz‖ - its centred 2 s moving average|): NFTSMC's is the largest "
              f"of the controllers and occurs within {NEAR_55[0]:g}..{NEAR_55[1]:g} s.")
    text_c = "NFTSMC: the strongest chattering of the four (Fig. 8)."
    crit_c = ("In the comparison, the total variation of the wrench per second after "
              "convergence, summed over X, Y, Z and over K, M, N: NFTSMC's is the largest of the "
              "controllers in both sums.")
    text_d = "NFTSMC: its convergence time depends on the initial state."
    crit_d = ("At least two NFTSMC runs from different initial states; their convergence times "
              "(latest DOF) differ by more than 20 % of their mean.")
    have = comp is not None and _by_controller(comp, "nftsmc") and _by_controller(comp, "ptnftsmc")
    if not have:
        why = "no comparison of controllers with both NFTSMC and PTNFTSMC (suite C)"
        out.append(make_claim("C4a", text_a, crit_a, NOT_COMPARABLE, "—", why))
        out.append(make_claim("C4b", text_b, crit_b, NOT_COMPARABLE, "—", why))
        out.append(make_claim("C4c", text_c, crit_c, NOT_COMPARABLE, "—", why))
    else:
        nf = _by_controller(comp, "nftsmc")[0]
        pt = _by_controller(comp, "ptnftsmc")[0]
        sh = {id(r): M[id(r)]["last_third"] for r in comp}
        # (a)
        parts, fails = [], []
        for key, unit, name in (("position_norm", "m", "position"), ("attitude", "rad", "attitude")):
            vals = {r.controller.upper(): sh[id(r)]["rms"][key] for r in comp}
            vn, vp = sh[id(nf)]["rms"][key], sh[id(pt)]["rms"][key]
            rt = (vn / vp) if (vn is not None and vp) else None
            parts.append(f"{name} RMS: " + ", ".join(f"{k} {_fmt(v, unit)}" for k, v in vals.items())
                         + f"; NFTSMC/PTNFTSMC = {_fmt(rt)}")
            if vn is None or any(v is not None and v > vn for v in vals.values()):
                fails.append(f"NFTSMC is not the worst in {name}")
            if rt is None or not ORDERS_LO <= rt <= ORDERS_HI:
                fails.append(f"{name} ratio {_fmt(rt)} is not about 100")
        meas = "; ".join(parts)
        short = _too_short(comp, STEADY_S)
        if short:
            out.append(make_claim("C4a", text_a, crit_a, NOT_COMPARABLE, meas,
                              short + ": no steady state to compare"))
        else:
            out.append(make_claim("C4a", text_a, crit_a, NOT_REPRODUCED if fails else REPRODUCED,
                              meas, "; ".join(fails) if fails else "worst in both, ratio about 100"))
        # (b)
        vals = {r.controller.upper(): (sh[id(r)]["fluctuation"]["position_norm"]["value"],
                                       sh[id(r)]["fluctuation"]["position_norm"]["t"]) for r in comp}
        vn, tn = vals[nf.controller.upper()]
        meas = ", ".join(f"{k} {_fmt(v, 'm')} at {_fmt(t, 's')}" for k, (v, t) in vals.items())
        short = _too_short(comp, NEAR_55[1] - 1)
        if short:
            out.append(make_claim("C4b", text_b, crit_b, NOT_COMPARABLE, meas,
                              short + " (the paper's runs last 60 s)"))
        else:
            fails = []
            if vn is None or any(v is not None and v > vn for v, _ in vals.values()):
                fails.append("NFTSMC's fluctuation is not the largest")
            if tn is None or not NEAR_55[0] <= tn <= NEAR_55[1]:
                fails.append(f"its largest fluctuation is at {_fmt(tn, 's')}, not near 55 s")
            out.append(make_claim("C4b", text_b, crit_b, NOT_REPRODUCED if fails else REPRODUCED,
                              meas, "; ".join(fails) if fails else "largest, near 55 s"))
        # (c)
        chs = {r.controller.upper(): M[id(r)]["chattering"] for r in comp}
        short = _too_short(comp, STEADY_S)
        if any(c is None for c in chs.values()):
            out.append(make_claim("C4c", text_c, crit_c, NOT_COMPARABLE, "—",
                              "a run of the comparison has no wrench recorded"))
        elif short:
            out.append(make_claim("C4c", text_c, crit_c, NOT_COMPARABLE, "—",
                              short + ": no steady state to compare"))
        else:
            meas = "; ".join(f"{k} {_fmt(c['tv_per_s_force_sum'], 'N/s')}, "
                             f"{_fmt(c['tv_per_s_moment_sum'], 'N m/s')}" for k, c in chs.items())
            cn = chs[nf.controller.upper()]
            fails = []
            for key, name in (("tv_per_s_force_sum", "forces"), ("tv_per_s_moment_sum", "moments")):
                vn = cn[key]
                if vn is None or any(c[key] is not None and c[key] > vn for c in chs.values()):
                    fails.append(f"not the largest in {name}")
            out.append(make_claim("C4c", text_c, crit_c, NOT_REPRODUCED if fails else REPRODUCED,
                              meas, "; ".join(fails) if fails else "largest in forces and moments"))
    # (d)
    nfs = _by_controller(runs, "nftsmc")
    x0s = {tuple(r.initial_state or ()) for r in nfs}
    if len(x0s) < 2:
        out.append(make_claim("C4d", text_d, crit_d, NOT_COMPARABLE,
                          f"{len(nfs)} NFTSMC run(s), {len(x0s)} initial state(s)",
                          "needs NFTSMC runs from two or more initial states (not in the paper's "
                          "suites)"))
    else:
        cs = [M[id(r)]["convergence_s"]["all"] for r in nfs]
        meas = ", ".join(f"{r.label} {_fmt(c, 's')}" for r, c in zip(nfs, cs))
        if any(c is None for c in cs):
            out.append(make_claim("C4d", text_d, crit_d, NOT_COMPARABLE, meas,
                              "a run never converged"))
        else:
            mean = sum(cs) / len(cs)
            spread = (max(cs) - min(cs)) / mean if mean > 0 else 0.0
            out.append(make_claim("C4d", text_d, crit_d,
                              REPRODUCED if spread > 0.2 else NOT_REPRODUCED,
                              meas + f"; spread {spread:.0%} of the mean",
                              "depends on the initial state" if spread > 0.2 else
                              "about the same from every initial state"))
    return out


# ---- PTNFTSMC chattering -------------------------------------------------------

def _c5_chatter(runs, comp, M, s):
    text = ("PTNFTSMC still chatters (no chattering suppression; a saturation function is "
            "the usual remedy) (Fig. 8).")
    crit = (f"After convergence, the part above {s.f_hf:g} Hz of at least one wrench component "
            f"has an RMS of at least {CHATTER_REL_RMS:.0%} of that component's RMS.")
    pool = comp if comp else runs
    rs = [r for r in _by_controller(pool, "ptnftsmc") if M[id(r)]["chattering"] is not None]
    if not rs:
        return make_claim("C5", text, crit, NOT_COMPARABLE, "—", "no PTNFTSMC run with a recorded wrench")
    r = rs[0]
    ch = M[id(r)]["chattering"]
    if M[id(r)]["convergence_s"]["all"] is None or not ch["basis"].startswith("after convergence"):
        return make_claim("C5", text, crit, NOT_COMPARABLE, f"{r.label}: no convergence "
                      f"(all DOFs: {_fmt(M[id(r)]['convergence_s']['all'], 's')})",
                      "the claim is about the command after convergence")
    rel = {a: v for a, v in ch["hf_rms_rel"].items() if v is not None}
    if not rel:
        return make_claim("C5", text, crit, NOT_COMPARABLE, "—",
                      "window too short or sampled too slowly to resolve the frequency")
    a_max = max(rel, key=rel.get)
    meas = (f"{r.label}, window {_fmt(ch['from_s'], 's')}..{_fmt(ch['to_s'], 's')} ({ch['basis']}): "
            f"RMS above {s.f_hf:g} Hz / RMS: " + ", ".join(f"{a} {v:.2%}" for a, v in rel.items())
            + f"; largest {a_max}: {_fmt(ch['hf_rms'][a_max])} "
            + ("N" if a_max in FORCE_AXES else "N m"))
    if rel[a_max] >= CHATTER_REL_RMS:
        return make_claim("C5", text, crit, REPRODUCED, meas,
                      f"{a_max}: high-frequency RMS is {rel[a_max]:.2%} of its RMS")
    return make_claim("C5", text, crit, NOT_REPRODUCED, meas,
                  f"at most {rel[a_max]:.2%} of any component's RMS above {s.f_hf:g} Hz")


__all__ = ["evaluate", "ftsmc_estimate", "REPRODUCED", "NOT_REPRODUCED", "NOT_COMPARABLE"]
