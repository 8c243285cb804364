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

import logging
import os
import time
from pathlib import Path

import numpy as np
from rov_description import contract

from rov_bringup.experiment.spec import ExperimentError, load_experiment, with_overrides
from rov_bringup.experiment.record import controller_class as _controller_class
from rov_bringup.experiment.record import resolved_gains
from rov_bringup.experiment.record import vehicle as _vehicle
from rov_bringup.step.blocks import StepBlocks
from rov_bringup.step.memory import MemoryRows
from rov_bringup.step.rows import Trace

_log = logging.getLogger(__name__)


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
#: rov_bringup.step.compiled where it supports the run, else the Python loop), ``compiled``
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
    ``writer`` and no ``trace`` takes the compiled loop (rov_bringup.step.compiled,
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
            from rov_bringup.step import compiled
            why = compiled.unsupported(sim, core, traj)
        if why is None:
            if memory is None:   # the loop writes its rows somewhere
                memory = MemoryRows(sim.k_end + 1)
            memory.step, memory.step_fallback = "compiled", None
            memory.use_state_names(core.state_names)
            return _flag_held(core, *compiled.run(sim, core, traj, memory, progress))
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
    rec = blocks = thrust_enc = scene = None
    if writer is not None:
        from rov_bringup.bag.qos import qos_profile
        from rov_bringup.experiment.scene import SceneRecorder
        rec = run_encoder(sim.world_frame, sim.body_frame, core.state_names)
        topics = contract.run_topics(act.kind if act is not None else "ideal",
                                     sim.sensor is not None)
        offered = [qos_profile(**contract.QOS)]   # what the graph's nodes offer
        for topic, typ in topics.items():
            writer.add_topic(topic, typ, offered)
        # /tf, /tf_static, /robot_description and the paths, as a graph run records them
        scene = SceneRecorder(writer=writer)
        scene.start(sim.stamp_ns)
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
            if scene is not None:
                scene.pose(t_ns, odom[0], odom[1], world, body)
                scene.reference_pose(t_ns, r.eta_d)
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
        if scene is not None:
            scene.finish()   # the paths' newest poses
    return _flag_held(core, message, t_end)


def _flag_held(core, message: str, t_end: float) -> tuple[str, float]:
    """The run's exit message, an error when the law's output or internal state
    went non-finite at some step (each such step held the last safe command and
    was counted, ``ControllerCore.rejected['law_non_finite']``): the run fails in
    its result instead of being reported as it ran."""
    n = core.rejected.get("law_non_finite", 0)
    if n and not message.startswith("error"):
        return (f"error: the controller's law was non-finite at {n} step(s) "
                "(each held the last safe command)"), t_end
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

    from rov_bringup.bag.writer import BagWriter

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
    # the compiled step loop (rov_bringup.step.compiled; ~11 s to compile, measured): one
    # specialisation serves every run it supports
    simulate(exp, memory=MemoryRows(16))
    return time.perf_counter() - t0
