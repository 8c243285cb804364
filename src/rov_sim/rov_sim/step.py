"""The simulator's step, compiled: the one form of it.

One control period with a command held, over the state arrays ``SimCore``
owns (``sim_arrays``):

    command check   the command (a body wrench, or per-thruster forces) is
                    finite, else REJECTED and nothing changes: NaN or Inf never
                    reaches an actuator or the plant
    actuators       none (the wrench as it is), ideal, box (``kernels.clip_box``),
                    or the thrusters: allocation and dead band
                    (``actuators.thrusters_command``; given forces: clipped to the
                    limits and the dead band, ``actuators.forces_command``), the
                    lag over the period's RK4 steps (``thrusters_advance_steps``)
    plant           the period's n_sub RK4 steps of dt (``plant._rk4_steps``: the
                    disturbance, the water current, the divergence check), the
                    wrench clipped first with ``Plant(saturate=True)``; one call
                    for the period when the wrench is the same at every step,
                    one per step otherwise
    sensing         the odometry sensor at every RK4 step (``sensing.sense``:
                    sampling instants, noise, the latency's delay line)

``sim_step`` is the four in one compiled call, without numba's reference
counting (``njit(refcounts=False)``: it allocates nothing; the cost of those
counts is measured in docs/architecture.md, "Design measurements"). The simulator node calls it once
per command message (through ``SimCore.advance``; ``sim_step_plant`` is the
same call for a simulator with neither actuators nor a sensor, given only the
arrays it reads, since numba's dispatch costs per array argument); the batch
engine's compiled loop (rov_bringup.step.compiled) calls the same function once per
control step, so the two agree to the last bit by construction
(tests/test_compiled_loop.py compares the recorded rows of both for every shipped
experiment, and tests/test_batch.py and tests/test_replay.py a graph run's).

The state is in arrays so that a compiled loop carries it without copies:
``si`` (int64, the ``SI_*`` slots: the sub-steps, the kinds, the plant's step
counter), ``sf`` (float64, the ``SF_*`` slots: dt, t0, the thrusters' lag and
dead band), the plant's, the actuators' and the sensor's own arrays (theirs,
not copies: ``Plant``, ``Actuators`` and ``OdometrySensor`` read the same
memory), and ``dv`` (25: at a divergence, the failing state, the command and
the wrench the plant was given).
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import clip_box, njit

from .actuators import forces_command, thrusters_advance_steps, thrusters_command
from .plant import _rk4_steps
from .sensing import S_OVER, due, sense

# ---- slots of si (int64) ---------------------------------------------------------------
(SI_T0NS, SI_FORCES, SI_NSUB, SI_STEPNS, SI_ACT, SI_SENSOR, SI_SUBSTEP, SI_SAT, SI_DIST_ON,
 SI_HAS_CUR, SI_MAXIT, SI_PK, SI_ITER, SI_SIZE) = range(14)
# ---- slots of sf (float64) -------------------------------------------------------------
(SF_DT, SF_T0, SF_DECAY, SF_GAIN, SF_DB_FWD, SF_DB_REV, SF_TOL, SF_SIZE) = range(8)
#: actuator kinds (si[SI_ACT])
ACT_NONE, ACT_IDEAL, ACT_BOX, ACT_THRUSTERS = 0, 1, 2, 3
#: what the command is (si[SI_FORCES])
WRENCH, FORCES = 0, 1
#: what a step answers
OK, REJECTED, DIVERGED, SENSING_OVERFLOW = 0, 1, 2, 3
#: dv's parts: the state that failed the divergence check, the command, the applied wrench
DV_STATE, DV_COMMAND, DV_APPLIED, DV_SIZE = 0, 13, 19, 25


@njit(refcounts=False)
def _finite(a):
    """Every entry of the 1-D array ``a`` is finite."""
    ok = True
    for i in range(a.shape[0]):
        ok &= math.isfinite(a[i])
    return ok


@njit(refcounts=False)
def sim_step(u, si, sf, P, x, tmax, dist, cur, wk, A, B, wts, lo, hi, fcmd, f, fbar, fmean,
             astate, ab, taus, Z, sb, ss, qavail, qstamp, qmeas, meas, dv):
    """One control period from sim time si[SI_T0NS] with the command ``u`` held (a
    body FRD wrench, or with si[SI_FORCES] the per-thruster forces): the command
    check, the actuators (``taus``: the wrench of each RK4 step; ``fcmd``/
    ``fmean``: the thrusters' commanded and mean forces), the plant (x, in
    place; si[SI_PK] counts its steps) and the sensor (``meas``: its newest
    delivered measurement). -> OK, REJECTED (nothing changed), DIVERGED (x at
    the last good step, ``dv`` says why) or SENSING_OVERFLOW (the delay line
    or the pre-drawn normals ran out: the caller makes room beforehand)."""
    if not _finite(u):   # the command check
        return REJECTED
    nsub = si[SI_NSUB]
    act = si[SI_ACT]
    # ---- actuators ----
    if act == ACT_THRUSTERS:
        if si[SI_FORCES] != 0:
            forces_command(u, lo, hi, sf[SF_DB_FWD], sf[SF_DB_REV], fcmd, astate)
            si[SI_ITER] = 0
        else:
            si[SI_ITER] = thrusters_command(A, B, wts, u, lo, hi, sf[SF_DB_FWD], sf[SF_DB_REV],
                                            fcmd, astate, ab, sf[SF_TOL], si[SI_MAXIT])
        thrusters_advance_steps(B, fcmd, f, sf[SF_DECAY], sf[SF_GAIN], lo, hi, nsub, taus, fbar,
                                fmean)
    elif act == ACT_BOX or act == ACT_IDEAL:
        w = taus[0]
        if act == ACT_BOX:
            clip_box(u, tmax, w)
        else:
            for j in range(6):
                w[j] = u[j]
        for i in range(1, nsub):
            for j in range(6):
                taus[i, j] = w[j]
    # ---- plant sub-steps, sensing ----
    wa = dv[DV_APPLIED:DV_SIZE]   # the wrench the plant integrates (no allocation per call)
    per_sub = si[SI_SUBSTEP] != 0
    n_calls = nsub if per_sub else 1
    n_each = 1 if per_sub else nsub
    for i in range(n_calls):
        wr = taus[i] if act != ACT_NONE else u
        if si[SI_SAT] != 0:   # Plant(saturate=True)
            clip_box(wr, tmax, wa)
        else:
            for j in range(6):
                wa[j] = wr[j]
        done = _rk4_steps(P, x, wa, n_each, sf[SF_DT], sf[SF_T0], si[SI_PK], dist,
                          si[SI_DIST_ON] != 0, cur, si[SI_HAS_CUR] != 0, dv[DV_STATE:DV_COMMAND], wk)
        si[SI_PK] += done
        if done < n_each:
            for j in range(6):
                dv[DV_COMMAND + j] = wr[j]
            return DIVERGED
        if si[SI_SENSOR] != 0:
            ts = si[SI_T0NS] + (i + 1) * si[SI_STEPNS]
            if due(ts, ss, qavail):   # else sense would change nothing
                sense(ts, x, ss, Z, sb[0], sb[1], qavail, qstamp, qmeas, meas)
                if ss[S_OVER] != 0:
                    return SENSING_OVERFLOW
    return OK


@njit
def sim_step_plant(u, si, sf, P, x, tmax, dist, cur, wk, taus, dv):
    """``sim_step`` for a simulator with neither actuators nor a sensor (the
    paper's runs): the same compiled step, called with only the arrays that
    configuration uses (the actuators' and the sensor's are empty here and
    never read: si[SI_ACT] is ACT_NONE, si[SI_SENSOR] 0). One call from Python
    pays numba's dispatch per array argument, about 0.15 us each (measured):
    this is SimCore.advance's call for that configuration."""
    e1 = np.empty(0)
    e2 = np.empty((0, 0))
    ei = np.empty(0, np.int64)
    return sim_step(u, si, sf, P, x, tmax, dist, cur, wk, e2, e2, e1, e1, e1, e1, e1, e1, e1, ei,
                    e1, taus, e2, e2, ei, ei, ei, e2, e1, dv)


_NONE0 = np.zeros(0)
_NONE0.setflags(write=False)


def sim_arrays(plant, actuators, sensor, n_sub: int, cp_ns: int, meas) -> tuple:
    """The arguments of ``sim_step`` after ``t0_ns``, for a plant, its actuator
    model (or None) and sensor (or None): (si, sf, the plant's, the actuators'
    and the sensor's own arrays, meas, dv). ``meas`` is the 13-float buffer the
    sensor's measurements are delivered into (ignored without a sensor)."""
    si, sf = np.zeros(SI_SIZE, np.int64), np.zeros(SF_SIZE)
    si[SI_NSUB], si[SI_PK] = n_sub, plant.steps
    si[SI_SAT], si[SI_DIST_ON], si[SI_HAS_CUR] = plant.saturate, plant._dist_on, plant._has_current
    sf[SF_DT], sf[SF_T0] = plant.dt, plant._t0
    e2 = np.zeros((0, 0))
    e2.setflags(write=False)
    A = B = e2
    wts = lo = hi = _NONE0
    fcmd, f, fbar, fmean, ab = (np.zeros(0),) * 5
    astate = np.zeros(0, np.int64)
    taus = np.zeros((n_sub, 6))
    if actuators is not None:
        act = actuators
        si[SI_ACT] = {"ideal": ACT_IDEAL, "box": ACT_BOX, "thrusters": ACT_THRUSTERS}[act.kind]
        if act.kind == "thrusters":
            act._set_dt(plant.dt)
            A, B, wts, lo, hi = act._A, act._B, act._w, act._lo, act._hi
            fcmd, f, fbar, fmean, astate, ab = (act.f_cmd, act.f, act.f_bar, act.f_mean,
                                                act._state, act._b)
            sf[SF_DECAY], sf[SF_GAIN], sf[SF_DB_FWD], sf[SF_DB_REV], sf[SF_TOL] = (
                act._decay, act._gain, act.db_fwd, act.db_rev, act._tol)
            si[SI_MAXIT] = act._maxit
    si[SI_SUBSTEP] = sensor is not None or (actuators is not None
                                            and actuators.kind == "thrusters"
                                            and actuators.config.time_constant != 0.0)
    Z, sb = np.zeros((0, 12)), np.zeros((2, 12))
    ss, qavail, qstamp, qmeas = (np.zeros(32, np.int64), np.zeros(1, np.int64),
                                 np.zeros(1, np.int64), np.zeros((1, 13)))
    si[SI_STEPNS] = cp_ns // n_sub
    if sensor is not None:
        si[SI_SENSOR], si[SI_STEPNS] = 1, sensor.step_ns
        sb = sensor._sb
        ss, qavail, qstamp, qmeas = sensor.ss, sensor.qavail, sensor.qstamp, sensor.qmeas
    dv = np.zeros(DV_SIZE)
    return (si, sf, plant.model.P, plant.state_array, plant.tau_max, plant._dist_arr, plant._cur,
            plant._wk, A, B, wts, lo, hi, fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail,
            qstamp, qmeas, meas, dv)


#: the positions in ``sim_arrays``' tuple that a caller replaces: the normals, the delay line
A_SI, A_X, A_FCMD, A_TAUS, A_Z, A_SS, A_QAVAIL, A_QSTAMP, A_QMEAS, A_MEAS, A_DV = (
    0, 3, 13, 19, 20, 22, 23, 24, 25, 26, 27)
