"""The Monte Carlo report of one or more sweep folders
(``rov-analyze --montecarlo DIR``): montecarlo.md, the ECDF and histogram
figures and montecarlo.json (analysis/montecarlo.py's docstring lists what
they hold)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .montecarlo import (QUANTITIES, STAY_S, TOOL, by_controller, read_results, summarise,
                         worst)
from .sweep_claims import claims, targets
from .text import fmt, json_safe, md_table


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
        fig, axs = plt.subplots(3, 3, figsize=(15, 11))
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
def _name(g: str) -> str:
    """A group's name for the report: the controller upper-cased, its point as is."""
    c, _, rest = g.partition(" ")
    return c.upper() + (" " + rest if rest else "")


def _fmt(v, nd=3):
    """A summary value: inf (never converged) -> "never"."""
    return fmt(v, nd, missing="—", infinite="never", scientific=False)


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
    tg = targets(rows)
    figs = figures(rows, out) if figures_too and rows else []
    L = [f"# Monte Carlo report: {len(rows)} runs", "",
         f"Made by `{TOOL}` from {', '.join(f'`{f}/results.jsonl`' for f in folders)} (the "
         "metrics each run's worker computed with rov-analyze's code; no bag read). A run "
         f"succeeds when it ends without an error and its pose has converged into the ball "
         f"(||e_xyz|| <= band_pos, the geodesic attitude error <= band_att; not the per-axis "
         f"box) and stayed there to the end, for at least {STAY_S:g} s; T_conv is the time it "
         f"entered the ball for good. T_conv/Tc is taken against the Tc "
         "the controller planned the run with where the run records it (robust_ptnftsmc: "
         "'planned'), else the configured Tc ('configured'); the table says which. Errors as "
         "rov-analyze measures them (on the ground truth when the run has a sensing model).", ""]
    L += ["## Per controller", ""]
    hdr = ["controller", "runs", "ok", "success", "success rate", "Tc configured (s)",
           "Tc divided by", "planned Tc (s): p05 / median / p95 / max"]

    def _planned(s):
        q = s["tc_planned"]
        return "—" if q["median"] is None else " / ".join(
            _fmt(q[k]) for k in ("p05", "median", "p95", "max"))
    L += md_table(hdr, [[_name(c), s["runs"], s["ok"], s["success"],
                       f"{s['success_rate']:.1%}" if s["success_rate"] is not None else "—",
                       ", ".join(f"{t:g}" for t in s["tc"]) or "—",
                       ", ".join(f"{k} ({v})" for k, v in s["tc_source"].items()) or "—",
                       _planned(s)] for c, s in summ.items()])
    L.append("")
    if tg:
        L += ["## The robust law's targets (robust_ptnftsmc)", "",
              "Each target of the issue, measured on these runs; R5 compares medians (success "
              "rate: higher is better; the rest: lower is better) and lists every figure on "
              "which robust_ptnftsmc is not better (docs/controllers.md says why). The steady "
              "RMS is over the runs that converged, from their convergence to the end.", ""]
        L += md_table(["", "group", "target", "measured", "verdict", "note"],
                    [[t["id"], _name(t["group"]), t["target"], t["measured"],
                      f"**{t['verdict']}**", t["note"]] for t in tg])
        L.append("")
    L += ["## Distributions (5 %, median, 95 %, max; 'never' = runs that never converged)", ""]
    for key, label, _f in QUANTITIES:
        L += [f"**{label}**", ""]
        L += md_table(["controller", "n", "p05", "median", "p95", "max", "never"],
                    [[_name(c), q["n"], _fmt(q["p05"]), _fmt(q["median"]), _fmt(q["p95"]),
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
        L += md_table(["run id", "label", "controller", "seed", "value", "ok", "re-run"],
                    [[r["run_id"], r["label"], r["controller"].upper(), r.get("seed", "—"),
                      _fmt(f(r)), "yes" if r.get("ok") else "FAILED: " + r.get("message", ""),
                      f"`rov-bringup run --from-sweep {r['_folder']} {r['run_id']}`"]
                     for r in worst(rows, key)])
        L.append("")
    L += ["## The paper's claims over the distributions", "",
          "Verdicts as in rov-analyze's report: **reproduced** — the runs needed are here and "
          "the criterion holds; **not reproduced** — they are here and it fails; **not "
          "comparable** — the runs or quantities needed are missing.", ""]
    L += md_table(["", "claim", "measured", "verdict", "why"],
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
    doc = {"runs": len(rows), "summary": summ, "claims": cl, "targets": tg,
           "worst": {k: [{"run_id": r["run_id"], "label": r["label"], "seed": r.get("seed"),
                          "value": f(r)} for r in worst(rows, k)] for k, _, f in QUANTITIES}}
    js.write_text(json.dumps(json_safe(doc, "never"), indent=1, allow_nan=False))
    return {"files": {"report": md, "json": js}, "figures": figs, "summary": summ, "claims": cl,
            "targets": tg, "rows": rows}
