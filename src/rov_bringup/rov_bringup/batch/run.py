"""One batch run's lifecycle in this process: its steps (step/loop.py's
``simulate``), its bag or in-memory rows, its metrics and digest, and the
memory check made before a batch starts."""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from rov_bringup.experiment.spec import ExperimentError
from rov_bringup.experiment.outcome import RunResult, finish_bag, unfinished_bag_message
from rov_bringup.experiment.record import run_record
from rov_bringup.step.memory import MemoryRows
from rov_bringup.step.loop import simulate


def _run_one(label, exp, gains, run_dir, suite, counter=None, tick=None, *, bag: bool = True,
             bag_on_failure: bool = False, metrics: bool = True, settings=None,
             step: str | None = None):
    """One run in this process -> RunResult, with the run's metrics (the same
    code as rov-analyze, from the numbers kept in memory: ``MemoryRows``) and
    the digest of those numbers in ``info``. ``bag``: write the bag to
    ``run_dir``/bag; ``bag_on_failure``: no bag, but a failed run is run
    again with one (runs are deterministic: the same numbers, tested).

    The bag is written into a hidden sibling folder and renamed to ``run_dir``
    when complete, so a run attempted twice (a Dask worker lost mid-run and its
    task re-run elsewhere) leaves one complete folder: if ``run_dir`` exists,
    an earlier attempt finished it (with the same numbers) and it is kept.

    ``step``: ``simulate``'s; a run without a bag takes the compiled loop where
    it supports the run (``info['step']`` says which loop ran, and
    ``info['step_fallback']`` why not the compiled one)."""
    import resource
    import shutil
    import uuid

    from rov_bringup.bag.writer import BagWriter

    t0 = time.monotonic()
    run_dir = Path(run_dir) if run_dir is not None else None
    writer = tmp = None
    if bag:
        tmp = run_dir.parent / f".{run_dir.name}.partial-{uuid.uuid4().hex[:8]}"
        tmp.mkdir(parents=True)
        writer = BagWriter(tmp / "bag")
    memory = MemoryRows(int(math.ceil(exp["duration"] / exp["control_period"] - 1e-9)) + 1) \
        if metrics else None
    ok, message, t_end = False, "", 0.0

    def progress(k):
        if counter is not None:
            with counter.get_lock():
                counter.value += 1000
        if tick is not None:
            tick()

    record = bag_error = None
    try:
        message, t_end = simulate(exp, gains, writer=writer, progress=progress, memory=memory,
                                  step=step)
        ok = not message.startswith("error")
    except Exception as exc:  # report, never lose the bag
        message = f"error: {type(exc).__name__}: {exc}"
    finally:
        stats = {"batch": {"exit": message}}
        record = run_record(exp, label, suite, "batch", gains, stats)
        if writer is not None:
            bag_error = finish_bag(writer, "rov_run", record)
    bag_dir = None
    if tmp is not None:
        try:
            tmp.rename(run_dir)
        except OSError:
            if not (run_dir / "bag").is_dir():
                raise
            shutil.rmtree(tmp)   # an earlier attempt of this run finished the folder
        bag_dir = run_dir / "bag"
    if bag_error is not None:   # a full disk: the run failed, its partial bag is kept
        ok = False
        moved = str(tmp), str(run_dir)   # the paths in the errors: where the bag is now
        message = unfinished_bag_message(str(bag_error).replace(*moved), bag_dir,
                                         message.replace(*moved) if message.startswith("error")
                                         else "error")
    info = {"steps": memory.n if memory is not None else None,
            "run_wall_s": time.monotonic() - t0}
    if memory is not None and memory.step is not None:
        info["step"] = memory.step
        if memory.step_fallback:
            info["step_fallback"] = memory.step_fallback
    m = None
    t_m = time.monotonic()
    if memory is not None and memory.n:
        from rov_bringup.analysis.run_data import SkipBag
        from rov_bringup.analysis.metrics import Settings, run_metrics
        info["digest"] = memory.digest()
        try:
            m = run_metrics(memory.to_run(record, label, str(bag_dir or "")),
                            settings or Settings())
        except SkipBag as exc:
            info["metrics_error"] = str(exc)
    plan = (m or {}).get("tc_planned") or {}
    if "envelope_exceeded" in plan:
        # the plan found no Tc (tc_min inf), said in the result (and the Monte Carlo
        # summary), not left silent, and which of its two reasons: the run's current
        # or external wrench needs more than the thrusters can give, or the start is
        # beyond the plan's reserve (metrics tc_planned)
        info["envelope_exceeded"] = bool(plan["envelope_exceeded"])
        info["no_feasible_start"] = bool(plan.get("no_feasible_start"))
        if plan["envelope_exceeded"]:
            print(f"warning: run {label}: the reference cannot be held within the thrust "
                  "envelope against the run's current and external wrench at any Tc "
                  "(the controller's plan: tc_min inf, tc_planned.envelope_exceeded); the "
                  "output stays bounded by the envelope", file=sys.stderr, flush=True)
        elif info["no_feasible_start"]:
            print(f"warning: run {label}: the start, not the reference, is beyond the "
                  "plan's reserve: no profile from it fits within the reserve at any Tc "
                  "(the controller's plan: tc_min inf, tc_planned.no_feasible_start; the "
                  "reference alone is held within the thrust envelope); the run goes on "
                  "at the profile that asks the least of the thrusters (tc_planned.value)",
                  file=sys.stderr, flush=True)
    info["metrics_wall_s"] = time.monotonic() - t_m
    info["maxrss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    res = RunResult(label, run_dir, bag_dir, ok, message, time.monotonic() - t0, t_end,
                    metrics=m, info=info)
    if not ok and not bag and bag_on_failure and run_dir is not None:
        again = _run_one(label, exp, gains, run_dir, suite, bag=True, metrics=metrics,
                         settings=settings, step=step)
        res.bag_dir = again.bag_dir
        res.info["bag_rerun_digest"] = again.info.get("digest")
    return res


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _check_memory(runs, physical: int | None = None) -> None:
    """Refuse, in one line naming the fields, a run whose rows for its metrics
    (``MemoryRows``, all of a run's steps in memory) would take more than half
    of this machine's memory: a valid but absurd duration (1e6 s at 1 kHz,
    600 GiB) ended in numpy's MemoryError traceback, or in swapping."""
    physical = _physical_memory() if physical is None else physical
    if not physical:
        return
    for label, exp in runs:
        need = MemoryRows.planned_bytes(exp)
        if need > physical // 2:
            steps = int(math.ceil(exp["duration"] / exp["control_period"] - 1e-9))
            most = exp["control_period"] * (physical // 2) / (need / max(steps, 1))
            raise ExperimentError(
                f"{label}: duration {exp['duration']:g} s at control_period "
                f"{exp['control_period']:g} s: the run's metrics keep its {steps:,} steps in "
                f"memory, about {need / 2 ** 30:,.1f} GiB, more than half of this machine's "
                f"{physical / 2 ** 30:,.1f} GiB: at most about {most:,.0f} s at this control "
                "period (split the run, or lengthen control_period)")


# ---- a run as a task of the engines (batch/engine.py) ------------------------------
@dataclass(frozen=True)
class Task:
    run_id: int
    label: str
    exp: dict
    gains: dict
    run_dir: str | None
    suite: str = ""
    bag: bool = True
    bag_on_failure: bool = False
    meta: dict = field(default_factory=dict)   # recorded with the result (seed, draws, ...)
    settings: dict | None = None               # analysis.metrics.Settings fields (None: defaults)
    step: str = "auto"                         # batch.STEPS: the compiled step loop where supported


def run_task(task: Task, counter=None, tick=None) -> dict:
    """One run in this process -> its result as a JSON-friendly dict."""
    import socket

    from rov_bringup.analysis.metrics import Settings

    res = _run_one(task.label, task.exp, task.gains, task.run_dir, task.suite, counter=counter,
                   tick=tick, bag=task.bag, bag_on_failure=task.bag_on_failure,
                   settings=Settings(**task.settings) if task.settings else None,
                   step=task.step)
    out = {"run_id": task.run_id, "label": task.label, **task.meta,
           "controller": task.exp["controller"], "tc": task.gains.get("Tc"),
           "ok": res.ok, "message": res.message,
           "sim_s": res.sim_s, "wall_s": res.wall_s,
           "run_dir": str(res.run_dir) if res.bag_dir is not None else None,
           "bag": str(res.bag_dir) if res.bag_dir is not None else None,
           "host": socket.gethostname(), "pid": os.getpid(), **res.info,
           "metrics": res.metrics}
    return out
