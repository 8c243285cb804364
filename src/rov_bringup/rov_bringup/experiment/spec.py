"""Experiment files: schema, validation, overrides, suites.

An experiment is a YAML mapping (see ``experiments/paper_base.yaml``); every
key is optional and falls back to ``DEFAULTS``. A suite file lists runs as
overrides of a base experiment. Every rule violation raises
``ExperimentError`` whose text is one line ``FILE: FIELD: what is allowed``,
before anything is started.

The schema is ``ExperimentSpec``: the plant and simulator fields are
``rov_sim.schema.SimFields`` (the same rules sim_node and the plant use), to
which it adds the controller and trajectory fields. Controller gains are
checked by the plugin's own ``Param`` table and trajectory parameters by
``rov_control.reference`` (``experiment.record.resolved_gains`` /
``resolved_trajectory_params``), before any run starts.

Files are read as YAML 1.2 (core schema), not PyYAML's YAML 1.1: ``1.0e7`` and
``1e7`` are floats, only ``true``/``false`` are booleans (``yes``, ``on`` are
strings, refused where a boolean belongs), ``010`` is 10, ``1:30`` is a
string; a key given twice, a file that is not UTF-8 and an empty file are
refused.
"""
from __future__ import annotations

import copy
import math
import os
import re
import tempfile
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Optional

import numpy as np
import yaml
from pydantic import Field, field_validator
from rov_control.reference import TRAJECTORIES as _REFERENCES
from rov_description.yaml12 import DuplicateKeyError, parse_yaml  # noqa: F401 (parse_yaml: re-exported)
from rov_description.yaml12 import resolve_file
from rov_sim import schema
from rov_sim.schema import (DURATION_MAX, ETA, NU, Rule, SchemaError, SimFields, choice, integer,
                            real, text)

TRAJECTORIES = tuple(_REFERENCES)  # rov_control.reference's trajectories, by name


class ExperimentError(ValueError):
    """An experiment or suite file broke a rule (the message says which and why)."""


_MAPPING = Annotated[dict[str, Any], Rule("a mapping of names to values")]


_CONTROLLER = text("a controller plugin's entry-point name (a non-empty string)")
_TC = Annotated[Optional[real(gt=0.0)], Rule("a finite number > 0 (s), or null")]
_TRAJECTORY = choice(*TRAJECTORIES)
_RUN_DURATION = real(gt=0.0, le=DURATION_MAX, unit="s")
_NAME = text()
_SEED = integer(ge=0)


class ExperimentSpec(SimFields):
    """One experiment: ``SimFields`` (vehicle, dt, control_period, duration,
    uncertainty, disturbance, saturate) plus the initial state and the
    controller and trajectory fields. ``duration`` must be > 0 here (sim_node's
    0 = run forever has no place in an experiment)."""
    name: _NAME = Field("experiment", description="run name (suites and sweeps set the label)")
    controller: _CONTROLLER = Field("ptnftsmc", description="controller plugin (entry point)")
    gains: _MAPPING = Field(default_factory=dict, description=(
        "over the controller's defaults; checked by the plugin's Param table"))
    tc: _TC = Field(10.0, description="predefined time Tc, s (controllers that have one)")
    initial_state: ETA = Field([20.0, 10.0, -10.0, -10.0, 10.0, 10.0],
                               description="eta0 = [x y z phi theta psi], NED / ZYX")
    initial_velocity: NU = Field([0.0] * 6, description="nu0 = [u v w p q r], body FRD")
    trajectory: _TRAJECTORY = Field("spiral36", description="reference (rov_control.reference)")
    trajectory_params: _MAPPING = Field(default_factory=dict, description=(
        "the trajectory's parameters; checked by rov_control.reference"))
    duration: _RUN_DURATION = Field(60.0, description="sim s")
    controller_vehicle: Annotated[Optional[str], Field(strict=True, min_length=1),
                                  Rule("null (the plant's vehicle) or a shipped vehicle name "
                                       "or a vehicle YAML path")] = Field(
        None, description="the controller's nominal model (null: the plant's vehicle)")
    seed: _SEED = Field(0, description="> 0 draws the disturbance phases")
    # Experiment-only fields go here; plant and simulator fields go in
    # rov_sim.schema.SimFields (docs/architecture.md, "Schema").

    @field_validator("controller_vehicle", mode="after")
    @classmethod
    def _controller_vehicle_loads(cls, v):
        return None if v is None else schema.vehicle_loads(v)

    def cross_check(self) -> None:
        """SimFields' rules, and a run of at least one control period (a duration of
        1e-300 s passed "> 0" and left a run with no step: the batch engine failed
        on it, the graph never ended)."""
        super().cross_check()
        if self.duration < self.control_period:
            raise SchemaError("duration", f"must be at least one control period "
                              f"(control_period = {self.control_period:g} s), "
                              f"got {self.duration!r}")


#: every field with its default (the resolved form of an empty experiment)
DEFAULTS = ExperimentSpec().model_dump()
#: the most runs one suite or sweep may expand to (rov-bringup sweep --max-runs)
MAX_RUNS = 100_000


def _shipped_dir():
    return resources.files("rov_bringup") / "experiments"


def shipped_experiments() -> list[str]:
    return sorted(p.name[:-5] for p in _shipped_dir().iterdir()
                  if p.name.endswith(".yaml") and not p.name.startswith("suite_"))


def shipped_suites() -> list[str]:
    return sorted(p.name[6:-5] for p in _shipped_dir().iterdir()
                  if p.name.startswith("suite_") and p.name.endswith(".yaml"))


def _resolve(name_or_path, prefix="") -> Path:
    """An experiment (or, with ``prefix`` "suite_", a suite) file by path or
    shipped name (``yaml12.resolve_file``; ExperimentError)."""
    kind = "suite" if prefix else "experiment"
    return resolve_file(name_or_path, _shipped_dir(), kind,
                        shipped_suites if prefix else shipped_experiments, ExperimentError,
                        prefix)


# ---- reading YAML: rov_description.yaml12 (the 1.2 core schema, no duplicate keys)
def yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: where and what."""
    if isinstance(exc, DuplicateKeyError):
        return (f"{exc.key}: duplicate key at line {exc.line} (first at line {exc.first}): "
                f"each key may appear once in a mapping")
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if "could not determine a constructor for the tag" in problem:
        problem = f"tag {problem.rsplit(' ', 1)[-1]} is not allowed (plain YAML values only)"
    return f"{where}not valid YAML: {problem}"


def _read_yaml(path: Path):
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ExperimentError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        text_ = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ExperimentError(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at line "
                              f"{line}): save the file as UTF-8") from None
    try:
        data = parse_yaml(text_)
    except yaml.YAMLError as exc:
        raise ExperimentError(f"{path}: {yaml_problem(exc)}") from None
    if data is None:
        raise ExperimentError(f"{path}: the file is empty (or only comments): write the "
                              f"fields to set, e.g. 'name: my_run' to run every default")
    if not isinstance(data, dict):
        raise ExperimentError(f"{path}: the top level must be a mapping of fields, got "
                              f"{schema.show(data)}")
    return data


# ---- validation -------------------------------------------------------------------
def validate(data: dict, src: str = "<experiment>", where: str = "") -> dict:
    """Validate ``data`` (missing fields take their defaults); returns the resolved
    dict. ``where`` prefixes the field in messages (``runs[2].``)."""
    try:
        spec = schema.check(ExperimentSpec, data)
    except SchemaError as exc:
        raise ExperimentError(f"{src}: {where}{exc}") from None
    e = spec.model_dump()
    d = e["disturbance"]
    if e["seed"] > 0:
        # seed > 0 draws the phases of the sinusoidal disturbance (one per axis,
        # uniform in [0, 2 pi)), so a sweep over seeds varies the disturbance
        # realisation; the drawn phases are stored in the resolved experiment.
        drawn = np.random.default_rng(e["seed"]).uniform(0.0, 2.0 * math.pi, 6).tolist()
        given = data.get("disturbance", {}).get("phase") if isinstance(data.get("disturbance"), dict) else None
        if given is not None and [float(x) for x in given] not in ([0.0] * 6, drawn):
            raise ExperimentError(f"{src}: {where}disturbance.phase: must be zeros (or omitted) "
                                  f"when 'seed' > 0: the seed draws the phases")
        d["phase"] = drawn
    return e


def load_experiment(name_or_path) -> dict:
    path = _resolve(name_or_path)
    return validate(_read_yaml(path), str(path))


def resolve_base(base, src: str) -> dict:
    """A suite's or sweep's ``base``: a mapping of fields, or an experiment name
    or path; ExperimentError naming ``base`` otherwise."""
    if isinstance(base, dict):
        return validate(base, src, "base.")
    if isinstance(base, str):
        return load_base(base, src)
    raise ExperimentError(f"{src}: base: must be an experiment name or path, or a "
                          f"mapping of fields, got {schema.show(base)}")


def load_base(name_or_path: str, src: str) -> dict:
    """The ``base`` experiment of a suite or sweep file (a name or path)."""
    try:
        path = _resolve(name_or_path)
    except ExperimentError as exc:
        raise ExperimentError(f"{src}: base: {exc}") from None
    return load_experiment(path)


def with_overrides(exp: dict, overrides: dict, src: str = "command line", where: str = "") -> dict:
    """Apply field overrides (and ``gains`` entries merged, not replaced)."""
    data = copy.deepcopy(exp)
    for k, v in overrides.items():
        if k == "gains" and isinstance(v, dict) and isinstance(data.get("gains"), dict):
            data["gains"] = {**data.get("gains", {}), **v}
        else:
            data[k] = v
    return validate(data, src, where)


_SUITE_FIELDS = ("base", "description", "include", "runs", "suite")


def load_suite(name_or_path, _including: tuple = ()) -> tuple[str, list[tuple[str, dict]]]:
    """-> (suite name, [(label, experiment)]). A suite file holds
    ``suite``, optional ``description``, ``base`` (experiment name/path or a
    mapping) and ``runs`` (list of overrides, each with a ``label``); a suite
    may also be ``include: [other suites]`` (no cycles). Labels must name
    distinct run folders (``run_dir_name``)."""
    path = _resolve(name_or_path, prefix="suite_")
    src = str(path)
    key = str(Path(src).resolve())
    if key in _including:
        chain = " -> ".join([*(Path(k).name for k in _including), Path(key).name])
        raise ExperimentError(f"{src}: include: the suite includes itself ({chain}): "
                              f"a suite may include other suites, without cycles")
    data = _read_yaml(path)
    bad = set(data) - set(_SUITE_FIELDS)
    if bad:
        raise ExperimentError(f"{src}: {sorted(bad)[0]}: unknown field "
                              f"(allowed: {', '.join(_SUITE_FIELDS)})")
    name = data.get("suite", path.stem)
    if not isinstance(name, str) or not name or run_dir_name(name) in (".", ".."):
        raise ExperimentError(f"{src}: suite: must be a non-empty name, got {schema.show(name)}")
    runs: list[tuple[str, dict]] = []
    inc = data.get("include", [])
    if inc is None or isinstance(inc, str):
        inc = [] if inc is None else [inc]
    if not isinstance(inc, list) or not all(isinstance(x, str) for x in inc):
        raise ExperimentError(f"{src}: include: must be a list of suite names or paths, "
                              f"got {schema.show(inc)}")
    for other in inc:
        try:
            other_path = _resolve(other, prefix="suite_")
        except ExperimentError as exc:
            raise ExperimentError(f"{src}: include: {exc}") from None
        runs += load_suite(other_path, (*_including, key))[1]
    if "runs" in data:
        base_exp = resolve_base(data.get("base", {}), src)
        if not isinstance(data["runs"], list) or not data["runs"]:
            raise ExperimentError(f"{src}: runs: must be a non-empty list of mappings, each "
                                  f"with a 'label', got {schema.show(data['runs'])}")
        for i, r in enumerate(data["runs"]):
            if not isinstance(r, dict) or not isinstance(r.get("label"), str) or not r["label"]:
                raise ExperimentError(f"{src}: runs[{i}]: must be a mapping with a non-empty "
                                      f"string 'label', got {schema.show(r)}")
            r = dict(r)
            lab = r.pop("label")
            if run_dir_name(lab) in (".", ".."):
                raise ExperimentError(f"{src}: runs[{i}].label: {lab!r} cannot name a run "
                                      f"folder: use letters, digits or _ . = - (not only dots)")
            label = f"{name}/{lab}"
            exp = with_overrides(base_exp, r, src, f"runs[{i}] ({lab}): ")
            exp["name"] = label
            runs.append((label, exp))
    if not runs:
        raise ExperimentError(f"{src}: runs: a suite needs 'runs' or 'include'")
    check_run_folders(runs, src)
    return name, runs


def check_run_folders(runs, src: str) -> None:
    """ExperimentError unless every run has its own folder (run_dir_name of its label)."""
    if len(runs) > MAX_RUNS:
        raise ExperimentError(f"{src}: runs: {len(runs)} runs exceed the maximum of "
                              f"{MAX_RUNS:,}")
    seen: dict[str, str] = {}
    for label, _ in runs:
        d = run_dir_name(label)
        if d in (".", ".."):
            raise ExperimentError(f"{src}: label: {label!r} cannot name a run folder: use "
                                  f"letters, digits or _ . = - (not only dots)")
        if d in seen:
            what = "duplicate run label" if seen[d] == label else "two labels, one folder"
            raise ExperimentError(f"{src}: label: {what}: {seen[d]!r} and {label!r} both name "
                                  f"the run folder {d!r} (characters other than letters, "
                                  f"digits and _ . = - become _): make them differ")
        seen[d] = label


def check_out(out: Path) -> None:
    """ExperimentError unless ``out`` can be created as a new folder: it must not
    exist, no part of its path may be a file, and the nearest existing folder
    must take a new folder (tried with a temporary one, removed at once)."""
    if out.exists() or out.is_symlink():
        raise ExperimentError(f"{out}: --out: the output folder already exists: choose a new "
                              "one (runs never share or overwrite a folder)")
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ExperimentError(f"{out}: --out: {parent} is a file, not a folder: choose a "
                              f"path below a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".rov-bringup-probe-", dir=parent)
        os.rmdir(probe)
    except OSError as exc:
        raise ExperimentError(f"{out}: --out: cannot create a folder in {parent} "
                              f"({exc.strerror or exc}): choose a writable place") from None


def run_dir_name(label: str) -> str:
    """A suite run's folder name from its label ('C/ptnftsmc' -> 'ptnftsmc')."""
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", label.split("/", 1)[-1]) or "run"


def to_yaml(exp: dict) -> str:
    return yaml.safe_dump(exp, sort_keys=True, default_flow_style=None)
