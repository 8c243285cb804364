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
import logging
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rov_description import contract
from rov_description.kernels import njit

from .experiment import ExperimentError, load_experiment, run_dir_name, with_overrides
from .runs import ProgressLine, RunResult, finish_bag, unfinished_bag_message
from .runrecord import controller_class as _controller_class
from .runrecord import resolved_gains, run_record
from .runrecord import vehicle as _vehicle

_log = logging.getLogger(__name__)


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
        if col != _ROW_HEAD + n_state:  # the layout _put_row writes (a plugin's STATE_EXTRA too)
            raise ValueError(f"StepBlocks: {col} doubles per step, _put_row writes "
                             f"{_ROW_HEAD + n_state}")
        self._T = np.empty(self.steps, dtype=np.uint64)
        self._V = np.empty((self.steps, col))
        self._n = 0

    def grow(self, extra: int) -> None:
        """Room for ``extra`` more rows."""
        self.T = np.concatenate([self.T, np.empty(extra, np.int64)])
        self.V = np.concatenate([self.V, np.empty((extra, self.V.shape[1]))])
        self.has_tau = np.concatenate([self.has_tau, np.zeros(extra, bool)])
        self.has_state = np.concatenate([self.has_state, np.zeros(extra, bool)])
        if self.X is not None:
            self.X = np.concatenate([self.X, np.empty((extra, 13))])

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


#: doubles per step in StepBlocks.FIELDS order before the controller state: odometry 13,
#: reference 18, wrench 6; then the state row (contract.STATE_NAMES, 44, and a plugin's
#: STATE_EXTRA: ControllerCore.state_names)
_ROW_HEAD = 13 + 18 + 6
_ROW_WIDTH = _ROW_HEAD + len(contract.STATE_NAMES)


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


class MemoryRows:
    """A run's recorded numbers kept in memory instead of a bag: per control
    step its stamp and the doubles a bag row holds (``_put_row``'s layout:
    odometry, reference, wrench, controller state), whether the wrench and the
    state were sent (a held command has no state; the step an exception cut
    short has neither). ``to_run`` gives the analysis' Run through the same
    function ``rov-analyze`` builds it with from a bag
    (``analysis.load.run_from_series``), so the metrics are the same
    (tests/test_montecarlo.py compares them with the metrics of the run's bag).
    60 s at 1 kHz: 60,001 rows x 81 doubles, 39 MB. The state columns follow
    the core's ``state_names`` (``use_state_names``, called by ``simulate``
    before the first row: STATE_NAMES and a plugin's STATE_EXTRA)."""

    def __init__(self, rows: int):
        rows = max(1, int(rows))
        self.T = np.empty(rows, dtype=np.int64)
        self.state_names: tuple = contract.STATE_NAMES
        self.V = np.empty((rows, _ROW_WIDTH))
        self.has_tau = np.zeros(rows, dtype=bool)
        self.has_state = np.zeros(rows, dtype=bool)
        self.n = 0
        self._nan_state = np.full(len(contract.STATE_NAMES), np.nan)
        self._nan_tau = np.full(6, np.nan)
        # runs with an actuator model: what sim_node publishes after each period
        # (/rov/applied_wrench; /rov/thrusters with thrusters), as the bag has them
        self.X = None   # (rows, 13) the exact state (/rov/ground_truth), runs with a sensing model
        self.actuated = False
        self.thruster_names: tuple = ()
        #: which step loop filled these rows ('compiled', 'python'; batch.simulate) and,
        #: for a run the compiled loop does not support, why (rov_bringup.fused.unsupported)
        self.step: str | None = None
        self.step_fallback: str | None = None
        self._app_t, self._app_w, self._thr_t, self._thr_a, self._thr_r = [], [], [], [], []

    @staticmethod
    def planned_bytes(exp: dict) -> int:
        """What the rows of run ``exp`` take: per step the row's doubles, stamp and
        flags (658 B), the exact state of a sensing run (104 B) and, with an
        actuator model, the per-period wrench and thruster forces kept as Python
        objects (~0.7 kB). Measured on 10 s runs: 658 B a step for paper_base,
        1,450 B for realistic (this gives 658 and 1,462)."""
        rows = int(math.ceil(exp["duration"] / exp["control_period"] - 1e-9)) + 1
        actuated = (exp.get("actuators") or {}).get("kind", "ideal") != "ideal"
        sensing = bool((exp.get("sensing") or {}).get("enabled"))
        per_row = 8 * _ROW_WIDTH + 10 + (8 * 13 if sensing else 0) + (700 if actuated else 0)
        return rows * per_row

    def use_state_names(self, names) -> None:
        """The controller-state columns of these rows (before the first row)."""
        names = tuple(names)
        if names == self.state_names:
            return
        if self.n:
            raise ValueError("state_names: must be set before the first row")
        self.state_names = names
        self.V = np.empty((self.T.size, _ROW_HEAD + len(names)))
        self._nan_state = np.full(len(names), np.nan)

    def add_actuation(self, t_ns: int, applied, f_alloc=None, f_real=None) -> None:
        self._app_t.append(t_ns)
        self._app_w.append(np.array(applied, dtype=float))
        if f_alloc is not None:
            self._thr_t.append(t_ns)
            self._thr_a.append(np.array(f_alloc, dtype=float))
            self._thr_r.append(np.array(f_real, dtype=float))

    def add(self, t_ns: int, odom, ref, tau=None, state=None, truth=None) -> None:
        i = self.n
        if i >= self.T.size:  # a run past its planned end (never in a batch run): grow
            self.grow(max(1024, self.T.size))
        self.T[i] = t_ns
        _put_row(self.V[i], odom[0], odom[1], odom[2], ref.eta_d, ref.eta_d_dot, ref.eta_d_ddot,
                 self._nan_tau if tau is None else tau,
                 self._nan_state if state is None else state)
        self.has_tau[i] = tau is not None
        self.has_state[i] = state is not None
        if truth is not None:
            if self.X is None:
                self.X = np.full((self.T.size, 13), np.nan)
            self.X[i, 0:3], self.X[i, 3:7], self.X[i, 7:13] = truth
        self.n = i + 1

    def digest(self) -> str:
        """BLAKE2b of every recorded stamp, double and flag: equal digests = the
        same run to the last bit."""
        import hashlib
        h = hashlib.blake2b(digest_size=16)
        n = self.n
        for a in (self.T[:n], self.V[:n], self.has_tau[:n], self.has_state[:n]):
            h.update(np.ascontiguousarray(a).tobytes())
        if self.X is not None:
            h.update(np.ascontiguousarray(self.X[:n]).tobytes())
        for a in (self._app_t, self._app_w, self._thr_t, self._thr_a, self._thr_r):
            if a:
                h.update(np.ascontiguousarray(np.array(a)).tobytes())
        return h.hexdigest()

    def to_run(self, record: dict, label: str, path: str = ""):
        """The analysis' Run of these rows (frames NED/FRD, as the batch engine
        publishes them)."""
        from .analysis.load import run_from_series

        n = self.n
        T, V = self.T[:n], self.V[:n]
        q = V[:, [6, 3, 4, 5]]       # the message's x y z w -> [w x y z], as load.py
        pos, lin, ang = V[:, 0:3], V[:, 7:10], V[:, 10:13]
        truth = self.X is not None
        if truth:   # what rov-analyze measures when the bag has /rov/ground_truth
            X = self.X[:n]
            pos, q, lin, ang = X[:, 0:3], X[:, 3:7], X[:, 7:10], X[:, 10:13]
        st, wt = self.has_state[:n], self.has_tau[:n]
        # views where every step has its state / wrench (the usual case): no copy of
        # the 44 state columns (21 MB for 60 s at 1 kHz)
        s_sel = slice(None) if st.all() else st
        w_sel = slice(None) if wt.all() else wt
        act = None
        if self.actuated:
            k = len(self.thruster_names)
            thr = ((np.array(self._thr_a).reshape(-1, k), np.array(self._thr_r).reshape(-1, k))
                   if self._thr_t else (np.zeros((0, 0)), np.zeros((0, 0))))
            act = (np.array(self._app_t, dtype=np.int64), np.array(self._app_w).reshape(-1, 6),
                   np.array(self._thr_t, dtype=np.int64), self.thruster_names, *thr)
        return run_from_series(
            path, label, record, T, pos, q, lin, ang,
            T, V[:, 13:19], T[s_sel], self.state_names, V[s_sel, 37:], T[w_sel],
            V[w_sel, 31:37], ref_dot=V[:, 19:25], ref_ddot=V[:, 25:31], actuation=act,
            truth=truth,
            counts={contract.ODOM: n, contract.REFERENCE: n, contract.CMD_WRENCH: int(wt.sum()),
                    contract.CONTROLLER_STATE: int(st.sum()),
                    **({contract.APPLIED_WRENCH: len(self._app_t)} if self.actuated else {}),
                    **({contract.THRUSTERS: len(self._thr_t)} if self._thr_t else {})})


def make_cores(exp: dict, gains: dict | None = None):
    """The run's step objects for an experiment: (SimCore, ControllerCore,
    trajectory), built as the three nodes build theirs from the same fields."""
    from rov_control.core import ControllerCore
    from rov_control.reference import make_trajectory
    from rov_description.model import VehicleModel
    from rov_sim import schema
    from rov_sim.core import SimCore

    gains = resolved_gains(exp) if gains is None else gains
    fields = schema.check(schema.SimFields, {k: exp[k] for k in schema.SimFields.model_fields})
    sim = SimCore.build(fields, _vehicle(exp["vehicle"]), exp["initial_state"],
                        exp["initial_velocity"], contract.WORLD_FRAME, contract.BODY_FRAME)
    ctrl = _controller_class(exp["controller"])(
        VehicleModel(_vehicle(exp["controller_vehicle"] or exp["vehicle"])), gains)
    core = ControllerCore(ctrl, euler_seed=list(exp["initial_state"][3:]), extra_state=True)
    traj = make_trajectory(exp["trajectory"], exp["trajectory_params"] or None)
    return sim, core, traj


#: how ``simulate`` runs a run's steps: ``auto`` (the compiled loop of
#: rov_bringup.fused where it supports the run, else the Python loop), ``compiled``
#: (the compiled loop or an error saying why not), ``python`` (the Python loop)
STEPS = ("auto", "compiled", "python")
#: the environment variable that sets the default of ``step`` (e.g. ROV_BATCH_STEP=python)
STEP_ENV = "ROV_BATCH_STEP"


def step_choice(step: str | None = None) -> str:
    """``step``, or $ROV_BATCH_STEP, or 'auto'; ExperimentError for another value."""
    value = step if step is not None else (os.environ.get(STEP_ENV) or "auto")
    if value not in STEPS:
        src = "step" if step is not None else STEP_ENV
        raise ExperimentError(f"{src}: must be one of {', '.join(STEPS)}, got {value!r}")
    return value


def simulate(exp: dict, gains: dict | None = None, *, writer=None, trace: Trace | None = None,
             progress=None, block_steps: int = 512, memory: MemoryRows | None = None,
             step: str | None = None) -> tuple[str, float]:
    """Run one experiment; -> (exit message, final sim time). Writes every
    message a graph run would record to ``writer`` (a BagWriter) if given:
    ``block_steps`` steps at a time (``StepBlocks``), or message by message
    with ``block_steps=0``; and the same numbers to ``memory`` if given.

    ``step`` (``STEPS``; default $ROV_BATCH_STEP or 'auto'): a run with no
    ``writer`` and no ``trace`` takes the compiled loop (rov_bringup.fused,
    the same numbers to the last bit) when it supports the run; otherwise the
    Python loop below, with the reason logged at debug level and kept in
    ``memory.step_fallback``. ``memory.step`` says which loop ran."""
    from rov_control.messages import run_encoder
    from rov_sim.plant import PlantDiverged

    step = step_choice(step)
    sim, core, traj = make_cores(exp, gains)
    if step != "python":
        why = ("a bag is written" if writer is not None else "a Trace is kept"
               if trace is not None else None)
        if why is None:
            from . import fused
            why = fused.unsupported(sim, core, traj)
        if why is None:
            if memory is None:   # the loop writes its rows somewhere
                memory = MemoryRows(sim.k_end + 1)
            memory.step, memory.step_fallback = "compiled", None
            return fused.run(sim, core, traj, memory, progress)
        if step == "compiled":
            raise ExperimentError(f"step: compiled is not supported for this run ({why})")
        _log.debug("batch run of %r: the Python step loop (%s)", exp.get("name"), why)
        if memory is not None:
            memory.step_fallback = why
    if memory is not None:
        memory.step = "python"
        memory.use_state_names(core.state_names)
    world, body = sim.world, sim.body
    act = sim.actuators
    rec = blocks = thrust_enc = None
    if writer is not None:
        rec = run_encoder(sim.world_frame, sim.body_frame, core.state_names)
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
            blocks = StepBlocks(writer, rec, len(core.state_names), block_steps)
    if memory is not None and act is not None:
        memory.actuated = True
        memory.thruster_names = tuple(act.names) if act.kind == "thrusters" else ()
    message, t_end = "duration reached", 0.0
    head = None  # a step's first three messages, until its wrench and state are known
    cut = None   # the same for memory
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
            if memory is not None:
                truth = sim.truth() if sim.sensor is not None else None
                cut = (t_ns, odom, r, None, None, truth)
            step = core.step(t_ns, *odom, world, body, r)   # what controller_node answers
            if memory is not None:
                memory.add(t_ns, odom, r, step.tau_out, step.state, truth)
                cut = None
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
            if act is not None and memory is not None:
                if act.kind == "thrusters":
                    memory.add_actuation(t_ns, sim.applied, act.f_cmd, sim.thrust)
                else:
                    memory.add_actuation(t_ns, sim.applied)
            if act is not None and rec is not None:   # what sim_node publishes after it
                writer.write(contract.APPLIED_WRENCH, rec.wrench(t_ns, sim.applied), t_ns, t_ns)
                if thrust_enc is not None:
                    writer.write(contract.THRUSTERS,
                                 thrust_enc.encode(t_ns, act.f_cmd, sim.thrust), t_ns, t_ns)
            if progress is not None and sim.k % 1000 == 1:
                progress(sim.k - 1)
    finally:
        if cut is not None:   # the step an exception cut short: its odometry and reference
            memory.add(*cut)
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
    compilation (~5 s once per machine for the kernels, ~11 s more for the
    compiled step loop, measured).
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
    # the compiled step loop (rov_bringup.fused; ~11 s to compile, measured): one
    # specialisation serves every run it supports
    simulate(exp, memory=MemoryRows(16))
    return time.perf_counter() - t0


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

    from .bag.writer import BagWriter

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
        from .analysis.load import SkipBag
        from .analysis.metrics import Settings, run_metrics
        info["digest"] = memory.digest()
        try:
            m = run_metrics(memory.to_run(record, label, str(bag_dir or "")),
                            settings or Settings())
        except SkipBag as exc:
            info["metrics_error"] = str(exc)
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


class _Counter:
    """multiprocessing.Value's interface for the steps counter of a run in this process."""
    value = 0

    def get_lock(self):
        return contextlib.nullcontext()


def run_batch(runs, out: Path, suite: str = "", single: bool = False, jobs: int | None = None,
              stream=sys.stderr, *, scheduler: str | None = None, bags="all",
              meta: list | None = None, sweep_info: dict | None = None,
              settings: dict | None = None, step: str | None = None) -> list[RunResult]:
    """Run [(label, experiment)] in-process: on ``jobs`` local worker processes,
    or on the Dask cluster at ``scheduler`` (rov_bringup.engine). Each run's
    metrics are computed where it runs; ``bags`` (``all``, ``none``,
    ``failed``, ``first N``; rov_bringup.montecarlo.bag_policy) says which
    runs write a bag. ``meta``: per run, what to record with its result (seed,
    draws); ``settings``: the metrics' Settings fields (bands, f_hf); ``step``: how
    the runs without a bag run their steps (``STEPS``, default $ROV_BATCH_STEP or
    'auto': the compiled loop where supported). Unless ``single``, the results go to ``out/results.jsonl`` (one
    line per run, as they finish) and ``out/results.csv`` (ordered by run id),
    and ``sweep_info`` to ``out/sweep.json``."""
    import json

    from . import engine
    from .montecarlo import bag_policy, write_results_csv

    out = Path(out)
    if out.exists():
        raise ExperimentError(f"output folder {out} already exists")
    policy = bag_policy(bags)
    step = step_choice(step)   # a bad value: one line before any folder is made
    if scheduler is not None:   # a scheduler that does not answer: one line, no folder made
        cl = engine.check_scheduler(scheduler)
        print(f"Dask scheduler {scheduler}: {cl['workers']} worker(s), {cl['threads']} "
              "thread(s)", file=stream, flush=True)
    if scheduler is None:
        _check_memory(runs)    # before any folder is made
    tasks = []
    for i, (label, exp) in enumerate(runs):
        run_dir = out if single else out / run_dir_name(label)
        bag, on_fail = policy(i)
        tasks.append(engine.Task(i, label, exp, resolved_gains(exp), str(run_dir), suite,
                                 bag, on_fail, dict(meta[i]) if meta else {},
                                 dict(settings) if settings else None, step))
    if not single:
        out.mkdir(parents=True)
        if sweep_info is not None:
            (out / "sweep.json").write_text(json.dumps(sweep_info, indent=1, sort_keys=True))
    total_steps = sum(int(round(t.exp["duration"] / t.exp["control_period"])) for t in tasks)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(tasks)))
    col = engine.Collector(len(tasks))
    line = ProgressLine(stream, period=0.2)
    jsonl = None if single else open(out / "results.jsonl", "w")

    def show(steps):
        frac = min(1.0, steps / max(total_steps, 1))
        line.show(steps, total_steps, f"[{'#' * int(frac * 30):.<30}] runs {len(col.results)}/"
                  f"{len(tasks)}  {line.rate(steps):,.0f} steps/s")

    def on_result(res):
        if not col.add(res):
            return
        if jsonl is not None:
            try:
                jsonl.write(json.dumps(res, sort_keys=True, allow_nan=False) + "\n")
                jsonl.flush()
            except OSError as exc:
                exc.filename = exc.filename or str(out / "results.jsonl")
                raise
        if scheduler is not None:
            show(sum(int(r.get("steps") or 0) for r in col.results.values()))
        if not line.tty or jobs == 1:
            if line.tty:
                line.newline()
            _report(res, stream)

    ran = False
    try:
        if scheduler is not None:
            engine.run_dask(tasks, scheduler, on_result)
        else:
            engine.run_local(tasks, jobs, on_result, on_tick=show)
        ran = True
    finally:
        if jsonl is not None:
            try:
                jsonl.close()
            except OSError as exc:   # a full disk: say which file; an earlier error goes first
                if ran:
                    exc.filename = exc.filename or str(out / "results.jsonl")
                    raise
    line.newline()
    ordered = [col.results[t.run_id] for t in tasks if t.run_id in col.results]
    if line.tty and jobs > 1:
        for res in ordered:
            _report(res, stream)
    if col.duplicates:
        print(f"{col.duplicates} result(s) of runs already reported were ignored "
              f"({col.mismatched} with other numbers)", file=stream, flush=True)
    if not single:
        write_results_csv(ordered, out / "results.csv")
        import shutil
        left = sorted(out.glob(".*.partial-*"))   # bags of attempts cut short (a lost worker)
        for d in left:
            shutil.rmtree(d, ignore_errors=True)
        if left:
            print(f"removed {len(left)} bag folder(s) of run attempts cut short (their runs "
                  "were run again)", file=stream, flush=True)
    return [RunResult(r["label"], Path(r["run_dir"]) if r.get("run_dir") else None,
                      Path(r["bag"]) if r.get("bag") else None, r["ok"], r["message"],
                      r["wall_s"], r["sim_s"], metrics=r.get("metrics"),
                      info={k: v for k, v in r.items() if k != "metrics"}) for r in ordered]


def _report(res, stream):
    status = "ok" if res["ok"] else "FAILED"
    where = f"bag: {res['bag']}" if res.get("bag") else "no bag"
    print(f"[{res['label']}] {status}: {res['message']} ({res['wall_s']:.1f} s wall); {where}",
          file=stream, flush=True)


# ---- sweep files: rov_bringup/sweep.py (re-exported here) -------------------------
from .sweep import expand_sweep  # noqa: E402,F401
