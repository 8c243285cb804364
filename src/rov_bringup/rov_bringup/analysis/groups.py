"""How the analysis groups runs into comparisons (``group_runs``): by the part
of a label before '/' (``C/ptnftsmc`` -> ``C``), else by the run record's
``suite``; inside a group, what varies (controllers, Tc, initial states)
decides the kind. The figures draw one comparison per group and the claims
judge one per group, so both take the groups from here
(tests/test_analysis.py ``test_figures_and_report_for_a_multi_run_set``
names the figure of each kind)."""
from __future__ import annotations

from dataclasses import dataclass

#: the paper's controllers in its order: figures, tables and summaries list
#: them so, then any other controller by name
PAPER_ORDER = ["ptnftsmc", "nftsmc", "ftsmc", "ptsmc"]


@dataclass
class Group:
    key: str
    kind: str        # controllers | tc | initial_states | single
    runs: list


def group_key(run) -> str:
    if "/" in run.label:
        return run.label.split("/", 1)[0]
    return run.suite or "runs"


def group_runs(runs) -> list[Group]:
    by: dict[str, list] = {}
    for r in runs:
        by.setdefault(group_key(r), []).append(r)
    groups = []
    for key, rs in by.items():
        ctrls = {r.controller for r in rs}
        tcs = {r.tc for r in rs}
        x0s = {tuple(r.initial_state) if r.initial_state else None for r in rs}
        if len(rs) < 2:
            kind = "single"
        elif len(ctrls) >= 2:
            kind = "controllers"
        elif len(tcs) >= 2:
            kind = "tc"
        elif len(x0s) >= 2:
            kind = "initial_states"
        else:
            kind = "single"
        if kind == "tc":
            rs = sorted(rs, key=lambda r: (r.tc is None, r.tc or 0.0))
        elif kind == "controllers":   # the paper's order, then any other
            rs = sorted(rs, key=lambda r: (PAPER_ORDER.index(r.controller)
                                           if r.controller in PAPER_ORDER else len(PAPER_ORDER),
                                           r.controller, r.label))
        groups.append(Group(key, kind, rs))
    return groups
