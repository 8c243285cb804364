"""Bags -> Run objects: the time series and configuration of one run.

Everything comes from the bag: the topics of docs/architecture.md and the
``rov_run`` metadata record. Time base: header stamps (sim time in lockstep),
seconds from the first odometry stamp. Frames: odometry in ``odom_ned`` /
``base_link_frd`` is used as is; ``odom`` / ``base_link`` (ENU/FLU, a real
vehicle's MAVROS bag) is converted to NED/FRD with the fixed rotations of
rov_description.frames (the same maps, vectorised).

A bag that cannot be analysed raises ``SkipBag`` with a message that says
what is missing; ``load_many`` collects those and goes on with the rest.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rov_description import contract, frames
from rov_description.contract import DOFS

from . import cdr
from .angles import quat_mul_v
# Actuation, Run, SkipBag and the topic names are run_data's, named here too
from .run_data import (RUN_RECORD, TOPIC_APPLIED, TOPIC_CLOCK, TOPIC_ODOM,  # noqa: F401
                       TOPIC_REFERENCE, TOPIC_STATE, TOPIC_THRUSTERS, TOPIC_WRENCH, Actuation, Run,
                       SkipBag, run_from_series)

#: topic -> (type, required?)
CONTRACT = {
    TOPIC_ODOM: (cdr.ODOMETRY, True),
    TOPIC_REFERENCE: (cdr.JOINT_TRAJECTORY, True),
    TOPIC_WRENCH: (cdr.WRENCH_STAMPED, False),
    TOPIC_STATE: (cdr.JOINT_STATE, False),
}
ACTUATOR_CONTRACT = {
    TOPIC_APPLIED: cdr.WRENCH_STAMPED,
    TOPIC_THRUSTERS: cdr.JOINT_STATE,
    # the simulator's exact state, next to the noisy odometry of a run with a
    # sensing model: the errors are measured on it when it is there
    contract.GROUND_TRUTH: cdr.ODOMETRY,
}



# ---- finding bags -----------------------------------------------------------

def is_bag_dir(p: Path) -> bool:
    return p.is_dir() and ((p / "metadata.yaml").is_file() or any(p.glob("*.mcap")))


def find_bags(path) -> list[Path]:
    """A bag directory -> [it]; a folder -> every bag directory below it
    (a suite's output, possibly nested), sorted; nothing found -> []."""
    p = Path(path)
    if is_bag_dir(p) or (p.is_file() and p.suffix == ".mcap"):
        return [p]
    found = []
    for root, dirs, _files in os.walk(p):
        dirs.sort()
        r = Path(root)
        if r != p and is_bag_dir(r):
            found.append(r)
            dirs[:] = []
    return sorted(found)


# ---- helpers ----------------------------------------------------------------

def _dedupe(stamps: np.ndarray):
    """Indices that sort by stamp and keep the first message of each stamp
    (the simulator re-publishes the same state at start-up, see the lockstep
    protocol), and the number of duplicates dropped."""
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    keep = np.ones(s.size, dtype=bool)
    keep[1:] = s[1:] != s[:-1]
    return order[keep], int(s.size - keep.sum())


def _valid_by_stamp(decoded):
    """(indices of the decodable messages of a stream sorted by stamp, first of each
    stamp; the stamps of all messages, ns; how many duplicates were dropped)."""
    st = decoded.stamp_ns()
    idx, dup = _dedupe(np.where(decoded.valid, st, np.iinfo(np.int64).max))
    return idx[decoded.valid[idx]], st, dup


def _describe_topics(topics: dict) -> str:
    if not topics:
        return "no topics at all"
    return ", ".join(f"{n} ({getattr(ti, 'type', '?')})" for n, ti in sorted(topics.items()))


def _frame_conventions(frame_ids, kind: str, topic: str) -> np.ndarray:
    """Per row 'ned'/'enu' (world) or 'frd'/'flu' (body); SkipBag names an
    unknown frame id."""
    frame_ids = np.asarray(frame_ids, dtype=object)
    conv = np.empty(frame_ids.size, dtype=object)
    for f in dict.fromkeys(frame_ids.tolist()):
        try:
            c = frames.world_convention(f) if kind == "world" else frames.body_convention(f)
        except ValueError as exc:
            raise SkipBag(f"{topic}: {exc}") from None
        conv[frame_ids == f] = c
    return conv


# ---- one bag ----------------------------------------------------------------

def _truncation_note(reader) -> str:
    notes = [n for n in getattr(reader, "notes", []) if "truncat" in n or "footer" in n]
    return notes[-1] if notes else "not finalised, e.g. the recorder was killed"


def _open_reader(bag_dir: Path):
    from rov_bringup.bag.errors import BagError
    from rov_bringup.bag.reader import BagReader
    try:
        return BagReader(str(bag_dir)), BagError
    except BagError as exc:
        raise SkipBag(f"cannot read the bag: {exc}") from None
    except (OSError, ValueError) as exc:
        raise SkipBag(f"cannot read the bag: {type(exc).__name__}: {exc}") from None


def _all_names(decoded) -> tuple:
    """Every ``name`` of a JointState stream, in order of first appearance."""
    out: list = []
    for row in decoded.infos("name"):
        for n in row or ():
            if n not in out:
                out.append(n)
    return tuple(out)


def load_run(bag_dir) -> Run:
    """Read one bag directory into a Run; raises SkipBag with the reason."""
    bag_dir = Path(bag_dir)
    reader, BagError = _open_reader(bag_dir)
    try:
        return _load(bag_dir, reader, BagError)
    except SkipBag as exc:
        if getattr(reader, "truncated", False):
            raise SkipBag(f"truncated bag ({_truncation_note(reader)}); what survives cannot be "
                          f"analysed: {exc}") from None
        raise
    finally:
        close = getattr(reader, "close", None)
        if close is not None:
            close()


def _load(bag_dir: Path, reader, BagError) -> Run:
    warnings: list[str] = []
    topics = dict(reader.topics)

    contract_present = [t for t in CONTRACT if t in topics]
    if not topics:
        raise SkipBag("the bag is empty: no topic and no message was recorded")
    if not contract_present:
        raise SkipBag("not a bag of this toolkit's ROV run: it has none of the topics "
                      f"{', '.join(f'{t} ({ty})' for t, (ty, _) in CONTRACT.items())}; "
                      f"it holds {_describe_topics(topics)}")
    missing, wrong = [], []
    for t, (ty, required) in CONTRACT.items():
        ti = topics.get(t)
        if ti is None:
            if required:
                missing.append(f"{t} ({ty})")
            else:
                warnings.append(f"topic {t} ({ty}) is not in the bag: "
                                + ("command metrics and force figures unavailable"
                                   if t == TOPIC_WRENCH else
                                   "Euler errors from odometry vs reference, no saturation/rejection counts"))
            continue
        if ti.type != ty:
            wrong.append(f"{t} has type {ti.type}, expected {ty}")
    if wrong:
        raise SkipBag("; ".join(wrong))
    if missing:
        raise SkipBag(f"missing topic(s) {', '.join(missing)}; the bag holds "
                      f"{_describe_topics(topics)}")

    extra = []
    for t, ty in ACTUATOR_CONTRACT.items():
        ti = topics.get(t)
        if ti is None:
            continue
        if ti.type != ty:
            warnings.append(f"{t} has type {ti.type}, expected {ty}: ignored (no actuator "
                            "metrics from it)")
            continue
        extra.append(t)

    truncated = bool(getattr(reader, "truncated", False))
    wanted = [t for t in CONTRACT if t in topics] + extra
    raw: dict[str, list] = {t: [] for t in wanted}
    try:
        for topic, _log, _pub, data in reader.messages(topics=wanted):
            lst = raw.get(topic)
            if lst is not None:
                lst.append(data)
    except BagError as exc:   # a damaged chunk (reader.BagDamaged) or a cut record
        damaged = f"reading stopped early: {exc}"
        warnings.append(damaged)
    else:
        damaged = ""
    if truncated:
        warnings.append(f"the bag is truncated ({_truncation_note(reader)}): analysed the "
                        "messages recorded up to the cut")
    counts = {t: len(v) for t, v in raw.items()}
    for t in (TOPIC_ODOM, TOPIC_REFERENCE):
        if counts.get(t, 0) == 0:
            raise SkipBag(f"topic {t} is in the bag but holds no message"
                          + (f" before the damage ({damaged})" if damaged else
                             " (the bag is truncated)" if truncated else ""))

    dec = {t: cdr.decode_many(CONTRACT[t][0] if t in CONTRACT else ACTUATOR_CONTRACT[t], raw[t])
           for t in wanted}
    raw.clear()
    for t, d in dec.items():
        if d.bad:
            i, why = d.bad[0]
            warnings.append(f"{t}: {len(d.bad)} message(s) could not be decoded "
                            f"(first, #{i}: {why}); ignored")

    # -- odometry: the errors are the vehicle's, so the simulator's exact state
    # when the run has a sensing model (the odometry then carries the sensor's
    # noise and latency; the controller saw that, the metrics judge the vehicle)
    od = dec[TOPIC_ODOM]
    truth = dec.get(contract.GROUND_TRUTH) is not None and dec[contract.GROUND_TRUTH].valid.any()
    if truth:
        od = dec[contract.GROUND_TRUTH]
    idx, st, dup = _valid_by_stamp(od)
    if dup > 1:
        warnings.append(f"{TOPIC_ODOM}: {dup} duplicate stamp(s) dropped (re-published states)")
    t_od = st[idx]
    pos = od.f64("position", 3)[idx]
    qxyzw = od.f64("orientation", 4)[idx]
    q = qxyzw[:, [3, 0, 1, 2]]
    lin = od.f64("linear", 3)[idx]
    ang = od.f64("angular", 3)[idx]
    world = _frame_conventions(od.info("frame_id")[idx], "world", TOPIC_ODOM)
    body = _frame_conventions(od.info("child_frame_id")[idx], "body", TOPIC_ODOM)
    enu = world == "enu"
    if enu.any():
        p = pos[enu]
        pos[enu] = np.stack([p[:, 1], p[:, 0], -p[:, 2]], axis=1)     # frames.ned_to_enu_vec
        q[enu] = quat_mul_v(frames.Q_ENU_NED, q[enu])
        warnings.append(f"{TOPIC_ODOM}: world frame ENU converted to NED")
    flu = body == "flu"
    if flu.any():
        q[flu] = quat_mul_v(q[flu], frames.Q_FRD_FLU)
        sgn = np.array([1.0, -1.0, -1.0])                               # frames.frd_to_flu_vec
        lin[flu] *= sgn
        ang[flu] *= sgn
        warnings.append(f"{TOPIC_ODOM}: body frame FLU converted to FRD")
    # -- reference
    rf = dec[TOPIC_REFERENCE]
    ridx, rst, rdup = _valid_by_stamp(rf)
    t_rf = rst[ridx]
    eta_d_all = rf.named("positions", "joint_names", DOFS)[ridx]
    names_seen = rf.infos("joint_names")
    if np.isnan(eta_d_all).all():
        raise SkipBag(f"{TOPIC_REFERENCE}: no point with joint_names {list(DOFS)} "
                      f"(saw {[list(n) for n in names_seen if n is not None][:3]})")
    enu_ref = [f for f in rf.infos("frame_id") if f in frames.ENU_WORLD_FRAMES]
    if enu_ref:
        raise SkipBag(f"{TOPIC_REFERENCE}: reference in the ENU frame {enu_ref[0]!r}; this "
                      "toolkit's reference is NED ('odom_ned', docs/architecture.md)")
    ref_dot_all = rf.named("velocities", "joint_names", DOFS)[ridx]
    ref_ddot_all = rf.named("accelerations", "joint_names", DOFS)[ridx]

    # -- controller state
    s_ns, names, vals = None, [], None
    if TOPIC_STATE in dec and dec[TOPIC_STATE].n:
        sd = dec[TOPIC_STATE]
        sidx, sst, _ = _valid_by_stamp(sd)
        names = _all_names(sd)
        vals = sd.named("position", "name", names)[sidx]
        s_ns = sst[sidx]

    # -- wrench
    w_ns, tau = None, None
    if TOPIC_WRENCH in dec and dec[TOPIC_WRENCH].n:
        wd = dec[TOPIC_WRENCH]
        widx, wst, _ = _valid_by_stamp(wd)
        tau = np.hstack([wd.f64("force", 3), wd.f64("torque", 3)])[widx]
        wbody = _frame_conventions(wd.info("frame_id")[widx], "body", TOPIC_WRENCH)
        wflu = wbody == "flu"
        if wflu.any():
            tau[wflu] *= np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])   # frames.wrench_to_frd
        w_ns = wst[widx]
    elif TOPIC_WRENCH in dec:
        warnings.append(f"topic {TOPIC_WRENCH} holds no message: command metrics unavailable")

    # -- configuration
    meta = getattr(reader, "metadata", {}) or {}
    rec = dict(meta.get(RUN_RECORD) or {})
    if not rec:
        warnings.append(f"no '{RUN_RECORD}' metadata record: label from the folder name, "
                        "configuration unknown")
    name = bag_dir.stem if bag_dir.is_file() else bag_dir.name
    label = rec.get("label") or (bag_dir.parent.name if name == "bag" and bag_dir.parent.name
                                 else name)
    act = _actuation_series(dec, warnings) if extra else None
    return run_from_series(str(bag_dir), label, rec, t_od, pos, q, lin, ang, t_rf, eta_d_all,
                           s_ns, names, vals, w_ns, tau, ref_dot=ref_dot_all,
                           ref_ddot=ref_ddot_all, actuation=act, truth=truth,
                           warnings=warnings, counts=counts, truncated=truncated)


def _actuation_series(dec: dict, warnings: list):
    """/rov/applied_wrench and /rov/thrusters as decoded: (applied stamps ns,
    applied wrench FRD (A, 6), thruster stamps ns, thruster names, allocated
    forces (T, n), realised forces (T, n)), stamps deduplicated."""
    app_ns = np.zeros(0, dtype=np.int64)
    app_w = np.zeros((0, 6))
    if TOPIC_APPLIED in dec and dec[TOPIC_APPLIED].n:
        d = dec[TOPIC_APPLIED]
        idx, st, _ = _valid_by_stamp(d)
        w = np.hstack([d.f64("force", 3), d.f64("torque", 3)])[idx]
        try:
            flu = _frame_conventions(d.info("frame_id")[idx], "body", TOPIC_APPLIED) == "flu"
        except SkipBag as exc:          # an optional topic: ignore it, analyse the rest
            warnings.append(f"{exc}: ignored (no wrench gap)")
            idx = idx[:0]
            w = w[:0]
            flu = np.zeros(0, dtype=bool)
        w[flu] *= np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])       # frames.wrench_to_frd
        app_ns, app_w = st[idx], w
    thr_ns = np.zeros(0, dtype=np.int64)
    names: tuple = ()
    fa = fr = np.zeros((0, 0))
    if TOPIC_THRUSTERS in dec and dec[TOPIC_THRUSTERS].n:
        d = dec[TOPIC_THRUSTERS]
        idx, st, _ = _valid_by_stamp(d)
        names = _all_names(d)
        fa = d.named("position", "name", names)[idx]
        fr = d.named("effort", "name", names)[idx]
        thr_ns = st[idx]
    return app_ns, app_w, thr_ns, names, fa, fr


@dataclass
class Batch:
    runs: list                 # [Run]
    skipped: list              # [(path, reason)]


def load_many(paths) -> Batch:
    """Every bag under the given paths; bags that cannot be analysed are
    listed in ``skipped`` with the reason, the rest are loaded."""
    runs, skipped, seen = [], [], set()
    for p in paths:
        p = Path(p)
        if not p.exists():
            skipped.append((str(p), "no such file or directory"))
            continue
        bags = find_bags(p)
        if not bags:
            skipped.append((str(p), "no bag directory (metadata.yaml or *.mcap) found in it"))
            continue
        for b in bags:
            key = str(b.resolve())
            if key in seen:
                continue
            seen.add(key)
            try:
                runs.append(load_run(b))
            except SkipBag as exc:
                skipped.append((str(b), str(exc)))
            except Exception as exc:  # noqa: BLE001 - one bad bag must not stop a batch
                skipped.append((str(b), f"unexpected error while reading: "
                                        f"{type(exc).__name__}: {exc}"))
    # labels must tell runs apart in a report
    n = {}
    for r in runs:
        n[r.label] = n.get(r.label, 0) + 1
    for lab, c in n.items():
        if c > 1:
            for r in runs:
                if r.label == lab:
                    r.label = f"{lab} [{Path(r.path).parent.name}/{Path(r.path).name}]"
    return Batch(runs, skipped)
