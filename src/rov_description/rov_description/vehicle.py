"""Vehicle parameter files: loading, validation and the constant matrices.

A vehicle file is YAML with the keys listed in ``REQUIRED`` / ``OPTIONAL``
(see ``vehicles/bluerov2_heavy.yaml``). Every rule violation raises
``VehicleError`` naming the file, the key and the rule.
"""
from __future__ import annotations

import functools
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
#: optional thruster keys: names (default t1..tn), the supply voltage the limits
#: are for, and the thrust curve (``ThrustCurveSpec``; rov_description.thrusters)
THRUSTER_OPTIONAL = {"names", "voltage", "curve"}
CURVE_KEYS = {"source", "cited", "pwm_min", "pwm_max", "pwm_stop", "dead_band", "exponent",
              "voltage_range", "power_coefficient", "power_exponent"}
CITED_KEYS = {"voltage", "max_forward", "max_reverse"}


class VehicleError(ValueError):
    """A vehicle file broke a rule; the message names file, key and rule."""


def _freeze(obj):
    """Make every numpy array attribute read-only (a frozen dataclass only stops
    re-assignment; an in-place edit would silently change every user's model)."""
    for k, v in vars(obj).items():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)


@dataclass(frozen=True)
class ThrustCurveSpec:
    """The thrust curve of one thruster model as the vehicle file gives it (plain
    data; the math is in ``rov_description.thrusters.ThrustCurve``).

    ``voltages``/``max_forward``/``max_reverse``: the cited full-command thrusts
    (N, positive magnitudes) at the cited supply voltages (V), ascending.
    Everything else is the model's shape (see the vehicle file)."""
    source: str
    voltages: tuple
    max_forward: tuple
    max_reverse: tuple
    pwm_min: float = 1100.0
    pwm_max: float = 1900.0
    pwm_stop: float = 1500.0
    dead_band: float = 25.0
    exponent: float = 2.0
    voltage_range: tuple = (10.0, 20.0)
    power_coefficient: float = 1.1
    power_exponent: float = 1.5


# eq=False: identity comparison and hashing (the generated __eq__/__hash__ would
# compare or hash numpy arrays, which raises)
@dataclass(frozen=True, eq=False)
class Thrusters:
    positions: np.ndarray      # (n, 3) m, body FRD
    directions: np.ndarray     # (n, 3) unit vectors, body FRD
    max_forward: float         # N, at ``voltage``
    max_reverse: float         # N, at ``voltage``
    names: tuple = ()          # one per thruster (default t1..tn)
    voltage: float | None = None          # V, the supply voltage the limits are for
    curve: ThrustCurveSpec | None = None  # thrust vs PWM and voltage

    def __post_init__(self):
        if not self.names:
            object.__setattr__(self, "names", tuple(f"t{i + 1}" for i in range(len(self.positions))))
        _freeze(self)

    @property
    def B(self) -> np.ndarray:
        """Thrust configuration matrix (6 x n): tau = B @ f."""
        moments = np.cross(self.positions, self.directions)
        return np.vstack([self.directions.T, moments.T])

    def tau_max(self) -> np.ndarray:
        """Per-axis box bound (N, N m), symmetric: each thruster contributes
        |B_ij| * min(max_forward, max_reverse).

        Not what the thrusters can give: roll alone reaches 0.88 of it, pitch
        0.75, surge and sway together 0.56, and no corner of the box is
        reachable (rov_description.thrusters.ThrusterModel measures the real
        envelope by linear programs; docs/sim.md). Kept as it is for the
        ``box`` actuator model and the paper's ``saturate``.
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
    """Resolve a shipped vehicle name (``bluerov2_heavy``) or a file path
    (``yaml12.resolve_file``; VehicleError)."""
    from .yaml12 import resolve_file

    return resolve_file(name_or_path, resources.files("rov_description") / "vehicles",
                        "vehicle", shipped_vehicles, VehicleError)


def load_vehicle(name_or_path: str | Path = "bluerov2_heavy") -> Vehicle:
    path = vehicle_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise VehicleError(f"vehicle file {path}: not valid YAML ({exc})") from None
    return vehicle_from_dict(data, source=str(path))


def _curve(c, err, scalar) -> ThrustCurveSpec:
    """``thrusters.curve`` of a vehicle file, validated (``err(key, rule)``)."""
    pre = "thrusters.curve."
    if not isinstance(c, dict):
        raise err("thrusters.curve", "must be a mapping")
    for k in sorted(set(c) - CURVE_KEYS, key=str):
        raise err(pre + str(k), f"unknown key (allowed: {', '.join(sorted(CURVE_KEYS))})")
    for k in ("source", "cited"):
        if k not in c:
            raise err(pre + k, "missing (required)")
    if not isinstance(c["source"], str) or not c["source"].strip():
        raise err(pre + "source", "must be a non-empty string")
    cited = c["cited"]
    if not isinstance(cited, dict):
        raise err(pre + "cited", "must be a mapping with voltage, max_forward, max_reverse")
    for k in sorted(set(cited) ^ CITED_KEYS, key=str):
        raise err(pre + "cited." + str(k), "unknown key" if k in cited else "missing (required)")
    rows = {}
    for k in sorted(CITED_KEYS):
        v = cited[k]
        if (not isinstance(v, list) or len(v) < 2 or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)
                or not all(math.isfinite(x) and x > 0 for x in v)):
            raise err(pre + "cited." + k, f"must be a list of at least 2 positive numbers, got {v!r}")
        rows[k] = tuple(float(x) for x in v)
    if not len(rows["voltage"]) == len(rows["max_forward"]) == len(rows["max_reverse"]):
        raise err(pre + "cited", "voltage, max_forward and max_reverse must have equal lengths")
    if any(b <= a for a, b in zip(rows["voltage"], rows["voltage"][1:])):
        raise err(pre + "cited.voltage", f"must be strictly ascending, got {list(rows['voltage'])}")
    kw = {}
    for k in ("pwm_min", "pwm_max", "pwm_stop", "exponent", "power_coefficient", "power_exponent"):
        if k in c:
            kw[k] = scalar(k, d=c, prefix=pre)
    if "dead_band" in c:
        kw["dead_band"] = scalar("dead_band", positive=False, d=c, prefix=pre)
        if kw["dead_band"] < 0:
            raise err(pre + "dead_band", f"must be >= 0 us, got {kw['dead_band']}")
    if "voltage_range" in c:
        vr = c["voltage_range"]
        if (not isinstance(vr, list) or len(vr) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in vr)
                or not 0 < vr[0] < vr[1] or not math.isfinite(vr[1])):
            raise err(pre + "voltage_range", f"must be [low, high] V with 0 < low < high, got {vr!r}")
        kw["voltage_range"] = (float(vr[0]), float(vr[1]))
    spec = ThrustCurveSpec(c["source"], rows["voltage"], rows["max_forward"], rows["max_reverse"], **kw)
    if not spec.pwm_min < spec.pwm_stop - spec.dead_band <= spec.pwm_stop + spec.dead_band < spec.pwm_max:
        raise err(pre + "dead_band", "need pwm_min < pwm_stop - dead_band <= pwm_stop + dead_band "
                  f"< pwm_max, got {spec.pwm_min}, {spec.pwm_stop}, {spec.dead_band}, {spec.pwm_max}")
    lo, hi = spec.voltage_range
    if not (lo <= spec.voltages[0] and spec.voltages[-1] <= hi):
        raise err(pre + "voltage_range", f"must hold the cited voltages, got {[lo, hi]}")
    return spec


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
    for k in sorted(set(th) - THRUSTER_KEYS - THRUSTER_OPTIONAL, key=str):
        raise err("thrusters." + str(k),
                  f"unknown key (allowed: {', '.join(sorted(THRUSTER_KEYS | THRUSTER_OPTIONAL))})")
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
    max_fwd = scalar("max_forward", d=th, prefix="thrusters.")
    max_rev = scalar("max_reverse", d=th, prefix="thrusters.")
    names = ()
    if "names" in th:
        names = th["names"]
        if (not isinstance(names, list) or len(names) != len(pos)
                or not all(isinstance(n, str) and n.strip() for n in names)
                or len(set(names)) != len(names)):
            raise err("thrusters.names", f"must be {len(pos)} distinct non-empty strings "
                      f"(one per position), got {names!r}")
        names = tuple(names)
    voltage = scalar("voltage", d=th, prefix="thrusters.") if "voltage" in th else None
    curve = _curve(th["curve"], err, scalar) if "curve" in th else None
    if curve is not None:
        if voltage is None:
            raise err("thrusters.voltage", "required with 'curve' (the supply voltage "
                      "max_forward/max_reverse are for)")
        lo, hi = curve.voltage_range
        if not lo <= voltage <= hi:
            raise err("thrusters.voltage", f"must be in the curve's voltage_range [{lo}, {hi}] V, "
                      f"got {voltage}")
        from .thrust_curve import ThrustCurve  # the curve's math (numpy only)
        tc = ThrustCurve(curve)
        for key, have, want in (("max_forward", max_fwd, tc.max_forward(voltage)),
                                ("max_reverse", max_rev, tc.max_reverse(voltage))):
            if abs(have - want) > 1e-6 * want:
                raise err("thrusters." + key, f"{have} N disagrees with the curve at "
                          f"{voltage} V ({want:.6g} N)")
    thrusters = Thrusters(P, Dn / norms[:, None], max_fwd, max_rev, names=names,
                          voltage=voltage, curve=curve)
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


@functools.lru_cache(maxsize=64)
def _load_vehicle_version(path: str, mtime_ns: int):
    return load_vehicle(path)


def load_vehicle_cached(name_or_path: str) -> Vehicle:
    """The vehicle (VehicleError if it does not load); read once per file version,
    as a sweep validates every run."""
    path = Path(vehicle_path(name_or_path))
    return _load_vehicle_version(str(path), path.stat().st_mtime_ns)
