"""The paper's figures from recorded runs (matplotlib, Agg backend, PNG).

Which figures are drawn depends on the runs present. Runs are grouped
(analysis/groups.py) by the part of their label before '/' (``C/ptnftsmc``
-> ``C``), else by the ``suite`` of their rov_run record; inside a group,
what varies decides the kind of comparison:
- several controllers -> Fig. 6 (3-D paths), Fig. 7 (errors, plus |e| on a
  log scale), Fig. 8 (forces and moments);
- one controller, several Tc -> Fig. 4 (errors) and Fig. 5 (3-D paths);
- one controller and Tc, several initial states -> Fig. 3 (errors);
- otherwise each run gets its own error and wrench figure.
Across every run that has a Tc: the measured convergence time against Tc with
the identity line (argued in the paper's words, never drawn there).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .groups import group_runs
from .metrics import AXES, AXIS_UNIT, DOF_UNIT, DOFS

DOF_LABEL = {"x": "x", "y": "y", "z": "z", "roll": "φ (roll)", "pitch": "θ (pitch)",
             "yaw": "ψ (yaw)"}
AXIS_LABEL = {"X": "X (surge force)", "Y": "Y (sway force)", "Z": "Z (heave force)",
              "K": "K (roll moment)", "M": "M (pitch moment)", "N": "N (yaw moment)"}
MAX_POINTS = 3000   # per line; min/max envelope decimation keeps chattering visible


def _plt():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def decimate(t, y, max_points: int = MAX_POINTS):
    """Min/max envelope: at most ~max_points points, every bucket's extremes kept."""
    t = np.asarray(t)
    y = np.asarray(y)
    n = t.size
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    b = n // buckets
    m = buckets * b
    Y = y[:m].reshape(buckets, b)
    T = t[:m].reshape(buckets, b)
    i_min = np.nanargmin(np.where(np.isfinite(Y), Y, np.inf), axis=1)
    i_max = np.nanargmax(np.where(np.isfinite(Y), Y, -np.inf), axis=1)
    lo, hi = np.minimum(i_min, i_max), np.maximum(i_min, i_max)
    r = np.arange(buckets)
    tt = np.empty(2 * buckets)
    yy = np.empty(2 * buckets)
    tt[0::2], tt[1::2] = T[r, lo], T[r, hi]
    yy[0::2], yy[1::2] = Y[r, lo], Y[r, hi]
    if m < n:
        tt = np.append(tt, t[m:][-1])
        yy = np.append(yy, y[m:][-1])
    return tt, yy


def legend_name(run, kind: str) -> str:
    if kind == "controllers":
        return (run.controller or run.label).upper()
    if kind == "tc":
        return f"Tc = {run.tc:g} s" if run.tc is not None else run.label
    if kind == "initial_states":
        short = run.label.split("/", 1)[-1]
        if run.initial_state:
            return f"{short}: η0 = [{', '.join(f'{v:g}' for v in run.initial_state)}]"
        return short
    return run.label


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", s).strip("_") or "run"


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def _grid(plt, title: str):
    fig, axs = plt.subplots(3, 2, figsize=(11, 8.5), sharex=True, constrained_layout=True)
    fig.suptitle(title, fontsize=13)
    return fig, axs


def _place(axs, i):
    # column 0: x y z (or X Y Z), column 1: the angles (or K M N)
    return axs[i % 3, i // 3]


def fig_errors(runs, kind: str, title: str, path: Path, log: bool = False, tc_lines=None) -> Path:
    """Error per DOF against time, one line per run (Figs. 3, 4, 7)."""
    plt = _plt()
    fig, axs = _grid(plt, title)
    for r in runs:
        name = legend_name(r, kind)
        for i, d in enumerate(DOFS):
            ax = _place(axs, i)
            y = np.abs(r.e[:, i]) if log else r.e[:, i]
            tt, yy = decimate(r.t, y)
            if log:
                yy = np.maximum(yy, 1e-12)
            ax.plot(tt, yy, lw=1.0, label=name if i == 0 else None)
    for i, d in enumerate(DOFS):
        ax = _place(axs, i)
        u = DOF_UNIT[d]
        ax.set_ylabel(f"{'|e|' if log else 'e'} {DOF_LABEL[d]} [{u}]")
        if log:
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        for tc in tc_lines or ():
            ax.axvline(tc, color="0.4", ls=":", lw=1.0, label=f"Tc = {tc:g} s" if i == 0 else None)
    for ax in axs[-1]:
        ax.set_xlabel("time t [s]")
    fig.legend(loc="outside lower center", ncol=min(len(runs) + bool(tc_lines), 3), fontsize=9)
    return _save(fig, path)


def fig_wrench(runs, kind: str, title: str, path: Path) -> Path:
    """Body forces and moments against time, one line per run (Fig. 8)."""
    plt = _plt()
    fig, axs = _grid(plt, title)
    for r in runs:
        if r.t_tau.size == 0:
            continue
        name = legend_name(r, kind)
        for i, a in enumerate(AXES):
            tt, yy = decimate(r.t_tau, r.tau[:, i])
            _place(axs, i).plot(tt, yy, lw=0.8, label=name if i == 0 else None)
    for i, a in enumerate(AXES):
        ax = _place(axs, i)
        ax.set_ylabel(f"{AXIS_LABEL[a]} [{AXIS_UNIT[a]}]")
        ax.grid(True, alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("time t [s]")
    fig.legend(loc="outside lower center", ncol=min(len(runs), 4), fontsize=9)
    return _save(fig, path)


def fig_path3d(runs, kind: str, title: str, path: Path) -> Path:
    """3-D path against the reference (Figs. 5, 6), NED with z drawn downwards."""
    plt = _plt()
    fig = plt.figure(figsize=(8.5, 7.5), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    ref = max(runs, key=lambda r: r.t.size)
    step = max(1, ref.t.size // MAX_POINTS)
    ax.plot(ref.eta_d[::step, 0], ref.eta_d[::step, 1], ref.eta_d[::step, 2], "k--", lw=1.5,
            label="reference η_d")
    for r in runs:
        st = max(1, r.t.size // MAX_POINTS)
        p = r.eta[::st, :3]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, label=legend_name(r, kind))
        ax.scatter([p[0, 0]], [p[0, 1]], [p[0, 2]], s=18, marker="o")
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_zlabel("z (down) [m]")
    ax.invert_zaxis()
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path)


def fig_convergence_vs_tc(rows, path: Path, band_text: str, about: float = 0.2) -> Path:
    """Measured convergence time against Tc, with the identity line.

    rows: [(controller, tc, t_position, t_all)] (t may be None = never)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6), constrained_layout=True)
    tcs = [r[1] for r in rows]
    hi = max(tcs + [v for r in rows for v in r[2:] if v is not None]) * 1.1
    ax.plot([0, hi], [0, hi], "k-", lw=1, label="identity: t_conv = Tc")
    ax.fill_between([0, hi], [0, (1 - about) * hi], [0, (1 + about) * hi], color="0.85",
                    label=f"'about Tc': {1 - about:.2g} Tc … {1 + about:.2g} Tc")
    ctrls = sorted({r[0] for r in rows})
    markers = "osD^v<>"
    for j, c in enumerate(ctrls):
        sub = [r for r in rows if r[0] == c]
        m = markers[j % len(markers)]
        xs = [r[1] for r in sub if r[3] is not None]
        ys = [r[3] for r in sub if r[3] is not None]
        ax.plot(xs, ys, m, ms=8, label=f"{c.upper()}: all DOFs")
        xs = [r[1] for r in sub if r[2] is not None]
        ys = [r[2] for r in sub if r[2] is not None]
        ax.plot(xs, ys, m, ms=5, mfc="none", label=f"{c.upper()}: x, y, z")
        never = [r[1] for r in sub if r[3] is None]
        if never:
            ax.plot(never, [hi * 0.98] * len(never), "x", color="r", ms=8,
                    label=f"{c.upper()}: never converged")
    ax.set_xlim(0, hi)
    ax.set_ylim(0, hi)
    ax.set_xlabel("predefined time Tc [s]")
    ax.set_ylabel(f"measured convergence time [s]  ({band_text})")
    ax.set_title("Measured convergence time against Tc")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path)


def make_figures(runs, metrics_by_run: dict, out: Path, band_text: str,
                 about: float = 0.2) -> list[tuple[str, Path]]:
    """Draw every figure the runs support; returns [(caption, path)]."""
    out = Path(out)
    made: list[tuple[str, Path]] = []
    for g in group_runs(runs):
        k = _slug(g.key)
        if g.kind == "controllers":
            made.append((f"Fig. 6 — 3-D path of the controllers against the reference ({g.key})",
                         fig_path3d(g.runs, g.kind, f"Actual and desired path, controllers ({g.key})",
                                    out / f"fig6_path3d_controllers_{k}.png")))
            made.append((f"Fig. 7 — tracking errors of the controllers per DOF ({g.key})",
                         fig_errors(g.runs, g.kind, f"Tracking error e = η − η_d ({g.key})",
                                    out / f"fig7_errors_controllers_{k}.png")))
            made.append((f"Fig. 7 (log scale) — |e| of the controllers per DOF ({g.key})",
                         fig_errors(g.runs, g.kind, f"|e| on a log scale ({g.key})",
                                    out / f"fig7b_abs_errors_log_controllers_{k}.png", log=True)))
            if any(r.t_tau.size for r in g.runs):
                made.append((f"Fig. 8 — body forces and moments of the controllers ({g.key})",
                             fig_wrench(g.runs, g.kind, f"Commanded forces and moments ({g.key})",
                                        out / f"fig8_wrench_controllers_{k}.png")))
        elif g.kind == "tc":
            c = g.runs[0].controller.upper() or "controller"
            made.append((f"Fig. 4 — {c} tracking errors for several Tc ({g.key})",
                         fig_errors(g.runs, g.kind, f"{c}: error e = η − η_d for several Tc ({g.key})",
                                    out / f"fig4_errors_tc_{k}.png")))
            made.append((f"Fig. 5 — {c} 3-D path for several Tc ({g.key})",
                         fig_path3d(g.runs, g.kind, f"{c}: path for several Tc ({g.key})",
                                    out / f"fig5_path3d_tc_{k}.png")))
        elif g.kind == "initial_states":
            c = g.runs[0].controller.upper() or "controller"
            tc = g.runs[0].tc
            tcs = f", Tc = {tc:g} s" if tc is not None else ""
            made.append((f"Fig. 3 — {c} tracking errors from several initial states ({g.key})",
                         fig_errors(g.runs, g.kind,
                                    f"{c}{tcs}: error e = η − η_d from several initial states ({g.key})",
                                    out / f"fig3_errors_initial_states_{k}.png",
                                    tc_lines=[tc] if tc else None)))
        else:
            for r in g.runs:
                s = _slug(r.label)
                made.append((f"Tracking errors of {r.label}",
                             fig_errors([r], "single", f"Tracking error e = η − η_d: {r.label}",
                                        out / f"run_{s}_errors.png",
                                        tc_lines=[r.tc] if r.tc else None)))
                if r.t_tau.size:
                    made.append((f"Forces and moments of {r.label}",
                                 fig_wrench([r], "single", f"Commanded forces and moments: {r.label}",
                                            out / f"run_{s}_wrench.png")))
    rows = []
    for r in runs:
        if r.tc is None:
            continue
        m = metrics_by_run[id(r)]
        rows.append((r.controller or "?", r.tc, m["convergence_s"]["position"],
                     m["convergence_s"]["all"]))
    if rows:
        made.append(("Measured convergence time against Tc, with the identity line",
                     fig_convergence_vs_tc(rows, out / "convergence_vs_tc.png", band_text,
                                                           about)))
    return made
