"""Vehicle parameter files: loading, validation and the constant matrices.

A vehicle file is YAML with the keys listed in ``REQUIRED`` / ``OPTIONAL``
(see ``vehicles/bluerov2_heavy.yaml``). Every rule violation raises
``VehicleError`` naming the file, the key and the rule.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from .model import M_RB as _M_RB

REQUIRED = {
    "name", "citation", "mass", "gravity", "rho", "r_g", "r_b", "inertia",
    "added_mass", "linear_damping", "quadratic_damping", "thrusters",
}
OPTIONAL = {"volume", "buoyancy"}  # exactly one of the two
THRUSTER_KEYS = {"max_forward", "max_reverse", "positions", "directions"}


class VehicleError(ValueError):
    """A vehicle file broke a rule; the message names file, key and rule."""


def _freeze(obj):
    """Make every numpy array attribute read-only (a frozen dataclass only stops
    re-assignment; an in-place edit would silently change every user's model)."""
    for k, v in vars(obj).items():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)


# eq=False: identity comparison and hashing (the generated __eq__/__hash__ would
# compare or hash numpy arrays, which raises)
@dataclass(frozen=True, eq=False)
class Thrusters:
    positions: np.ndarray      # (n, 3) m, body FRD
    directions: np.ndarray     # (n, 3) unit vectors, body FRD
    max_forward: float         # N
    max_reverse: float         # N

    def __post_init__(self):
        _freeze(self)

    @property
    def B(self) -> np.ndarray:
        """Thrust configuration matrix (6 x n): tau = B @ f."""
        moments = np.cross(self.positions, self.directions)
        return np.vstack([self.directions.T, moments.T])

    def tau_max(self) -> np.ndarray:
        """Largest body wrench each axis can get alone (N, N m), symmetric.

        Each thruster contributes |B_ij| * min(max_forward, max_reverse), so the
        bound holds in both directions of every axis.
        """
        f = min(self.max_forward, self.max_reverse)
        return np.abs(self.B).sum(axis=1) * f


@dataclass(frozen=True, eq=False)
class Vehicle:
    name: str
    citation: str
    m: float                   # kg
    gravity: float             # m/s^2
    rho: float                 # kg/m^3
    W: float                   # N, weight m*g
    B: float                   # N, buoyancy rho*g*volume
    r_g: np.ndarray            # (3,) m
    r_b: np.ndarray            # (3,) m
    I_o: np.ndarray            # (3, 3) kg m^2 about CO
    M_A_diag: np.ndarray       # (6,) added mass magnitudes
    D_lin: np.ndarray          # (6,) linear damping magnitudes
    D_quad: np.ndarray         # (6,) quadratic damping magnitudes
    thrusters: Thrusters
    source: str = ""           # file it came from
    M_RB: np.ndarray = field(init=False, repr=False)
    M_A: np.ndarray = field(init=False, repr=False)
    M: np.ndarray = field(init=False, repr=False)
    M_inv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        M_RB = _M_RB(self.m, self.r_g, self.I_o)
        M_A = np.diag(self.M_A_diag)
        M = M_RB + M_A
        object.__setattr__(self, "M_RB", M_RB)
        object.__setattr__(self, "M_A", M_A)
        object.__setattr__(self, "M", M)
        object.__setattr__(self, "M_inv", np.linalg.inv(M))
        _freeze(self)

    @property
    def tau_max(self) -> np.ndarray:
        return self.thrusters.tau_max()

    def to_dict(self) -> dict:
        """Plain-data form (for run records and bags)."""
        return {
            "name": self.name, "citation": self.citation, "mass": self.m,
            "gravity": self.gravity, "rho": self.rho, "weight": self.W,
            "buoyancy": self.B, "r_g": self.r_g.tolist(), "r_b": self.r_b.tolist(),
            "inertia": np.diag(self.I_o).tolist(), "added_mass": self.M_A_diag.tolist(),
            "linear_damping": self.D_lin.tolist(),
            "quadratic_damping": self.D_quad.tolist(),
            "tau_max": self.tau_max.tolist(), "source": self.source,
        }


def shipped_vehicles() -> list[str]:
    """Names of the vehicle files that ship with this package."""
    d = resources.files("rov_description") / "vehicles"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".yaml"))


def vehicle_path(name_or_path: str | Path) -> Path:
    """Resolve a shipped vehicle name (``bluerov2_heavy``) or a file path."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if p.is_dir():
            raise VehicleError(f"vehicle file {p}: is a directory, not a file")
        if not p.is_file():
            raise VehicleError(f"vehicle file {p}: not found")
        return p
    cand = resources.files("rov_description") / "vehicles" / f"{name_or_path}.yaml"
    if not cand.is_file():
        raise VehicleError(
            f"vehicle {name_or_path!r}: not a file and not a shipped vehicle "
            f"(shipped: {', '.join(shipped_vehicles())})")
    return Path(str(cand))


def load_vehicle(name_or_path: str | Path = "bluerov2_heavy") -> Vehicle:
    path = vehicle_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise VehicleError(f"vehicle file {path}: not valid YAML ({exc})") from None
    return vehicle_from_dict(data, source=str(path))


def vehicle_from_dict(data, source: str = "<dict>") -> Vehicle:
    def err(key, rule):
        return VehicleError(f"vehicle file {source}: key '{key}': {rule}")

    if not isinstance(data, dict):
        raise VehicleError(f"vehicle file {source}: top level must be a mapping")
    unknown = set(data) - REQUIRED - OPTIONAL
    if unknown:
        raise err(sorted(unknown)[0], f"unknown key (allowed: {', '.join(sorted(REQUIRED | OPTIONAL))})")
    for k in sorted(REQUIRED):
        if k not in data:
            raise err(k, "missing (required)")
    if ("volume" in data) == ("buoyancy" in data):
        raise err("volume", "give exactly one of 'volume' (m^3) or 'buoyancy' (N)")

    def scalar(key, positive=True, d=data, prefix=""):
        key = str(key)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise err(prefix + key, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise err(prefix + key, f"must be finite, got {v}")
        if positive and v <= 0:
            raise err(prefix + key, f"must be > 0, got {v}")
        return v

    def vector(key, n, nonneg=False, positive=False, d=data, prefix=""):
        v = d[key]
        key = str(key)  # list index for thruster rows
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise err(prefix + key, f"must be a list of {n} numbers, got {v!r}")
        if any(isinstance(x, bool) for x in v):
            raise err(prefix + key, f"must be a list of {n} numbers, got {v!r}")
        try:
            a = np.array([float(x) for x in v])
        except (TypeError, ValueError):
            raise err(prefix + key, f"must be a list of {n} numbers, got {v!r}") from None
        if not np.all(np.isfinite(a)):
            raise err(prefix + key, f"must be finite, got {v!r}")
        if positive and np.any(a <= 0):
            raise err(prefix + key, f"every entry must be > 0, got {v!r}")
        if nonneg and np.any(a < 0):
            raise err(prefix + key, f"every entry must be >= 0 (positive magnitudes), got {v!r}")
        return a

    for key in ("name", "citation"):
        if not isinstance(data[key], str) or not data[key].strip():
            raise err(key, "must be a non-empty string")
    m = scalar("mass")
    g_ = scalar("gravity")
    rho = scalar("rho")
    if "volume" in data:
        B = rho * g_ * scalar("volume")
    else:
        B = scalar("buoyancy")
    inertia = vector("inertia", 3, positive=True)
    th = data["thrusters"]
    if not isinstance(th, dict):
        raise err("thrusters", "must be a mapping")
    for k in sorted(set(th) - THRUSTER_KEYS):
        raise err("thrusters." + str(k), f"unknown key (allowed: {', '.join(sorted(THRUSTER_KEYS))})")
    for k in sorted(THRUSTER_KEYS - set(th)):
        raise err("thrusters." + k, "missing (required)")
    pos, dirs = th["positions"], th["directions"]
    if not isinstance(pos, list) or not isinstance(dirs, list) or len(pos) != len(dirs) or not pos:
        raise err("thrusters.positions", "positions and directions must be non-empty lists of equal length")
    P = np.array([vector(i, 3, d=pos, prefix="thrusters.positions.") for i in range(len(pos))])
    Dn = np.array([vector(i, 3, d=dirs, prefix="thrusters.directions.") for i in range(len(dirs))])
    norms = np.linalg.norm(Dn, axis=1)
    if np.any(norms < 1e-9):
        raise err("thrusters.directions", "every direction must be non-zero")
    thrusters = Thrusters(P, Dn / norms[:, None],
                          scalar("max_forward", d=th, prefix="thrusters."),
                          scalar("max_reverse", d=th, prefix="thrusters."))
    veh = Vehicle(
        name=data["name"], citation=data["citation"], m=m, gravity=g_, rho=rho,
        W=m * g_, B=B, r_g=vector("r_g", 3), r_b=vector("r_b", 3),
        I_o=np.diag(inertia), M_A_diag=vector("added_mass", 6, nonneg=True),
        D_lin=vector("linear_damping", 6, nonneg=True),
        D_quad=vector("quadratic_damping", 6, nonneg=True),
        thrusters=thrusters, source=source)
    M = veh.M
    if not np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max()):
        raise err("inertia", "mass matrix M = M_RB + M_A is not symmetric")
    if np.linalg.eigvalsh(0.5 * (M + M.T)).min() <= 0:
        raise err("inertia", "mass matrix M = M_RB + M_A is not positive definite "
                  "(check mass, inertia and r_g)")
    return veh
