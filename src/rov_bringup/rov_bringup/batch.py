"""The batch engine: an experiment in-process, with no middleware, many at once.

It is a short loop over the same step objects the nodes wrap (the lockstep
protocol of docs/architecture.md without DDS):

    SimCore.odometry()  ->  ControllerCore.step(odometry, Trajectory.sample(t_k))
        ->  SimCore.check_command / accept / advance

``rov_sim.core.SimCore`` is the simulator node's step, ``rov_control.core.
ControllerCore`` the controller node's, so a batch run and a graph run agree
to the last bit by construction (tests/test_batch.py holds them to 1e-9).
Runs are independent; they are spread over processes, one per core. Each run
writes the same kind of bag as a graph run: the same topics, types, stamps and
``rov_run`` record (``engine: batch``). Messages are serialised by
``rov_description.cdr`` (fixed layouts written with ``struct``), the encoder
the nodes publish with, so the bytes are the same. No ROS is imported here.
"""
from __future__ import annotations

import contextlib
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rov_description import contract
from rov_description.kernels import njit

from .experiment import ExperimentError, load_experiment, run_dir_name, with_overrides
from .runs import ProgressLine, RunResult
from .runrecord import resolved_gains, run_record


@dataclass
class Trace:
    """What one run produced, step by step (for tests and in-memory use)."""
    t_ns: list = field(default_factory=list)
    x: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    eta_d: list = field(default_factory=list)


class StepBlocks:
    """The MCAP records of the run's five topics, built for many steps at once.

    Every control step records the same five messages (``/clock``,
    odometry, reference, wrench, controller state), each of a fixed CDR
    layout once the frame ids are fixed. So one step is one fixed-size row of
    bytes: the records with their headers, taken from a template made by the
    ``Encoder`` (the nodes' encoder), where only the stamps, times and
    doubles change. ``add`` keeps a step's numbers; every ``steps`` steps
    they are written into a (steps x row) uint8 array through strided numpy
    views and handed to ``BagWriter.write_block`` as one chunk. The bytes are
    those of ``writer.write(topic, encoder.<type>(...), t, t)`` message by
    message (tests/test_batch.py compares the two bags), at ~1/4 of the cost,
    in this thread (docs/bags.md gives both measurements).
    """

    #: per topic, in row order: the walker's fields filled from a step's numbers
    FIELDS = {
        contract.CLOCK: (),
        contract.ODOM: (("position", 3), ("orientation", 4), ("linear", 3), ("angular", 3)),
        contract.REFERENCE: (("positions", 6), ("velocities", 6), ("accelerations", 6)),
        contract.CMD_WRENCH: (("force", 3), ("torque", 3)),
        contract.CONTROLLER_STATE: (("position", None),),
    }

    def __init__(self, writer, encoder, n_state: int, steps: int = 512):
        from rov_control.controllers.base import Reference
        from rov_description import cdr

        from .bag.writer import (MESSAGE_DATA_AT, MESSAGE_LOG_TIME_AT, MESSAGE_PUBLISH_TIME_AT,
                                 message_record)

        self.writer, self.steps = writer, int(steps)
        z6 = [0.0] * 6
        payloads = {
            contract.CLOCK: encoder.clock(0),
            contract.ODOM: encoder.odometry(0, z6[:3], [1.0, 0.0, 0.0, 0.0], z6),
            contract.REFERENCE: encoder.reference(0, Reference(z6, z6, z6)),
            contract.CMD_WRENCH: encoder.wrench(0, z6),
            contract.CONTROLLER_STATE: encoder.state(0, [0.0] * n_state),
        }
        row = b""
        self._stamps, self._times, self._doubles, self._index = [], [], [], []
        col = 0
        for topic in self.FIELDS:
            data = payloads[topic]
            lay, _, fmt, _ = cdr.walk(writer.topics[topic].type, data)
            assert fmt == "<"
            ch = writer.topics[topic].channel_id
            o = len(row)
            self._index.append((ch, o))
            self._times.append((o + MESSAGE_LOG_TIME_AT, o + MESSAGE_PUBLISH_TIME_AT))
            self._stamps.append(o + MESSAGE_DATA_AT + lay["stamp"])
            for name, n in self.FIELDS[topic]:
                off, cnt = lay[name]
                n = cnt if n is None else n
                self._doubles.append((o + MESSAGE_DATA_AT + off, n, col))
                col += n
            row += message_record(ch, data, 0, 0)
        self.row = np.frombuffer(row, dtype=np.uint8)
        self.width = col
        if col != _ROW_WIDTH:  # the layout _put_row writes
            raise ValueError(f"StepBlocks: {col} doubles per step, _put_row writes {_ROW_WIDTH}")
        self._T = np.empty(self.steps, dtype=np.uint64)
        self._V = np.empty((self.steps, col))
        self._n = 0

    def add(self, t_ns: int, odom, ref, tau, state) -> None:
        """One step: its stamp, the odometry (position, quaternion [w x y z], twist)
        as published, the Reference, the wrench sent and the controller-state row."""
        i = self._n
        self._T[i] = t_ns
        _put_row(self._V[i], odom[0], odom[1], odom[2], ref.eta_d, ref.eta_d_dot,
                 ref.eta_d_ddot, tau, state)
        self._n = i + 1
        if self._n >= self.steps:
            self.flush()

    def flush(self) -> None:
        """Write the steps kept so far as one chunk."""
        if not self._n:
            return
        T, V = self._T[:self._n], self._V[:self._n]
        data, indexes, start, end = self._build(T, V)
        self._n = 0
        self.writer.write_block(data, indexes, start, end)

    def _build(self, T, V):
        """The block's bytes, message indexes and time range."""
        B, S = T.size, self.row.size
        buf = np.empty((B, S), dtype=np.uint8)
        buf[:] = self.row
        sec = (T // 1_000_000_000).astype("<i4")
        nsec = (T % 1_000_000_000).astype("<u4")
        for o_log, o_pub in self._times:
            buf[:, o_log:o_log + 8].view("<u8")[:, 0] = T
            buf[:, o_pub:o_pub + 8].view("<u8")[:, 0] = T
        for o in self._stamps:
            buf[:, o:o + 4].view("<i4")[:, 0] = sec
            buf[:, o + 4:o + 8].view("<u4")[:, 0] = nsec
        for o, n, c in self._doubles:
            buf[:, o:o + 8 * n].view("<f8")[:] = V[:, c:c + n]
        base = np.arange(B, dtype=np.uint64) * np.uint64(S)
        indexes = {ch: np.stack([T, base + np.uint64(o)], axis=1) for ch, o in self._index}
        return buf.tobytes(), indexes, int(T[0]), int(T[-1])


#: doubles per step in StepBlocks.FIELDS order: odometry 13, reference 18, wrench 6,
#: controller state 44 (contract.STATE_NAMES)
_ROW_WIDTH = 13 + 18 + 6 + len(contract.STATE_NAMES)


@njit
def _put_row(row, pos, quat, twist, eta_d, eta_d_dot, eta_d_ddot, tau, state):
    """A step's doubles into ``row`` in StepBlocks.FIELDS order: position, the
    quaternion as the message has it (x y z w), linear, angular; the reference's
    positions, velocities, accelerations; force, torque; the controller-state row."""
    for j in range(3):
        row[j] = pos[j]
    row[3], row[4], row[5], row[6] = quat[1], quat[2], quat[3], quat[0]
    for j in range(6):
        row[7 + j] = twist[j]
        row[13 + j] = eta_d[j]
        row[19 + j] = eta_d_dot[j]
        row[25 + j] = eta_d_ddot[j]
        row[31 + j] = tau[j]
    for j in range(state.size):
        row[37 + j] = state[j]


def make_cores(exp: dict, gains: dict | None = None):
    """The run's step objects for an experiment: (SimCore, ControllerCore,
    trajectory), built as the three nodes build theirs from the same fields."""
    from rov_control.controllers import load_controller
    from rov_control.core import ControllerCore
    from rov_control.reference import make_trajectory
    from rov_description.model import VehicleModel
    from rov_description.vehicle import load_vehicle
    from rov_sim import schema
    from rov_sim.core import SimCore

    gains = resolved_gains(exp) if gains is None else gains
    fields = schema.check(schema.SimFields, {k: exp[k] for k in schema.SimFields.model_fields})
    sim = SimCore.build(fields, load_vehicle(exp["vehicle"]), exp["initial_state"],
                        exp["initial_velocity"], contract.WORLD_FRAME, contract.BODY_FRAME)
    ctrl = load_controller(exp["controller"])(
        VehicleModel(load_vehicle(exp["controller_vehicle"] or exp["vehicle"])), gains)
    core = ControllerCore(ctrl, euler_seed=list(exp["initial_state"][3:]))
    traj = make_trajectory(exp["trajectory"], exp["trajectory_params"] or None)
    return sim, core, traj


def simulate(exp: dict, gains: dict | None = None, *, writer=None, trace: Trace | None = None,
             progress=None, block_steps: int = 512) -> tuple[str, float]:
    """Run one experiment; -> (exit message, final sim time). Writes every
    message a graph run would record to ``writer`` (a BagWriter) if given:
    ``block_steps`` steps at a time (``StepBlocks``), or message by message
    with ``block_steps=0``."""
    from rov_control.messages import run_encoder
    from rov_sim.plant import PlantDiverged

    sim, core, traj = make_cores(exp, gains)
    world, body = sim.world, sim.body
    act = sim.actuators
    rec = blocks = thrust_enc = None
    if writer is not None:
        rec = run_encoder(sim.world_frame, sim.body_frame)
        topics = contract.run_topics(act.kind if act is not None else "ideal",
                                     sim.sensor is not None)
        for topic, typ in topics.items():
            writer.add_topic(topic, typ)
        if act is not None and act.kind == "thrusters":
            from rov_description.cdr import JointStateEncoder
            thrust_enc = JointStateEncoder(contract.BODY_FRAME, act.names)
        # the five topics of every step in blocks; with an actuator model the
        # run has more topics (and a slower control rate): message by message
        if block_steps and act is None and sim.sensor is None:
            blocks = StepBlocks(writer, rec, len(contract.STATE_NAMES), block_steps)
    message, t_end = "duration reached", 0.0
    head = None  # a step's first three messages, until its wrench and state are known
    try:
        while True:
            t_ns = sim.stamp_ns
            odom = sim.odometry()   # what sim_node publishes (copies)
            r = traj.sample(t_ns * 1e-9)
            if blocks is not None:
                head = (t_ns, odom, r)
            elif rec is not None:
                writer.write(contract.CLOCK, rec.clock(t_ns), t_ns, t_ns)
                writer.write(contract.ODOM, rec.odometry(t_ns, *odom), t_ns, t_ns)
                if sim.sensor is not None:   # what sim_node publishes with the odometry
                    writer.write(contract.GROUND_TRUTH, rec.odometry(t_ns, *sim.truth()), t_ns,
                                 t_ns)
                writer.write(contract.REFERENCE, rec.reference(t_ns, r), t_ns, t_ns)
            step = core.step(t_ns, *odom, world, body, r)   # what controller_node answers
            if step.state is None and rec is not None:
                # a held command (rejected input): the wrench alone, as controller_node
                # publishes it, so this step is written message by message
                if blocks is not None:
                    blocks.flush()
                    head = None
                    writer.write(contract.CLOCK, rec.clock(t_ns), t_ns, t_ns)
                    writer.write(contract.ODOM, rec.odometry(t_ns, *odom), t_ns, t_ns)
                    writer.write(contract.REFERENCE, rec.reference(t_ns, r), t_ns, t_ns)
                writer.write(contract.CMD_WRENCH, rec.wrench(t_ns, step.tau_out), t_ns, t_ns)
            elif blocks is not None:
                blocks.add(t_ns, odom, r, step.tau_out, step.state)
                head = None
            elif rec is not None:
                writer.write(contract.CMD_WRENCH, rec.wrench(t_ns, step.tau_out), t_ns, t_ns)
                writer.write(contract.CONTROLLER_STATE, rec.state(t_ns, step.state.tolist()),
                             t_ns, t_ns)
            if trace is not None:
                trace.t_ns.append(t_ns)
                trace.x.append(np.array(sim.plant.state_array))
                trace.tau.append(step.tau)
                trace.eta_d.append(r.eta_d)
            t_end = t_ns * 1e-9
            if sim.finished:
                break
            tau, reason, text = sim.check_command(t_ns, sim.body_frame, step.tau_out)
            if reason is not None:
                raise RuntimeError(f"simulator rejected the controller's command at "
                                   f"t = {t_ns * 1e-9:.9f} s ({reason}: {text})")
            sim.accept(t_ns, tau)
            try:
                sim.advance(tau)
            except PlantDiverged as exc:
                message = f"error: {exc}"
                break
            if act is not None and rec is not None:   # what sim_node publishes after it
                writer.write(contract.APPLIED_WRENCH, rec.wrench(t_ns, sim.applied), t_ns, t_ns)
                if thrust_enc is not None:
                    writer.write(contract.THRUSTERS,
                                 thrust_enc.encode(t_ns, act.f_cmd, sim.thrust), t_ns, t_ns)
            if progress is not None and sim.k % 1000 == 1:
                progress(sim.k - 1)
    finally:
        if blocks is not None:
            blocks.flush()
            if head is not None:  # the step an exception cut short: what a graph run records
                t_ns, odom, r = head
                writer.write(contract.CLOCK, rec.clock(t_ns), t_ns, t_ns)
                writer.write(contract.ODOM, rec.odometry(t_ns, *odom), t_ns, t_ns)
                writer.write(contract.REFERENCE, rec.reference(t_ns, r), t_ns, t_ns)
    return message, t_end


def warm_up() -> float:
    """Compile every kernel a run uses, or load them from numba's on-disk cache
    (rov_description.jit): a 10 ms batch run with a bag, a disturbance and a
    water current; and remove cache digests unused for a week. scripts/env.sh
    calls it after installing, so the first node or run does not pay the
    compilation (~5 s once per machine, measured).
    -> seconds taken."""
    import tempfile

    from rov_description import jit

    from .bag.writer import BagWriter

    t0 = time.perf_counter()
    jit.setup_cache()
    jit.prune_caches()
    exp = with_overrides(load_experiment("paper_base"), {
        "duration": 0.01, "disturbance": {"amplitude": [1.0] * 6, "frequency_hz": [1.0] * 6,
                                          "current_ned": [0.1, 0.0, 0.0]}})
    with tempfile.TemporaryDirectory(prefix="rov_warm_up_") as tmp:
        w = BagWriter(Path(tmp) / "bag")
        try:
            simulate(exp, writer=w)
        finally:
            w.close()
    return time.perf_counter() - t0


def _run_one(label, exp, gains, run_dir, suite, counter=None, tick=None):
    from .bag.writer import BagWriter

    t0 = time.monotonic()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=False)
    bag_dir = run_dir / "bag"
    writer = BagWriter(bag_dir)
    ok, message, t_end = False, "", 0.0

    def progress(k):
        if counter is not None:
            with counter.get_lock():
                counter.value += 1000
        if tick is not None:
            tick()

    try:
        message, t_end = simulate(exp, gains, writer=writer, progress=progress)
        ok = not message.startswith("error")
    except Exception as exc:  # report, never lose the bag
        message = f"error: {type(exc).__name__}: {exc}"
    finally:
        stats = {"batch": {"exit": message}}
        writer.add_metadata("rov_run", run_record(exp, label, suite, "batch", gains, stats))
        writer.close()
    return RunResult(label, run_dir, bag_dir, ok, message, time.monotonic() - t0, t_end)


class _Counter:
    """multiprocessing.Value's interface for the steps counter of a run in this process."""
    value = 0

    def get_lock(self):
        return contextlib.nullcontext()


_COUNTER = None


def _init_worker(counter):
    global _COUNTER
    _COUNTER = counter


def _worker(args):
    return _run_one(*args, counter=_COUNTER)


def run_batch(runs, out: Path, suite: str = "", single: bool = False, jobs: int | None = None,
              stream=sys.stderr) -> list[RunResult]:
    """Run [(label, experiment)] in-process on ``jobs`` worker processes."""
    import multiprocessing as mp

    out = Path(out)
    if out.exists():
        raise ExperimentError(f"output folder {out} already exists")
    work = []
    for label, exp in runs:
        run_dir = out if single else out / run_dir_name(label)
        work.append((label, exp, resolved_gains(exp), str(run_dir), suite))
    if not single:
        out.mkdir(parents=True)
    total_steps = sum(int(round(e["duration"] / e["control_period"])) for _, e, *_ in work)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(work)))
    results = []
    line = ProgressLine(stream, period=0.2)

    def show(steps):
        frac = min(1.0, steps / max(total_steps, 1))
        line.show(steps, total_steps, f"[{'#' * int(frac * 30):.<30}] runs {len(results)}/"
                  f"{len(work)}  {line.rate(steps):,.0f} steps/s")

    if jobs == 1:  # in this process, one after the other
        counter = _Counter()
        for w in work:
            res = _run_one(*w, counter=counter, tick=lambda: show(counter.value))
            results.append(res)
            if line.tty:
                line.newline()
            _report(res, stream)
        return results
    ctx = mp.get_context("spawn")  # rclpy and forked DDS state do not mix
    counter = ctx.Value("q", 0)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(counter,)) as pool:
        futs = [pool.submit(_worker, w) for w in work]
        pending = set(futs)
        while pending:
            done = {f for f in pending if f.done()}
            for f in done:
                res = f.result()
                results.append(res)
                if not line.tty:
                    _report(res, stream)
            pending -= done
            show(counter.value)
            time.sleep(0.2)
    line.newline()
    order = {lab: i for i, (lab, *_) in enumerate(work)}
    results.sort(key=lambda r: order[r.label])
    if line.tty:
        for res in results:
            _report(res, stream)
    return results


def _report(res, stream):
    status = "ok" if res.ok else "FAILED"
    print(f"[{res.label}] {status}: {res.message} ({res.wall_s:.1f} s wall); bag: {res.bag_dir}",
          file=stream, flush=True)


# ---- sweep files: rov_bringup/sweep.py (re-exported here) -------------------------
from .sweep import expand_sweep  # noqa: E402,F401
