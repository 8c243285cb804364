"""Reference trajectories eta_d(t) with analytic eta_d_dot, eta_d_ddot (pure).

    make_trajectory("spiral36")                       eq. (36), exactly as printed
    make_trajectory("helix", {"radius": 5.0, ...})     same x, y, z; level, heading along the path
    make_trajectory("setpoint", {"x": 1.0, ...})       constant pose

Units: m, rad, s; NED world frame, ZYX Euler angles (unwrapped: the spiral's
phi_d = theta_d = t grow without bound, as the paper treats eta as a vector).
Each trajectory declares its parameters with the same ``Param`` type as the
controllers (so a node can expose them as ROS parameters).

One form: every shipped trajectory's ``sample`` is the compiled
``reference_into`` (its kind ``KIND``, its constants ``kernel_params``), the
function the batch engine's compiled loop calls too.
"""
from __future__ import annotations

import math

import numpy as np

from rov_description.kernels import njit

from .controllers.base import ControllerConfigError, Param, Reference, validate_params

#: the kinds of ``reference_into``, by ``Trajectory.KIND``
SPIRAL36, SPIRAL36_SLOWED, HELIX, SETPOINT = range(4)


@njit(refcounts=False)
def reference_into(kind, p, t, rd):
    """The reference of trajectory ``kind`` with constants ``p``
    (``Trajectory.kernel_params``) at t into rd (3 x 6: eta_d, eta_d_dot,
    eta_d_ddot); the classes' docstrings give the equations."""
    for i in range(3):
        for j in range(6):
            rd[i, j] = 0.0
    if kind == SPIRAL36 or kind == SPIRAL36_SLOWED:   # eq. (36); slowed: on t' = s t
        w = p[0]
        s = p[1]
        if kind == SPIRAL36_SLOWED:
            t = s * t
        c, sn = math.cos(w * t), math.sin(w * t)
        rd[0, 0], rd[0, 1], rd[0, 2] = 5.0 * c + 5.0, 5.0 * sn + 5.0, -0.25 * t
        rd[0, 3], rd[0, 4], rd[0, 5] = t, t, -0.25
        rd[1, 0], rd[1, 1], rd[1, 2] = -5.0 * w * sn, 5.0 * w * c, -0.25
        rd[1, 3], rd[1, 4], rd[1, 5] = 1.0, 1.0, 0.0
        rd[2, 0], rd[2, 1] = -5.0 * w * w * c, -5.0 * w * w * sn
        if kind == SPIRAL36_SLOWED:
            s2 = s * s
            for j in range(6):
                rd[1, j] = s * rd[1, j]
                rd[2, j] = s2 * rd[2, j]
    elif kind == HELIX:
        r, w, vz, cx, cy, z0, t0, psi0 = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
        moving = t >= t0
        tp = t - t0 if moving else 0.0
        c, sn = math.cos(w * tp), math.sin(w * tp)
        yaw_rate = w if psi0 != 0.0 else 0.0
        rd[0, 0], rd[0, 1], rd[0, 2] = cx + r * c, cy + r * sn, z0 + vz * tp
        rd[0, 5] = yaw_rate * tp + psi0
        if moving:
            rd[1, 0], rd[1, 1], rd[1, 2], rd[1, 5] = -r * w * sn, r * w * c, vz, yaw_rate
            rd[2, 0], rd[2, 1] = -r * w * w * c, -r * w * w * sn
    else:   # SETPOINT
        for j in range(6):
            rd[0, j] = p[j]


class TrajectoryConfigError(ControllerConfigError):
    """A trajectory parameter broke its rule (message names it, its value and the rule)."""


class Trajectory:
    """Base class: ``PARAMS``, ``params`` (current values), ``sample(t) -> Reference``.
    A shipped trajectory sets ``KIND`` (a kind of ``reference_into``) and, in
    ``_apply``, ``kernel_params``; one from elsewhere overrides ``sample``."""

    name = "trajectory"
    PARAMS: dict[str, Param] = {}
    KIND: int | None = None
    kernel_params = np.zeros(0)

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

    def sample(self, t: float) -> Reference:
        """The reference at t (s): ``reference_into`` of this kind."""
        rd = np.empty((3, 6))
        reference_into(self.KIND, self.kernel_params, self._time(t), rd)
        return Reference(rd[0], rd[1], rd[2])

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
    KIND = SPIRAL36
    W = 0.05 * math.pi  # rad/s

    def _apply(self):
        self.kernel_params = np.array([self.W, 1.0])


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

    KIND = HELIX

    def _apply(self):
        p = self.params
        self.r, self.w, self.vz = p["radius"], p["angular_rate"], p["depth_rate"]
        self.cx, self.cy, self.z0, self.t0 = p["center_x"], p["center_y"], p["z0"], p["start_time"]
        self.psi0 = math.copysign(0.5 * math.pi, self.w) if self.w != 0.0 and self.r > 0 else 0.0
        self.kernel_params = np.array([self.r, self.w, self.vz, self.cx, self.cy, self.z0,
                                       self.t0, self.psi0])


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

    KIND = SETPOINT

    def _apply(self):
        self.eta = np.array([self.params[k] for k in self.KEYS])
        self.kernel_params = self.eta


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

    KIND = SPIRAL36_SLOWED

    def _apply(self):
        self._s = self.params["time_scale"]
        self.kernel_params = np.array([Spiral36.W, self._s])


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
