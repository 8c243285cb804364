"""The simulator's step, ROS-free: the one place it is written.

``SimCore`` holds the true plant (plant.py) and the run's clock: control
step k is sim time t_k = k * control_period (an integer number of ns, no
drift), and one command is held over the control period's ``n_sub`` RK4
sub-steps of dt. Per control step:

    odometry()                the sample published for t_k, in the sim's frames
    check_command(...)        the command policy: frame id, finiteness, stamps
    accept(stamp, tau)        the command to apply from now on
    advance(tau)              integrate one control period; k += 1

The two hooks where the simulator meets the world are ``odometry`` (what the
vehicle's sensing reports: today the exact state at t_k) and ``advance``
(what its actuators do with the command: today the ideal wrench, or the box
clip of ``Plant(saturate=True)``).

sim_node is decode -> this -> encode (sim_node.py); the batch engine calls
the same object once per step (rov_bringup/batch.py), so the two agree to the
last bit by construction.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description import frames

from .plant import Plant

NS = 1_000_000_000


class SimCore:
    """The plant, the control-period clock and the command policy (module docstring).

    ``world_frame``, ``body_frame``: the frame ids of the odometry it publishes
    (NED or ENU, FRD or FLU); a command must come in ``body_frame``.
    ``k_end``: the run ends at control step k_end (0 = never)."""

    def __init__(self, plant: Plant, n_sub: int, control_period_ns: int, k_end: int = 0,
                 world_frame: str = "odom_ned", body_frame: str = "base_link_frd"):
        self.plant = plant
        self.n_sub, self.cp_ns, self.k_end = int(n_sub), int(control_period_ns), int(k_end)
        self.world_frame, self.body_frame = world_frame, body_frame
        self.world = frames.world_convention(world_frame)
        self.body = frames.body_convention(body_frame)
        self.ned_frd = self.world == "ned" and self.body == "frd"
        self.k = 0                    # control steps integrated
        self.last_applied_ns = None   # stamp of the last command accepted
        self.last_tau = np.zeros(6)   # the command held (FRD)

    # ---- clock ----------------------------------------------------------------------
    @property
    def stamp_ns(self) -> int:
        """Sim time of control step k, ns."""
        return self.k * self.cp_ns

    @property
    def finished(self) -> bool:
        """The last control step of the run is reached (its state is the final one)."""
        return bool(self.k_end) and self.k >= self.k_end

    # ---- the sensing hook --------------------------------------------------------------
    def odometry(self):
        """The odometry sample of the current state, in the sim's frame
        conventions: (position, quaternion [w x y z], twist [v, omega]), copies."""
        x = self.plant.state_array
        if self.ned_frd:
            return x[0:3].copy(), x[3:7].copy(), x[7:13].copy()
        p, q = frames.pose_from_ned_frd(x[0:3], x[3:7], self.world, self.body)
        return p, q, frames.twist_from_frd(x[7:13], self.body)

    # ---- the command policy -----------------------------------------------------------
    def check_command(self, stamp_ns: int, frame_id: str, tau, now_ns: int | None = None,
                      future_tolerance_ns: int = 0, timeout_ns: int | None = None):
        """-> (tau_frd, None, "") for a command to accept, (None, "duplicate", "") for
        the one already accepted (an answer to a re-published state), or
        (None, reason, text) for one to reject: a frame other than ``body_frame``,
        NaN/Inf, a stamp older than the last accepted command.

        Real time (``now_ns``, the simulator's wall clock): also a stamp more than
        ``future_tolerance_ns`` ahead of it ("future": one command stamped 1 h
        ahead used to lock out every later, correctly stamped one until the
        clock passed it) or more than ``timeout_ns`` behind it ("stale")."""
        if frame_id != self.body_frame:
            return None, "wrong_frame", f"frame_id {frame_id!r}, expected {self.body_frame!r}"
        if not all(map(math.isfinite, tau)):
            return None, "non_finite", f"wrench {list(tau)} holds NaN/Inf"
        if now_ns is not None:
            if stamp_ns - now_ns > future_tolerance_ns:
                return None, "future", (f"stamp {stamp_ns * 1e-9:.3f} s is "
                                        f"{(stamp_ns - now_ns) * 1e-9:.3f} s ahead of the clock")
            if timeout_ns is not None and now_ns - stamp_ns > timeout_ns:
                return None, "stale", (f"stamp {stamp_ns * 1e-9:.3f} s is "
                                       f"{(now_ns - stamp_ns) * 1e-9:.3f} s old")
        if stamp_ns == self.last_applied_ns:
            return None, "duplicate", ""
        if self.last_applied_ns is not None and stamp_ns < self.last_applied_ns:
            return None, "stamp_in_past", (
                f"stamp {stamp_ns * 1e-9:.9f} s is older than the last applied command "
                f"({self.last_applied_ns * 1e-9:.9f} s)")
        if self.body == "flu":
            return frames.wrench_to_frd(tau, "flu"), None, ""
        return np.array(tau, dtype=float), None, ""

    def accept(self, stamp_ns: int, tau_frd) -> None:
        """The command stamped ``stamp_ns`` (FRD) is the one held from now on."""
        self.last_applied_ns = stamp_ns
        self.last_tau = tau_frd

    # ---- the actuator hook ------------------------------------------------------------
    def advance(self, tau_frd) -> None:
        """Integrate one control period with ``tau_frd`` held; raises
        rov_sim.plant.PlantDiverged (k is not advanced then)."""
        self.plant.step(tau_frd, self.n_sub)
        self.k += 1
