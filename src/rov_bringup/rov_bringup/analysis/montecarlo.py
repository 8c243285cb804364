"""The Monte Carlo report of a sweep's results (``rov-analyze --montecarlo DIR``).

Input: the ``results.jsonl`` a sweep writes (one line per run, with the
run's metrics computed where it ran by ``metrics.run_metrics``, its seed
and its drawn values; rov_bringup/montecarlo.py). No bag is read. Output,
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

Success of a run: it ended without an error and every DOF converged into
its band by the start of the last third of the run and stayed there
(``convergence_s.all`` <= ``last_third.from_s``; bands as in the run's
metrics, ``Settings``). The errors are what rov-analyze measures from a bag:
the simulator's exact state when the run has a sensing model
(/rov/ground_truth), else the odometry.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .claims import ABOUT, MARGIN_S, NOT_COMPARABLE, NOT_REPRODUCED, REPRODUCED, STEADY_S, judge

TOOL = "rov-analyze --montecarlo"
PAPER_ORDER = ["ptnftsmc", "nftsmc", "ftsmc", "ptsmc"]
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
    """T_conv (s, latest DOF); inf = never; None without metrics."""
    m = r.get("metrics")
    if m is None:
        return None
    c = metric(m, ("convergence_s", "all"))
    return math.inf if c is None else c


def t_conv_rel(r):
    """T_conv / Tc for a controller with a Tc (inf = never), None for one without."""
    c = t_conv_s(r)
    if c is None or not r.get("tc"):
        return None
    return c / r["tc"]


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
    ("t_conv", "T_conv, all DOFs (s)", t_conv_s),
    ("steady_error", "steady error: RMS ||e_xyz||, last third (m)",
     lambda r: metric(r.get("metrics"), ("last_third", "rms", "position_norm"))),
    ("peak_thrust", "peak thrust (N): per thruster, else |force| commanded", peak_thrust),
    ("saturation", "time in saturation (s): actuators, else the |tau| bound", saturation_s),
    ("chattering", "chattering: TV of force per s (N/s)",
     lambda r: metric(r.get("metrics"), ("chattering", "tv_per_s_force_sum"))),
)


def success(r) -> bool:
    """Ended without an error, and every DOF converged by the start of the
    last third and stayed in its band to the end (a run that enters the band
    in its last seconds does not count)."""
    m = r.get("metrics")
    c = metric(m, ("convergence_s", "all"))
    t_late = metric(m, ("last_third", "from_s"))
    return bool(r.get("ok")) and c is not None and t_late is not None and c <= t_late


def read_results(folder) -> list[dict]:
    p = Path(folder) / "results.jsonl"
    if not p.is_file():
        raise FileNotFoundError(f"{folder}: no results.jsonl (not the output folder of a sweep)")
    rows = [json.loads(x) for x in p.read_text().splitlines() if x.strip()]
    return sorted(rows, key=lambda r: r["run_id"])


def _order(names):
    return sorted(names, key=lambda n: (PAPER_ORDER.index(n) if n in PAPER_ORDER else 99, n))


def by_controller(rows) -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault(r["controller"], []).append(r)
    return {k: out[k] for k in _order(out)}


def _quantiles(vals):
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
        out[ctrl] = {"runs": n, "ok": ok, "success": succ, "success_rate": succ / n if n else None,
                     "tc": sorted({r.get("tc") for r in rs if r.get("tc")}),
                     "quantities": {k: _quantiles([f(r) for r in rs]) for k, _, f in QUANTITIES}}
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


# ---- claims -----------------------------------------------------------------------
def _claim(cid, text, criterion, verdict, measured, why):
    return {"id": cid, "claim": text, "criterion": criterion, "verdict": verdict,
            "measured": measured, "why": why}


def claims(rows) -> list[dict]:
    """The paper's claims that a distribution can be held against, judged over
    every run of the sweep (the criteria of analysis/claims.py, per run)."""
    groups = by_controller(rows)
    out = []
    text = ("PTNFTSMC: every DOF converges in about Tc, whatever the conditions (the predefined-"
            "time property, Fig. 3), here under the sweep's drawn conditions.")
    crit = (f"Every PTNFTSMC run ends without error and its convergence time (latest DOF) is at "
            f"most {1 + ABOUT:.2f} x Tc (analysis/claims.py 'about', upper end; a run shorter "
            f"than {1 + ABOUT:.2f} Tc + {MARGIN_S:g} s decides only a convergence already past it).")
    pt = [r for r in groups.get("ptnftsmc", []) if r.get("tc")]
    if not pt:
        out.append(_claim("MC1", text, crit, NOT_COMPARABLE, "—", "no PTNFTSMC run with a Tc"))
    else:
        bad, open_ = [], []
        for r in pt:
            if not r.get("ok"):
                bad.append(r)
                continue
            c = metric(r["metrics"], ("convergence_s", "all"))
            j = judge(c, metric(r["metrics"], ("duration_s",)) or 0.0, 0.0, (1 + ABOUT) * r["tc"])
            (bad if j == "out" else open_ if j == "open" else []).append(r)
        rel = [t_conv_rel(r) for r in pt if r.get("ok")]
        fin = [v for v in rel if v is not None and math.isfinite(v)]
        meas = (f"{len(pt)} runs; T_conv/Tc median {np.median(fin):.3g}, max {max(fin):.3g}"
                if fin else f"{len(pt)} runs; none converged")
        meas += f"; {len(rel) - len(fin)} never converged" if len(rel) > len(fin) else ""
        if bad:
            out.append(_claim("MC1", text, crit, NOT_REPRODUCED, meas,
                              f"{len(bad)} of {len(pt)} runs failed or exceeded {1 + ABOUT:.2f} Tc "
                              f"(e.g. run {bad[0]['run_id']}, seed {bad[0].get('seed')})"))
        elif open_:
            out.append(_claim("MC1", text, crit, NOT_COMPARABLE, meas,
                              f"{len(open_)} run(s) too short to decide (run "
                              f"{open_[0]['run_id']} lasts "
                              f"{metric(open_[0]['metrics'], ('duration_s',)):.3g} s)"))
        else:
            out.append(_claim("MC1", text, crit, REPRODUCED, meas,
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
            out.append(_claim(cid, text, crit, NOT_COMPARABLE, "—",
                              "needs NFTSMC and another controller with the quantity measured"))
            continue
        short = [r for r in rows if (metric(r.get("metrics"), ("duration_s",)) or 0) < STEADY_S]
        meas = ", ".join(f"{c.upper()} {v:.3g}" for c, v in med.items())
        if short:
            out.append(_claim(cid, text, crit, NOT_COMPARABLE, meas,
                              f"{len(short)} run(s) shorter than {STEADY_S:g} s: no steady state"))
            continue
        top = max(med, key=med.get)
        out.append(_claim(cid, text, crit, REPRODUCED if top == "nftsmc" else NOT_REPRODUCED,
                          meas, "NFTSMC's is the largest" if top == "nftsmc"
                          else f"{top.upper()}'s is larger"))
    return out


# ---- figures ----------------------------------------------------------------------
def _plt():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def figures(rows, out: Path) -> list[tuple[str, Path]]:
    plt = _plt()
    groups = by_controller(rows)
    made = []
    for kind in ("ecdf", "hist"):
        fig, axs = plt.subplots(2, 4, figsize=(17, 7.5))
        for ax, (key, label, f) in zip(axs.flat, QUANTITIES):
            drawn = False
            for ctrl, rs in groups.items():
                v = np.array([f(r) for r in rs if r.get("ok") and f(r) is not None], float)
                never = int(np.isinf(v).sum())
                v = v[np.isfinite(v)]
                if v.size == 0:
                    continue
                name = f"{ctrl.upper()} (n={v.size}" + (f", {never} never)" if never else ")")
                if kind == "ecdf":
                    # the share of all the controller's runs at or below x: a run that
                    # never converged keeps the curve below 1
                    xs = np.concatenate([[v.min()], np.sort(v)])
                    ys = np.arange(0, xs.size) / (xs.size - 1 + never)
                    ax.step(xs, ys, where="post", label=name)
                else:
                    ax.hist(v, bins=min(30, max(5, v.size // 5)), alpha=0.5, label=name)
                drawn = True
            lo_hi = [f(r) for r in rows if r.get("ok") and f(r) is not None]
            lo_hi = [x for x in lo_hi if math.isfinite(x)]
            if kind == "ecdf" and lo_hi and min(lo_hi) > 0 and max(lo_hi) > 100 * min(lo_hi):
                ax.set_xscale("log")   # e.g. the peak thrust of four laws spans decades
            ax.set_xlabel(label, fontsize=8)
            ax.set_ylabel("share of runs ≤ x" if kind == "ecdf" else "runs", fontsize=8)
            ax.grid(alpha=0.3)
            if drawn:
                ax.legend(fontsize=7)
        for ax in list(axs.flat)[len(QUANTITIES):-1]:
            ax.axis("off")
        ax = axs.flat[-1]
        summ = summarise(rows)
        names = list(summ)
        ax.bar(range(len(names)), [summ[n]["success_rate"] or 0.0 for n in names])
        ax.set_xticks(range(len(names)), [n.upper() for n in names], fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("success rate", fontsize=8)
        ax.grid(alpha=0.3, axis="y")
        fig.suptitle(f"Monte Carlo: {len(rows)} runs, "
                     + ("empirical CDFs" if kind == "ecdf" else "histograms"))
        fig.tight_layout()
        p = out / f"montecarlo_{kind}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(("Empirical CDFs per controller" if kind == "ecdf" else
                     "Histograms per controller", p))
    return made


# ---- the report -------------------------------------------------------------------
def _fmt(v, nd=3):
    if v is None:
        return "—"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return f"{v:.{nd}g}" if isinstance(v, float) else str(v)


def _table(header, rows):
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
    return (["| " + " | ".join(esc(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
            + ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows])


def _clean(v):
    """inf (never converged) -> "never", for strict JSON."""
    if isinstance(v, float) and not math.isfinite(v):
        return "never"
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def report(folders, out, figures_too: bool = True) -> dict:
    """The report of one or more sweep folders -> {"files": ..., "summary": ..., "claims": ...}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for f in folders:
        for r in read_results(f):
            r["_folder"] = str(f)
            rows.append(r)
    summ = summarise(rows)
    cl = claims(rows)
    figs = figures(rows, out) if figures_too and rows else []
    L = [f"# Monte Carlo report: {len(rows)} runs", "",
         f"Made by `{TOOL}` from {', '.join(f'`{f}/results.jsonl`' for f in folders)} (the "
         "metrics each run's worker computed with rov-analyze's code; no bag read). A run "
         "succeeds when it ends without an error and every DOF has converged into its band by "
         "the start of the last third of the run and stayed there. Errors as rov-analyze "
         "measures them (on the ground truth when the run has a sensing model).", ""]
    L += ["## Per controller", ""]
    hdr = ["controller", "runs", "ok", "success", "success rate", "Tc (s)"]
    L += _table(hdr, [[c.upper(), s["runs"], s["ok"], s["success"],
                       f"{s['success_rate']:.1%}" if s["success_rate"] is not None else "—",
                       ", ".join(f"{t:g}" for t in s["tc"]) or "—"] for c, s in summ.items()])
    L.append("")
    L += ["## Distributions (5 %, median, 95 %, max; 'never' = runs that never converged)", ""]
    for key, label, _f in QUANTITIES:
        L += [f"**{label}**", ""]
        L += _table(["controller", "n", "p05", "median", "p95", "max", "never"],
                    [[c.upper(), q["n"], _fmt(q["p05"]), _fmt(q["median"]), _fmt(q["p95"]),
                      _fmt(q["max"]), q["never"]]
                     for c, s in summ.items() for q in [s["quantities"][key]]])
        L.append("")
    L += ["## Worst runs", "",
          "Each re-runs alone, bit-identically, with `rov-bringup run --from-sweep DIR RUN_ID` "
          "(a bag included).", ""]
    for key, label in (("t_conv", "slowest convergence (s)"), ("steady_error", "largest steady error"),
                       ("peak_thrust", "largest peak thrust")):
        f = dict((k, fn) for k, _, fn in QUANTITIES)[key]
        L += [f"**{label}**", ""]
        L += _table(["run id", "label", "controller", "seed", "value", "ok", "re-run"],
                    [[r["run_id"], r["label"], r["controller"].upper(), r.get("seed", "—"),
                      _fmt(f(r)), "yes" if r.get("ok") else "FAILED: " + r.get("message", ""),
                      f"`rov-bringup run --from-sweep {r['_folder']} {r['run_id']}`"]
                     for r in worst(rows, key)])
        L.append("")
    L += ["## The paper's claims over the distributions", "",
          "Verdicts as in rov-analyze's report: **reproduced** — the runs needed are here and "
          "the criterion holds; **not reproduced** — they are here and it fails; **not "
          "comparable** — the runs or quantities needed are missing.", ""]
    L += _table(["", "claim", "measured", "verdict", "why"],
                [[c["id"], c["claim"], c["measured"], f"**{c['verdict']}**", c["why"]]
                 for c in cl])
    L += ["", "Criteria:", ""] + [f"- {c['id']}: {c['criterion']}" for c in cl] + [""]
    if figs:
        L += ["## Figures", ""]
        for cap, p in figs:
            L += [f"**{cap}**", "", f"![{cap}]({p.name})", ""]
    md = out / "montecarlo.md"
    md.write_text("\n".join(L) + "\n", encoding="utf-8")
    js = out / "montecarlo.json"
    js.write_text(json.dumps(_clean({"runs": len(rows), "summary": summ, "claims": cl,
                              "worst": {k: [{"run_id": r["run_id"], "label": r["label"],
                                             "seed": r.get("seed"), "value": f(r)}
                                            for r in worst(rows, k)]
                                        for k, _, f in QUANTITIES}}),
                             indent=1, allow_nan=False))
    return {"files": {"report": md, "json": js}, "figures": figs, "summary": summ, "claims": cl,
            "rows": rows}
