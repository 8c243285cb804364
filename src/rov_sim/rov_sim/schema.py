"""The one schema of the plant and simulator fields (pydantic v2).

Every rule about a plant or simulator field is written here once and used by
all three readers of those fields:

* ``rov_sim.plant``: ``Uncertainty`` and ``Disturbance`` validate through
  ``UncertaintySpec`` / ``DisturbanceSpec``;
* ``rov_sim.sim_node``: its ROS parameters (names, defaults, descriptions,
  ranges) are generated from ``SimNodeParams`` and validated by it;
* ``rov_bringup.experiment.spec``: the experiment model subclasses ``SimFields``
  and adds the controller and trajectory fields.

Why pydantic (docs/architecture.md, "Schema"): the error of a nested field
comes with its path (``disturbance.amplitude[2]``), strict types refuse a
string or a bool where a number belongs (and a number where a bool belongs),
``extra='forbid'`` refuses an unknown or misspelt key, and the models give a
JSON schema for free.

Errors: ``check(model, data)`` returns the validated model or raises
``SchemaError`` whose text is one line ``FIELD: must be ALLOWED, got VALUE``;
the "allowed" text is generated from the same constraints pydantic checks
(``real``, ``vector``, ``text`` below), so the message cannot drift from the
rule.

Adding a field: add it to the model it belongs to with one of the type
factories below (``real(ge=..., le=...)``, ``vector(n, ...)``, ``text()``,
``choice(...)``), a default and ``description=``. It is then validated in
experiment files and, for ``SimNodeParams``, declared as a ROS parameter of
sim_node. A nested group (like ``disturbance``) is a ``Spec`` subclass
used as a field type (its ROS parameters are named ``group.field``).
"""
from __future__ import annotations

import array
import math
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, ValidationError,
                      field_validator)

#: |dM|, |dC|, |dD|, |dg| upper bound (relative error). One bound for the plant,
#: the simulator node and experiment files (the experiment files had 10, the
#: node 100): a true plant 11 times the nominal one is already far outside any
#: identification error this project models; above it the RK4 step of the shipped
#: vehicles needs a smaller dt anyway.
UNCERTAINTY_MAX = 10.0
#: the longest run, s, an experiment or the simulator node may ask for
#: (sim_node: 0 = run until stopped)
DURATION_MAX = 1e6


class SchemaError(ValueError):
    """A field broke a rule. ``field`` is its path (``disturbance.amplitude[2]``);
    ``str()`` is one line ``FIELD: RULE``."""

    def __init__(self, field: str, rule: str):
        super().__init__(f"{field}: {rule}" if field else rule)
        self.field, self.rule = field, rule


# ---- the allowed-values text, kept with the constraint ------------------------------
class Rule:
    """Annotated marker: what a field allows, in words (``item``: of one element)."""

    def __init__(self, text, item: str | None = None):
        self._text, self.item = text, item  # text: words, or a function giving them

    @property
    def text(self) -> str:
        return self._text() if callable(self._text) else self._text

    def __repr__(self):
        return f"Rule({self.text!r})"


def _g(x: float) -> str:
    return f"{x:g}"


def _bounds_text(gt=None, ge=None, lt=None, le=None) -> str:
    parts = []
    if gt is not None:
        parts.append(f"> {_g(gt)}")
    if ge is not None:
        parts.append(f">= {_g(ge)}")
    if lt is not None:
        parts.append(f"< {_g(lt)}")
    if le is not None:
        parts.append(f"<= {_g(le)}")
    return " and ".join(parts)


def _plain(v):
    """numpy scalars -> Python numbers (the plant's API takes numpy values)."""
    if isinstance(v, np.generic):
        return v.item()
    return v


def real(*, gt=None, ge=None, lt=None, le=None, unit: str = ""):
    """A finite float (an int is taken as a float; a bool or a string is refused)."""
    b = _bounds_text(gt, ge, lt, le)
    text = "a finite number" + (f" {b}" if b else "") + (f" ({unit})" if unit else "")
    return Annotated[float, BeforeValidator(_plain),
                     Field(strict=True, allow_inf_nan=False, gt=gt, ge=ge, lt=lt, le=le),
                     Rule(text)]


def integer(*, ge=None, le=None):
    b = _bounds_text(ge=ge, le=le)
    return Annotated[int, BeforeValidator(_plain), Field(strict=True, ge=ge, le=le),
                     Rule("an integer" + (f" {b}" if b else ""))]


def _as_list(v):
    if isinstance(v, (tuple, np.ndarray, array.array)):
        return [_plain(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def vector(n: int, *, ge=None, le=None, unit: str = ""):
    """A list of n finite floats (each >= ge and <= le if given)."""
    b = _bounds_text(ge=ge, le=le)
    item = "a finite number" + (f" {b}" if b else "")
    text = f"a list of {n} numbers, each finite" + (f" and {b}" if b else "") + \
        (f" ({unit})" if unit else "")
    elem = Annotated[float, BeforeValidator(_plain),
                     Field(strict=True, allow_inf_nan=False, ge=ge, le=le)]
    return Annotated[list[elem], BeforeValidator(_as_list), Field(min_length=n, max_length=n),
                     Rule(text, item)]


def text(what: str = "a non-empty string"):
    return Annotated[str, Field(strict=True, min_length=1), Rule(what)]


def choice(*values: str):
    return Annotated[Literal[values], Rule("one of " + ", ".join(values))]


FLAG = Annotated[bool, Field(strict=True), Rule("true or false")]


class Spec(BaseModel):
    """Base of every schema model: strict, unknown keys refused, immutable."""
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True,
                              validate_default=False)
    #: words for "must be ..." when the whole group is wrong (e.g. null)
    ALLOWED: ClassVar[str] = "a mapping"


# ---- vehicles ---------------------------------------------------------------------------
def vehicle_loads(v):
    """``v`` if the vehicle file loads; ValueError with the loader's words otherwise."""
    from rov_description.vehicle import VehicleError, load_vehicle_cached
    try:
        load_vehicle_cached(v)
    except VehicleError as exc:
        raise ValueError(str(exc)) from None
    return v


def _vehicle_rule() -> str:
    try:
        from rov_description.vehicle import shipped_vehicles
        names = ", ".join(shipped_vehicles())
    except Exception:  # noqa: BLE001 - only for the words of a message
        names = "bluerov2_heavy"
    return f"a shipped vehicle name ({names}) or a vehicle YAML path"


VEHICLE = Annotated[str, Field(strict=True, min_length=1), Rule(_vehicle_rule)]


# ---- the plant's groups ----------------------------------------------------------------
_REL = real(gt=-1.0, le=UNCERTAINTY_MAX)


class UncertaintySpec(Spec):
    """Relative errors of the true plant vs the nominal model (eq. 2's Delta
    terms): the true term is (1 + d) times the nominal one, so d > -1 keeps its
    sign (M_true stays positive definite)."""
    ALLOWED: ClassVar[str] = (f"a mapping of dM, dC, dD, dg (each a finite number > -1 and "
                              f"<= {_g(UNCERTAINTY_MAX)})")
    dM: _REL = Field(0.0, description="true M = (1 + dM) M (relative error)")
    dC: _REL = Field(0.0, description="true C(nu) = (1 + dC) C(nu)")
    dD: _REL = Field(0.0, description="true D(nu) = (1 + dD) D(nu)")
    dg: _REL = Field(0.0, description="true g = (1 + dg) g")


# Bounds on what an experiment or sim_node may ask for: far beyond any real run
# (the BlueROV2 Heavy's thrusters give ~100 N, it swims at ~1.5 m/s) and small
# enough that the plant's numbers stay finite. Without them a finite but absurd
# value (1e308) reached the plant (a NaN state at the first step) or the
# sensor model (a math domain error).
#: |tau_d| per axis (N, N m)
FORCE_MAX = 1e4
#: disturbance frequency (Hz): 100 steps of the 1 ms plant per period at the most
FREQ_MAX = 10.0
#: |current| per axis (m/s)
CURRENT_MAX = 10.0
_FORCE6 = vector(6, ge=-FORCE_MAX, le=FORCE_MAX, unit="N, N m")
_AMPLITUDE6 = vector(6, ge=0.0, le=FORCE_MAX, unit="N, N m; use phase for the sign")
_FREQ6 = vector(6, ge=0.0, le=FREQ_MAX, unit="Hz")
_PHASE6 = vector(6, ge=-1e4, le=1e4, unit="rad")
_CURRENT3 = vector(3, ge=-CURRENT_MAX, le=CURRENT_MAX, unit="m/s, NED")


class DisturbanceSpec(Spec):
    """tau_d(t) = constant + amplitude * sin(2 pi frequency_hz t + phase), body
    [X Y Z K M N] (Assumption 1: bounded, bounded derivative), and a constant
    irrotational water current (NED)."""
    ALLOWED: ClassVar[str] = ("a mapping of constant, amplitude, frequency_hz, phase "
                              "(6 numbers each) and current_ned (3 numbers)")
    constant: _FORCE6 = Field(
        [0.0] * 6, description="constant part of tau_d, body [X Y Z K M N], N and N m")
    amplitude: _AMPLITUDE6 = Field(
        [0.0] * 6, description="amplitude of the sinusoidal part of tau_d (>= 0), per axis")
    frequency_hz: _FREQ6 = Field(
        [0.0] * 6, description="frequency of the sinusoid (>= 0), Hz")
    phase: _PHASE6 = Field([0.0] * 6, description="phase of the sinusoid, rad")
    current_ned: _CURRENT3 = Field(
        [0.0] * 3, description="constant irrotational water current, NED m/s "
                               "(enters C_A and D via nu_r)")


#: noise std and bias bounds per quantity: position m, attitude rad (a rotation of
#: pi is the largest there is), linear velocity m/s, angular velocity rad/s
_SD3_POS, _BIAS3_POS = vector(3, ge=0.0, le=100.0), vector(3, ge=-100.0, le=100.0)
_SD3_ATT, _BIAS3_ATT = vector(3, ge=0.0, le=math.pi), vector(3, ge=-math.pi, le=math.pi)
_SD3_LIN, _BIAS3_LIN = vector(3, ge=0.0, le=10.0), vector(3, ge=-10.0, le=10.0)
_SD3_ANG, _BIAS3_ANG = vector(3, ge=0.0, le=10.0), vector(3, ge=-10.0, le=10.0)


class ActuatorsSpec(Spec):
    """What the commanded wrench becomes before the plant (rov_sim.actuators):
    ``ideal`` (as commanded, the paper's runs), ``box`` (clipped per axis to
    Vehicle.tau_max, as ``saturate``) or the eight ``thrusters`` (allocation,
    dead band, first-order lag, limits at ``voltage``)."""
    ALLOWED: ClassVar[str] = ("a mapping of kind (ideal, box, thrusters), voltage, "
                              "time_constant, dead_band")
    kind: choice("ideal", "box", "thrusters") = Field(
        "ideal", description="ideal: the wrench as commanded; box: clipped per axis to the "
                             "vehicle's tau_max; thrusters: allocated onto the 8 T200")
    voltage: real(ge=0.0, le=20.0, unit="V") = Field(
        0.0, description="thrusters' supply voltage, V (10-20 for the T200 curve; 0 = the "
                         "vehicle file's)")
    time_constant: real(ge=0.0, le=10.0, unit="s") = Field(
        0.1, description="first-order thrust lag, s (0 = none)")
    dead_band: FLAG = Field(True, description="the ESC's +-25 us dead band around 1500 us")

    def config(self):
        """The rov_sim.actuators.ActuatorConfig of these fields."""
        from .actuators import ActuatorConfig
        return ActuatorConfig(kind=self.kind, voltage=self.voltage or None,
                              time_constant=self.time_constant, dead_band=self.dead_band)


class SensingSpec(Spec):
    """The odometry stream (rov_sim.sensing): off (the exact state at every
    control step, the paper's runs) or at ``rate_hz`` = 1 / control_period with
    latency, seeded white noise and constant bias (docs/sim.md gives the
    BlueROV2 figures)."""
    ALLOWED: ClassVar[str] = ("a mapping of enabled, rate_hz, latency, timing, seed and the "
                              "*_std / *_bias triples")
    enabled: FLAG = Field(False, description="false: odometry is the exact state")
    rate_hz: real(gt=0.0, le=1000.0, unit="Hz") = Field(
        50.0, description="odometry rate, Hz (= 1 / control_period)")
    latency: real(ge=0.0, le=1.0, unit="s") = Field(
        0.02, description="age of the state an odometry message carries, s")
    seed: integer(ge=0, le=2**63 - 1) = Field(0, description="seed of the noise")
    position_std: _SD3_POS = Field([0.1, 0.1, 0.002], description="m, NED x y z")
    attitude_std: _SD3_ATT = Field([0.0087, 0.0087, 0.0175],
                                   description="rad, small rotation about body x y z")
    linear_velocity_std: _SD3_LIN = Field([0.01, 0.01, 0.01], description="m/s, body u v w")
    angular_velocity_std: _SD3_ANG = Field([0.005, 0.005, 0.005],
                                           description="rad/s, body p q r")
    position_bias: _BIAS3_POS = Field([0.0] * 3, description="m")
    attitude_bias: _BIAS3_ATT = Field([0.0] * 3, description="rad")
    linear_velocity_bias: _BIAS3_LIN = Field([0.0] * 3, description="m/s")
    angular_velocity_bias: _BIAS3_ANG = Field([0.0] * 3, description="rad/s")
    timing: choice("grid", "arrival") = Field(
        "grid", description="grid: sampled at the control instants, a latency of part of "
        "a period rounded up to whole periods at the step; arrival: sampled so that each "
        "sample arrives at a control instant and is used latency old, as the controller "
        "node steps on each odometry message on a vehicle (rov_sim.sensing)")

    def config(self):
        """The rov_sim.sensing.SensingConfig of these fields (None when disabled)."""
        if not self.enabled:
            return None
        from .sensing import SensingConfig
        return SensingConfig(**{k: (tuple(v) if isinstance(v, list) else v)
                                for k, v in self.model_dump().items()
                                if k not in ("enabled", "seed")})


def _group(spec):
    return Annotated[spec, Rule(spec.ALLOWED)]


# ---- the fields shared by experiment files and sim_node ---------------------------------
DT = real(ge=1e-6, le=0.1, unit="s")
CONTROL_PERIOD = real(ge=1e-6, le=1.0, unit="s")
DURATION = real(ge=0.0, le=DURATION_MAX, unit="s")
#: initial pose [x y z phi theta psi] and body velocity [u v w p q r]
#: (positions within 10 km of the origin, angles within 1e4 rad; speeds within 100)
ETA = vector(6, ge=-1e4, le=1e4, unit="m, rad: x y z phi theta psi")
NU = vector(6, ge=-100.0, le=100.0, unit="m/s, rad/s: u v w p q r")


class SimFields(Spec):
    """The plant and simulator fields an experiment file and sim_node share
    (same names, same rules). Defaults here are sim_node's; an experiment
    overrides some (rov_bringup.experiment.spec.DEFAULTS)."""
    vehicle: VEHICLE = Field("bluerov2_heavy",
                             description="true plant's vehicle: shipped name or YAML path")
    dt: DT = Field(0.001, description="RK4 step, s")
    control_period: CONTROL_PERIOD = Field(
        0.001, description="s between published states (an integer multiple of dt; "
                           "the wrench is held over it)")
    duration: DURATION = Field(
        0.0, description="sim s to run, then publish the final state and exit; 0 = forever")
    uncertainty: _group(UncertaintySpec) = Field(default_factory=UncertaintySpec)
    disturbance: _group(DisturbanceSpec) = Field(default_factory=DisturbanceSpec)
    saturate: FLAG = Field(False, description="clip the wrench per axis to the vehicle's "
                                              "thruster limits (the same as actuators.kind box)")
    actuators: _group(ActuatorsSpec) = Field(default_factory=ActuatorsSpec)
    sensing: _group(SensingSpec) = Field(default_factory=SensingSpec)

    @field_validator("vehicle", mode="after")
    @classmethod
    def _vehicle_file_loads(cls, v):
        return vehicle_loads(v)

    def cross_check(self) -> None:
        """Rules between fields (SchemaError)."""
        cp, dt = self.control_period, self.dt
        ratio = cp / dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise SchemaError("control_period", f"must be a whole multiple of dt (an integer "
                              f"multiple of dt = {dt:g} s, >= dt), got {cp:g} "
                              f"({cp:g} / {dt:g} = {ratio:g})")
        if abs(round(cp * 1e9) - cp * 1e9) > 1e-3:
            raise SchemaError("control_period", f"must be a whole number of ns, got {cp!r}")
        if self.saturate and self.actuators.kind != "ideal":
            raise SchemaError("saturate", f"must be false with actuators.kind "
                              f"{self.actuators.kind} (the actuator model clips), got true")
        if self.sensing.enabled:
            period = 1.0 / self.sensing.rate_hz
            if abs(period - cp) > 1e-9 * cp:
                raise SchemaError("sensing.rate_hz", f"must be 1 / control_period = "
                                  f"{1.0 / cp:g} Hz (the controller runs at the odometry's "
                                  f"rate), got {self.sensing.rate_hz:g}")
            steps = self.sensing.latency / dt
            if abs(steps - round(steps)) > 1e-9:
                raise SchemaError("sensing.latency", f"must be a whole number of plant steps "
                                  f"(dt = {dt:g} s), got {self.sensing.latency:g}")


# ---- sim_node's parameters ---------------------------------------------------------------
def _frame(kind):
    def conv(v):
        from rov_description import frames
        (frames.world_convention if kind == "world" else frames.body_convention)(v)
        return v
    return conv


def _frames_rule(kind):
    from rov_description import frames
    if kind == "world":
        return ("one of " + ", ".join(frames.NED_WORLD_FRAMES + frames.ENU_WORLD_FRAMES)
                + " (NED or ENU pose)")
    return "one of " + ", ".join(frames.FRD_BODY_FRAMES + frames.FLU_BODY_FRAMES) + " (FRD or FLU)"


_TOPIC = Annotated[str, Field(strict=True, pattern=r"^/"),
                   Rule("an absolute topic name (starting with /)")]
_WALL_S = real(ge=1e-3, le=3600.0, unit="wall s")
_SUBSCRIBERS = integer(ge=0, le=1000)
_EXECUTOR = choice("events", "single")


class SimNodeParams(SimFields):
    """Every parameter of ``ros2 run rov_sim sim_node`` (docs/sim.md). The
    groups ``uncertainty`` and ``disturbance`` are ROS parameters
    ``uncertainty.dM`` ... ``disturbance.current_ned``."""
    initial_eta: ETA = Field(
        [0.0] * 6, description="initial pose [x y z phi theta psi], m and rad, NED / ZYX Euler "
                               "(any real angles)")
    initial_nu: NU = Field(
        [0.0] * 6, description="initial body velocity [u v w p q r], m/s and rad/s, FRD")
    lockstep: FLAG = Field(True, description="true: sim time, publish /clock, wait for each "
                                             "command; false: real time (wall clock)")
    command_timeout: _WALL_S = Field(
        5.0, description="wall s; lockstep: stop with an error if the awaited command does not "
                         "come; real time: a command older than this is zeroed")
    startup_timeout: _WALL_S = Field(
        60.0, description="wall s to wait for the graph and for the first command (lockstep)")
    republish_period: _WALL_S = Field(
        0.5, description="wall s; lockstep: publish the current /clock + odometry again if "
                         "no command came")
    world_frame: Annotated[str, Field(strict=True), Rule(lambda: _frames_rule("world"))] = Field(
        "odom_ned", description="odometry header.frame_id")
    body_frame: Annotated[str, Field(strict=True), Rule(lambda: _frames_rule("body"))] = Field(
        "base_link_frd", description="odometry child_frame_id and the required command frame")
    odom_topic: _TOPIC = Field("/rov/odom", description="nav_msgs/Odometry output")
    cmd_topic: _TOPIC = Field("/rov/cmd_wrench", description="geometry_msgs/WrenchStamped input")
    min_odom_subscribers: _SUBSCRIBERS = Field(
        1, description="lockstep: matched odometry subscribers (and >= 1 command publisher) to "
                       "wait for before the first publication")
    command_input: choice("wrench", "thrusters") = Field(
        "wrench", description="wrench: a body wrench on cmd_topic; thrusters: per-thruster "
                              "forces on thruster_command_topic (sensor_msgs/JointState effort, "
                              "N, as rov_control's allocator_node publishes; needs "
                              "actuators.kind thrusters)")
    thruster_command_topic: _TOPIC = Field(
        "/rov/thrusters/command", description="sensor_msgs/JointState input with "
                                              "command_input thrusters")
    min_clock_subscribers: _SUBSCRIBERS = Field(
        0, description="lockstep: matched /clock subscribers to wait for as well (e.g. the "
                       "trajectory node and a recorder)")
    wait_for_topics: Annotated[str, Field(strict=True), Rule("comma-separated absolute topic "
                                                            "names, or ''")] = Field(
        "", description="lockstep: topics that must each have a publisher before the first "
                        "publication (then 0.2 s for matching), so the simulator can start "
                        "with the other nodes")
    stats_file: Annotated[str, Field(strict=True), Rule("a file path or ''")] = Field(
        "", description="if set, JSON counts written here on exit")
    executor: _EXECUTOR = Field(
        "events", description="rclpy executor: 'events' (rclpy.experimental.EventsExecutor, "
                              "the faster one) or 'single' (SingleThreadedExecutor)")

    def cross_check(self) -> None:
        super().cross_check()
        if self.command_input == "thrusters" and self.actuators.kind != "thrusters":
            raise SchemaError("command_input", f"thrusters needs actuators.kind thrusters, "
                              f"got {self.actuators.kind}")

    @field_validator("wait_for_topics", mode="after")
    @classmethod
    def _topics(cls, v):
        bad = [t for t in (x.strip() for x in v.split(",")) if t and not t.startswith("/")]
        if bad:
            raise ValueError(f"{bad[0]!r} is not an absolute topic name")
        return v

    @field_validator("world_frame", mode="after")
    @classmethod
    def _world(cls, v):
        return _frame("world")(v)

    @field_validator("body_frame", mode="after")
    @classmethod
    def _body(cls, v):
        return _frame("body")(v)


# ---- introspection: rules, ranges, flat ROS names ---------------------------------------
def _rule_of(field_info) -> Rule | None:
    for m in field_info.metadata:
        if isinstance(m, Rule):
            return m
    return None


def _sub_model(field_info):
    t = field_info.annotation
    return t if isinstance(t, type) and issubclass(t, BaseModel) else None


def allowed(model: type[BaseModel], path: tuple) -> str:
    """What the field at ``path`` allows, in words ("a finite number >= 0 (Hz)")."""
    cur, rule, names = model, None, []
    for i, part in enumerate(path):
        if isinstance(part, int):
            return (rule.item if rule is not None and rule.item else rule.text if rule else "valid")
        if cur is None or part not in cur.model_fields:
            break
        names.append(part)
        fi = cur.model_fields[part]
        rule = _rule_of(fi)
        cur = _sub_model(fi)
    return rule.text if rule is not None else "valid"


def bounds(model: type[BaseModel], name: str) -> tuple[float | None, float | None]:
    """(lowest, highest) allowed value of a scalar number field (None where open)."""
    lo = hi = None
    for m in model.model_fields[name].metadata:
        for attr in ("ge", "gt"):
            if getattr(m, attr, None) is not None:
                lo = float(getattr(m, attr))
        for attr in ("le", "lt"):
            if getattr(m, attr, None) is not None:
                hi = float(getattr(m, attr))
    return lo, hi


def show(v, limit: int = 60) -> str:
    """A value as a YAML reader writes it (null, true, 'text', [1.0, 2.0])."""
    if v is None:
        s = "null"
    elif isinstance(v, bool):
        s = "true" if v else "false"
    elif isinstance(v, (list, tuple)):
        s = "[" + ", ".join(show(x, limit) for x in v) + "]"
    elif isinstance(v, dict):
        s = "{" + ", ".join(f"{k}: {show(x, limit)}" for k, x in v.items()) + "}"
    else:
        s = repr(v)
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _path_text(loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def explain(model: type[BaseModel], exc: ValidationError) -> SchemaError:
    """The first error of ``exc`` as one line naming the field and what it allows."""
    err = exc.errors(include_url=False)[0]
    loc = tuple(p for p in err["loc"])
    path = _path_text(loc)
    kind = err["type"]
    got = err.get("input")
    if kind == "extra_forbidden":
        parent = model
        for part in loc[:-1]:
            if isinstance(part, str) and parent is not None and part in parent.model_fields:
                parent = _sub_model(parent.model_fields[part])
        names = ", ".join(sorted(parent.model_fields)) if parent is not None else ""
        return SchemaError(path, f"unknown field (allowed: {names})")
    if kind == "value_error":
        return SchemaError(path, str(err["ctx"]["error"]))
    rule = allowed(model, loc)
    if kind in ("too_short", "too_long") and isinstance(got, list):
        return SchemaError(path, f"must be {rule}, got {len(got)} elements ({show(got)})")
    return SchemaError(path, f"must be {rule}, got {show(got)}")


def check(model: type[Spec], data: Any):
    """``model`` validated from ``data`` (a mapping) and cross-checked; SchemaError
    (one line) otherwise."""
    if not isinstance(data, dict):
        raise SchemaError("", f"must be {model.ALLOWED}, got {show(data)}")
    try:
        obj = model.model_validate(data)
    except ValidationError as exc:
        raise explain(model, exc) from None
    cross = getattr(obj, "cross_check", None)
    if cross is not None:
        cross()
    return obj


# ---- flat parameter names (ROS) -----------------------------------------------------------
def flat_fields(model: type[BaseModel]):
    """[(ROS parameter name, default, description, (lo, hi) or None, rule text)] of every
    leaf field; a group's fields are named 'group.field'."""
    out = []
    for name, fi in model.model_fields.items():
        sub = _sub_model(fi)
        if sub is not None:
            for sname, sfi in sub.model_fields.items():
                out.append((f"{name}.{sname}", sfi.default, sfi.description or "",
                            _range(sub, sname), allowed(model, (name, sname))))
        else:
            out.append((name, fi.default, fi.description or "", _range(model, name),
                        allowed(model, (name,))))
    return out


def _range(model, name):
    lo, hi = bounds(model, name)
    if lo is None or hi is None:
        return None
    return lo, hi


def nest(flat: dict) -> dict:
    """{'uncertainty.dM': 0.1, 'dt': ...} -> {'uncertainty': {'dM': 0.1}, 'dt': ...}"""
    out: dict = {}
    for k, v in flat.items():
        head, dot, sub = k.partition(".")
        if dot:
            out.setdefault(head, {})[sub] = v
        else:
            out[k] = v
    return out
