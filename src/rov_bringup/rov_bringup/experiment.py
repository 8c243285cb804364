"""Experiment files: schema, validation, overrides, suites.

An experiment is a YAML mapping (see ``experiments/paper_base.yaml``); every
key is optional and falls back to ``DEFAULTS``. A suite file lists runs as
overrides of a base experiment. Every rule violation raises
``ExperimentError`` naming the file, the field and the allowed range, before
anything is started.
"""
from __future__ import annotations

import copy
import functools
import math
import re
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from rov_control.reference import TRAJECTORIES as _REFERENCES
from rov_description.vehicle import VehicleError, load_vehicle, vehicle_path

DEFAULTS = {
    "name": "experiment",
    "controller": "ptnftsmc",
    "gains": {},
    "tc": 10.0,
    "initial_state": [20.0, 10.0, -10.0, -10.0, 10.0, 10.0],
    "initial_velocity": [0.0] * 6,
    "trajectory": "spiral36",
    "trajectory_params": {},
    "duration": 60.0,
    "control_period": 0.001,
    "dt": 0.001,
    "vehicle": "bluerov2_heavy",
    "controller_vehicle": None,
    "uncertainty": {"dM": 0.0, "dC": 0.0, "dD": 0.0, "dg": 0.0},
    "disturbance": {
        "constant": [0.0] * 6, "amplitude": [0.0] * 6, "frequency_hz": [0.0] * 6,
        "phase": [0.0] * 6, "current_ned": [0.0] * 3,
    },
    "saturate": False,
    "seed": 0,
}
TRAJECTORIES = tuple(_REFERENCES)  # rov_control.reference's trajectories, by name


class ExperimentError(ValueError):
    """An experiment or suite file broke a rule (the message says which and why)."""


def _shipped_dir():
    return resources.files("rov_bringup") / "experiments"


def shipped_experiments() -> list[str]:
    return sorted(p.name[:-5] for p in _shipped_dir().iterdir()
                  if p.name.endswith(".yaml") and not p.name.startswith("suite_"))


def shipped_suites() -> list[str]:
    return sorted(p.name[6:-5] for p in _shipped_dir().iterdir()
                  if p.name.startswith("suite_") and p.name.endswith(".yaml"))


def _resolve(name_or_path, prefix="") -> Path:
    p = Path(str(name_or_path))
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ExperimentError(f"{p}: file not found")
        return p
    cand = _shipped_dir() / f"{prefix}{name_or_path}.yaml"
    if not cand.is_file():
        avail = shipped_suites() if prefix else shipped_experiments()
        kind = "suite" if prefix else "experiment"
        raise ExperimentError(f"{kind} {name_or_path!r}: not a file and not a shipped {kind} "
                              f"(shipped: {', '.join(avail)})")
    return Path(str(cand))


def _read_yaml(path: Path):
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ExperimentError(f"{path}: not valid YAML ({exc})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ExperimentError(f"{path}: the top level must be a mapping")
    return data


# ---- validation -------------------------------------------------------------------
def _num(src, field, v, *, lo=None, hi=None, lo_open=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ExperimentError(f"{src}: field '{field}' must be a number, got {v!r}")
    if integer and int(v) != v:
        raise ExperimentError(f"{src}: field '{field}' must be an integer, got {v!r}")
    v = int(v) if integer else float(v)
    if not math.isfinite(v):
        raise ExperimentError(f"{src}: field '{field}' must be finite, got {v}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ExperimentError(f"{src}: field '{field}' must be {'>' if lo_open else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise ExperimentError(f"{src}: field '{field}' must be <= {hi}, got {v}")
    return v


def _vec(src, field, v, n):
    if not isinstance(v, (list, tuple)) or len(v) != n:
        got = f"{len(v)} elements" if isinstance(v, (list, tuple)) else repr(v)
        raise ExperimentError(f"{src}: field '{field}' must be a list of {n} numbers, got {got}")
    return [_num(src, f"{field}[{i}]", x) for i, x in enumerate(v)]


def _mapping(src, field, v):
    if not isinstance(v, dict):
        raise ExperimentError(f"{src}: field '{field}' must be a mapping, got {v!r}")
    return v


def _check_vehicle(name_or_path: str) -> None:
    """VehicleError unless the vehicle file loads (once per file version: a
    sweep validates every run)."""
    path = Path(vehicle_path(name_or_path))
    _load_vehicle_version(str(path), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _load_vehicle_version(path: str, mtime_ns: int) -> None:
    load_vehicle(path)


def validate(data: dict, src: str = "<experiment>") -> dict:
    """Merge ``data`` over DEFAULTS and validate every field; returns the resolved dict."""
    unknown = set(data) - set(DEFAULTS)
    if unknown:
        raise ExperimentError(f"{src}: unknown field '{sorted(unknown)[0]}' "
                              f"(allowed: {', '.join(sorted(DEFAULTS))})")
    e = copy.deepcopy(DEFAULTS)
    for k, v in data.items():
        if k in ("uncertainty", "disturbance") and isinstance(v, dict):
            bad = set(v) - set(DEFAULTS[k])
            if bad:
                raise ExperimentError(f"{src}: unknown field '{k}.{sorted(bad)[0]}' "
                                      f"(allowed: {', '.join(sorted(DEFAULTS[k]))})")
            e[k].update(v)
        else:
            e[k] = copy.deepcopy(v)
    for k in ("name", "controller", "trajectory", "vehicle"):
        if not isinstance(e[k], str) or not e[k]:
            raise ExperimentError(f"{src}: field '{k}' must be a non-empty string, got {e[k]!r}")
    if e["controller_vehicle"] is not None and not isinstance(e["controller_vehicle"], str):
        raise ExperimentError(f"{src}: field 'controller_vehicle' must be a string or null")
    for k in ("vehicle", "controller_vehicle"):  # the file loads and validates now, not at start
        if e[k] is not None:
            try:
                _check_vehicle(e[k])
            except VehicleError as exc:
                raise ExperimentError(f"{src}: field '{k}': {exc}") from None
    if e["trajectory"] not in TRAJECTORIES:
        raise ExperimentError(f"{src}: field 'trajectory' must be one of {', '.join(TRAJECTORIES)}, "
                              f"got {e['trajectory']!r}")
    e["gains"] = dict(_mapping(src, "gains", e["gains"]))
    e["trajectory_params"] = dict(_mapping(src, "trajectory_params", e["trajectory_params"]))
    if e["tc"] is not None:
        e["tc"] = _num(src, "tc", e["tc"], lo=0.0, lo_open=True)
    e["initial_state"] = _vec(src, "initial_state", e["initial_state"], 6)
    e["initial_velocity"] = _vec(src, "initial_velocity", e["initial_velocity"], 6)
    e["duration"] = _num(src, "duration", e["duration"], lo=0.0, lo_open=True, hi=1e6)
    e["dt"] = _num(src, "dt", e["dt"], lo=0.0, lo_open=True, hi=0.1)
    e["control_period"] = _num(src, "control_period", e["control_period"], lo=0.0, lo_open=True, hi=1.0)
    ratio = e["control_period"] / e["dt"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ExperimentError(f"{src}: field 'control_period' must be a whole multiple of 'dt' "
                              f"({e['control_period']} / {e['dt']} = {ratio})")
    for k, v in e["uncertainty"].items():
        e["uncertainty"][k] = _num(src, f"uncertainty.{k}", v, lo=-1.0, lo_open=True, hi=10.0)
    d = e["disturbance"]
    for k in ("constant", "amplitude", "frequency_hz", "phase"):
        d[k] = _vec(src, f"disturbance.{k}", d[k], 6)
    if any(f < 0 for f in d["frequency_hz"]):
        raise ExperimentError(f"{src}: field 'disturbance.frequency_hz' must be >= 0")
    d["current_ned"] = _vec(src, "disturbance.current_ned", d["current_ned"], 3)
    if not isinstance(e["saturate"], bool):
        raise ExperimentError(f"{src}: field 'saturate' must be true or false, got {e['saturate']!r}")
    e["seed"] = _num(src, "seed", e["seed"], lo=0, integer=True)
    if e["seed"] > 0:
        # seed > 0 draws the phases of the sinusoidal disturbance (one per axis,
        # uniform in [0, 2 pi)), so a sweep over seeds varies the disturbance
        # realisation; the drawn phases are stored in the resolved experiment.
        drawn = np.random.default_rng(e["seed"]).uniform(0.0, 2.0 * math.pi, 6).tolist()
        given = data.get("disturbance", {}).get("phase") if isinstance(data.get("disturbance"), dict) else None
        if given is not None and [float(x) for x in given] not in ([0.0] * 6, drawn):
            raise ExperimentError(f"{src}: field 'disturbance.phase' must be zeros (or omitted) "
                                  f"when 'seed' > 0: the seed draws the phases")
        d["phase"] = drawn
    return e


def load_experiment(name_or_path) -> dict:
    path = _resolve(name_or_path)
    return validate(_read_yaml(path), str(path))


def with_overrides(exp: dict, overrides: dict, src: str = "command line") -> dict:
    """Apply field overrides (and ``gains`` entries merged, not replaced)."""
    data = copy.deepcopy(exp)
    for k, v in overrides.items():
        if k == "gains":
            data["gains"] = {**data.get("gains", {}), **v}
        else:
            data[k] = v
    return validate(data, src)


def load_suite(name_or_path) -> tuple[str, list[tuple[str, dict]]]:
    """-> (suite name, [(label, experiment)]). A suite file holds
    ``suite``, optional ``description``, ``base`` (experiment name/path or a
    mapping) and ``runs`` (list of overrides, each with a ``label``); a suite
    may also be ``include: [other suites]``."""
    path = _resolve(name_or_path, prefix="suite_")
    data = _read_yaml(path)
    src = str(path)
    allowed = {"suite", "description", "base", "runs", "include"}
    bad = set(data) - allowed
    if bad:
        raise ExperimentError(f"{src}: unknown field '{sorted(bad)[0]}' (allowed: {', '.join(sorted(allowed))})")
    name = str(data.get("suite", path.stem))
    runs: list[tuple[str, dict]] = []
    for inc in data.get("include", []) or []:
        runs += load_suite(inc)[1]
    if "runs" in data:
        base = data.get("base", {})
        base_exp = validate(base, src) if isinstance(base, dict) else load_experiment(base)
        if not isinstance(data["runs"], list) or not data["runs"]:
            raise ExperimentError(f"{src}: field 'runs' must be a non-empty list")
        for i, r in enumerate(data["runs"]):
            if not isinstance(r, dict) or not isinstance(r.get("label"), str):
                raise ExperimentError(f"{src}: runs[{i}] must be a mapping with a string 'label'")
            r = dict(r)
            label = f"{name}/{r.pop('label')}"
            exp = with_overrides(base_exp, r, f"{src} runs[{i}]")
            exp["name"] = label
            runs.append((label, exp))
    if not runs:
        raise ExperimentError(f"{src}: a suite needs 'runs' or 'include'")
    labels = [lab for lab, _ in runs]
    dup = {x for x in labels if labels.count(x) > 1}
    if dup:
        raise ExperimentError(f"{src}: duplicate run label {sorted(dup)[0]!r}")
    return name, runs


def run_dir_name(label: str) -> str:
    """A suite run's folder name from its label ('C/ptnftsmc' -> 'ptnftsmc')."""
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", label.split("/", 1)[-1]) or "run"


def to_yaml(exp: dict) -> str:
    return yaml.safe_dump(exp, sort_keys=True, default_flow_style=None)
