"""One compiled step: a whole batch run in one compiled loop.

``simulate`` (step/loop.py) is a Python loop over the step objects the nodes
wrap (``SimCore``, ``ControllerCore``, the trajectory). ``run`` here takes the
same objects, built by the same ``make_cores``, hands their state arrays to
one compiled function (``_run_steps``) and runs the step loop there:

    reference sample            rov_control.reference.reference_into (eq. 36, its slowed
                                clock, the helix, a set-point): Trajectory.sample's kernel
    the controller's step       rov_control.step.control_step: the one compiled step
                                ControllerCore.step calls (unit quaternion, eq. 1,
                                the law by its id, eq. 4 and the bound, the hold
                                policy, the state row), on the core's own arrays
    command policy              SimCore.check_command (finite) and accept
    actuators                   rov_sim.actuators.thrusters_command / thrusters_advance_steps
                                (thrusters), the box clip (kernels.clip_box)
    plant                       rov_sim.plant._rk4_steps (disturbance, current, divergence)
    sensing                     OdometrySensor.sample: sampling instants, the latency
                                delay line (a ring buffer); rov_sim.sensing.measure_into
                                (noise and bias), the kernel OdometrySensor.measure calls
    recording                   step.rows._put_row into MemoryRows' arrays (and the truth,
                                the actuation rows)

so the numbers are the same to the last bit (tests/test_fused.py compares
``MemoryRows.digest`` of both paths for every shipped experiment it
supports and the four laws). Two things need care for that:

* **The noise** is numpy's Generator (PCG64); numba's ``np.random`` is
  another stream. The loop takes the standard normals pre-drawn from the
  run's own generator, in the order the sensor would draw them (12 per
  measurement; one call of ``standard_normal((n, 12))`` gives the same
  numbers as n calls of 12, tested).
* **B f** of the recorded applied wrench is numpy's matrix-vector product
  (BLAS ``dgemv``, not a plain sum): the loop keeps the forces and the
  wrench is formed after the loop with the same numpy product, per row.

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
second afterwards (benchmarks/bench_fused.py prints both).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from rov_control.controllers.base import _all_finite
from rov_control.reference import reference_into
from rov_control.step import NO_LAW, OK, ROBUST, control_step
from rov_description.kernels import clip_box, njit
from rov_sim.actuators import thrusters_advance_steps, thrusters_command
from rov_sim.plant import _rk4_steps
from rov_sim.sensing import S_COUNT, S_OVER, S_ZI, sense

from rov_bringup.step.rows import _put_row

log = logging.getLogger(__name__)

#: the steps a chunk of the loop runs between two progress calls (as simulate's
#: progress(k) for k = 0, 1000, 2000, ...)
PROGRESS_EVERY = 1000


# ---- slots of the loop's integer array I ---------------------------------------------
(K, PK, KEND, NSUB, CPNS, STEPNS, LAW, TRAJ, SENSOR, ACT, SUBSTEP, DIST_ON, HAS_CUR,
 SAT, SAT_OUT, ROW, MAXIT, APP_N, STATUS, I_SIZE) = range(20)
# ---- slots of the float array F -------------------------------------------------------
(DT, T0, BOUND, DECAY, GAIN, DB_FWD, DB_REV, TOL, F_SIZE) = range(9)
# ---- loop status ------------------------------------------------------------------------
RUNNING, FINISHED, DIVERGED, REJECTED = 0, 1, 2, 3
# actuator kinds
ACT_NONE, ACT_BOX, ACT_THRUSTERS = 0, 1, 2


# ---- the pieces of a step ----------------------------------------------------------------
@njit
def _run_steps(k_stop, I, F, P, Pc, kv, tmax_p, tmax_c, dist, cur, x, meas, traj_p,
               A, Bm, wts, lo, hi, fcmd, f, fbar, fmean, astate, ab, taus,
               Z, std, bias, ss, qavail, qstamp, qmeas, ci, cf, ls, last_tau, T, V, has_tau, has_state, X,
               app_w, thr_a, thr_r, bad, tau_c, tau_a):
    """Control steps from I[K] until the run ends (-> FINISHED), the plant
    diverges (DIVERGED: the failing state in ``bad``, the plant's command in
    tau_c / tau_a), a command is refused (REJECTED: the command in tau_c) or
    step k_stop is reached (RUNNING). Everything a step changes is in the
    arrays (the module docstring names the Python code each part follows)."""
    rd = np.empty((3, 6))
    o = np.empty(13)
    mo = np.empty(18)
    q_unit = np.empty(4)
    e = np.empty(6)
    ed = np.empty(6)
    lout = np.empty((5, 6))
    tau_raw = np.empty(6)
    tau = np.empty(6)
    xo = np.empty(0)
    st = np.empty(V.shape[1] - 37)
    nan_st = np.full(V.shape[1] - 37, np.nan)
    wr = np.empty(6)
    wa = np.empty(6)
    sensor = I[SENSOR] != 0
    act = I[ACT]
    nsub = I[NSUB]
    while True:
        k = I[K]
        if k >= k_stop:
            return RUNNING
        t_ns = k * I[CPNS]
        src = meas if sensor else x
        for j in range(13):
            o[j] = src[j]
        reference_into(I[TRAJ], traj_p, t_ns * 1e-9, rd)   # Trajectory.sample's kernel
        # ---- ControllerCore.step: the one compiled step (rov_control.step) ----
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
        # ---- SimCore.check_command, accept ----
        if not _all_finite(last_tau):
            for j in range(6):
                tau_c[j] = last_tau[j]
            return REJECTED
        # ---- SimCore.advance ----
        app = I[APP_N]
        if act == ACT_THRUSTERS:
            thrusters_command(A, Bm, wts, last_tau, lo, hi, F[DB_FWD], F[DB_REV], fcmd, astate,
                              ab, F[TOL], I[MAXIT])
            thrusters_advance_steps(Bm, fcmd, f, F[DECAY], F[GAIN], lo, hi, nsub, taus, fbar,
                                    fmean)
            for j in range(fcmd.shape[0]):
                thr_a[app, j] = fcmd[j]
                thr_r[app, j] = fmean[j]
        elif act == ACT_BOX:
            clip_box(last_tau, tmax_p, wa)
            for i in range(nsub):
                for j in range(6):
                    taus[i, j] = wa[j]
            for j in range(6):
                app_w[app, j] = wa[j]
        per_sub = I[SUBSTEP] != 0
        n_calls = nsub if per_sub else 1
        n_each = 1 if per_sub else nsub
        for i in range(n_calls):
            for j in range(6):
                wr[j] = taus[i, j] if act != ACT_NONE else last_tau[j]
            if I[SAT] != 0:   # Plant(saturate=True)
                clip_box(wr, tmax_p, wa)
            else:
                for j in range(6):
                    wa[j] = wr[j]
            done = _rk4_steps(P, x, wa, n_each, F[DT], F[T0], I[PK], dist, I[DIST_ON] != 0,
                              cur, I[HAS_CUR] != 0, bad)
            I[PK] += done
            if done < n_each:
                for j in range(6):
                    tau_c[j] = wr[j]
                    tau_a[j] = wa[j]
                return DIVERGED
            if sensor:
                sense(t_ns + (i + 1) * I[STEPNS], x, ss, Z, std, bias, qavail, qstamp, qmeas,
                      meas)
                if ss[S_OVER] != 0:
                    return RUNNING
        I[K] = k + 1
        if act != ACT_NONE:
            I[APP_N] = app + 1


# ---- the Python side -----------------------------------------------------------------------
def _followed():
    """The simulator's Python methods whose order the loop writes again (the control
    period: command check, actuators, RK4 sub-steps), as (owner, name): a run where
    one of them is not the one written in its own module (a test's monkeypatch)
    keeps the Python loop. The controller's step, the trajectories and the sensor
    are the compiled functions the loop calls, so they are not listed."""
    from rov_sim.actuators import Actuators
    from rov_sim.core import SimCore
    from rov_sim.plant import Plant

    names = {SimCore: ("odometry", "truth", "check_command", "accept", "advance"),
             Plant: ("step", "saturated"), Actuators: ("command", "advance", "advance_steps")}
    return [(owner, n) for owner, ns in names.items() for n in ns]


def _patched(owner, name) -> bool:
    fn = getattr(owner, name)
    if isinstance(owner, type):
        home = next((c for c in owner.__mro__ if name in c.__dict__), owner)
        return (getattr(fn, "__module__", None) != home.__module__
                or getattr(fn, "__qualname__", None) != f"{home.__name__}.{name}")
    return (getattr(fn, "__module__", None) != owner.__name__
            or getattr(fn, "__qualname__", None) != name)


def unsupported(sim, core, traj) -> str | None:
    """Why this run cannot take the compiled loop (None: it can)."""
    from rov_description.contract import STATE_NAMES
    from rov_control.core import ControllerCore
    from rov_control.reference import Trajectory
    from rov_sim.actuators import Actuators
    from rov_sim.core import SimCore
    from rov_sim.plant import Plant
    from rov_sim.sensing import OdometrySensor

    from numba import config

    if config.DISABLE_JIT:   # the loop as plain Python would be slower than the Python loop
        return "NUMBA_DISABLE_JIT=1 (nothing is compiled)"
    for owner, name in _followed():
        if _patched(owner, name):
            return f"{owner.__name__}.{name} is not the one the compiled loop follows"
    ctrl = core.ctrl
    if type(core) is not ControllerCore or core.envelope is not None:
        return "controller core: not the batch engine's ControllerCore"
    if core.law_id == NO_LAW:
        return f"controller {ctrl.name!r}: no compiled law (rov_control.step.LAWS)"
    if core.state_names != STATE_NAMES and core.law_id != ROBUST:
        return f"controller {ctrl.name!r}: state extras (the loop writes the 44 STATE_NAMES)"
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
    I = np.zeros(I_SIZE, np.int64)
    F = np.zeros(F_SIZE)
    I[K], I[PK], I[KEND], I[NSUB], I[CPNS] = sim.k, plant.steps, k_end, sim.n_sub, sim.cp_ns
    I[LAW] = core.law_id
    I[TRAJ] = traj.KIND
    I[DIST_ON], I[HAS_CUR], I[SAT] = plant._dist_on, plant._has_current, plant.saturate
    I[SAT_OUT], I[ROW] = ctrl._sat_out, memory.n
    F[DT], F[T0], F[BOUND] = plant.dt, plant._t0, ctrl._bound
    e0, e2 = np.zeros((0,)), np.zeros((0, 0))
    r0, r2 = np.zeros((0,)), np.zeros((0, 0))   # read-only as the thruster model's arrays:
    r0.setflags(write=False)                     # one compiled specialisation for every run
    r2.setflags(write=False)
    A = Bm = r2
    wts = lo = hi = r0
    fcmd = f = fbar = fmean = ab = e0
    astate = np.zeros(0, np.int64)
    taus = np.zeros((sim.n_sub, 6))
    app_w, thr_a, thr_r = np.zeros((0, 6)), e2, e2
    if act is not None:
        I[ACT] = ACT_THRUSTERS if act.kind == "thrusters" else ACT_BOX
        if act.kind == "thrusters":
            act._set_dt(plant.dt)
            A, Bm, wts, lo, hi = act._A, act._B, act._w, act._lo, act._hi
            fcmd, f, fbar, fmean, astate, ab = (act.f_cmd, act.f, act.f_bar, act.f_mean,
                                                act._state, act._b)
            F[DECAY], F[GAIN], F[DB_FWD], F[DB_REV], F[TOL] = (act._decay, act._gain, act.db_fwd,
                                                               act.db_rev, act._tol)
            I[MAXIT] = act._maxit
            thr_a, thr_r = np.empty((k_end, act.n)), np.empty((k_end, act.n))
        else:
            app_w = np.empty((k_end, 6))
    I[SUBSTEP] = sensor is not None or (act is not None and act.kind == "thrusters"
                                        and act.config.time_constant != 0.0)
    meas = np.array(sim._meas if sim._meas is not None else np.zeros(13), dtype=float)
    Z, std, bias = np.zeros((0, 12)), np.zeros(12), np.zeros(12)
    ss, qavail, qstamp, qmeas = (np.zeros(S_ZI + 8, np.int64), np.zeros(1, np.int64),
                                 np.zeros(1, np.int64), np.zeros((1, 13)))
    if sensor is not None:   # the sensor's own state, stepped in place by sensing.sense
        I[SENSOR], I[STEPNS] = 1, sensor.step_ns
        std, bias = np.array(sensor._std, dtype=float), np.array(sensor._bias, dtype=float)
        while sensor.qavail.shape[0] < sensor.ss[S_COUNT] + sensor.latency_ns // sensor.period_ns + 2:
            sensor._grow()
        ss, qavail, qstamp, qmeas = sensor.ss, sensor.qavail, sensor.qstamp, sensor.qmeas
        ss[S_ZI] = 0
        if sensor._noisy:   # the normals the sensor would draw, in its order
            t_max = k_end * sim.cp_ns
            n = (t_max - sensor.next_ns) // sensor.period_ns + 1 if t_max >= sensor.next_ns else 0
            Z = sensor.rng.standard_normal((int(n), 12))
    bad, tau_c, tau_a = np.empty(13), np.empty(6), np.empty(6)
    X = memory.X if memory.X is not None else np.zeros((0, 13))
    x = plant.state_array   # updated in place
    args = (I, F, plant.model.P, ctrl.model.P, ctrl._kv, plant.tau_max, ctrl.tau_max,
            plant._dist_arr, plant._cur, x, meas, traj.kernel_params, A, Bm, wts, lo, hi,
            fcmd, f, fbar, fmean, astate, ab, taus, Z, std, bias, ss, qavail, qstamp, qmeas,
            core.ci, core.cf, core.law_state, core.last_tau,
            memory.T, memory.V, memory.has_tau, memory.has_state, X, app_w, thr_a, thr_r,
            bad, tau_c, tau_a)
    while True:
        # simulate calls progress(k) after the step that makes sim.k % 1000 == 1
        stop = ((int(I[K]) - 1) // PROGRESS_EVERY + 1) * PROGRESS_EVERY + 1 \
            if progress is not None else np.iinfo(np.int64).max
        status = _run_steps(stop, *args)
        if ss[S_OVER]:   # cannot happen: the ring holds every measurement in flight
            raise RuntimeError("fused loop: the sensing delay line overflowed or ran out of "
                               "pre-drawn noise")
        if status != RUNNING:
            break
        progress(int(I[K]) - 1)
    # ---- the objects' state after the run, and what MemoryRows keeps --------------------
    n = int(I[ROW])
    memory.n = n
    sim.k, plant._k = int(I[K]), int(I[PK])
    if sensor is not None:
        sim._meas = meas
    if act is not None:
        m = int(I[APP_N])
        stamps = (np.arange(m, dtype=np.int64) * sim.cp_ns).tolist()
        memory._app_t.extend(stamps)
        if act.kind == "thrusters":
            B = act.model.B
            memory._app_w.extend(B @ thr_r[i] for i in range(m))   # numpy's B f, as SimCore
            memory._thr_t.extend(stamps)
            memory._thr_a.extend(thr_a[:m])
            memory._thr_r.extend(thr_r[:m])
        else:
            memory._app_w.extend(app_w[:m])
    t_ns = int(memory.T[n - 1])
    t_end = t_ns * 1e-9
    if status == FINISHED:
        return "duration reached", t_end
    if status == DIVERGED:
        try:
            plant._diverged(bad.copy(), tau_c.copy(), tau_a.copy())
        except PlantDiverged as exc:
            return f"error: {exc}", t_end
    tau, reason, text = sim.check_command(t_ns, sim.body_frame, tau_c.copy())
    raise RuntimeError(f"simulator rejected the controller's command at "
                       f"t = {t_ns * 1e-9:.9f} s ({reason}: {text})")

