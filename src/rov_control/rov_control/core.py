"""The controller's step, ROS-free: ``ControllerCore``, the owner of its state.

``ControllerCore.step`` takes one odometry sample (in any accepted frame
convention) and the reference for it, and gives the body wrench to send and
the controller-state row to record. The step itself is one compiled function
over the core's state arrays (rov_control/step.py), split at the law:

    odometry (world/body conventions; ENU/FLU converted by messages.odometry_to_ned_frd)
      -> step.pre_law      unit quaternion, unwrapped eta, nu, eta_dot = J(eta) nu (eq. 1)
      -> the law           compiled (step.law, by the plugin's law id) or the plugin's
                           numpy ``_law`` / own ``compute`` in Python
      -> step.post_law     eq. (4), the bound, the state row, the last safe command
      -> the wrench in the odometry's body convention, the state row

with the policy for what cannot be answered: an input that is rejected
(not a unit quaternion, non-finite, J(eta) nu overflowing, a law that
overflows) is counted by reason and answered with the last safe command
(``hold``); ``zero`` makes the zero wrench the last safe command (the node's
watchdog, a disarm). The real-time output bound (``envelope``) is applied
after post_law, in Python: the node's, the batch engine has none.

The controller node is decode -> this -> encode (controller_node.py); the
batch engine's compiled loop calls ``step.control_step`` on the same state
arrays (rov_bringup.step.compiled), so the two agree to the last bit by
construction.
"""
from __future__ import annotations

import inspect
import math
from typing import NamedTuple

import numpy as np

from rov_description import frames
from rov_description.contract import STATE_NAMES, state_names
from rov_description.kernels import float_vector, quat_norm2
from rov_description.stamps import clock_check

from . import step as cstep
from .controllers.base import Controller, Measurement, Reference
from .measurement import AttitudeUnwrapper
from .messages import QUAT_NORM_TOLERANCE, MessageError, odometry_to_ned_frd, state_row

_EMPTY = np.zeros(0)


class Step(NamedTuple):
    """One answer of the controller.

    stamp_ns  the odometry's stamp (the wrench is stamped with it)
    tau       body wrench in FRD (what the plant gets, after conversion by the receiver)
    tau_out   the same wrench in the odometry's body convention (what is sent)
    state     the controller-state row (ControllerCore.state_names order: STATE_NAMES,
              then the plugin's extras if asked for), or None for a held command
    reason    None, or why the input was rejected and the last safe command held
    detail    what was wrong with it, for the log
    """
    stamp_ns: int
    tau: np.ndarray
    tau_out: np.ndarray
    state: np.ndarray | None
    reason: str | None = None
    detail: str = ""


class ControllerCore:
    """Odometry + reference -> wrench + state row, with the reject/hold policy
    (module docstring). It owns the step's state: ``ci``, ``cf`` (the slots of
    rov_control.step: the unwrapping branch, the counters), ``last_tau`` (the
    last safe command, FRD) and ``law_state`` (a law's own state array), which
    a compiled loop steps in place."""

    def __init__(self, controller, euler_seed=None, envelope=None, extra_state: bool = False):
        self.ctrl = controller
        #: the state row's names: STATE_NAMES, then (``extra_state``, opt-in) the
        #: plugin's own ``STATE_EXTRA`` (contract.state_names; none for the paper's
        #: four, whose rows stay as they are either way). Whoever encodes the row
        #: (``messages.run_encoder(..., state_names=core.state_names)``) and
        #: records it takes the names from here.
        extra = tuple(getattr(controller, "STATE_EXTRA", ())) if extra_state else ()
        self.state_names = state_names(extra)
        self._extra = bool(extra)
        #: None; or the real-time output bound (``clip_to_envelope``): a
        #: ``ThrustEnvelope`` (the wrench the thrusters can give) or a per-axis bound
        #: array; the batch engine leaves it None
        self.envelope = (None if envelope is None else envelope if hasattr(envelope, "project")
                         else np.asarray(envelope, dtype=float))
        # the sample's time for a plugin whose compute takes it (a law with memory);
        # a plugin written against compute(meas, ref) keeps working
        try:
            self._with_t = "t" in inspect.signature(controller.compute).parameters
        except (TypeError, ValueError):
            self._with_t = False
        #: the compiled law's id (rov_control.step.LAWS), or NO_LAW: the plugin's
        #: law runs in Python between the compiled halves
        self.law_id = cstep.law_id(controller)
        self._own_compute = type(controller).compute is not Controller.compute
        self._seed = _seed(euler_seed)
        self.ci, self.cf, self.last_tau = cstep.new_state()
        cstep.seed_state(self.ci, self.cf, self._seed)
        self._other: dict[str, int] = {}   # rejects counted outside the compiled step
        self._work = (np.empty(18), np.empty(4), np.empty(6), np.empty(6), np.empty((5, 6)),
                      np.empty(6))
        #: room for the compiled law's row extras (those the row records: none
        #: without ``extra_state``)
        self._xo = np.empty(len(self.state_names) - len(STATE_NAMES))

    def reset(self, euler_seed=None) -> None:
        if euler_seed is not None:
            self._seed = _seed(euler_seed)
        self.ci[:] = 0
        self.cf[:] = 0.0
        self.last_tau[:] = 0.0
        cstep.seed_state(self.ci, self.cf, self._seed)
        self._other = {}
        self.ctrl.reset()

    # ---- the state, read -------------------------------------------------------------
    @property
    def law_state(self) -> np.ndarray:
        """The law's own persistent state: the plugin's ``law_state`` array (stepped
        in place; reset by its reset), empty for the paper's four static laws."""
        return getattr(self.ctrl, "law_state", _EMPTY)

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected inputs by reason (those of the compiled step, then the others)."""
        out = {}
        for reason, slot in (("odometry", cstep.CI_REJ_ODOM), ("law_non_finite", cstep.CI_REJ_LAW),
                             ("infeasible_tc", cstep.CI_REJ_TC)):
            if self.ci[slot]:
                out[reason] = int(self.ci[slot])
        for reason, n in self._other.items():
            out[reason] = out.get(reason, 0) + n
        return out

    @property
    def n_rejected(self) -> int:
        return int(self.ci[cstep.CI_NREJ])

    @property
    def last_safe_tau(self) -> np.ndarray:
        """The last safe command (FRD), a copy."""
        return self.last_tau.copy()

    @last_safe_tau.setter
    def last_safe_tau(self, tau) -> None:
        self.last_tau[:] = tau

    @property
    def euler_reference(self):
        """The Euler triple the next sample is unwrapped closest to, or None."""
        return tuple(self.cf[:3].tolist()) if self.ci[cstep.CI_HAS_REF] else None

    @property
    def unwrapper(self) -> AttitudeUnwrapper:
        """A copy of the unwrapping branch as an AttitudeUnwrapper (the next sample is
        taken closest to the same triple), for a caller that checks a sample
        without stepping the core (realtime.odometry_refusal)."""
        u = AttitudeUnwrapper()
        u.prev = self.euler_reference
        return u

    # ---- the step ------------------------------------------------------------------------
    def step(self, stamp_ns: int, position, quaternion, twist, world: str, body: str,
             ref) -> Step:
        """Answer one odometry sample (position, quaternion [w x y z], twist in
        the (world, body) conventions) with the reference ``ref`` for its stamp."""
        try:
            if world == "ned" and body == "frd":
                p = float_vector("position", position, 3)
                q = float_vector("quaternion", quaternion, 4)
                nu = float_vector("twist", twist, 6)
                normalised = False
            else:
                p, q, nu = odometry_to_ned_frd(float_vector("position", position, 3),
                                               float_vector("quaternion", quaternion, 4),
                                               float_vector("twist", twist, 6), world, body)
                normalised = True
            eta_d = float_vector("reference.eta_d", ref.eta_d, 6)
            eta_d_dot = float_vector("reference.eta_d_dot", ref.eta_d_dot, 6)
            eta_d_ddot = float_vector("reference.eta_d_ddot", ref.eta_d_ddot, 6)
        except (MessageError, ValueError) as exc:
            return self.hold(stamp_ns, body, "odometry", str(exc))
        ctrl, ci = self.ctrl, self.ci
        mo, q_unit, e, e_dot, lout, tau_raw = self._work
        t = stamp_ns * 1e-9
        tau = np.empty(6)
        if self.law_id != cstep.NO_LAW:   # the whole step compiled
            row = np.empty(len(self.state_names))
            try:
                code = cstep.control_step(
                    self.law_id, t, p, q, nu, eta_d, eta_d_dot, eta_d_ddot, normalised, ci,
                    self.cf, ctrl.model.P, ctrl._kv, ctrl._bound, ctrl._sat_out, ctrl.tau_max,
                    self.law_state, mo, q_unit, e, e_dot, lout, self._xo, tau_raw, tau, row,
                    self.last_tau)
            except ArithmeticError as exc:
                # a compiled law that divides by zero at a gain inside its range
                # (robust_ptnftsmc Tc = 1e-308): it escaped the node's callback and
                # stopped the controller; now a non-finite law, held, then zero
                cstep.hold(ci, cstep.LAW_NON_FINITE)
                return self._answer_held(stamp_ns, body, "law_non_finite",
                                         f"the law raised {type(exc).__name__}: {exc}")
            if code != cstep.OK:
                return self._held(stamp_ns, body, code, (p, q, nu, eta_d, eta_d_dot, eta_d_ddot))
        else:
            code = cstep.pre_law(p, q, nu, eta_d, eta_d_dot, eta_d_ddot, ci, self.cf,
                                 normalised, mo, q_unit, e, e_dot)
            if code != cstep.OK:
                cstep.hold(ci, code)
                return self._held(stamp_ns, body, code, (p, q, nu, eta_d, eta_d_dot, eta_d_ddot))
            try:
                row = self._python_law(t, mo, q_unit, e, e_dot, eta_d, eta_d_dot, eta_d_ddot, tau)
            except (ValueError, ArithmeticError) as exc:
                # a law that overflows (LawNonFinite) or a plugin that refuses the
                # step names its own reason (exc.reason); an arithmetic error of the law
                # itself (a ZeroDivisionError at robust_ptnftsmc Tc = 1e-308, which
                # escaped the node's callback) is a non-finite law: held, then zero
                reason = getattr(exc, "reason", None) or (
                    "law_non_finite" if isinstance(exc, ArithmeticError) else "odometry")
                if reason == "law_non_finite":
                    cstep.hold(ci, cstep.LAW_NON_FINITE)
                    return self._answer_held(stamp_ns, body, reason, str(exc))
                return self.hold(stamp_ns, body, reason, str(exc))
        if self.envelope is not None:
            clipped_tau, clipped = clip_to_envelope(tau, self.envelope)
            if clipped:
                row[STATE_NAMES.index("saturated")] = 1.0
            tau = clipped_tau
            self.last_tau[:] = tau
        return Step(stamp_ns, tau, frames.wrench_from_frd(tau, body), row)

    def _python_law(self, t, mo, q_unit, e, e_dot, eta_d, eta_d_dot, eta_d_ddot, tau):
        """The law of a plugin without a compiled one: its numpy ``_law`` between
        pre_law and post_law, or its own ``compute`` after pre_law. -> the state row
        (``tau`` and the last safe command set); ValueError as the plugin raises it."""
        ctrl = self.ctrl
        if not self._own_compute:   # Controller.compute's law: the numpy _law
            lout = ctrl._law_rows(e.copy(), e_dot.copy(), eta_d_ddot)
            row = np.empty(len(self.state_names))
            tau_raw = np.empty(6)
            if cstep.post_law(cstep.OK, lout, _EMPTY, ctrl.model.P, mo, e, e_dot, ctrl._bound,
                              ctrl._sat_out, ctrl.tau_max, self.ci, tau_raw, tau, row,
                              self.last_tau) != cstep.OK:   # the row overflowed
                err = ValueError("the controller state overflowed (inf/NaN)")
                err.reason = "law_non_finite"
                raise err
            return row
        m = mo.copy()
        meas = Measurement(m[0:6], m[6:12], m[12:18], q_unit.copy())
        r = Reference(eta_d, eta_d_dot, eta_d_ddot)
        out = ctrl.compute(meas, r, t=t) if self._with_t else ctrl.compute(meas, r)
        row = state_row(out, self.n_rejected)
        if self._extra:
            row = np.concatenate((row, ctrl.state_extra(out)))
        if not np.isfinite(row).all():
            # the law's raw wrench overflowed though the bound kept tau finite (a
            # twist of 1e154): every published value is finite, so it is held
            err = ValueError("the controller state overflowed (inf/NaN)")
            err.reason = "law_non_finite"
            raise err
        tau[:] = out.tau
        self.last_tau[:] = out.tau
        return row

    def _held(self, stamp_ns, body, code, inputs) -> Step:
        """The answer to an input the compiled step refused (already counted)."""
        if code == cstep.INFEASIBLE_TC:
            detail = self.ctrl.infeasible_message()
        elif code == cstep.BAD_TIME:
            detail = f"stamp {stamp_ns * 1e-9:.9f} s: the law's time must not decrease"
        else:
            detail = _detail(code, *inputs)
        return self._answer_held(stamp_ns, body, cstep.REASONS[code], detail)

    def _answer_held(self, stamp_ns, body, reason, detail) -> Step:
        tau = self.last_tau.copy()
        return Step(stamp_ns, tau, frames.wrench_from_frd(tau, body), None, reason, detail)

    def count(self, reason: str) -> None:
        """Count a rejected input (also those the transport refuses: a frame id, a
        malformed message); the count is the state row's ``rejected``."""
        self._other[reason] = self._other.get(reason, 0) + 1
        self.ci[cstep.CI_NREJ] += 1

    def hold(self, stamp_ns: int, body: str, reason: str, detail: str = "") -> Step:
        """A rejected input (``reason``), answered with the last safe command in
        the ``body`` convention ('frd' or 'flu')."""
        self.count(reason)
        return self._answer_held(stamp_ns, body, reason, detail)

    def zero(self) -> None:
        """From now on the last safe command is the zero wrench."""
        self.last_tau[:] = 0.0


def _seed(euler_seed):
    """The unwrapping seed as a tuple of 3 floats (or None); ValueError otherwise."""
    if euler_seed is None:
        return None
    a = np.asarray(euler_seed, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"seed: must be 3 finite Euler angles [phi, theta, psi] (rad), "
                         f"got {euler_seed!r}")
    return tuple(a.tolist())


_INPUT_NAMES = ("measurement.eta", "measurement.nu", "measurement.eta_dot",
                "reference.eta_d", "reference.eta_d_dot", "reference.eta_d_ddot")


def _detail(code, p, q, nu, eta_d, eta_d_dot, eta_d_ddot) -> str:
    """What was wrong with an input the compiled step refused, for the log."""
    if code == cstep.BAD_QUATERNION:
        n = math.sqrt(quat_norm2(q, 0))
        return (f"orientation is not a unit quaternion (|q| = {n:.6g}, must be within "
                f"{QUAT_NORM_TOLERANCE:g} of 1)")
    if code == cstep.BAD_ORIENTATION:
        return f"quaternion {q.tolist()}: must be finite and non-zero"
    if code == cstep.BAD_POSITION:
        return f"position_ned: every entry must be finite, got {p.tolist()}"
    if code == cstep.BAD_TWIST:
        return f"nu_frd: every entry must be finite, got {nu.tolist()}"
    if code == cstep.LAW_NON_FINITE:
        return "the law overflowed (inf/NaN)"
    for n, v in zip(_INPUT_NAMES[3:], (eta_d, eta_d_dot, eta_d_ddot)):
        if not np.isfinite(v).all():
            return f"{n}: every entry must be finite, got {v.tolist()}"
    return "measurement.eta_dot: J(eta) nu is not finite"



# ---- real time: stamps and the reference for a stamp ---------------------------------
#: s; a stamp up to this far ahead of the node's clock is accepted (clock offset
#: between the driver's computer and this one, NTP-synchronised: ~ms)
FUTURE_TOLERANCE_S = 0.05


class StampCheck:
    """The real-time stamp policy of the odometry (docs/interfaces.md, "Time and
    stamps"), ROS-free: the clock rule every node shares
    (``rov_description.stamps.clock_check``: 'stale' older than the timeout,
    'future' ahead of the clock by more than the tolerance), then

        backwards   stamp <= the last accepted stamp (not newer than what was answered)

    and accepted otherwise (the accepted stamp becomes the last one). The
    tolerance applies to the future only: a backwards or repeated stamp is
    never newer information."""

    def __init__(self, timeout_s: float, future_tolerance_s: float = FUTURE_TOLERANCE_S):
        self.timeout_ns = int(timeout_s * 1e9)
        self.future_ns = int(future_tolerance_s * 1e9)
        self.last_ns: int | None = None

    def set_timeout(self, timeout_s: float) -> None:
        self.timeout_ns = int(timeout_s * 1e9)

    def check(self, stamp_ns: int, now_ns: int):
        """-> None (accepted) or (reason, detail)."""
        bad = clock_check(stamp_ns, now_ns, self.timeout_ns, self.future_ns)
        if bad is not None:
            return bad
        if self.last_ns is not None and stamp_ns <= self.last_ns:
            return "backwards", (f"stamp {stamp_ns * 1e-9:.9f} s is not newer than the last "
                                 f"accepted one ({self.last_ns * 1e-9:.9f} s)")
        self.last_ns = stamp_ns
        return None

    def age_ns(self, now_ns: int) -> int | None:
        """How old the last accepted stamp is on the clock (None before the first)."""
        return None if self.last_ns is None else now_ns - self.last_ns


class ReferenceTrack:
    """The references received in real time, and the one for a given stamp.

    ``at(stamp)``: the reference stamped nearest to ``stamp`` (before or
    after: the reference and the odometry come on two topics, so the one for
    a sample may arrive just after it) carried to ``stamp`` along its own
    derivatives over the gap dt = stamp - its stamp (a second-order Taylor
    step, exact for eq. 36's z_d, phi_d, theta_d and for a set-point):

        eta_d(stamp)     = eta_d + eta_d_dot dt + eta_d_ddot dt^2 / 2
        eta_d_dot(stamp) = eta_d_dot + eta_d_ddot dt,   eta_d_ddot held

    None when |dt| exceeds ``max_gap_ns`` (no reference close enough in time:
    the caller treats that as a stale reference). Keeps the last ``size``."""

    def __init__(self, size: int = 64):
        self.size = size
        self.items: list[tuple[int, object]] = []   # (stamp ns, Reference), stamp-sorted

    def clear(self) -> None:
        self.items = []

    def add(self, stamp_ns: int, ref) -> None:
        if self.items and stamp_ns <= self.items[-1][0]:
            # out of order (or repeated): insert in place, replacing an equal stamp
            self.items = [it for it in self.items if it[0] != stamp_ns]
            self.items.append((stamp_ns, ref))
            self.items.sort(key=lambda it: it[0])
        else:
            self.items.append((stamp_ns, ref))
        if len(self.items) > self.size:
            del self.items[: len(self.items) - self.size]

    @property
    def newest_ns(self) -> int | None:
        return self.items[-1][0] if self.items else None

    def at(self, stamp_ns: int, max_gap_ns: int):
        if not self.items:
            return None
        base = min(self.items, key=lambda it: abs(stamp_ns - it[0]))
        dt_ns = stamp_ns - base[0]
        if abs(dt_ns) > max_gap_ns:
            return None
        ref = base[1]
        if dt_ns == 0:
            return ref
        dt = dt_ns * 1e-9
        eta_d = ref.eta_d + ref.eta_d_dot * dt + 0.5 * ref.eta_d_ddot * dt * dt
        return type(ref)(eta_d, ref.eta_d_dot + ref.eta_d_ddot * dt, ref.eta_d_ddot)


class ThrustEnvelope:
    """The wrench the vehicle's thrusters can give: tau -> B alloc(tau), the
    allocation policy of rov_description.thrusters (exact inside the envelope,
    weighted bounded least squares with heave, roll and pitch first outside it),
    so what is sent is what the thrusters can realise."""

    def __init__(self, vehicle, voltage=None):
        from rov_description.thrusters import ThrusterModel

        self.model = ThrusterModel(vehicle, voltage=voltage)

    def project(self, tau) -> np.ndarray:
        return self.model.B @ self.model.alloc(tau)


def clip_to_envelope(tau, envelope):
    """The real-time output bound: tau projected onto the thrust envelope (a
    ThrustEnvelope) or clipped per axis to +-envelope (an array), and whether
    it changed (beyond 1e-9 N of the projection's rounding)."""
    if hasattr(envelope, "project"):
        out = envelope.project(tau)
        return out, bool(np.max(np.abs(out - tau)) > 1e-9)
    out = np.minimum(np.maximum(tau, -envelope), envelope)
    return out, bool(np.any(out != tau))
