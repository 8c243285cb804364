"""The controller plugin interface (pure Python, no ROS).

A controller maps the measured state and the reference to a body-frame wrench:

    compute(Measurement(eta, nu, eta_dot, q), Reference(eta_d, eta_d_dot, eta_d_ddot))
        -> ControlOutput(tau, tau_raw, e, e_dot, s, reaching, cv, phase, saturated)

Every controller of the paper has the same structure (eqs. 22, 37, 39 and the
NFTSMC law of Section IV-C): a law for the Earth-fixed acceleration command
eta_ddot_cmd, then the model-based wrench of eq. (4)

    tau = M_T eta_ddot_cmd + C_T eta_dot + D_T eta_dot + g,

evaluated by the compiled ``rov_description.kernels.tau_earth`` (nominal
model, bounded at theta = +-pi/2). One form per law: a shipped plugin's law
is its compiled kernel (``_kernel`` with its constants ``_kv``, set in
``_after_configure``); the numpy forms of the four paper laws live in the
tests as the oracle they are checked against (tests/law_oracles.py). A plugin
from elsewhere may supply only ``_law`` (numpy) instead. This module does the
validation, the |tau| bound, the optional output saturation and the NaN/Inf
guard, identically for all of them (``_wrench``, compiled).

A law that overflows (absurd but finite inputs: |e| ~ 1e300) raises
``LawNonFinite`` in both modes, compiled (inf/NaN in its rows) and
interpreted (NUMBA_DISABLE_JIT=1, where Python floats raise OverflowError or
ZeroDivisionError instead): the caller (rov_control.core) holds the last
safe command and counts it. There is no second code path for such inputs.

Gains are described by ``Param`` (enough for a ROS ParameterDescriptor and for
the error message) and validated atomically by ``configure``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from rov_description import kernels
from rov_description.kernels import njit


class ControllerConfigError(ValueError):
    """A gain broke its rule; the message names the gain, its value and the rule."""


class LawNonFinite(ValueError):
    """The law gave inf/NaN (or overflowed) for finite inputs; nothing is commanded."""
    reason = "law_non_finite"   # how rov_control.core counts it


@dataclass(frozen=True)
class Param:
    """One gain or option: default, description, type and allowed range.

    ``kind`` is 'float', 'int', 'bool' or 'str'. Numeric bounds are ``lo`` /
    ``hi`` (None = unbounded) with ``lo_open`` / ``hi_open`` saying whether the
    bound itself is excluded. ``choices`` restricts a 'str' (or any) value.
    """
    default: Any
    description: str
    kind: str = "float"
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    unit: str = ""

    def rule(self) -> str:
        """The allowed range in words, e.g. '0 < value < 1' or 'one of: sign, sat'."""
        if self.choices:
            return "one of: " + ", ".join(map(str, self.choices))
        if self.kind in ("float", "int"):
            parts = []
            if self.lo is not None:
                parts.append(f"{self.lo:g} {'<' if self.lo_open else '<='} ")
            parts.append("value")
            if self.hi is not None:
                parts.append(f" {'<' if self.hi_open else '<='} {self.hi:g}")
            text = "".join(parts)
            kind = "a finite float" if self.kind == "float" else "an integer"
            return kind if text == "value" else f"{kind}, {text}"
        return {"bool": "true or false", "str": "a string"}.get(self.kind, "")

    def check(self, name: str, value, what: str = "gain") -> Any:
        """The value, coerced to the kind (int -> float for a float); raises
        ControllerConfigError naming the gain, the value and the rule."""
        def bad():
            return ControllerConfigError(
                f"{what} '{name}' = {value!r} is invalid: must be {self.rule()}")

        if self.kind == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise bad()
            v = float(value)
            if not math.isfinite(v):
                raise bad()
        elif self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise bad()
            v = int(value)
        elif self.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise bad()
            v = bool(value)
        elif self.kind == "str":
            if not isinstance(value, str):
                raise bad()
            v = value
        else:  # pragma: no cover - a programming error in a PARAMS table
            raise TypeError(f"Param kind {self.kind!r} unknown")
        if self.kind in ("float", "int"):
            if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
                raise bad()
            if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
                raise bad()
        if self.choices and v not in self.choices:
            raise bad()
        return v


def validate_params(params_spec: dict, current: dict, changes: dict, what: str = "gain") -> dict:
    """Check every entry of ``changes`` against ``params_spec`` and return the
    merged dict (``current`` updated); raises before changing anything."""
    if not isinstance(changes, dict):
        raise ControllerConfigError(f"{what}s must be a mapping of name -> value, got {changes!r}")
    unknown = sorted(set(changes) - set(params_spec))
    if unknown:
        raise ControllerConfigError(
            f"{what} '{unknown[0]}' is unknown (known: {', '.join(sorted(params_spec)) or 'none'})")
    merged = dict(current)
    for k, v in changes.items():
        merged[k] = params_spec[k].check(k, v, what)
    return merged


class Measurement(NamedTuple):
    """Measured state: eta = [x y z phi theta psi] with UNWRAPPED Euler angles
    (rov_control.measurement), nu body FRD, eta_dot = J(eta) nu (eq. 1), and
    the unit quaternion q = [w x y z] (body FRD -> NED) it was taken from
    (None when a caller builds a Measurement from eta alone)."""
    eta: np.ndarray
    nu: np.ndarray
    eta_dot: np.ndarray
    q: np.ndarray | None = None


class Reference(NamedTuple):
    """Desired pose and its first two time derivatives (Earth-fixed)."""
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    eta_d_ddot: np.ndarray


@dataclass
class ControlOutput:
    """One control step.

    tau       body wrench sent to the vehicle, always finite
    tau_raw   the model-based wrench of the law before the |tau| bound / saturation
    e, e_dot  tracking error eta - eta_d (eq. 17) and its rate (eq. 18)
    s         sliding variable
    reaching  the reaching term of the law (the commanded s_dot)
    cv        the active Cv of eq. (16) per DOF (0 for controllers without one)
    phase     per DOF: 1 far from the equilibrium (V_i = s_i^2/2 > 1), 0 near
    saturated True when the |tau| bound, the output saturation or the
              non-finite guard changed tau
    """
    tau: np.ndarray
    tau_raw: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    s: np.ndarray
    reaching: np.ndarray
    cv: np.ndarray
    phase: np.ndarray
    saturated: bool


#: gains every sliding-mode controller here has
COMMON_PARAMS: dict[str, Param] = {
    "tau_bound": Param(
        1.0e7, "per-axis bound on |tau| (N, N m), a last-resort guard that keeps the "
        "wrench finite when the sampled loop demands absurd values; it is large so it "
        "does not act on the paper's runs with ideal actuators (it is reported in "
        "ControlOutput.saturated when it acts)", lo=0.0, lo_open=True, unit="N"),
    "switching": Param(
        "sign", "switching function of the reaching law: 'sign' as printed, or the "
        "chattering suppression of Remark 4: 'sat' (s/boundary_layer clipped to [-1, 1]) "
        "or 'tanh' (tanh(s/boundary_layer))", kind="str", choices=("sign", "sat", "tanh")),
    "boundary_layer": Param(
        0.01, "boundary layer width of the 'sat' / 'tanh' switching (units of s)",
        lo=0.0, lo_open=True),
    "output_saturation": Param(
        False, "clip tau per axis to the vehicle's thruster-derived tau_max "
        "(rov_description Vehicle.tau_max)", kind="bool"),
}


class Controller:
    """Base class of the controller plugins (module docstring).

    Subclasses set ``name``, ``PARAMS`` (including ``COMMON_PARAMS``), and the
    law: a compiled ``_kernel`` with its constants ``_kv`` (set in
    ``_after_configure``; the shipped plugins), or a numpy
    ``_law(e, e_dot, eta_d_ddot) -> (eta_ddot_cmd, s, reaching, cv, phase)``;
    and, if they precompute constants, ``_apply()`` and ``_check_combined``.
    """

    name: str = "controller"
    PARAMS: dict[str, Param] = dict(COMMON_PARAMS)

    def __init__(self, model, params: dict | None = None):
        self.model = model
        self.tau_max = np.array(model.vehicle.tau_max, dtype=float)
        self.params: dict = {k: p.default for k, p in self.PARAMS.items()}
        self.configure(params or {})
        self.reset()              # n_bounded: steps where the bound / saturation / guard acted

    # ---- configuration ----------------------------------------------------------
    def configure(self, params: dict) -> None:
        """Validate every entry first (atomic: all or nothing), then merge over the
        current values. Unknown gain or broken rule -> ControllerConfigError."""
        merged = validate_params(self.PARAMS, self.params, params)
        self._check_combined(merged)
        old = self.params
        self.params = merged
        try:
            self._apply()
        except Exception as exc:
            self.params = old
            self._apply()
            if isinstance(exc, ControllerConfigError) or not isinstance(
                    exc, (ArithmeticError, ValueError)):
                raise
            # a value inside its range whose derived constants overflow or divide by
            # zero (ftsmc p = 1e15, ptnftsmc q2 = 1e-308): refused, naming it, as a
            # range is (it escaped as an OverflowError: a traceback at start, and out
            # of the node's parameter callback at run time)
            names = "; ".join(f"'{k}' = {params[k]!r} (must be {self.PARAMS[k].rule()})"
                              for k in sorted(params) if k in self.PARAMS)
            raise ControllerConfigError(
                f"gain {names or 'values'} is invalid: the law's constants cannot be "
                f"computed from it ({type(exc).__name__}: {exc}); a smaller magnitude "
                "is needed") from None
        p = self.params
        self._bound = p["tau_bound"]
        self._sat_out = p["output_saturation"]
        self._switching = p["switching"]
        self._sw_code = float(SWITCHING.index(self._switching))  # for switch_value
        self._phi = p["boundary_layer"]
        self._after_configure()

    def _after_configure(self) -> None:
        """Hook: derived data that needs the common gains too (e.g. a compiled
        law's constant vector)."""

    def _check_combined(self, params: dict) -> None:
        """Rules between gains (single-gain ranges are in PARAMS)."""

    def _apply(self) -> None:
        """Precompute constants from self.params."""

    def convergence_estimate(self) -> float | None:
        """The controller's own a-priori bound on its reaching time (s), if its
        design gives one (Tc for the predefined-time laws, eq. 38 for FTSMC);
        None if it depends on the initial state (NFTSMC)."""
        return None

    def reset(self) -> None:
        """Forget per-run state (these laws are static; the counters are reset)."""
        self.n_bounded = 0
        self.n_steps = 0

    # ---- helpers ------------------------------------------------------------------
    def switch(self, s: np.ndarray) -> np.ndarray:
        """sgn(s) as printed, or sat / tanh of s over the boundary layer (Remark 4):
        ``switch_value`` on arrays, for a plugin that supplies a numpy ``_law``."""
        if self._switching == "sign":
            return np.sign(s)
        if self._switching == "sat":
            return np.clip(s / self._phi, -1.0, 1.0)
        return np.tanh(s / self._phi)

    # ---- the step -----------------------------------------------------------------
    def compute(self, meas: Measurement, ref: Reference, t: float | None = None) -> ControlOutput:
        """tau for the measured state and the reference; raises ValueError for a
        non-finite or mis-shaped input and LawNonFinite when the law overflows,
        never returns a non-finite tau. ``t``: the time of the sample (s; the
        odometry's stamp), for a law with memory (the paper's laws are static
        and ignore it)."""
        eta, nu, eta_dot, eta_d, eta_d_dot, eta_d_ddot = _inputs(meas, ref)
        e = eta - eta_d              # eq. (17)
        e_dot = eta_dot - eta_d_dot  # eq. (18)
        eta_ddot_cmd, s, reaching, cv, phase = self._law_rows(e, e_dot, eta_d_ddot)
        # eq. (4) (the model's compiled tau_earth), then the bound, NaN guard and
        # output saturation, in one compiled call
        tau_raw, tau = np.empty(6), np.empty(6)
        acted = _wrench(self.model.P, eta, eta_dot, eta_ddot_cmd, self._bound,
                        self._sat_out, self.tau_max, tau_raw, tau)
        self.n_steps += 1
        if acted:
            self.n_bounded += 1
        return ControlOutput(tau, tau_raw, e, e_dot, s, reaching, cv, phase, acted)

    #: the law, compiled, set by a shipped plugin in _after_configure with its
    #: constants ``self._kv`` (named slots, see each module's KV):
    #: kernel(e, e_dot, eta_d_ddot, kv, out) fills out (5 x 6) with
    #: eta_ddot_cmd, s, reaching, cv, phase
    _kernel = None

    def _law_rows(self, e, e_dot, eta_d_ddot) -> np.ndarray:
        """The law's rows (eta_ddot_cmd, s, reaching, cv, phase) as one new (5 x 6)
        array (each ControlOutput keeps its own): the compiled ``_kernel``, or an
        outside plugin's numpy ``_law``. LawNonFinite if any entry is not finite."""
        if self._kernel is not None:
            out = np.empty((5, 6))
            try:
                self._kernel(e, e_dot, eta_d_ddot, self._kv, out)
            except (OverflowError, ZeroDivisionError):  # interpreted (no-jit) floats
                out[:] = np.nan
        else:
            with np.errstate(all="ignore"):
                out = np.array(self._law(e, e_dot, eta_d_ddot), dtype=float)
            if out.shape != (5, 6):
                raise TypeError(f"{type(self).__name__}._law must return 5 rows of 6")
        if not _all_finite(out.reshape(-1)):
            raise LawNonFinite(f"{self.name}: the law overflowed (inf/NaN) for |e| up to "
                               f"{float(np.max(np.abs(e))):.3g}, |e_dot| up to "
                               f"{float(np.max(np.abs(e_dot))):.3g}")
        return out

    def _law(self, e, e_dot, eta_d_ddot):  # pragma: no cover - abstract
        """An outside plugin's law in numpy (the shipped ones are compiled kernels)."""
        raise NotImplementedError(f"{type(self).__name__} sets neither _kernel nor _law")


def kernel_constants(names: tuple, values: dict) -> np.ndarray:
    """A compiled law's constant vector: ``values[name]`` in the order of
    ``names`` (the module's KV, whose slot indices its kernel reads), checked
    to name each slot exactly once."""
    if set(values) != set(names) or len(set(names)) != len(names):
        raise KeyError(f"kernel constants: expected {names}, got {sorted(values)}")
    return np.array([float(values[n]) for n in names])


_INPUT_NAMES = ("measurement.eta", "measurement.nu", "measurement.eta_dot",
                "reference.eta_d", "reference.eta_d_dot", "reference.eta_d_ddot")


def _inputs(meas, ref):
    """The six input vectors as float arrays (views of one concatenation);
    ValueError naming the first one that is mis-shaped or not finite."""
    meas = (meas.eta, meas.nu, meas.eta_dot)
    try:
        flat = np.concatenate((*meas, *ref)).astype(float, copy=False)
    except (ValueError, TypeError):
        flat = None
    if flat is None or flat.shape != (36,) or not _all_finite(flat):
        for n, v in zip(_INPUT_NAMES, (*meas, *ref)):
            a = np.asarray(v, dtype=float)
            if a.shape != (6,):
                raise ValueError(f"{n}: must have 6 entries, got shape {a.shape}")
            if not np.isfinite(a).all():
                raise ValueError(f"{n}: every entry must be finite, got {a.tolist()}")
        raise ValueError("measurement/reference: must be six vectors of 6 finite entries")
    return flat[0:6], flat[6:12], flat[12:18], flat[18:24], flat[24:30], flat[30:36]


#: the switching functions, in the order of their codes for ``switch_value``
SWITCHING = ("sign", "sat", "tanh")


@njit
def switch_value(s, code, phi):
    """``Controller.switch`` of one entry, compiled: sgn(s) as printed (code 0), or
    Remark 4's chattering suppression, sat(s/phi) (1) or tanh(s/phi) (2)."""
    if code == 0.0:
        return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    if code == 1.0:
        return min(1.0, max(-1.0, s / phi))
    return math.tanh(s / phi)


@njit(refcounts=False)
def _all_finite(a):
    """Every entry of the 1-D array ``a`` is finite (no early exit: the loop has no
    branch, ~2x faster on the 44 values of a state row, measured)."""
    ok = True
    for i in range(a.shape[0]):
        ok &= math.isfinite(a[i])
    return ok


@njit
def _wrench(P, eta, eta_dot, eta_ddot_cmd, bound, sat_out, tau_max, tau_raw, tau):
    """tau_raw = eq. (4) (rov_description.kernels.tau_earth with the nominal
    model vector P); tau = tau_raw with |tau_i| <= bound and NaN -> 0, then
    clipped to +-tau_max if sat_out. -> whether the bound, guard or saturation
    changed anything (ControlOutput.saturated)."""
    kernels.tau_earth(P, eta, eta_dot, eta_ddot_cmd, tau_raw)
    acted = False
    for j in range(6):
        t = tau_raw[j]
        if not abs(t) <= bound:  # also NaN
            acted = True
            t = 0.0 if math.isnan(t) else min(max(t, -bound), bound)
        if sat_out:
            c = min(max(t, -tau_max[j]), tau_max[j])
            if c != t:
                acted = True
            t = c
        tau[j] = t
    return acted
