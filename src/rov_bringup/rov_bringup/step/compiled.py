"""One compiled step: a whole batch run in one compiled loop.

``simulate`` (step/loop.py) is a Python loop over the step objects the nodes
wrap (``SimCore``, ``ControllerCore``, the trajectory). ``run`` here takes the
same objects, built by the same ``make_cores``, hands their state arrays to
one compiled function (``_run_steps``) and runs the step loop there. A step
is three calls and the recording, each the one form of its part:

    reference sample            rov_control.reference.reference_into (eq. 36, its slowed
                                clock, the helix, a set-point): Trajectory.sample's kernel
    the controller's step       rov_control.step.control_step, the function
                                ControllerCore.step calls, on the core's own arrays
    the simulator's step        rov_sim.step.sim_step, the function SimCore.advance
                                calls (command check, actuators, RK4 sub-steps,
                                sensing), on the arrays SimCore owns (SimCore.arrays)
    recording                   step.rows._put_row into MemoryRows' arrays (and the truth,
                                the actuation rows)

so the numbers are the same as the Python loop's to the last bit by
construction (tests/test_compiled_loop.py compares ``MemoryRows.digest`` of both
paths for every shipped experiment, every suite run, every option and the
four laws). The loop itself writes no part of a step; what it adds is what
a run records and two things the Python loop gets elsewhere:

* **The noise** is numpy's Generator (PCG64); numba's ``np.random`` is
  another stream. The loop takes the standard normals pre-drawn from the
  run's own generator, in the order the sensor would draw them (12 per
  measurement; one call of ``standard_normal((n, 12))`` gives the same
  numbers as n calls of 12, tested), as SimCore.advance draws a period's.
* **B f** of the recorded applied wrench is numpy's matrix-vector product
  (BLAS ``dgemv``, not a plain sum): the loop keeps the forces and the
  wrench is formed after the loop with the same numpy product, per row
  (one ``matmul`` over the stack of rows, a gemv each).

What it does not do, and where ``simulate`` runs the Python loop instead
(``unsupported`` gives the reason, logged at debug level and recorded in the
run's result as ``step_fallback``): writing a bag (the engine writes bags
with the Python loop: a run with a bag is a run to look at, not one of a
thousand), a ``Trace``, a controller without a compiled law
(``rov_control.step.LAWS``: the paper's four and robust_ptnftsmc), a
trajectory other than the four shipped, a run without an end
(``duration`` 0), and frames other than NED/FRD (the batch engine's).

The law is chosen by an integer inside ``control_step``, not by passing the
law's dispatcher as an argument: numba compiles a function with a dispatcher
argument per dispatcher, but does not cache such a specialisation on disk
(measured: a cache miss in every new process), so every worker process would
pay the loop's compilation. With the law id, the loop is compiled once per
machine (numba's cache via rov_description.jit) and loaded in a fraction of a
second afterwards (benchmarks/bench_compiled_loop.py prints both).
"""
from __future__ import annotations

import logging

import numpy as np

from rov_control.reference import reference_into
from rov_control.step import N_STATE, NO_LAW, OK, control_step
from rov_description.kernels import njit
from rov_sim.sensing import S_COUNT, S_ZI
from rov_sim.step import (A_DV, A_QAVAIL, A_QMEAS, A_QSTAMP, A_SI, A_Z, ACT_NONE, ACT_THRUSTERS,
                          DV_APPLIED, DV_COMMAND, DV_SIZE, DV_STATE, SI_ACT, SI_FORCES, SI_PK,
                          SI_T0NS, WRENCH,
                          sim_step)
from rov_sim.step import DIVERGED as SIM_DIVERGED
from rov_sim.step import OK as SIM_OK
from rov_sim.step import REJECTED as SIM_REJECTED

from rov_bringup.step.rows import _put_row

log = logging.getLogger(__name__)

#: the steps a chunk of the loop runs between two progress calls (as simulate's
#: progress(k) for k = 0, 1000, 2000, ...)
PROGRESS_EVERY = 1000


# ---- slots of the loop's integer array I ---------------------------------------------
(K, KEND, CPNS, LAW, TRAJ, SENSOR, ACT, SAT_OUT, ROW, APP_N, I_SIZE) = range(11)
# ---- slots of the float array F -------------------------------------------------------
(BOUND, F_SIZE) = range(2)
# ---- loop status ------------------------------------------------------------------------
RUNNING, FINISHED, DIVERGED, REJECTED, OVERFLOW = 0, 1, 2, 3, 4


@njit
def _run_steps(k_stop, I, F, Pc, kv, tmax_c, traj_p, ci, cf, ls, last_tau, T, V, has_tau,
               has_state, X, app_w, thr_a, thr_r, si, sf, P, x, tmax, dist, cur, wk, A, B, wts,
               lo, hi, fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail, qstamp, qmeas,
               meas, dv):
    """Control steps from I[K] until the run ends (-> FINISHED), the plant
    diverges (DIVERGED: ``dv`` says why), a command is refused (REJECTED: the
    command is ``last_tau``), the sensing's room ran out (OVERFLOW) or step
    k_stop is reached (RUNNING). Everything a step changes is in the arrays:
    the controller's (``ci``, ``cf``, ``ls``, ``last_tau``), the simulator's
    (``si`` to ``dv``, SimCore's: rov_sim.step.sim_arrays) and the rows'."""
    st = np.empty(V.shape[1] - 37)
    return _steps(k_stop, I, F, Pc, kv, tmax_c, traj_p, ci, cf, ls, last_tau, T, V, has_tau,
                  has_state, X, app_w, thr_a, thr_r, si, sf, P, x, tmax, dist, cur, wk, A, B,
                  wts, lo, hi, fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail, qstamp,
                  qmeas, meas, dv, np.empty((3, 6)), np.empty(13), np.empty(18), np.empty(4),
                  np.empty(6), np.empty(6), np.empty((5, 6)), np.empty(6), np.empty(6), st,
                  np.empty(st.shape[0] - N_STATE), np.full(V.shape[1] - 37, np.nan))


@njit(refcounts=False)
def _steps(k_stop, I, F, Pc, kv, tmax_c, traj_p, ci, cf, ls, last_tau, T, V, has_tau,
           has_state, X, app_w, thr_a, thr_r, si, sf, P, x, tmax, dist, cur, wk, A, B, wts, lo,
           hi, fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail, qstamp, qmeas, meas,
           dv, rd, o, mo, q_unit, e, ed, lout, tau_raw, tau, st, xo, nan_st):
    """``_run_steps``' loop, compiled without reference counts (no atomic count for
    each view a step takes of the rows and its temporaries), on the temporaries
    ``_run_steps`` makes once per call: rd (3 x 6), o (13), mo (18), q_unit (4), e,
    ed (6), lout (5 x 6), tau_raw, tau (6), st (the state row), xo (the law's row
    extras the rows record), nan_st (the state row of a held step: NaN)."""
    sensor = I[SENSOR] != 0
    act = I[ACT]
    while True:
        k = I[K]
        if k >= k_stop:
            return RUNNING
        t_ns = k * I[CPNS]
        src = meas if sensor else x
        for j in range(13):
            o[j] = src[j]
        reference_into(I[TRAJ], traj_p, t_ns * 1e-9, rd)   # Trajectory.sample's kernel
        # ---- ControllerCore.step: the controller's one compiled step (rov_control.step) ----
        held = control_step(I[LAW], t_ns * 1e-9, o[0:3], o[3:7], o[7:13], rd[0], rd[1], rd[2],
                            False, ci, cf, Pc, kv, F[BOUND], I[SAT_OUT] != 0, tmax_c, ls, mo,
                            q_unit, e, ed, lout, xo, tau_raw, tau, st, last_tau) != OK
        # ---- MemoryRows.add ----
        row = I[ROW]
        T[row] = t_ns
        _put_row(V[row], o[0:3], o[3:7], o[7:13], rd[0], rd[1], rd[2], last_tau,
                 nan_st if held else st)
        has_tau[row] = True
        has_state[row] = not held
        if sensor:
            for j in range(13):
                X[row, j] = x[j]
        I[ROW] = row + 1
        if I[KEND] != 0 and k >= I[KEND]:
            return FINISHED
        # ---- SimCore.advance: the simulator's one compiled step (rov_sim.step) ----
        si[SI_T0NS] = t_ns
        code = sim_step(last_tau, si, sf, P, x, tmax, dist, cur, wk, A, B, wts, lo, hi, fcmd, f,
                        fbar, fmean, astate, ab, taus, Z, sb, ss, qavail, qstamp, qmeas, meas, dv)
        if code == SIM_REJECTED:
            return REJECTED
        if code == SIM_DIVERGED:
            return DIVERGED
        if code != SIM_OK:
            return OVERFLOW
        # ---- MemoryRows.add_actuation ----
        app = I[APP_N]
        if act == ACT_THRUSTERS:
            for j in range(fcmd.shape[0]):
                thr_a[app, j] = fcmd[j]
                thr_r[app, j] = fmean[j]
        elif act != ACT_NONE:
            for j in range(6):
                app_w[app, j] = taus[0, j]
        I[K] = k + 1
        if act != ACT_NONE:
            I[APP_N] = app + 1


# ---- the Python side -----------------------------------------------------------------------
def unsupported(sim, core, traj) -> str | None:
    """Why this run cannot take the compiled loop (None: it can)."""
    from rov_control.core import ControllerCore
    from rov_control.reference import Trajectory
    from rov_sim.actuators import Actuators
    from rov_sim.core import SimCore
    from rov_sim.plant import Plant
    from rov_sim.sensing import OdometrySensor

    from numba import config

    if config.DISABLE_JIT:   # the loop as plain Python would be slower than the Python loop
        return "NUMBA_DISABLE_JIT=1 (nothing is compiled)"
    ctrl = core.ctrl
    if type(core) is not ControllerCore or core.envelope is not None:
        return "controller core: not the batch engine's ControllerCore"
    if core.law_id == NO_LAW:
        return f"controller {ctrl.name!r}: no compiled law (rov_control.step.LAWS)"
    if type(sim) is not SimCore or type(sim.plant) is not Plant:
        return "simulator: not SimCore with the compiled Plant"
    if not sim.ned_frd or sim.k_end <= 0:
        return "simulator: frames other than NED/FRD or a run without an end"
    if sim.actuators is not None and type(sim.actuators) is not Actuators:
        return "actuators: not rov_sim.actuators.Actuators"
    if sim.sensor is not None and type(sim.sensor) is not OdometrySensor:
        return "sensing: not rov_sim.sensing.OdometrySensor"
    if traj.KIND is None or type(traj).sample is not Trajectory.sample:
        return f"trajectory {traj.name!r}: not one of the shipped ones (reference_into)"
    return None


def run(sim, core, traj, memory, progress=None) -> tuple[str, float]:
    """The run of these step objects (fresh from ``batch.make_cores``, checked by
    ``unsupported``) into ``memory`` -> (exit message, final sim time), as
    ``batch.simulate``; raises the same RuntimeError for a refused command."""
    from rov_sim.plant import PlantDiverged

    plant, ctrl, act, sensor = sim.plant, core.ctrl, sim.actuators, sim.sensor
    k_end = int(sim.k_end)
    rows = k_end + 1
    if memory.T.size < memory.n + rows:   # room for every step (as MemoryRows.add grows)
        memory.grow(memory.n + rows - memory.T.size)
    if act is not None:
        memory.actuated = True
        memory.thruster_names = tuple(act.names) if act.kind == "thrusters" else ()
    if sensor is not None and memory.X is None:
        memory.X = np.full((memory.T.size, 13), np.nan)
    a = sim.arrays()   # the simulator's state, stepped in place by sim_step
    I = np.zeros(I_SIZE, np.int64)
    F = np.zeros(F_SIZE)
    I[K], I[KEND], I[CPNS] = sim.k, k_end, sim.cp_ns
    I[LAW], I[TRAJ] = core.law_id, traj.KIND
    I[SAT_OUT], I[ROW] = ctrl._sat_out, memory.n
    I[ACT] = a[A_SI][SI_ACT]
    a[A_SI][SI_FORCES] = WRENCH   # the controller's wrench
    F[BOUND] = ctrl._bound
    app_w, thr_a, thr_r = np.zeros((0, 6)), np.zeros((0, 0)), np.zeros((0, 0))
    if act is not None:
        if act.kind == "thrusters":
            thr_a, thr_r = np.empty((k_end, act.n)), np.empty((k_end, act.n))
        else:
            app_w = np.empty((k_end, 6))
    if sensor is not None:   # room in the delay line, the normals the sensor would draw
        I[SENSOR] = 1
        while sensor.qavail.shape[0] < sensor.ss[S_COUNT] + sensor.latency_ns // sensor.period_ns + 2:
            sensor._grow()
        a[A_QAVAIL], a[A_QSTAMP], a[A_QMEAS] = sensor.qavail, sensor.qstamp, sensor.qmeas
        sensor.ss[S_ZI] = 0
        if sensor._noisy:   # in its order: one call of (n, 12) gives the numbers of n calls
            t_max = k_end * sim.cp_ns
            n = (t_max - sensor.next_ns) // sensor.period_ns + 1 if t_max >= sensor.next_ns else 0
            a[A_Z] = sensor.rng.standard_normal((int(n), 12))
    X = memory.X if memory.X is not None else np.zeros((0, 13))
    args = (I, F, ctrl.model.P, ctrl._kv, ctrl.tau_max, traj.kernel_params, core.ci, core.cf,
            core.law_state, core.last_tau, memory.T, memory.V, memory.has_tau, memory.has_state,
            X, app_w, thr_a, thr_r, *a)
    while True:
        # simulate calls progress(k) after the step that makes sim.k % 1000 == 1
        stop = ((int(I[K]) - 1) // PROGRESS_EVERY + 1) * PROGRESS_EVERY + 1 \
            if progress is not None else np.iinfo(np.int64).max
        status = _run_steps(stop, *args)
        if status == OVERFLOW:   # cannot happen: the ring holds every measurement in flight
            raise RuntimeError("compiled loop: the sensing delay line overflowed or ran out of "
                               "pre-drawn noise")
        if status != RUNNING:
            break
        progress(int(I[K]) - 1)
    # ---- the objects' state after the run, and what MemoryRows keeps --------------------
    n = int(I[ROW])
    memory.n = n
    sim.k, plant._k = int(I[K]), int(a[A_SI][SI_PK])
    if act is not None:
        m = int(I[APP_N])
        stamps = np.arange(m, dtype=np.int64) * sim.cp_ns
        if act.kind == "thrusters":
            B = act.model.B
            # numpy's B f per row, as SimCore forms it: matmul over the stack of (n, 1)
            # columns is one BLAS gemv per row, the call B @ f makes (the same bits,
            # tests/test_compiled_loop.py; 3,000 rows 8.2 -> 0.4 ms), where F @ B.T
            # (one gemm) would round differently
            memory.add_actuation_block(stamps, np.matmul(B, thr_r[:m, :, None])[:, :, 0],
                                       thr_a[:m], thr_r[:m])
        else:
            memory.add_actuation_block(stamps, app_w[:m])
    t_ns = int(memory.T[n - 1])
    t_end = t_ns * 1e-9
    if status == FINISHED:
        return "duration reached", t_end
    if status == DIVERGED:
        dv = a[A_DV]
        try:
            plant._diverged(dv[DV_STATE:DV_COMMAND].copy(), dv[DV_COMMAND:DV_APPLIED].copy(),
                            dv[DV_APPLIED:DV_SIZE].copy())
        except PlantDiverged as exc:
            return f"error: {exc}", t_end
    tau, reason, text = sim.check_command(t_ns, sim.body_frame, core.last_tau.copy())
    raise RuntimeError(f"simulator rejected the controller's command at "
                       f"t = {t_ns * 1e-9:.9f} s ({reason}: {text})")
