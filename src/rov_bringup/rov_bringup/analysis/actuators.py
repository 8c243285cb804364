"""Actuator metrics of one run with an actuator model (``load.Actuation``).

From the bag: ``/rov/applied_wrench`` (the wrench the plant integrated over
each control period) and ``/rov/thrusters`` (per thruster the allocated force
after the dead band in ``position[]``, the realised mean force in
``effort[]``), each stamped t_k for [t_k, t_k+1): zero-order hold, as the
command metrics (metrics.py). From the model (``rov_description``): the
thrusters' limits at the run's voltage, B, the T200 curve's power, and the
wrench the reference itself needs. Those modules are imported inside
``thruster_context``, only for bags that have thrusters
(``rov_description.thrusters`` compiles the allocation with numba; the rest
of the analysis runs without it).

Figures (``ACTUATOR_DEFINITIONS`` prints them in the report):

* saturation per thruster: samples with the allocated force within
  ``SAT_TOL_N`` of f_min or f_max at the run's voltage (the allocation puts a
  saturated thruster exactly on its limit: the count is the same for any
  tolerance from 1e-9 N to 1e-2 N, tests/test_analysis_thrusters.py);
* peak and RMS of each thruster's realised force;
* electrical power of the thrusters, P_i = ThrustCurve.power(f_i): the
  curve's MODEL c |f|^1.5 (momentum theory exponent, coefficient 1.1 W/N^1.5
  an assumption, not fitted to Blue Robotics' table: the vehicle file says
  which figures are cited), of the period's mean force (for a lagged force
  this is a lower bound of the period's mean power, |f|^1.5 being convex);
* the realised-vs-commanded wrench gap, applied - /rov/cmd_wrench of the same
  stamp, RMS and max per axis; and max |B effort - applied| (the recording's
  own consistency);
* the reference beyond the envelope: tau_ref = M nu_dot_d + C(nu_d) nu_d +
  D(nu_d) nu_d + g(eta_d) (eq. 2, ``rov_description.model.reference_wrench``;
  the vehicle's nominal model in still water, no current, disturbance or
  model error) at every recorded reference sample, checked with
  ``ThrusterModel.feasible`` (the allocation realises it to 1e-6): the time
  (and share) the reference asks for more than the thrusters can give, i.e.
  when even perfect tracking would saturate.
"""
from __future__ import annotations

import numpy as np

from .series import AXES, hold_dt, max_abs, rms
from .series import finite_or_none as _f

#: N: |allocated force - limit| at or below this counts as saturated
SAT_TOL_N = 1e-3

#: keys of the vehicle record compared with the vehicle file the model is built from
_VEHICLE_KEYS = ("mass", "gravity", "rho", "weight", "buoyancy", "r_g", "r_b", "inertia",
                 "added_mass", "linear_damping", "quadratic_damping")


class ThrusterContext:
    """The model side of a run's thrusters: limits, B, power, feasibility."""

    def __init__(self, vehicle, model, voltage):
        self.vehicle = vehicle
        self.model = model              # rov_description.thrusters.ThrusterModel
        self.voltage = model.voltage if voltage is None else voltage


def thruster_context(act) -> tuple[ThrusterContext | None, str | None]:
    """(context, None), or (None, why the model cannot be built) for the run's
    vehicle file and voltage (the record's ``actuators.voltage``; 0 or None =
    the vehicle file's ``thrusters.voltage``)."""
    from rov_description.vehicle import load_vehicle_cached

    if not act.vehicle:
        return None, "the run record names no vehicle (experiment_yaml 'vehicle')"
    try:   # read once per file version: a Monte Carlo's runs share the vehicle file
        veh = load_vehicle_cached(act.vehicle)
    except (OSError, ValueError) as exc:
        return None, f"vehicle {act.vehicle!r} cannot be loaded: {exc}"
    # the record's actuators.voltage; 0 (the schema's default) or absent = the
    # vehicle file's thrusters.voltage, as the simulator reads it
    v = act.config.get("voltage")
    try:
        tm = _thruster_model(veh, v if v else None)
    except ValueError as exc:
        return None, f"thruster model of {veh.name}: {exc}"
    if tm.n != len(act.names):
        return None, (f"the bag has {len(act.names)} thrusters {list(act.names)}, the vehicle "
                      f"file {veh.name} {tm.n} {list(tm.names)}")
    return ThrusterContext(veh, tm, tm.voltage), None


def _thruster_model(veh, voltage):
    """ThrusterModel(veh, voltage), one per (vehicle object, voltage) in this
    process: ``load_vehicle_cached`` gives the same object for a file version,
    and the model's figures and allocation depend on nothing else (the
    allocation starts every call from every thruster free)."""
    from rov_description.thrusters import ThrusterModel

    key = (id(veh), voltage)
    hit = _MODELS.get(key)
    if hit is None or hit[0] is not veh:
        if len(_MODELS) > 16:
            _MODELS.clear()
        hit = _MODELS[key] = (veh, ThrusterModel(veh, voltage=voltage))
    return hit[1]


_MODELS: dict = {}


def _beyond_envelope(tm, tau_ref) -> np.ndarray:
    """~tm.feasible_rows(tau_ref), kept for the last few (allocation, tau_ref)
    of this process (keyed by their bytes): every run of a Monte Carlo has the same reference, so its
    feasibility (one allocation per reference sample, ~15 us each) is computed
    once per worker, not once per run."""
    import hashlib

    tau_ref = np.ascontiguousarray(tau_ref, dtype=float)
    al = tm.allocator
    h = hashlib.blake2b(digest_size=16)
    for a in (al.B, al.lower, al.upper, al.weights, np.array([al.regularisation]), tau_ref):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    key = (tau_ref.shape, h.digest())   # what the answer depends on: the allocation, the rows
    hit = _BEYOND.get(key)
    if hit is None:
        if len(_BEYOND) > 8:
            _BEYOND.clear()
        hit = _BEYOND[key] = ~tm.feasible_rows(tau_ref)
        hit.setflags(write=False)
    return hit


_BEYOND: dict = {}


def vehicle_mismatch(vehicle, record: dict) -> list[str]:
    """Keys where the run's vehicle record (vehicle_json) differs from the
    vehicle file the model was built from today (empty: the same)."""
    if not record:
        return []
    now = vehicle.to_dict()
    bad = []
    for k in _VEHICLE_KEYS:
        if k not in record:
            continue
        a, b = np.asarray(record[k], dtype=float), np.asarray(now.get(k), dtype=float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-12, atol=0.0):
            bad.append(k)
    return bad


def saturation(t, f, f_min, f_max, tol: float = SAT_TOL_N) -> dict:
    """Per thruster column of f (T, n): samples at a limit (within tol) and the
    zero-order-hold time there. -> {'at_max', 'at_min', 'any'}: (T, n) bool
    arrays, 'time_s' (n,), 'share' (n,), 'span_s'."""
    f = np.asarray(f, dtype=float)
    at_max = np.abs(f - np.asarray(f_max)[None, :]) <= tol
    at_min = np.abs(f - np.asarray(f_min)[None, :]) <= tol
    sat = at_max | at_min
    dt = hold_dt(t)
    span = float(dt.sum())
    time_s = dt @ sat
    return {"at_max": at_max, "at_min": at_min, "any": sat, "time_s": time_s,
            "share": time_s / span if span > 0 else np.full(f.shape[1], np.nan),
            "span_s": span, "dt": dt}


def reference_demand(run, vehicle):
    """tau_ref (R, 6) at the recorded reference samples and how nu_dot_d was
    obtained; (None, None, why) if the reference is too short."""
    from rov_description.model import reference_wrench

    t, eta = run.t_ref, run.ref_eta_d
    if t is None or t.size < 2:
        return None, None, "fewer than 2 reference samples"
    d1, d2 = run.ref_eta_d_dot, run.ref_eta_d_ddot
    have_d1 = d1 is not None and np.isfinite(d1).all()
    have_d2 = d2 is not None and np.isfinite(d2).all()
    if have_d1 and have_d2:
        return reference_wrench(vehicle, eta, d1, d2), (
            "analytic: the recorded eta_d_dot and eta_d_ddot (reference velocities and "
            "accelerations)"), None
    if not have_d1:
        d1 = np.gradient(eta, t, axis=0, edge_order=1)
        basis = ("finite differences: eta_d_dot of the recorded positions, nu_dot_d of nu_d "
                 "(the reference has no velocities)")
    else:
        basis = ("finite differences of nu_d over the recorded stamps (the reference has no "
                 "accelerations)")
    return reference_wrench(vehicle, eta, d1, t=t), basis, None


def actuator_metrics(run) -> dict:
    """Every actuator figure of a run that has ``run.actuation`` (module docstring)."""
    act = run.actuation
    cfg = act.config
    thr_kind = act.has_thrusters
    out: dict = {"kind": act.kind,
                 "voltage_V": (_f(cfg.get("voltage")) or None) if thr_kind else None,
                 "time_constant_s": _f(cfg.get("time_constant")) if thr_kind else None,
                 "dead_band": cfg.get("dead_band") if thr_kind and isinstance(
                     cfg.get("dead_band"), bool) else None, "notes": []}

    # realised vs commanded wrench
    if act.t_applied.size:
        gap = act.tau_applied - act.tau_cmd
        ok = np.isfinite(gap).all(axis=1)
        out["wrench_gap"] = {
            "samples": int(ok.sum()),
            "rms": {a: rms(gap[ok, i]) for i, a in enumerate(AXES)},
            "max": {a: max_abs(gap[ok, i]) for i, a in enumerate(AXES)},
        }
        if (~ok).any():
            out["notes"].append(f"{int((~ok).sum())} applied wrench(es) without a commanded "
                                "one of the same stamp: left out of the gap")
    else:
        out["wrench_gap"] = None

    if not act.has_thrusters:
        return out

    n = len(act.names)
    ctx, why = thruster_context(act)
    out["voltage_V"] = _f(ctx.voltage) if ctx is not None else out["voltage_V"]
    out["saturation_tolerance_N"] = SAT_TOL_N
    thr: dict = {}
    fr = act.f_real
    dt = hold_dt(act.t_thr)
    span = float(dt.sum())
    for j, name in enumerate(act.names):
        pk = max_abs(fr[:, j])
        thr[name] = {"peak_N": pk, "rms_N": rms(fr[:, j])}
    if ctx is None:
        out["notes"].append(f"no thruster model ({why}): saturation, power, B effort and "
                            "the reference's feasibility not computed")
        out["thrusters"] = thr
        return out
    tm = ctx.model
    out["f_min_N"], out["f_max_N"] = _f(tm.f_min[0]), _f(tm.f_max[0])
    if tuple(tm.names) != tuple(act.names):
        out["notes"].append(f"thruster names in the bag {list(act.names)} differ from the "
                            f"vehicle file's {list(tm.names)}: matched by position")
    mism = vehicle_mismatch(ctx.vehicle, act.vehicle_record)
    if mism:
        out["notes"].append(f"the vehicle file {ctx.vehicle.name} differs from the run's record "
                            f"in {', '.join(mism)}: model figures use today's file")

    sat = saturation(act.t_thr, act.f_alloc, tm.f_min, tm.f_max)
    P = np.asarray(tm.power(fr), dtype=float).reshape(fr.shape)   # W per thruster (model)
    for j, name in enumerate(act.names):
        f = fr[:, j]
        # the peak as a share of the limit on its own side (forward f_max, reverse f_min)
        sh = np.where(f >= 0.0, f / tm.f_max[j], f / tm.f_min[j]) if f.size else f
        thr[name].update({
            "peak_share": _f(np.max(sh)) if sh.size else None,
            "saturated_s": _f(sat["time_s"][j]), "saturated_share": _f(sat["share"][j]),
            "at_max_share": _f(dt @ sat["at_max"][:, j] / span) if span else None,
            "at_min_share": _f(dt @ sat["at_min"][:, j] / span) if span else None,
            "mean_power_W": _f(dt @ P[:, j] / span) if span else None,
            "peak_power_W": _f(P[:, j].max()) if P.shape[0] else None,
        })
    out["thrusters"] = thr
    anys = sat["any"].any(axis=1)
    out["any_saturated_s"] = _f(dt @ anys)
    out["any_saturated_share"] = _f(dt @ anys / span) if span else None
    total = P.sum(axis=1)
    k = int(np.argmax(total)) if total.size else 0
    out["power"] = {
        "mean_W": _f(dt @ total / span) if span else None,
        "peak_W": _f(total[k]) if total.size else None,
        "peak_t_s": _f(act.t_thr[k]) if total.size else None,
        "energy_J": _f(dt @ total),
        "model": (f"ThrustCurve.power at {ctx.voltage:g} V: P = "
                  f"{tm.curve.spec.power_coefficient:g} |f|^{tm.curve.spec.power_exponent:g} "
                  "per thruster (model; coefficient assumed, see the vehicle file)"),
    }
    # the recording's consistency: B effort = applied wrench (same stamps)
    if act.t_applied.size:
        ka = np.searchsorted(act.t_thr, act.t_applied)
        ka = np.clip(ka, 0, act.t_thr.size - 1)
        same = act.t_thr[ka] == act.t_applied
        if same.any():
            res = act.f_real[ka[same]] @ tm.B.T - act.tau_applied[same]
            out["b_effort_residual"] = _f(np.abs(res).max())
    out.setdefault("b_effort_residual", None)

    # the reference's own demand against the envelope
    tau_ref, basis, why_ref = reference_demand(run, ctx.vehicle)
    if tau_ref is None:
        out["reference"] = None
        out["notes"].append(f"reference feasibility not computed: {why_ref}")
        return out
    beyond = _beyond_envelope(tm, tau_ref)
    rdt = hold_dt(run.t_ref)
    rspan = float(rdt.sum())
    out["reference"] = {
        "samples": int(tau_ref.shape[0]),
        "beyond_envelope_s": _f(rdt @ beyond),
        "beyond_envelope_share": _f(rdt @ beyond / rspan) if rspan else None,
        "peak": {a: max_abs(tau_ref[:, i]) for i, a in enumerate(AXES)},
        "basis": basis,
    }
    return out


#: (key, definition) of the actuator figures, printed in reports with such runs
ACTUATOR_DEFINITIONS = [
    ("actuators.thrusters.*.saturated", "Time (zero-order hold: the message stamped t_k "
     "covers [t_k, t_k+1)) during which a thruster's allocated force (/rov/thrusters "
     "position[], after the dead band) is within {sat_tol} N of f_min or f_max at the run's "
     "supply voltage (record actuators.voltage; the vehicle file's thrust curve), and its "
     "share of the run; at_max / at_min: the shares at each limit; any_saturated: at least "
     "one thruster at a limit."),
    ("actuators.thrusters.*.peak_N / rms_N", "Peak and RMS of a thruster's realised mean "
     "force (effort[], N)."),
    ("actuators.thrusters.*.peak_share", "The thruster's largest realised force as a share "
     "of its limit on the same side (f / f_max forward, f / f_min reverse, at the run's "
     "voltage)."),
    ("actuators.power", "Electrical power of the thrusters from the T200 curve's model, "
     "P = c |f|^k per thruster (rov_description.thrusters.ThrustCurve.power: k = 1.5 from "
     "momentum theory, c = 1.1 W/N^1.5 an ASSUMPTION, not fitted to Blue Robotics' table) "
     "of each period's realised mean force (a lower bound of the period's mean power when "
     "the force varies inside it); mean over the run, peak of the sum and its time, energy "
     "= its integral."),
    ("actuators.wrench_gap", "Realised minus commanded body wrench, /rov/applied_wrench - "
     "/rov/cmd_wrench of the same stamp: RMS and max per axis (N, N m). "
     "b_effort_residual: max |B effort - applied| (the recording's consistency, ~1e-13)."),
    ("actuators.reference", "The wrench the reference itself needs, tau_ref = M nu_dot_d + "
     "C(nu_d) nu_d + D(nu_d) nu_d + g(eta_d) (eq. 2; nu_d = [R^T p_dot_d; T^-1 "
     "Theta_dot_d], the bounded Euler-rate -> body-rate map; nu_dot_d analytic from the "
     "recorded accelerations, else finite differences) with the vehicle's nominal model "
     "in still water, at every recorded reference sample; beyond_envelope: time (and "
     "share) when no thruster forces within the limits give it (ThrusterModel.feasible), "
     "i.e. when even perfect tracking must saturate; peak: largest |tau_ref| per axis."),
]
