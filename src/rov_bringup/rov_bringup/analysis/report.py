"""The analysis of a batch of bags: metrics.json, metrics.csv, report.md, figures.

``analyse(paths, out, settings)`` is what ``rov-analyze`` runs. The report is
written for a person: what was analysed and what was skipped (and why), the
runs side by side, the paper's claims with a verdict, then the definitions of
every metric and each run's details.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import claims as _claims
from .figures import make_figures
from .groups import group_runs
from .load import load_many
from .text import fmt, json_safe, md_table
from .metrics import (ATT_DOFS, AXES, AXIS_UNIT, DEFINITIONS, DOF_UNIT, DOFS, FORCE_AXES,
                      MOMENT_AXES, POS_DOFS, Settings, run_metrics)

TOOL = "rov-analyze"


@dataclass
class Analysis:
    runs: list
    metrics: dict                       # id(run) -> metrics dict
    skipped: list                       # [(path, reason)]
    claims: list
    figures: list = field(default_factory=list)   # [(caption, path)]
    files: dict = field(default_factory=dict)     # kind -> path
    timings: dict = field(default_factory=dict)   # phase -> s
    settings: Settings = field(default_factory=Settings)

    @property
    def messages_decoded(self) -> int:
        return sum(r.n_decoded for r in self.runs)


def analyse(paths, out, settings: Settings | None = None, figures: bool = True) -> Analysis:
    s = settings or Settings()
    out = Path(out)
    tm = {}
    t0 = time.perf_counter()
    batch = load_many(paths)
    tm["load_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    M = {id(r): run_metrics(r, s) for r in batch.runs}
    cl = _claims.evaluate(batch.runs, M, s) if batch.runs else []
    tm["metrics_s"] = time.perf_counter() - t1
    a = Analysis(batch.runs, M, batch.skipped, cl, settings=s, timings=tm)
    out.mkdir(parents=True, exist_ok=True)
    t2 = time.perf_counter()
    if figures and batch.runs:
        a.figures = make_figures(batch.runs, M, out, band_text(s), _claims.ABOUT)
    tm["figures_s"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    a.files["json"] = write_json(a, out / "metrics.json")
    a.files["csv"] = write_csv(a, out / "metrics.csv")
    a.files["report"] = write_markdown(a, out / "report.md")
    tm["report_s"] = time.perf_counter() - t3
    return a


def band_text(s: Settings) -> str:
    return f"band {s.band_pos:g} m / {s.band_att:g} rad"


# ---- formatting ---------------------------------------------------------------

def fmt_t(v) -> str:
    """A time: None (never came) -> "never"."""
    return fmt(v, missing="never", scientific=False)


def _triple(d: dict, keys, f=fmt) -> str:
    return " / ".join(f(d.get(k)) for k in keys)


# ---- JSON / CSV ----------------------------------------------------------------

def _run_entry(r, m) -> dict:
    return {
        "label": r.label, "path": r.path, "suite": r.suite, "controller": r.controller,
        "tc": r.tc, "initial_state": r.initial_state, "trajectory": r.trajectory,
        "engine": r.engine, "truncated": r.truncated, "messages": r.counts,
        "error_source": r.e_source, "warnings": r.warnings, "node_stats": r.node_stats,
        "gains": r.gains, "metrics": m,
    }


def write_json(a: Analysis, path: Path) -> Path:
    doc = {
        "tool": TOOL,
        "settings": a.settings.to_dict(),
        "runs": [_run_entry(r, a.metrics[id(r)]) for r in a.runs],
        "skipped": [{"path": p, "reason": why} for p, why in a.skipped],
        "claims": a.claims,
        "figures": [{"caption": c, "file": Path(p).name} for c, p in a.figures],
    }
    path.write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def _flatten(prefix, v, out):
    if isinstance(v, dict):
        for k, x in v.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), x, out)
    elif isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            _flatten(f"{prefix}[{i}]", x, out)
    else:
        out.append((prefix, v))


_SUFFIX_UNIT = (("_share", "1"), ("_s", "s"), ("_N", "N"), ("_W", "W"), ("_J", "J"),
                ("_V", "V"))


def unit_of(key: str) -> str:
    """Unit of a flattened metric key (metrics.csv)."""
    last = key.rsplit(".", 1)[-1]
    head = key.split(".", 1)[0]
    if head == "actuators":
        if last in AXIS_UNIT:
            return AXIS_UNIT[last]
        if last == "b_effort_residual":
            return "N, N m"
        for suf, u in _SUFFIX_UNIT:
            if last.endswith(suf):
                return u
        return ""
    if head in ("convergence_s", "coarse_convergence_s", "duration_s", "control_period_s") or \
            last in ("from_s", "to_s", "t", "time_s") or ".t_of_max." in f".{key}.":
        return "s"
    if ".fluctuation." in f".{key}." and last == "value":
        return "m" if ".position_norm." in f".{key}." else "rad"
    if head == "convergence_over_tc" or last in ("fraction",) or \
            any(f".{k}." in f".{key}." for k in ("hf_share", "hf_rms_rel")):
        return "1"
    if head == "control_energy":
        return {"force": "N^2 s", "moment": "(N m)^2 s"}.get(last, "N^2 s + (N m)^2 s")
    if head in ("peak_tau", "peak_tau_windows") or ".hf_rms." in f".{key}.":
        ax = [p for p in key.split(".") if p in AXIS_UNIT]
        return AXIS_UNIT[ax[0]] if ax else ""
    if ".tv_per_s." in f".{key}.":
        ax = [p for p in key.split(".") if p in AXIS_UNIT]
        return (AXIS_UNIT[ax[0]] + "/s") if ax else ""
    if last == "tv_per_s_force_sum":
        return "N/s"
    if last == "tv_per_s_moment_sum":
        return "N m/s"
    if head in ("rms_after_convergence", "max_after_convergence", "initial_error", "last_third"):
        if last in DOF_UNIT:
            return DOF_UNIT[last]
        return {"position_norm": "m", "attitude": "rad"}.get(last, "")
    if head == "iae":
        return {"m": "m s", "rad": "rad s"}[DOF_UNIT.get(last, "rad")]
    return ""


def write_csv(a: Analysis, path: Path) -> Path:
    """One row per (run, metric): tidy, for spreadsheets and pandas."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["label", "suite", "controller", "tc", "metric", "value", "unit", "path"])
        for r in a.runs:
            rows = []
            _flatten("", a.metrics[id(r)], rows)
            for k, v in rows:
                if isinstance(v, str):
                    continue
                if isinstance(v, bool):
                    v = int(v)
                w.writerow([r.label, r.suite, r.controller, "" if r.tc is None else r.tc, k,
                            "" if v is None else v, unit_of(k), r.path])
    return path


# ---- Markdown ------------------------------------------------------------------

def _peak_of(m, axes):
    p = m.get("peak_tau")
    if not p:
        return None, None, None
    best = max(axes, key=lambda a: p[a]["value"] or 0.0)
    return p[best]["value"], p[best]["t"], best


def _side_by_side(runs, M, s: Settings) -> list[str]:
    header = ["metric"] + [r.label for r in runs]
    rows = []

    def row(name, fn):
        rows.append([name] + [fn(r, M[id(r)]) for r in runs])

    row("controller", lambda r, m: r.controller or "?")
    row("Tc [s]", lambda r, m: fmt(r.tc))
    row("initial state η0", lambda r, m: ("[" + ", ".join(f"{v:g}" for v in r.initial_state) + "]")
        if r.initial_state else "—")
    row("duration [s] / samples", lambda r, m: f"{fmt(m['duration_s'])} / {m['samples']}")
    row("convergence x / y / z [s]", lambda r, m: _triple(m["convergence_s"], POS_DOFS, fmt_t))
    row("convergence φ / θ / ψ [s]", lambda r, m: _triple(m["convergence_s"], ATT_DOFS, fmt_t))
    row("convergence, geodesic attitude [s]", lambda r, m: fmt_t(m["convergence_s"]["attitude"]))
    row("**convergence, all DOFs [s]**", lambda r, m: "**" + fmt_t(m["convergence_s"]["all"]) + "**")
    row("convergence, position + geodesic attitude [s]",
        lambda r, m: fmt_t(m["convergence_s"]["pose"]))
    row("convergence / Tc (all DOFs)", lambda r, m: fmt(m["convergence_over_tc"]["all"])
        if m["convergence_over_tc"] else "no Tc")
    row(f"coarse convergence (×{s.coarse_factor:g} band), all [s]",
        lambda r, m: fmt_t(m["coarse_convergence_s"]["all"]))
    row("RMS e after conv. x / y / z [m]", lambda r, m: _triple(m["rms_after_convergence"], POS_DOFS))
    row("RMS e after conv. φ / θ / ψ [rad]", lambda r, m: _triple(m["rms_after_convergence"], ATT_DOFS))
    row("max |e| after conv. x / y / z [m]", lambda r, m: _triple(m["max_after_convergence"], POS_DOFS))
    row("RMS ‖e_xyz‖, last third [m]", lambda r, m: fmt(m["last_third"]["rms"]["position_norm"]))
    row("RMS geodesic attitude error, last third [rad]",
        lambda r, m: fmt(m["last_third"]["rms"]["attitude"]))
    row("max ‖e_xyz‖, last third [m] (at [s])",
        lambda r, m: f"{fmt(m['last_third']['max']['position_norm'])} "
                     f"({fmt(m['last_third']['t_of_max']['position_norm'])})")
    row("largest fluctuation of ‖e_xyz‖, last third [m] (at [s])",
        lambda r, m: f"{fmt(m['last_third']['fluctuation']['position_norm']['value'])} "
                     f"({fmt(m['last_third']['fluctuation']['position_norm']['t'])})")
    row("IAE x / y / z [m s]", lambda r, m: _triple(m["iae"], POS_DOFS))
    row("IAE φ / θ / ψ [rad s]", lambda r, m: _triple(m["iae"], ATT_DOFS))
    row("control energy ∫‖τ‖²dt: force [N² s] / moment [(N m)² s]",
        lambda r, m: f"{fmt(m['control_energy']['force'])} / {fmt(m['control_energy']['moment'])}"
        if m["control_energy"] else "—")

    def peak(r, m, axes, unit):
        v, t, a = _peak_of(m, axes)
        return "—" if v is None else f"{fmt(v)} {unit} ({a} at {fmt(t)} s)"
    row("peak |force|", lambda r, m: peak(r, m, FORCE_AXES, "N"))
    row("peak |moment|", lambda r, m: peak(r, m, MOMENT_AXES, "N m"))
    row("chattering: TV/s of forces (ΣX,Y,Z) [N/s]",
        lambda r, m: fmt(m["chattering"]["tv_per_s_force_sum"]) if m["chattering"] else "—")
    row("chattering: TV/s of moments (ΣK,M,N) [N m/s]",
        lambda r, m: fmt(m["chattering"]["tv_per_s_moment_sum"]) if m["chattering"] else "—")

    def largest(key):
        """Cell: the largest per-axis value of chattering[key], with its axis."""
        def cell(r, m):
            ch = m["chattering"]
            v = {a: x for a, x in ch[key].items() if x is not None} if ch else {}
            if not v:
                return "—"
            a = max(v, key=v.get)
            return f"{v[a]:.2%} ({a})"
        return cell
    row(f"largest power share above {s.f_hf:g} Hz", largest("hf_share"))
    row(f"largest RMS above {s.f_hf:g} Hz / RMS", largest("hf_rms_rel"))
    row("chattering window [s]", lambda r, m: f"{fmt(m['chattering']['from_s'])}–"
                                              f"{fmt(m['chattering']['to_s'])}"
        if m["chattering"] else "—")
    row("time in saturation [s] (share)",
        lambda r, m: f"{fmt(m['saturation']['time_s'])} ({fmt(m['saturation']['fraction'])})"
        if m["saturation"] else "not recorded")
    row("rejected samples (controller)", lambda r, m: fmt(m["rejected_by_controller"]))
    row("rejected (node stats, all nodes)", lambda r, m: fmt(_node_rejected(r.node_stats)))
    row("warnings", lambda r, m: str(len(r.warnings)))
    return md_table(header, rows)


def _pct(v) -> str:
    return "—" if v is None else f"{100 * v:.3g} %"


def _actuators_table(runs, M) -> list[str]:
    """Runs side by side: the actuator figures (runs with an actuator model)."""
    header = ["metric"] + [r.label for r in runs]
    rows = []

    def row(name, fn):
        cells = []
        for r in runs:
            a = M[id(r)]["actuators"]
            try:
                cells.append(fn(a))
            except (KeyError, TypeError):
                cells.append("—")
        rows.append([name] + cells)

    def sat_list(a):
        th = a["thrusters"]
        return ", ".join(f"{n} {_pct(v.get('saturated_share'))}" for n, v in th.items())

    def worst(a, key, f=fmt):
        th = a["thrusters"]
        n = max(th, key=lambda k: th[k].get(key) or 0.0)
        return f"{f(th[n].get(key))} ({n})"

    row("actuator model", lambda a: a["kind"])
    row("supply voltage [V] / time constant [s] / dead band",
        lambda a: f"{fmt(a['voltage_V'])} / {fmt(a['time_constant_s'])} / {fmt(a['dead_band'])}")
    row("thrust limits f_min / f_max [N]", lambda a: f"{fmt(a['f_min_N'])} / {fmt(a['f_max_N'])}")
    row("**reference beyond the envelope [s] (share)**",
        lambda a: f"**{fmt(a['reference']['beyond_envelope_s'])} "
                  f"({_pct(a['reference']['beyond_envelope_share'])})**")
    row("peak |τ_ref| X / Y / Z [N]", lambda a: _triple(a["reference"]["peak"], FORCE_AXES))
    row("peak |τ_ref| K / M / N [N m]", lambda a: _triple(a["reference"]["peak"], MOMENT_AXES))
    row("some thruster saturated [s] (share)",
        lambda a: f"{fmt(a['any_saturated_s'])} ({_pct(a['any_saturated_share'])})")
    row("saturated share per thruster", sat_list)
    row("largest peak |f| [N] (thruster)", lambda a: worst(a, "peak_N"))
    row("largest RMS f [N] (thruster)", lambda a: worst(a, "rms_N"))
    row("electrical power, mean / peak [W] (model)",
        lambda a: f"{fmt(a['power']['mean_W'])} / {fmt(a['power']['peak_W'])}")
    row("energy [J] (model)", lambda a: fmt(a["power"]["energy_J"]))
    row("RMS gap applied − commanded X / Y / Z [N]",
        lambda a: _triple(a["wrench_gap"]["rms"], FORCE_AXES))
    row("RMS gap applied − commanded K / M / N [N m]",
        lambda a: _triple(a["wrench_gap"]["rms"], MOMENT_AXES))
    row("max |B effort − applied|", lambda a: fmt(a["b_effort_residual"]))
    return md_table(header, rows)


def _thruster_rows(a) -> list[str]:
    th = a.get("thrusters") or {}
    rows = [[n, fmt(v.get("saturated_s")), _pct(v.get("saturated_share")),
             _pct(v.get("at_max_share")), _pct(v.get("at_min_share")), fmt(v.get("peak_N")),
             fmt(v.get("rms_N")), fmt(v.get("mean_power_W")), fmt(v.get("peak_power_W"))]
            for n, v in th.items()]
    return md_table(["thruster", "saturated [s]", "share", "at f_max", "at f_min", "peak |f| [N]",
                   "RMS f [N]", "mean P [W]", "peak P [W]"], rows)


def _node_rejected(ns):
    if not isinstance(ns, dict) or not ns:
        return None
    tot, seen = 0, False
    for v in ns.values():
        if isinstance(v, dict) and isinstance(v.get("rejected"), (int, float)):
            tot += v["rejected"]
            seen = True
    return int(tot) if seen else None


def _definitions(s: Settings) -> list[str]:
    subs = {"band_pos": f"{s.band_pos:g}", "band_att": f"{s.band_att:g}",
            "coarse_factor": f"{s.coarse_factor:g}", "coarse_pos": f"{s.band_pos * s.coarse_factor:g}",
            "coarse_att": f"{s.band_att * s.coarse_factor:g}", "f_hf": f"{s.f_hf:g}"}
    return [f"- **{k}**: {v.format(**subs)}" for k, v in DEFINITIONS]


def _run_details(r, m, s: Settings) -> list[str]:
    L = [f"### {r.label}", "", f"- bag: `{r.path}`",
         f"- controller `{r.controller or '?'}`, Tc {fmt(r.tc)} s, trajectory `{r.trajectory or '?'}`, "
         f"engine `{r.engine or '?'}`",
         "- messages read: " + ", ".join(f"{k} {v}" for k, v in r.counts.items()),
         "- Euler-angle errors from: " + "; ".join(f"{d}: {r.e_source.get(d, '?')}" for d in ATT_DOFS)]
    if r.truncated:
        L.append("- **truncated bag**: analysed what was recorded before the cut")
    for w in r.warnings:
        L.append(f"- warning: {w}")
    if r.node_stats:
        L.append("- node stats: " + "; ".join(
            f"{n}: " + (", ".join(f"{k} {v}" for k, v in st.items()) if isinstance(st, dict) else str(st))
            for n, st in r.node_stats.items()))
    L.append("")
    rows = []
    tcr = m["convergence_over_tc"]
    for d in list(DOFS) + ["attitude"]:
        unit = DOF_UNIT.get(d, "rad")
        rows.append([d if d != "attitude" else "attitude (geodesic)", unit,
                     fmt(m["initial_error"][d]), fmt_t(m["convergence_s"][d]),
                     fmt(tcr[d]) if tcr else "—", fmt_t(m["coarse_convergence_s"][d]),
                     fmt(m["rms_after_convergence"][d]), fmt(m["max_after_convergence"][d]),
                     fmt(m["iae"][d])])
    L += md_table(["DOF", "unit", "e(0)", "t_conv [s]", "t_conv/Tc", "coarse t_conv [s]",
                 "RMS after", "max after", "IAE [unit s]"], rows)
    if m["peak_tau"]:
        L.append("")
        ch = m["chattering"]
        rows = []
        for a in AXES:
            pk = m["peak_tau"][a]
            rows.append([a, AXIS_UNIT[a], fmt(pk["value"]), fmt(pk["t"]),
                         fmt(ch["tv_per_s"][a]),
                         "—" if ch["hf_share"][a] is None else f"{ch['hf_share'][a]:.3%}",
                         fmt(ch["hf_rms"][a]),
                         "—" if ch["hf_rms_rel"][a] is None else f"{ch['hf_rms_rel'][a]:.3%}"])
        L += md_table(["axis", "unit", "peak |τ|", "at [s]", "TV/s [unit/s]",
                     f"power > {s.f_hf:g} Hz", f"RMS > {s.f_hf:g} Hz [unit]",
                     f"RMS > {s.f_hf:g} Hz / RMS"], rows)
        L.append("")
        L.append(f"Chattering window {fmt(ch['from_s'])}–{fmt(ch['to_s'])} s: {ch['basis']}.")
    act = m.get("actuators")
    if act:
        L += ["", f"Actuators ({act['kind']}):", ""]
        for note in act.get("notes") or ():
            L.append(f"- note: {note}")
        if act.get("reference"):
            L.append(f"- reference demand: {act['reference']['samples']} samples, "
                     f"nu_dot_d {act['reference']['basis']}")
        if act.get("power"):
            L.append(f"- power: {act['power']['model']}")
        if act.get("thrusters"):
            L.append("")
            L += _thruster_rows(act)
    L.append("")
    return L


def write_markdown(a: Analysis, path: Path) -> Path:
    s = a.settings
    L = [f"# Analysis of {len(a.runs)} run(s)", ""]
    L.append(f"Made by `{TOOL}` from the bags alone. Settings: convergence {band_text(s)}, "
             f"coarse band ×{s.coarse_factor:g}, chattering frequency f_hf = {s.f_hf:g} Hz. "
             "Times are seconds from each run's first odometry sample (header stamps, sim time).")
    L.append("")
    L.append("Runs analysed: " + (", ".join(f"`{r.label}`" for r in a.runs) or "none") + ".")
    L.append("")
    if a.skipped:
        L += [f"## Skipped bags ({len(a.skipped)})", ""]
        L += [f"- `{p}`: {why}" for p, why in a.skipped]
        L.append("")
    warned = [r for r in a.runs if r.warnings]
    if warned:
        L += ["## Warnings", ""]
        for r in warned:
            for w in r.warnings:
                L.append(f"- `{r.label}`: {w}")
        L.append("")

    if a.runs:
        L += ["## Runs side by side", ""]
        for g in group_runs(a.runs):
            what = {"controllers": "controllers compared", "tc": "several Tc",
                    "initial_states": "several initial states", "single": "runs"}[g.kind]
            L += [f"### {g.key} ({what})", ""]
            L += _side_by_side(g.runs, a.metrics, s)
            L.append("")

        L += ["## The paper's claims against the measurements", "",
              "Claims from Yu et al., IEEE Access 2022, Section IV (as listed in the project's "
              "reading notes). Verdicts: **reproduced** — the runs needed are here and the stated "
              "criterion holds; **not reproduced** — they are here and it fails; **not comparable** "
              "— the runs or quantities needed are missing. The criteria are this project's "
              "reading of the paper's \"about\", chosen before looking at the numbers and the same "
              "for every batch.", ""]
        rows = [[c["id"], c["claim"], c["measured"], f"**{c['verdict']}**", c["why"]] for c in a.claims]
        L += md_table(["", "claim", "measured", "verdict", "why"], rows)
        L += ["", "Criteria:", ""]
        L += [f"- {c['id']}: {c['criterion']}" for c in a.claims]
        L.append("")

    acted = [r for r in a.runs if a.metrics[id(r)].get("actuators")]
    if acted:
        L += ["## Actuators", "",
              "Runs with an actuator model (`/rov/applied_wrench`, `/rov/thrusters`); the "
              "limits, power and reference demand come from the run's vehicle file at its "
              "supply voltage (definitions below; per thruster in each run's details).", ""]
        groups = group_runs(acted)
        for g in groups:
            if len(groups) > 1:
                L += [f"### {g.key}", ""]
            L += _actuators_table(g.runs, a.metrics)
            L.append("")

    if a.figures:
        L += ["## Figures", ""]
        for cap, p in a.figures:
            L += [f"**{cap}**", "", f"![{cap}]({Path(p).name})", ""]

    L += ["## Definitions of the metrics", ""]
    L += _definitions(s)
    if acted:
        from .actuators import ACTUATOR_DEFINITIONS, SAT_TOL_N
        L += [f"- **{k}**: {v.format(sat_tol=f'{SAT_TOL_N:g}')}" for k, v in ACTUATOR_DEFINITIONS]
    L.append("")
    if a.runs:
        L += ["## Each run", ""]
        for r in a.runs:
            L += _run_details(r, a.metrics[id(r)], s)
    L += ["## Files", "", "- `metrics.json`: every metric of every run, the settings, the claims, "
          "the skipped bags", "- `metrics.csv`: one row per run and metric (label, suite, "
          "controller, tc, metric, value, unit, path)", "- `report.md`: this page", ""]
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    return path
