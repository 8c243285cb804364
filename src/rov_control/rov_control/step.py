"""The controller's step, compiled: the one form of it, split at the law.

    pre_law    odometry (NED/FRD) -> the unit-quaternion check (|q|^2 by
               ``kernels.quat_norm2``) -> unwrapped measurement eta, nu,
               eta_dot = J(eta) nu (eq. 1, ``measurement._measurement``) ->
               e = eta - eta_d (eq. 17), e_dot = eta_dot - eta_d_dot (eq. 18)
    law        the plugin's law: ``law`` below picks a compiled one by its id
               (``LAWS``, the law table); a plugin with a numpy law runs it in
               Python between the two halves (rov_control.core.ControllerCore)
    post_law   eq. (4) with the |tau| bound, the NaN guard and the output
               saturation (``base._wrench``), unless the law formed its wrench
               itself -> the state row (``messages._state_row``, then the law's
               extras) and the last safe command

with the reject policy: an input refused by pre_law, by the law, or a law that
is not finite leaves the last safe command as it is and is counted (``hold``).

``control_step`` is the three in one compiled call, the same for every law: it
knows no law but through ``law``'s table. The controller node calls it once
per odometry message (through ControllerCore.step); the batch engine's
compiled loop calls the same function once per control step, so the two agree
to the last bit by construction (tests/test_compiled_loop.py, tests/test_batch.py).
The five functions below allocate nothing and are compiled without numba's
reference counting (``njit(refcounts=False)``: numba's count of every array
argument at each call cost the paper_base sweep about a fifth of its step,
docs/architecture.md; the robust law they call allocates and keeps its own).

The core's state lives in two arrays, so that a compiled loop carries it
without copies: ``ci`` (int64, the ``CI_*`` slots: counters, the unwrapping
branch's flag) and ``cf`` (float64, the ``CF_*`` slots: the unwrapping branch),
plus the last safe command (6) and the law's own state ``ls`` (a float array,
empty for the paper's four laws). See docs/architecture.md, "Adding a
controller", for the law interface.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.contract import STATE_NAMES
from rov_description.kernels import njit, quat_norm2

from .controllers import ftsmc as _ftsmc
from .controllers import nftsmc as _nftsmc
from .controllers import ptnftsmc as _ptnftsmc
from .controllers import ptsmc as _ptsmc
from .controllers import robust_loop as _robust
from .controllers.base import _all_finite, _wrench
from .measurement import COS_THETA_MIN_MEAS, _measurement
from .messages import QUAT_NORM_TOLERANCE, _state_row

#: the state row's STATE_NAMES (44); a law's extras follow them
N_STATE = len(STATE_NAMES)

# ---- slots of ci (int64) -----------------------------------------------------------------
(CI_HAS_REF, CI_NREJ, CI_REJ_ODOM, CI_REJ_LAW, CI_NSTEPS, CI_NBOUNDED, CI_REJ_TC,
 CI_SIZE) = range(8)
# ---- slots of cf (float64): the Euler triple the next sample is unwrapped closest to ------
(CF_REF0, CF_REF1, CF_REF2, CF_SIZE) = range(4)

#: what a step answers: OK, or why the input was refused (the last safe command held)
(OK, BAD_QUATERNION, BAD_ORIENTATION, BAD_POSITION, BAD_TWIST, BAD_INPUT,
 LAW_NON_FINITE, INFEASIBLE_TC, BAD_TIME) = range(9)
#: the reject reason counted for each code (ControllerCore.rejected)
REASONS = (None, "odometry", "odometry", "odometry", "odometry", "odometry", "law_non_finite",
           "infeasible_tc", "odometry")
#: what a law may answer besides OK (post_law forms eq. 4 from its eta_ddot_cmd) and
#: a refusal (LAW_NON_FINITE, INFEASIBLE_TC, BAD_TIME): it formed the wrench itself
#: (tau_raw, tau), with its own bound not acting / acting; never a step's answer
FORMED, FORMED_BOUNDED = 9, 10

#: the compiled laws, by law id: ``law`` has one branch per entry (module names)
LAWS = ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc", "robust_ptnftsmc")
#: the law id of a plugin with no compiled law here (its law runs in Python)
NO_LAW = -1
#: robust_loop.law_rows' answers (its R_* codes, in order) as the law's answer here
_ROBUST_ANSWER = (FORMED, BAD_TIME, LAW_NON_FINITE, INFEASIBLE_TC, FORMED_BOUNDED)
assert (_robust.R_OK, _robust.R_BAD_TIME, _robust.R_NON_FINITE, _robust.R_INFEASIBLE,
        _robust.R_BOUNDED) == (0, 1, 2, 3, 4), "_ROBUST_ANSWER is indexed by these"


def law_id(controller) -> int:
    """The id of ``controller``'s compiled law in ``LAWS``, or NO_LAW. A plugin
    names its compiled law in ``COMPILED_LAW`` (a law that forms its wrench
    itself, through its own ``compute``: the id holds while ``compute`` is the
    one of the class that names it), or sets one of the paper's kernels as its
    ``_kernel`` and keeps Controller.compute."""
    from rov_description.jit import py_func

    from .controllers.base import Controller

    cls = type(controller)
    name = getattr(controller, "COMPILED_LAW", None)
    if name is not None:
        owner = next(c for c in cls.__mro__ if "COMPILED_LAW" in vars(c))
        return LAWS.index(name) if name in LAWS and cls.compute is owner.compute else NO_LAW
    if cls.compute is not Controller.compute:
        return NO_LAW
    kernels = [py_func(m._law_kernel) for m in (_ptnftsmc, _nftsmc, _ftsmc, _ptsmc)]
    k = py_func(getattr(controller, "_kernel", None))
    return kernels.index(k) if k is not None and k in kernels else NO_LAW


def new_state():
    """Fresh state arrays (ci, cf, last safe command): no reference branch yet,
    no rejects, the zero wrench."""
    return np.zeros(CI_SIZE, np.int64), np.zeros(CF_SIZE), np.zeros(6)


def seed_state(ci, cf, seed) -> None:
    """The unwrapping branch at the start of a run: the next sample is taken
    closest to ``seed`` (3 Euler angles) or, with None, is the principal triple."""
    if seed is None:
        ci[CI_HAS_REF] = 0
    else:
        cf[CF_REF0], cf[CF_REF1], cf[CF_REF2] = seed
        ci[CI_HAS_REF] = 1


@njit(refcounts=False)
def hold(ci, code):
    """Count a refused input (``code``, not OK); the last safe command stays."""
    ci[CI_NREJ] += 1
    if code == LAW_NON_FINITE:
        ci[CI_REJ_LAW] += 1
    elif code == INFEASIBLE_TC:
        ci[CI_REJ_TC] += 1
    else:
        ci[CI_REJ_ODOM] += 1


@njit(refcounts=False)
def pre_law(p, q, nu, eta_d, eta_d_dot, eta_d_ddot, ci, cf, normalised, mo, q_unit, e, e_dot):
    """Odometry (NED position p, quaternion q = [w x y z], FRD twist nu) and the
    reference -> the measurement ``mo`` (eta, nu, eta_dot = J(eta) nu: eq. 1),
    the unit quaternion, e (eq. 17) and e_dot (eq. 18); the unwrapping branch
    moves to this sample's angles. ``normalised``: q was checked and normalised
    by the caller (a frame conversion, messages.odometry_to_ned_frd). -> OK or
    the code of what is wrong (nothing counted here)."""
    # q_unit holds the checked quaternion until _measurement normalises it in place
    # (it reads its q before writing q_unit): no array is allocated per step
    if normalised:
        for j in range(4):
            q_unit[j] = q[j]
    else:
        qn = quat_norm2(q, 0)
        if not abs(math.sqrt(qn) - 1.0) <= QUAT_NORM_TOLERANCE:
            return BAD_QUATERNION
        sq = math.sqrt(qn)
        for j in range(4):
            q_unit[j] = q[j] / sq
    code = _measurement(p, q_unit, nu, cf[CF_REF0], cf[CF_REF1], cf[CF_REF2],
                        ci[CI_HAS_REF] != 0, COS_THETA_MIN_MEAS, mo, q_unit)
    if code != 0:
        return BAD_ORIENTATION + code - 1
    cf[CF_REF0], cf[CF_REF1], cf[CF_REF2] = mo[3], mo[4], mo[5]
    ci[CI_HAS_REF] = 1
    if not (_all_finite(mo) and _all_finite(eta_d) and _all_finite(eta_d_dot)
            and _all_finite(eta_d_ddot)):
        return BAD_INPUT   # J(eta) nu overflowed, or a reference entry is not finite
    for j in range(6):
        e[j] = mo[j] - eta_d[j]              # eq. (17)
        e_dot[j] = mo[12 + j] - eta_d_dot[j]  # eq. (18)
    return OK


@njit(refcounts=False)
def law(lid, t, e, e_dot, eta_d, eta_d_dot, eta_d_ddot, mo, q_unit, P, kv, bound, sat_out,
        tau_max, ls, out, xo, tau_raw, tau):
    """The compiled law ``LAWS[lid]`` at time t (s), after pre_law: fills ``out``
    (5 x 6: eta_ddot_cmd, s, reaching, cv, phase) and, for a law with
    STATE_EXTRA, ``xo`` (its extra state-row values, as many as xo holds). The
    paper's four are static: they read e, e_dot, eta_d_ddot and their constants
    ``kv`` and answer OK (post_law forms eq. 4). A law with memory steps its
    state ``ls``; one that forms its wrench itself (robust_ptnftsmc: its own
    errors at the predicted state, its observer, its bound on the thrust
    envelope) writes tau_raw, tau and the errors the row reports (e, e_dot)
    and answers FORMED or FORMED_BOUNDED; a law may refuse the step
    (LAW_NON_FINITE, INFEASIBLE_TC, BAD_TIME)."""
    if lid == 0:
        _ptnftsmc._law_kernel(e, e_dot, eta_d_ddot, kv, out)
    elif lid == 1:
        _nftsmc._law_kernel(e, e_dot, eta_d_ddot, kv, out)
    elif lid == 2:
        _ftsmc._law_kernel(e, e_dot, eta_d_ddot, kv, out)
    elif lid == 3:
        _ptsmc._law_kernel(e, e_dot, eta_d_ddot, kv, out)
    else:
        return _ROBUST_ANSWER[_robust.law_rows(t, mo, q_unit, eta_d, eta_d_dot, eta_d_ddot, P,
                                               kv, ls, bound, sat_out, tau_max, e, e_dot, out,
                                               xo, tau_raw, tau)]
    return OK


@njit(refcounts=False)
def post_law(code, lout, xo, P, mo, e, e_dot, bound, sat_out, tau_max, ci, tau_raw, tau, row,
             last_tau):
    """The law's answer ``code`` (OK, FORMED, FORMED_BOUNDED) and rows ``lout``
    -> eq. (4) with the bound, guard and saturation (``tau``; OK only: a law
    that formed its wrench gave tau itself), the state row (STATE_NAMES, then
    ``xo``) and the last safe command. -> OK, or LAW_NON_FINITE (an entry of
    lout, xo or the row is not finite; nothing is commanded)."""
    if not (_all_finite(lout.reshape(-1)) and _all_finite(xo)):
        return LAW_NON_FINITE
    if code == OK:
        acted = _wrench(P, mo[0:6], mo[12:18], lout[0], bound, sat_out, tau_max, tau_raw, tau)
    else:
        acted = code == FORMED_BOUNDED
    ci[CI_NSTEPS] += 1
    if acted:
        ci[CI_NBOUNDED] += 1
    _state_row(row, e, e_dot, lout[1], lout[2], lout[3], lout[4], tau_raw,
               1.0 if acted else 0.0, float(ci[CI_NREJ]))
    for j in range(min(xo.shape[0], row.shape[0] - N_STATE)):
        row[N_STATE + j] = xo[j]
    if not _all_finite(row):
        # the raw wrench overflowed though the bound kept tau finite (a twist of
        # 1e154): every published value is finite, so the step is held
        return LAW_NON_FINITE
    for j in range(6):
        last_tau[j] = tau[j]
    return OK


@njit(refcounts=False)
def control_step(lid, t, p, q, nu, eta_d, eta_d_dot, eta_d_ddot, normalised, ci, cf, P, kv,
                 bound, sat_out, tau_max, ls, mo, q_unit, e, e_dot, lout, xo, tau_raw, tau,
                 row, last_tau):
    """One step of a controller with a compiled law (pre_law -> law -> post_law,
    the reject counted): -> OK (``tau``, ``row`` and ``last_tau`` hold the answer)
    or the code of the refused input (``last_tau`` is the command held). ``xo``
    has room for the law's row extras that ``row`` records (none: empty)."""
    code = pre_law(p, q, nu, eta_d, eta_d_dot, eta_d_ddot, ci, cf, normalised, mo, q_unit, e,
                   e_dot)
    if code == OK:
        code = law(lid, t, e, e_dot, eta_d, eta_d_dot, eta_d_ddot, mo, q_unit, P, kv, bound,
                   sat_out, tau_max, ls, lout, xo, tau_raw, tau)
        if code == OK or code >= FORMED:
            code = post_law(code, lout, xo, P, mo, e, e_dot, bound, sat_out, tau_max, ci,
                            tau_raw, tau, row, last_tau)
    if code != OK:
        hold(ci, code)
    return code
