"""A run's numbers as the metrics read them (``Run``, ``Actuation``), made from
its time series in the world/body frames NED/FRD (``run_from_series``): what
a bag's topics decode to (analysis/load.py) or what the batch engine kept in
memory (step/rows.py's ``MemoryRows``)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from rov_description import contract
from rov_description.contract import ATT_DOFS, DOFS

from .angles import euler_nearest, quat_to_euler_v, wrap_angle

TOPIC_ODOM = contract.ODOM
TOPIC_REFERENCE = contract.REFERENCE
TOPIC_WRENCH = contract.CMD_WRENCH
TOPIC_STATE = contract.CONTROLLER_STATE
TOPIC_CLOCK = contract.CLOCK

#: optional topics of runs with an actuator model (contract.ACTUATOR_TOPICS):
#: read when present, no warning when absent (the paper's runs have none)
TOPIC_APPLIED = contract.APPLIED_WRENCH
TOPIC_THRUSTERS = contract.THRUSTERS
RUN_RECORD = "rov_run"


class SkipBag(Exception):
    """This bag cannot be analysed; str() says why, naming what is missing."""


def float_or_none(s):
    if s is None or s == "":
        return None
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def json_or(s, default):
    if not s:
        return default
    try:
        return json.loads(s)
    except (TypeError, ValueError):
        return default


def match_stamps(src_stamps: np.ndarray, dst_stamps: np.ndarray):
    """For each dst stamp, the index in (sorted, unique) src with that exact
    stamp, or -1."""
    k = np.searchsorted(src_stamps, dst_stamps)
    k = np.clip(k, 0, max(src_stamps.size - 1, 0))
    ok = src_stamps.size > 0
    hit = (src_stamps[k] == dst_stamps) if ok else np.zeros(dst_stamps.size, bool)
    return np.where(hit, k, -1)


@dataclass
class Actuation:
    """What the simulator's actuator model recorded (``/rov/applied_wrench``,
    ``/rov/thrusters``) and its configuration from the run record. Each
    message stamped t_k covers the control period [t_k, t_k+1). Times in s
    from the run's first odometry stamp, like Run.t."""
    kind: str                    # actuators.kind of the record, else from the topics
    config: dict                 # the record's experiment 'actuators' section ({} if unknown)
    vehicle: str | None          # the record's experiment 'vehicle' (name or path)
    vehicle_record: dict         # rov_run 'vehicle_json' ({} if absent)
    t_applied: np.ndarray        # (A,) s
    tau_applied: np.ndarray      # (A, 6) realised body FRD wrench
    tau_cmd: np.ndarray          # (A, 6) /rov/cmd_wrench of the same stamp (NaN rows: none)
    t_thr: np.ndarray            # (T,) s
    names: tuple                 # thruster names, column order of f_alloc / f_real
    f_alloc: np.ndarray          # (T, n) N, allocated force after the dead band (position[])
    f_real: np.ndarray           # (T, n) N, realised mean force over the period (effort[])

    @property
    def has_thrusters(self) -> bool:
        return self.t_thr.size > 0


@dataclass
class Run:
    path: str
    label: str
    suite: str
    controller: str
    tc: float | None
    initial_state: list | None
    trajectory: str
    engine: str
    record: dict                 # the rov_run record as stored (strings)
    gains: dict
    node_stats: dict
    t: np.ndarray                # (N,) s, samples where odometry and reference meet
    eta: np.ndarray              # (N, 6) NED position and ZYX Euler angles (branch of e)
    eta_d: np.ndarray            # (N, 6)
    e: np.ndarray                # (N, 6) eta - eta_d (eq. 17)
    q: np.ndarray                # (N, 4) measured orientation [w x y z], body FRD -> NED
    nu: np.ndarray               # (N, 6) body FRD twist
    t_tau: np.ndarray            # (M,) s
    tau: np.ndarray              # (M, 6) commanded body FRD wrench
    t_state: np.ndarray          # (K,) s
    state: dict                  # name -> (K,) controller state values
    t0_ns: int = 0
    e_source: dict = field(default_factory=dict)   # dof -> where its error came from
    counts: dict = field(default_factory=dict)     # topic -> messages read
    warnings: list = field(default_factory=list)
    truncated: bool = False
    # the whole reference (own stamps, not aligned): for the wrench it needs
    t_ref: np.ndarray | None = None          # (R,) s
    ref_eta_d: np.ndarray | None = None      # (R, 6)
    ref_eta_d_dot: np.ndarray | None = None  # (R, 6), NaN where not recorded
    ref_eta_d_ddot: np.ndarray | None = None  # (R, 6), NaN where not recorded
    actuation: Actuation | None = None       # runs with an actuator model

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def n_decoded(self) -> int:
        return int(sum(self.counts.values()))


def run_from_series(path: str, label: str, rec: dict, t_od, pos, q, lin, ang, t_rf, eta_d_all,
                    s_ns=None, state_names=(), state_vals=None, w_ns=None, tau=None, *,
                    ref_dot=None, ref_ddot=None, actuation=None, truth=False, warnings=None,
                    counts=None, truncated=False) -> Run:
    """A Run from a run's time series in the world/body frames NED/FRD: what a
    bag's topics decode to (``load_run``) or what the batch engine kept in
    memory (``rov_bringup.step.memory.MemoryRows``), so both give the same Run and
    the same metrics. Stamps in ns (int64), sorted and unique; odometry ``pos``
    (N, 3), ``q`` (N, 4) [w x y z], ``lin``/``ang`` (N, 3); reference
    ``eta_d_all``, ``ref_dot``, ``ref_ddot`` (R, 6) at ``t_rf``; controller state
    ``state_vals`` (K, len(state_names)) at ``s_ns`` (or None); wrench ``tau``
    (M, 6) at ``w_ns`` (or None); ``actuation``: the applied wrench and thruster
    series (``_actuation_series``) or None; ``truth``: the pose and twist are
    the simulator's exact state (/rov/ground_truth), not the noisy odometry, so
    the controller's recorded angle errors are not used; ``rec``: the rov_run
    record."""
    warnings = [] if warnings is None else warnings
    qn = np.linalg.norm(q, axis=1)
    good = np.isfinite(pos).all(1) & np.isfinite(q).all(1) & (qn > 0.5)
    if not good.all():
        warnings.append(f"{TOPIC_ODOM}: {int((~good).sum())} sample(s) with non-finite or "
                        "non-unit pose ignored")
        t_od, pos, q, lin, ang, qn = t_od[good], pos[good], q[good], lin[good], ang[good], qn[good]
    if t_od.size == 0:
        raise SkipBag(f"{TOPIC_ODOM}: no usable sample")
    q = q / qn[:, None]
    keep = np.isfinite(eta_d_all).all(1)
    t_rf, eta_d_all = t_rf[keep], eta_d_all[keep]
    nan6 = np.full((keep.size, 6), np.nan)
    ref_dot = (nan6 if ref_dot is None else ref_dot)[keep]
    ref_ddot = (nan6 if ref_ddot is None else ref_ddot)[keep]
    if t_rf.size == 0:
        raise SkipBag(f"{TOPIC_REFERENCE}: no sample with all six positions finite")

    # align: exact stamps (lockstep), else linear interpolation onto odometry
    k = match_stamps(t_rf, t_od)
    if (k >= 0).mean() >= 0.9:
        sel = k >= 0
        t_ns = t_od[sel]
        eta_d = eta_d_all[k[sel]]
        pos, q, lin, ang = pos[sel], q[sel], lin[sel], ang[sel]
        if (~sel).sum() > 1:
            warnings.append(f"{int((~sel).sum())} odometry sample(s) without a reference of the "
                            "same stamp ignored")
    else:
        inside = (t_od >= t_rf[0]) & (t_od <= t_rf[-1])
        if inside.sum() < 2:
            raise SkipBag("odometry and reference stamps do not overlap "
                          f"(odometry {t_od[0]}..{t_od[-1]} ns, reference {t_rf[0]}..{t_rf[-1]} ns)")
        t_ns = t_od[inside]
        x = (t_rf - t_rf[0]).astype(float)
        xi = (t_ns - t_rf[0]).astype(float)
        eta_d = np.stack([np.interp(xi, x, eta_d_all[:, j]) for j in range(6)], axis=1)
        pos, q, lin, ang = pos[inside], q[inside], lin[inside], ang[inside]
        warnings.append("odometry and reference stamps differ (not lockstep): reference "
                        "interpolated linearly onto the odometry stamps")
    t0 = int(t_ns[0])
    t = (t_ns - t0) * 1e-9

    # -- errors (eq. 17); Euler angles on the branch nearest the reference
    att = euler_nearest(quat_to_euler_v(q), eta_d[:, 3:])
    e = np.empty((t.size, 6))
    e[:, :3] = pos - eta_d[:, :3]
    e[:, 3:] = att - eta_d[:, 3:]
    src = "ground truth" if truth else "odometry"
    e_source = {d: f"{src} - reference" for d in DOFS}
    for d in ATT_DOFS:
        e_source[d] = f"{src} - reference (nearest 2 pi branch / ZYX twin)"

    # -- controller state
    t_state = np.zeros(0)
    state: dict = {}
    if s_ns is not None and len(s_ns):
        vals = state_vals
        names = list(state_names)
        t_state = (s_ns - t0) * 1e-9
        state = {n: vals[:, j] for j, n in enumerate(names)}
        k = match_stamps(s_ns, t_ns)
        hit = k >= 0
        for i, d in enumerate(DOFS):
            if i < 3 or truth:   # the controller's errors are of its noisy measurement
                continue
            col = state.get(f"e.{d}")
            if col is None:
                continue
            v = np.where(hit, col[np.maximum(k, 0)], np.nan)
            ok = np.isfinite(v)
            if ok.any():
                # the controller's unwrapped error where it has one; between
                # them the odometry error, moved to the nearest branch of it
                e[ok, i] = v[ok]
                if (~ok).any() and ok.any():
                    ref = np.interp(t[~ok], t[ok], v[ok])
                    e[~ok, i] = ref + wrap_angle(e[~ok, i] - ref)
                e_source[d] = ("controller state e." + d
                               + ("" if ok.all() else f" ({int(ok.sum())} of {ok.size} samples)"))
        if not truth and not any(f"e.{d}" in state for d in ATT_DOFS):
            warnings.append(f"{TOPIC_STATE} has no 'e.<angle>' values: Euler errors from "
                            "odometry vs reference")
    eta = eta_d + e
    eta[:, :3] = pos

    # -- wrench
    t_tau = np.zeros(0)
    t_tau_ns = np.zeros(0, dtype=np.int64)
    tau_out = np.zeros((0, 6))
    if w_ns is not None and len(w_ns):
        bad = ~np.isfinite(tau).all(1)
        if bad.any():
            warnings.append(f"{TOPIC_WRENCH}: {int(bad.sum())} non-finite wrench(es) ignored")
        tau_out = tau[~bad]
        t_tau_ns = w_ns[~bad]
        t_tau = (t_tau_ns - t0) * 1e-9
    tau = tau_out

    # -- configuration
    gains = json_or(rec.get("gains_json"), {})
    tc = float_or_none(rec.get("tc"))
    actuation = (_actuation(rec, t0, t_tau_ns, tau, warnings, *actuation)
                 if actuation is not None else None)
    return Run(
        path=path, label=label, suite=rec.get("suite", ""),
        controller=rec.get("controller", ""), tc=tc,
        initial_state=json_or(rec.get("initial_state_json"), None),
        trajectory=rec.get("trajectory", ""), engine=rec.get("engine", ""),
        record=rec, gains=gains if isinstance(gains, dict) else {},
        node_stats=json_or(rec.get("node_stats_json"), {}),
        t=t, eta=eta, eta_d=eta_d, e=e, q=q, nu=np.hstack([lin, ang]),
        t_tau=t_tau, tau=tau, t_state=t_state, state=state, t0_ns=t0,
        e_source=e_source, counts=counts if counts is not None else {}, warnings=warnings,
        truncated=truncated, t_ref=(t_rf - t0) * 1e-9, ref_eta_d=eta_d_all,
        ref_eta_d_dot=ref_dot, ref_eta_d_ddot=ref_ddot, actuation=actuation)


def _experiment(rec: dict, warnings: list) -> dict:
    """The record's resolved experiment (``experiment_yaml``), {} if absent."""
    text = rec.get("experiment_yaml")
    if not text:
        return {}
    import yaml

    try:
        # libyaml's parser where PyYAML has it (the same safe constructor, so the same
        # values; ~10x faster on a run's record, which a Monte Carlo reads per run)
        exp = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        warnings.append(f"rov_run experiment_yaml cannot be read ({type(exc).__name__}): "
                        "actuator configuration unknown")
        return {}
    return exp if isinstance(exp, dict) else {}


def _actuation(rec: dict, t0: int, t_tau_ns, tau, warnings: list, app_ns, app_w, thr_ns,
               names, fa, fr) -> Actuation | None:
    """The Actuation of a run from its applied wrench and thruster series
    (``_actuation_series``, or the batch engine's memory): rows with non-finite
    values dropped (warning); the commanded wrench of the same stamp matched to
    each applied one."""
    exp = _experiment(rec, warnings)
    cfg = exp.get("actuators") if isinstance(exp.get("actuators"), dict) else {}
    t_app = np.zeros(0)
    tau_app = np.zeros((0, 6))
    tau_cmd = np.zeros((0, 6))
    if len(app_ns):
        w = app_w
        ok = np.isfinite(w).all(1)
        if not ok.all():
            warnings.append(f"{TOPIC_APPLIED}: {int((~ok).sum())} non-finite wrench(es) ignored")
        s_ns = app_ns[ok]
        tau_app = w[ok]
        t_app = (s_ns - t0) * 1e-9
        tau_cmd = np.full(tau_app.shape, np.nan)
        if len(t_tau_ns):
            # the commanded wrench of the same stamp (sorted, unique stamps)
            order = np.argsort(t_tau_ns, kind="stable")
            k = match_stamps(np.asarray(t_tau_ns)[order], s_ns)
            hit = k >= 0
            tau_cmd[hit] = np.asarray(tau)[order][k[hit]]
    t_thr = np.zeros(0)
    f_alloc = f_real = np.zeros((0, 0))
    if len(thr_ns):
        ok = np.isfinite(fa).all(1) & np.isfinite(fr).all(1)
        if not ok.all():
            warnings.append(f"{TOPIC_THRUSTERS}: {int((~ok).sum())} message(s) with a missing "
                            "or non-finite force ignored")
        t_thr = (thr_ns[ok] - t0) * 1e-9
        f_alloc, f_real = fa[ok], fr[ok]
    kind = cfg.get("kind") if isinstance(cfg.get("kind"), str) else (
        "thrusters" if t_thr.size else "box")
    return Actuation(kind=kind, config=dict(cfg), vehicle=exp.get("vehicle"),
                     vehicle_record=json_or(rec.get("vehicle_json"), {}),
                     t_applied=t_app, tau_applied=tau_app, tau_cmd=tau_cmd, t_thr=t_thr,
                     names=tuple(names), f_alloc=f_alloc, f_real=f_real)
