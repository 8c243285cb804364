"""Monte Carlo sweeps: random draws, per-run seeds, the bag policy, the results files.

A sweep file (rov_bringup.sweep / batch.expand_sweep) may add to ``base``,
``sweep`` and ``mode``:

    runs: 200                 # draws per grid point (the grid of ``sweep``; none: one point)
    seed: 7                   # the master seed (default 0)
    draws:                    # field -> distribution, drawn anew for every run
      uncertainty.dM: {uniform: [-0.2, 0.2]}
      initial_state[0]: {normal: [20.0, 2.0]}
      disturbance.amplitude: {uniform: [0.0, 5.0]}   # a list field: each element drawn
      gains.k1: {loguniform: [0.1, 10.0]}
      trajectory: {choice: [spiral36, helix]}
      seed: {integers: [1, 1000000]}                 # the experiment's own seed (phases)
    bags: failed              # all (default) | none | failed | first N
    metrics: {band_pos: 0.1}  # the metrics' settings (analysis.metrics.Settings), default theirs

Distributions (numpy Generator methods): ``uniform: [a, b]`` on [a, b);
``normal: [mu, sigma]``; ``loguniform: [a, b]``, exp(uniform(log a, log b)),
0 < a < b; ``choice: [v, ...]``, one of the values with equal probability;
``integers: [a, b]``, an integer in [a, b] (both included). Field paths: a
top-level experiment field (``tc``, ``duration``, ``seed``, ...), one entry of
a group (``gains``, ``uncertainty``, ``disturbance``, ``trajectory_params``,
``actuators``, ``sensing``: ``head.name``, e.g. ``sensing.seed``, the sensor
noise seed), and one element of a list field (``initial_state[2]``,
``disturbance.phase[5]``); a list field without an index gets every
element drawn from the distribution, independently.

Seeds: the master seed's ``numpy.random.SeedSequence`` is spawned once per
draw index i (children ``SeedSequence(seed, spawn_key=(i,))``); run i's seed
is the child's first 63-bit word, and its values are drawn, in the order the
fields are listed, from ``numpy.random.default_rng(run_seed)``. So run i's
draws depend on the master seed and i alone (not on ``runs``), every grid
point gets the same N conditions (common random numbers: controllers of a
grid are compared on the same draws), and one run is re-drawn from its
recorded seed alone (``draw_values``). Each result records ``seed`` (the run
seed), ``draw`` (i) and ``draws`` (the values drawn); ``sweep.json`` the
master seed and the sweep file's text.
"""
from __future__ import annotations

import copy
import csv
import json
import math
import re
import sys

import numpy as np

from .analysis.montecarlo import metric, peak_force
from .experiment import ExperimentError

#: the sweep-file fields this module reads
SWEEP_FIELDS = ("runs", "draws", "seed", "bags", "metrics")
DISTRIBUTIONS = ("uniform", "normal", "loguniform", "choice", "integers")
#: |a|, |b| of {integers: [a, b]}: read as floats, exact integers only up to 2^53
#: (and numpy draws 64-bit integers)
INT_DRAW_MAX = 2 ** 53
_PATH = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\.([A-Za-z_][A-Za-z0-9_]*))?(?:\[(\d+)\])?$")


def _finite(src, where, args):
    if not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
               for a in args):
        raise ExperimentError(f"{src}: {where}: takes finite numbers, got {args!r}")
    return [float(a) for a in args]


def parse_draws(spec, src: str) -> list[tuple[str, str, list]]:
    """``draws`` -> [(field path, distribution, arguments)], validated."""
    if not isinstance(spec, dict) or not spec:
        raise ExperimentError(f"{src}: draws: must map fields to distributions, e.g. "
                              "'uncertainty.dM: {uniform: [-0.2, 0.2]}'")
    out = []
    for path, d in spec.items():
        where = f"draws.{path}"
        if not isinstance(path, str) or not _PATH.match(path):
            raise ExperimentError(f"{src}: {where}: not a field path (field, head.name, "
                                  "field[i] or head.name[i])")
        if not (isinstance(d, dict) and len(d) == 1 and next(iter(d)) in DISTRIBUTIONS):
            raise ExperimentError(f"{src}: {where}: one of {{uniform: [a, b]}}, {{normal: [mu, "
                                  "sigma]}, {loguniform: [a, b]}, {choice: [...]}, "
                                  f"{{integers: [a, b]}}; got {d!r}")
        kind, args = next(iter(d.items()))
        if not isinstance(args, list) or not args:
            raise ExperimentError(f"{src}: {where}.{kind}: must be a non-empty list, got {args!r}")
        if kind == "choice":
            out.append((path, kind, list(args)))
            continue
        if len(args) != 2:
            raise ExperimentError(f"{src}: {where}.{kind}: wants 2 numbers, got {args!r}")
        a, b = _finite(src, f"{where}.{kind}", args)
        if kind == "uniform" and not a < b:
            raise ExperimentError(f"{src}: {where}.uniform: needs a < b, got [{a:g}, {b:g}]")
        if kind == "uniform" and not math.isfinite(b - a):
            raise ExperimentError(f"{src}: {where}.uniform: b - a must be a finite number "
                                  f"(at most {sys.float_info.max:g}), got [{a:g}, {b:g}]")
        if kind == "normal" and not b >= 0:
            raise ExperimentError(f"{src}: {where}.normal: sigma must be >= 0, got {b:g}")
        if kind == "loguniform" and not 0 < a < b:
            raise ExperimentError(f"{src}: {where}.loguniform: needs 0 < a < b, got "
                                  f"[{a:g}, {b:g}]")
        if kind == "integers" and not (a == int(a) and b == int(b) and a <= b):
            raise ExperimentError(f"{src}: {where}.integers: needs integers a <= b, got "
                                  f"[{a:g}, {b:g}]")
        if kind == "integers" and not (-INT_DRAW_MAX <= a and b <= INT_DRAW_MAX):
            raise ExperimentError(f"{src}: {where}.integers: a and b must lie in "
                                  f"[-{INT_DRAW_MAX}, {INT_DRAW_MAX}] (2^53), got [{a:g}, {b:g}]")
        out.append((path, kind, [a, b]))
    return out


def run_seed(master_seed: int, i: int) -> int:
    """Draw i's seed: the first 63 bits of SeedSequence(master, spawn_key=(i,))
    (the i-th child of SeedSequence(master).spawn)."""
    ss = np.random.SeedSequence(int(master_seed), spawn_key=(int(i),))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def _one(rng, kind, args):
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "normal":
        return float(rng.normal(args[0], args[1]))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if kind == "integers":
        return int(rng.integers(int(args[0]), int(args[1]), endpoint=True))
    v = args[int(rng.integers(len(args)))]          # choice
    return copy.deepcopy(v)


def _current(base: dict, path: str, src: str):
    head, sub, idx = _PATH.match(path).groups()
    if head not in base:
        raise ExperimentError(f"{src}: draws.{path}: no experiment field '{head}'")
    if sub is not None:
        if not isinstance(base[head], dict):
            heads = [h for h, v in base.items() if isinstance(v, dict)]
            raise ExperimentError(f"{src}: draws.{path}: '{head}' is not a group of fields; "
                                  f"sub-fields exist in {', '.join(heads)}")
        if head != "gains" and sub not in base[head]:
            raise ExperimentError(f"{src}: draws.{path}: '{head}' has no field '{sub}' (fields: "
                                  f"{', '.join(sorted(base[head]))})")
        cur = base[head].get(sub) if head != "gains" else base["gains"].get(sub, 0.0)
    else:
        cur = base[head]
    if idx is not None:
        if not isinstance(cur, list) or int(idx) >= len(cur):
            n = len(cur) if isinstance(cur, list) else 0
            raise ExperimentError(f"{src}: draws.{path}: index {idx} out of range (the field has "
                                  f"{n} element{'s' if n != 1 else ''})")
    return head, sub, None if idx is None else int(idx), cur


def draw_values(draws, seed: int, base: dict, src: str = "<sweep>") -> dict:
    """One run's values: path -> value (a list for a whole list field), drawn
    from default_rng(seed) in the order of ``draws``."""
    rng = np.random.default_rng(int(seed))
    vals = {}
    for path, kind, args in draws:
        _h, _s, idx, cur = _current(base, path, src)
        if idx is None and isinstance(cur, list):
            vals[path] = [_one(rng, kind, args) for _ in cur]
        else:
            vals[path] = _one(rng, kind, args)
    return vals


def overrides_of(values: dict, base: dict, src: str = "<sweep>", ov: dict | None = None) -> dict:
    """Drawn values -> experiment overrides (merged into ``ov``, a grid point's
    overrides, if given: a drawn field replaces the grid's)."""
    ov = copy.deepcopy(ov) if ov else {}
    for path, v in values.items():
        head, sub, idx, _cur = _current(base, path, src)
        if sub is not None:
            d = ov.setdefault(head, copy.deepcopy(base[head]) if head != "gains" else {})
            if idx is None:
                d[sub] = v
            else:
                lst = list(d.get(sub, base[head].get(sub)))
                lst[idx] = v
                d[sub] = lst
        elif idx is not None:
            lst = list(ov.get(head, base[head]))
            lst[idx] = v
            ov[head] = lst
        else:
            ov[head] = v
    return ov


def sweep_draws(data: dict, base: dict, src: str, max_runs: int | None = None) -> list[dict] | None:
    """The draws of a sweep file (``runs``, ``draws``, ``seed``): per draw
    index i, {"draw": i, "seed": run seed, "draws": values}; None when the file
    has neither ``runs`` nor ``draws``. ``runs`` above ``max_runs`` is refused
    before anything is drawn (each grid point has ``runs`` runs)."""
    if "runs" not in data and "draws" not in data:
        if "seed" in data:
            raise ExperimentError(f"{src}: seed: the master seed of 'draws'; the file has no "
                                  "'runs' or 'draws' (an experiment's own seed goes in 'base')")
        return None
    n = data.get("runs", 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ExperimentError(f"{src}: runs: must be an integer >= 1, got {n!r}")
    if max_runs is not None and n > max_runs:
        raise ExperimentError(f"{src}: runs: {n:,} exceed the maximum of {max_runs:,} runs: "
                              "split the sweep or raise it with --max-runs")
    master = data.get("seed", 0)
    if isinstance(master, bool) or not isinstance(master, int) or master < 0:
        raise ExperimentError(f"{src}: seed: must be an integer >= 0, got {master!r}")
    draws = parse_draws(data["draws"], src) if "draws" in data else []
    out = []
    for i in range(n):
        s = run_seed(master, i)
        out.append({"draw": i, "seed": s, "draws": draw_values(draws, s, base, src)})
    return out


def metric_settings(data: dict, src: str) -> dict | None:
    """The sweep file's ``metrics`` (fields of analysis.metrics.Settings:
    band_pos, band_att, f_hf, coarse_factor), validated; None if absent."""
    if "metrics" not in data:
        return None
    from dataclasses import fields

    from .analysis.metrics import Settings

    m = data["metrics"]
    names = [f.name for f in fields(Settings)]
    if not isinstance(m, dict) or set(m) - set(names):
        bad = sorted(set(m) - set(names))[0] if isinstance(m, dict) else m
        raise ExperimentError(f"{src}: metrics: {bad!r} is not a setting (settings: "
                              f"{', '.join(names)})")
    try:
        return Settings(**m).to_dict()
    except (TypeError, ValueError) as exc:
        raise ExperimentError(f"{src}: metrics: {exc}") from None


# ---- bags --------------------------------------------------------------------------
def bag_policy(spec, src: str = ""):
    """``all`` | ``none`` | ``failed`` | ``first N`` (or {first: N}) ->
    f(run index) -> (write a bag, write one only if the run failed)."""
    if isinstance(spec, dict) and set(spec) == {"first"}:
        spec = f"first {spec['first']}"
    text = str(spec).strip() if spec is not None else "all"
    if text == "all":
        return lambda i: (True, False)
    if text == "none":
        return lambda i: (False, False)
    if text == "failed":
        return lambda i: (False, True)
    m = re.fullmatch(r"first\s+(\d+)", text)
    if m:
        n = int(m.group(1))
        return lambda i: (i < n, False)
    raise ExperimentError(f"{src + ': ' if src else ''}bags: must be all, none, failed or "
                          f"'first N' (N >= 0), got {spec!r}")


# ---- results files -----------------------------------------------------------------
#: (column, path into a result's metrics) of results.csv
CSV_METRICS = (
    ("t_conv_s", ("convergence_s", "all")),
    ("t_conv_over_tc", ("convergence_over_tc", "all")),
    ("t_conv_position_s", ("convergence_s", "position")),
    ("t_conv_euler_s", ("convergence_s", "euler")),
    ("rms_pos_last_third_m", ("last_third", "rms", "position_norm")),
    ("rms_att_last_third_rad", ("last_third", "rms", "attitude")),
    ("max_pos_last_third_m", ("last_third", "max", "position_norm")),
    ("control_energy", ("control_energy", "total")),
    ("saturation_s", ("saturation", "time_s")),
    ("tv_force_per_s", ("chattering", "tv_per_s_force_sum")),
    ("tv_moment_per_s", ("chattering", "tv_per_s_moment_sum")),
    ("rejected", ("rejected_by_controller",)),
)


def write_results_csv(results, path) -> None:
    cols = ["run_id", "label", "controller", "ok", "seed", "draw", "sim_s", "wall_s", "bag",
            "digest"]
    draw_keys = []
    for r in results:
        for k in (r.get("draws") or {}):
            if k not in draw_keys:
                draw_keys.append(k)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols + [f"draw:{k}" for k in draw_keys] + [c for c, _ in CSV_METRICS]
                   + ["peak_force_N", "message"])
        for r in results:
            m = r.get("metrics")
            row = [r.get(c) for c in cols]
            row += [json.dumps(r["draws"][k]) if k in (r.get("draws") or {}) else ""
                    for k in draw_keys]
            row += [metric(m, p) for _, p in CSV_METRICS] + [peak_force(m), r.get("message")]
            w.writerow(["" if v is None else v for v in row])


def read_results(folder) -> list[dict]:
    """results.jsonl of a sweep folder, ordered by run id (analysis.montecarlo's
    reader; a folder without one is an ExperimentError, the command line's)."""
    from .analysis.montecarlo import ResultsError
    from .analysis.montecarlo import read_results as read

    try:
        return read(folder)
    except (FileNotFoundError, ResultsError) as exc:
        raise ExperimentError(str(exc)) from None


# ---- one run of a sweep alone ------------------------------------------------------
def sweep_run(folder, run_id: str):
    """(label, experiment, meta, recorded result, metrics settings) of one run of a sweep's output
    folder, the experiment re-derived from the sweep file kept in sweep.json
    (its ``base`` the resolved base experiment) and the master seed."""
    import tempfile
    from pathlib import Path

    import yaml

    from .sweep import expand_sweep

    folder = Path(folder)
    info_p = folder / "sweep.json"
    if not info_p.is_file():
        raise ExperimentError(f"{folder}: no sweep.json (not the output folder of a sweep)")
    try:
        info = json.loads(info_p.read_text())
        data = yaml.safe_load(info["text"]) or {}
        data["base"] = info["base"]
        name = str(info["name"])
    except (OSError, UnicodeDecodeError, ValueError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ExperimentError(f"{info_p}: not the record a sweep writes (its name, text and "
                              f"base; {type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ExperimentError(f"{info_p}: text: not the sweep file of a sweep")
    with tempfile.TemporaryDirectory(prefix="rov_rerun_") as tmp:
        p = Path(tmp) / f"{Path(name).name or 'sweep'}.yaml"
        p.write_text(yaml.safe_dump(data, sort_keys=False))
        meta: dict = {}
        runs = expand_sweep(p, meta=meta)
    recorded = {str(r["run_id"]): r for r in read_results(folder)}
    by_label = {r["label"]: str(r["run_id"]) for r in recorded.values()}
    rid = by_label.get(run_id, run_id)
    if not rid.isdigit() or not 0 <= int(rid) < len(runs):
        raise ExperimentError(f"RUN_ID: {run_id!r} is neither a run id (0..{len(runs) - 1}) nor "
                              f"a label of {folder / 'results.jsonl'}")
    i = int(rid)
    label, exp = runs[i]
    rec = recorded.get(rid)
    if rec is not None and (rec["label"] != label or rec.get("seed") != meta["runs"][i].get("seed")):
        raise ExperimentError(f"{folder}: run {rid} re-derives as {label!r} (seed "
                              f"{meta['runs'][i].get('seed')}), but results.jsonl has "
                              f"{rec['label']!r} (seed {rec.get('seed')})")
    return label, exp, meta["runs"][i], rec, meta.get("settings")


def rerun(folder, run_id: str, out=None, stream=None) -> int:
    """``rov-bringup run --from-sweep DIR RUN_ID``: the run alone, with a bag
    (in ``out``, default DIR/rerun-RUN_ID); prints whether its numbers (digest)
    and metrics equal the sweep's record. -> exit code (0 equal, 1 not, or failed)."""
    import sys
    from pathlib import Path

    from .batch import _run_one
    from .runrecord import resolved_gains

    stream = stream or sys.stdout
    label, exp, meta, rec, settings = sweep_run(folder, run_id)
    out = Path(out) if out else Path(folder) / f"rerun-{meta.get('draw', run_id)}-{run_id}"
    if out.exists():
        raise ExperimentError(f"output folder {out} already exists: choose a new one")
    from .analysis.metrics import Settings

    res = _run_one(label, exp, resolved_gains(exp), out, "sweep", bag=True,
                   settings=Settings(**settings) if settings else None)
    print(f"[{label}] {'ok' if res.ok else 'FAILED'}: {res.message} ({res.wall_s:.1f} s wall); "
          f"bag: {res.bag_dir}", file=stream, flush=True)
    (out / "result.json").write_text(json.dumps(
        {"label": label, **meta, "ok": res.ok, "message": res.message, **res.info,
         "metrics": res.metrics}, indent=1, sort_keys=True))
    if rec is None:
        print(f"run {run_id} has no recorded result in {folder} to compare with", file=stream)
        return 0 if res.ok else 1
    same = rec.get("digest") == res.info.get("digest")
    same_m = json.dumps(rec.get("metrics"), sort_keys=True) == json.dumps(res.metrics,
                                                                         sort_keys=True)
    print(f"compared with the sweep's run {rec['run_id']} (seed {rec.get('seed')}): numbers "
          f"{'bit-identical' if same else 'DIFFERENT'} (digest {res.info.get('digest')}), metrics "
          f"{'equal' if same_m else 'DIFFERENT'}", file=stream, flush=True)
    return 0 if (same and same_m and res.ok == rec["ok"]) else 1
