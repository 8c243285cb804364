"""The controller's step, ROS-free: the one place it is written.

``ControllerCore.step`` takes one odometry sample (in any accepted frame
convention) and the reference for it, and gives the body wrench to send and
the controller-state row to record:

    odometry (world/body conventions)
      -> odometry_to_ned_frd          (messages.py: NED/FRD, unit quaternion)
      -> measurement_from_state       (measurement.py: unwrapped eta, nu, eta_dot = J(eta) nu, eq. 1)
      -> Controller.compute           (the plugin's law and eq. 4, controllers/)
      -> the wrench in the odometry's body convention, the state row

with the policy for what cannot be answered: an input that is rejected
(not a unit quaternion, non-finite, J(eta) nu overflowing) is counted by
reason and answered with the last safe command (``hold``); ``zero`` makes the
zero wrench the last safe command (the node's watchdog, a disarm).

The controller node is decode -> this -> encode (controller_node.py); the
batch engine calls the same object once per step (rov_bringup/batch.py), so
the two agree to the last bit by construction.
"""
from __future__ import annotations

import inspect
from typing import NamedTuple

import numpy as np

from rov_description import frames

from .measurement import AttitudeUnwrapper, measurement_from_state
from .messages import MessageError, odometry_to_ned_frd, state_row

class Step(NamedTuple):
    """One answer of the controller.

    stamp_ns  the odometry's stamp (the wrench is stamped with it)
    tau       body wrench in FRD (what the plant gets, after conversion by the receiver)
    tau_out   the same wrench in the odometry's body convention (what is sent)
    state     the controller-state row (STATE_NAMES order), or None for a held command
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
    (module docstring). State: the unwrapper's branch, the last safe command,
    the reject counts."""

    def __init__(self, controller, euler_seed=None):
        self.ctrl = controller
        # the sample's time for a plugin whose compute takes it (a law with memory);
        # a plugin written against compute(meas, ref) keeps working
        try:
            self._with_t = "t" in inspect.signature(controller.compute).parameters
        except (TypeError, ValueError):
            self._with_t = False
        self.unwrapper = AttitudeUnwrapper(seed=euler_seed)
        self.last_safe_tau = np.zeros(6)
        self.rejected: dict[str, int] = {}
        self.n_rejected = 0

    def reset(self, euler_seed=None) -> None:
        self.unwrapper.reset(euler_seed)
        self.last_safe_tau = np.zeros(6)
        self.rejected = {}
        self.n_rejected = 0
        self.ctrl.reset()

    def step(self, stamp_ns: int, position, quaternion, twist, world: str, body: str,
             ref) -> Step:
        """Answer one odometry sample (position, quaternion [w x y z], twist in
        the (world, body) conventions) with the reference ``ref`` for its stamp."""
        try:
            p, q, nu = odometry_to_ned_frd(position, quaternion, twist, world, body)
            meas = measurement_from_state(p, q, nu, self.unwrapper)
            out = (self.ctrl.compute(meas, ref, t=stamp_ns * 1e-9) if self._with_t
                   else self.ctrl.compute(meas, ref))
        except (MessageError, ValueError) as exc:
            # not a unit quaternion, J(eta) nu overflows: 'odometry'; a law that
            # overflows (LawNonFinite) or a plugin that refuses the step names its
            # own reason (exc.reason)
            return self.hold(stamp_ns, body, getattr(exc, "reason", None) or "odometry",
                             str(exc))
        tau = out.tau
        self.last_safe_tau = tau
        return Step(stamp_ns, tau, frames.wrench_from_frd(tau, body),
                    state_row(out, self.n_rejected))

    def count(self, reason: str) -> None:
        """Count a rejected input (also those the transport refuses: a frame id, a
        malformed message); the count is the state row's ``rejected``."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.n_rejected += 1

    def hold(self, stamp_ns: int, body: str, reason: str, detail: str = "") -> Step:
        """A rejected input (``reason``), answered with the last safe command in
        the ``body`` convention ('frd' or 'flu')."""
        self.count(reason)
        tau = self.last_safe_tau
        return Step(stamp_ns, tau, frames.wrench_from_frd(tau, body), None, reason, detail)

    def zero(self) -> None:
        """From now on the last safe command is the zero wrench."""
        self.last_safe_tau = np.zeros(6)

