"""Reference trajectories eta_d(t) with analytic eta_d_dot, eta_d_ddot (pure).

    make_trajectory("spiral36")                       eq. (36), exactly as printed
    make_trajectory("helix", {"radius": 5.0, ...})     same x, y, z; level, heading along the path
    make_trajectory("setpoint", {"x": 1.0, ...})       constant pose

Units: m, rad, s; NED world frame, ZYX Euler angles (unwrapped: the spiral's
phi_d = theta_d = t grow without bound, as the paper treats eta as a vector).
Each trajectory declares its parameters with the same ``Param`` type as the
controllers (so a node can expose them as ROS parameters).
"""
from __future__ import annotations

import math

import numpy as np

from .controllers.base import ControllerConfigError, Param, Reference, validate_params


class TrajectoryConfigError(ControllerConfigError):
    """A trajectory parameter broke its rule (message names it, its value and the rule)."""


class Trajectory:
    """Base class: ``PARAMS``, ``params`` (current values), ``sample(t) -> Reference``."""

    name = "trajectory"
    PARAMS: dict[str, Param] = {}

    def __init__(self, params: dict | None = None):
        self.params = {k: p.default for k, p in self.PARAMS.items()}
        self.configure(params or {})

    def configure(self, params: dict) -> None:
        """Validate all entries first, then merge (atomic)."""
        try:
            merged = validate_params(self.PARAMS, self.params, params, what="parameter")
        except ControllerConfigError as exc:
            raise TrajectoryConfigError(f"trajectory '{self.name}': {exc}") from None
        self.params = merged
        self._apply()

    def _apply(self) -> None:
        pass

    def sample(self, t: float) -> Reference:  # pragma: no cover - abstract
        raise NotImplementedError

    @staticmethod
    def _time(t) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"trajectory time t = {t}: must be finite")
        return t


class Spiral36(Trajectory):
    """Eq. (36) exactly as printed (no parameters):

        x_d = 5 cos(0.05 pi t) + 5,  y_d = 5 sin(0.05 pi t) + 5,  z_d = -0.25 t,
        phi_d = t,  theta_d = t,  psi_d = -0.25.

    theta_d passes +-pi/2 + k pi (the Euler kinematics J(eta) are singular
    there) and phi_d, theta_d grow without bound (unwrapped angles).
    """

    name = "spiral36"
    W = 0.05 * math.pi  # rad/s

    def sample(self, t) -> Reference:
        t = self._time(t)
        w = self.W
        c, s = math.cos(w * t), math.sin(w * t)
        eta_d = np.array([5.0 * c + 5.0, 5.0 * s + 5.0, -0.25 * t, t, t, -0.25])
        eta_d_dot = np.array([-5.0 * w * s, 5.0 * w * c, -0.25, 1.0, 1.0, 0.0])
        eta_d_ddot = np.array([-5.0 * w * w * c, -5.0 * w * w * s, 0.0, 0.0, 0.0, 0.0])
        return Reference(eta_d, eta_d_dot, eta_d_ddot)


class Helix(Trajectory):
    """A helix a real ROV can follow: the spiral's x, y, z with level attitude
    (phi_d = theta_d = 0) and the heading along the horizontal path.

        t' = max(t - start_time, 0)
        x_d = center_x + radius cos(w t'),  y_d = center_y + radius sin(w t'),
        z_d = z0 + depth_rate t',  phi_d = theta_d = 0,
        psi_d = w t' + sgn(w) pi/2   (the direction of (x_d_dot, y_d_dot), unwrapped)

    The defaults reproduce the x, y, z of eq. (36). Before ``start_time`` the
    reference holds the start pose at rest (the velocity steps to the helix's
    at start_time). With angular_rate = 0 the path is vertical and psi_d = 0.
    """

    name = "helix"
    PARAMS = {
        "radius": Param(5.0, "helix radius (m)", lo=0.0, unit="m"),
        "angular_rate": Param(0.05 * math.pi, "angular rate w around the axis (rad/s; "
                              "> 0 counter-clockwise seen from above in x-north, y-east)",
                              unit="rad/s"),
        "depth_rate": Param(-0.25, "dz_d/dt (m/s, NED: negative rises, as eq. 36)", unit="m/s"),
        "center_x": Param(5.0, "x of the helix axis (m)", unit="m"),
        "center_y": Param(5.0, "y of the helix axis (m)", unit="m"),
        "z0": Param(0.0, "z_d at the start (m, NED)", unit="m"),
        "start_time": Param(0.0, "time the helix starts; before it the start pose is held (s)",
                            lo=0.0, unit="s"),
    }

    def _apply(self):
        p = self.params
        self.r, self.w, self.vz = p["radius"], p["angular_rate"], p["depth_rate"]
        self.cx, self.cy, self.z0, self.t0 = p["center_x"], p["center_y"], p["z0"], p["start_time"]
        self.psi0 = math.copysign(0.5 * math.pi, self.w) if self.w != 0.0 and self.r > 0 else 0.0

    def sample(self, t) -> Reference:
        t = self._time(t)
        moving = t >= self.t0
        tp = t - self.t0 if moving else 0.0
        r, w = self.r, self.w
        c, s = math.cos(w * tp), math.sin(w * tp)
        yaw_rate = w if self.psi0 != 0.0 else 0.0
        eta_d = np.array([self.cx + r * c, self.cy + r * s, self.z0 + self.vz * tp,
                          0.0, 0.0, yaw_rate * tp + self.psi0])
        if not moving:
            return Reference(eta_d, np.zeros(6), np.zeros(6))
        eta_d_dot = np.array([-r * w * s, r * w * c, self.vz, 0.0, 0.0, yaw_rate])
        eta_d_ddot = np.array([-r * w * w * c, -r * w * w * s, 0.0, 0.0, 0.0, 0.0])
        return Reference(eta_d, eta_d_dot, eta_d_ddot)


class SetPoint(Trajectory):
    """A constant pose eta = [x y z roll pitch yaw] (m, rad), zero derivatives.

    ``SetPoint(eta)`` or ``SetPoint(params={"x": ..., "yaw": ...})``.
    """

    name = "setpoint"
    KEYS = ("x", "y", "z", "roll", "pitch", "yaw")
    PARAMS = {k: Param(0.0, f"set-point {k} ({'m' if i < 3 else 'rad'})",
                       unit="m" if i < 3 else "rad") for i, k in enumerate(KEYS)}

    def __init__(self, eta=None, params: dict | None = None):
        merged = dict(params or {})
        if eta is not None:
            a = np.asarray(eta, dtype=float).reshape(-1)
            if a.shape != (6,):
                raise TrajectoryConfigError(
                    f"trajectory 'setpoint': eta must have 6 entries [x y z roll pitch yaw], "
                    f"got {a.size}")
            merged = {**dict(zip(self.KEYS, a.tolist())), **merged}
        super().__init__(merged)

    def _apply(self):
        self.eta = np.array([self.params[k] for k in self.KEYS])

    def sample(self, t) -> Reference:
        self._time(t)
        return Reference(self.eta.copy(), np.zeros(6), np.zeros(6))


class Spiral36Slowed(Trajectory):
    """Eq. (36) on a slower clock, for a vehicle with real thrusters: with
    t' = time_scale * t,

        eta_d(t) = eq36(t'),  eta_d_dot = time_scale eq36_dot(t'),
        eta_d_ddot = time_scale^2 eq36_ddot(t')

    the same path (the spiral and its tumbling attitude phi_d = theta_d = t')
    traversed time_scale times as fast. time_scale = 1 is eq. (36). How slow a
    BlueROV2 Heavy needs it is measured (docs/sim.md, reference feasibility)."""

    name = "spiral36_slowed"
    PARAMS = {"time_scale": Param(0.25, "speed factor of eq. (36)'s clock, 0 < s <= 1",
                                  lo=0.0, hi=1.0, lo_open=True)}

    def _apply(self):
        self._s = self.params["time_scale"]
        self._eq36 = Spiral36()

    def sample(self, t) -> Reference:
        s = self._s
        r = self._eq36.sample(s * self._time(t))
        return Reference(r.eta_d, s * r.eta_d_dot, (s * s) * r.eta_d_ddot)


TRAJECTORIES = {"spiral36": Spiral36, "spiral36_slowed": Spiral36Slowed, "helix": Helix,
                "setpoint": SetPoint}


def available_trajectories() -> list[str]:
    return sorted(TRAJECTORIES)


def make_trajectory(name: str, params: dict | None = None) -> Trajectory:
    """Trajectory by name ('spiral36', 'helix', 'setpoint'), configured with params."""
    if name not in TRAJECTORIES:
        raise TrajectoryConfigError(
            f"trajectory {name!r} is unknown (available: {', '.join(available_trajectories())})")
    return TRAJECTORIES[name](params=params)
