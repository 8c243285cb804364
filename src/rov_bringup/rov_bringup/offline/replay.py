"""``rov-bringup replay``: a recorded dive fed through a controller, offline.

    rov-bringup replay BAG [--controller NAME] [--param NAME=VALUE ...] --out DIR
                           [--vehicle V] [--pairing auto|stamp|latest] [--timeout S]
                           [--odom-topic T] [--reference-topic T]

The recorded odometry and reference go through ``rov_control.core.
ControllerCore``, the step the controller node runs, paired as the node pairs
them (controller_node.py):

* ``stamp`` (the node's lockstep mode): once per odometry stamp, with the
  reference of exactly that stamp; an odometry re-published with the stamp
  just answered is skipped. The bag is read in log-time order (``play.
  ordered``); an odometry waits for its reference up to ``play.REORDER_NS``
  of log time (the node waits as long as it takes), so a recorder that logged
  the two out of order changes nothing. Answers keep odometry order.
* ``latest`` (the node's real-time mode): every odometry sample with the
  latest reference received before it (by log time). Deviation: the node's
  staleness watchdog runs on its clock; here it runs on log time: an
  odometry whose latest reference is older than ``--timeout`` (or that has
  none) is answered with the zero wrench the watchdog would send, and a gap
  in the odometry longer than ``--timeout`` makes zero the last safe command
  (``core.zero()``, what the watchdog does). The watchdog's own periodic zero
  messages are not reproduced, and a held command is stamped with its
  odometry's stamp (the node stamps it with its clock).
* ``auto`` (default): ``stamp`` for this project's runs (a ``rov_run`` record
  of engine graph or batch: the launcher runs them in lockstep), else
  ``stamp`` if each of the first 100 odometry stamps has a reference of the
  same stamp, else ``latest``.

Rejected input is what the node rejects, counted by the same reasons
(``ControllerCore.count``/``hold``): a frame id of no known convention
(``frame_id``, not answered), malformed odometry (``odometry``, not
answered), NaN/Inf or a non-unit quaternion (``odometry``, the last safe
command held), a law that overflows (``law_non_finite``, held), a malformed
reference (``reference``). A held command has no controller state (the node
publishes none).

Controller and gains default to the bag's ``rov_run`` record: its
controller and its resolved gains (``gains_json``), the nominal vehicle
(``controller_vehicle`` or ``vehicle`` of ``experiment_yaml``) and the
Euler seed (``initial_state_json`` angles, as the launcher gives the node).
``--param`` changes gains on top of them; another ``--controller`` starts
from its shipped defaults, with the recorded experiment's ``tc`` where it has
a Tc (``experiment.record.resolved_gains``, the launcher's rule). A bag without a
record (a real vehicle's) needs ``--controller``; the vehicle is then
``bluerov2_heavy`` unless ``--vehicle`` says, and there is no Euler seed (the
node's default).

Output, in ``DIR``:

* ``bag/``: every recorded topic copied as recorded (bytes, log and publish
  times, sequence; schemas, QoS; the metadata records and attachments), plus
  ``/rov/replay/cmd_wrench`` (WrenchStamped, in the odometry's body frame)
  and ``/rov/replay/controller/state`` (JointState, ``ControllerCore.state_names``: STATE_NAMES and the plugin's STATE_EXTRA)
  stamped with the odometry's stamp and logged at the log time of the message
  that completed the pair; encoded by ``messages.run_encoder``, the node's
  encoder, so a replay with the recorded controller and gains of a lockstep
  run gives the recorded bytes. And a ``rov_replay`` metadata record (source
  bag, controller, gains, pairing, counts).
* ``report.md`` (and ``comparison.json``, the same numbers): per axis the
  RMS and max of |tau_replay - tau_recorded| over the stamps both hold, the
  fraction of those with identical commands (all six doubles bit for bit)
  and identical controller state, held and rejected counts per reason.
"""
from __future__ import annotations

import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rov_description import contract

from rov_bringup.offline.comparison import Comparison
from rov_bringup.offline.pairing import DEFAULT_TIMEOUT, PAIRINGS, Pairer, probe_pairing
from rov_bringup.offline.play import REORDER_NS, PlayError, Selection, open_bag, ordered
from rov_bringup.offline.replay_report import brief, report_md

REPLAY_CMD = "/rov/replay/cmd_wrench"
REPLAY_STATE = "/rov/replay/controller/state"
REPLAY_TOPICS = {REPLAY_CMD: contract.TOPICS[contract.CMD_WRENCH],
                 REPLAY_STATE: contract.TOPICS[contract.CONTROLLER_STATE]}


class ReplayError(PlayError):
    """Bad input to replay (one line, printed as ``rov-bringup: error: ...``)."""


# ------------------------------------------------------------------ the controller
@dataclass
class Setup:
    """What the replay runs: controller, gains, nominal vehicle, Euler seed, and
    what the bag recorded (for the report)."""
    controller: str
    gains: dict
    vehicle: str
    euler_seed: list | None
    recorded_controller: str = ""
    recorded_gains: dict = field(default_factory=dict)
    record: dict = field(default_factory=dict)


def recorded_setup(reader) -> dict:
    """The bag's ``rov_run`` record, decoded: {} if it has none."""
    from rov_bringup.experiment.spec import parse_yaml

    rec = reader.metadata.get("rov_run")
    if not rec:
        return {}
    out = {"record": dict(rec), "controller": rec.get("controller", ""),
           "engine": rec.get("engine", "")}
    try:
        out["gains"] = json.loads(rec.get("gains_json") or "{}")
        exp = parse_yaml(rec.get("experiment_yaml") or "") or {}
        out["experiment"] = exp if isinstance(exp, dict) else {}
    except Exception as exc:  # noqa: BLE001 - a damaged record (JSON or YAML): say so
        raise ReplayError(f"BAG: its rov_run record is unreadable ({exc}): give --controller "
                          "and --param") from None
    return out


def resolve_setup(reader, controller: str | None, params: dict, vehicle: str | None) -> Setup:
    """Controller, gains and vehicle for the replay (module docstring), validated
    (ReplayError naming the flag)."""
    from rov_bringup.experiment.spec import ExperimentError
    from rov_bringup.experiment.record import resolved_gains

    rec = recorded_setup(reader)
    exp = rec.get("experiment", {})
    name = controller or rec.get("controller")
    if not name:
        raise ReplayError("--controller: the bag has no rov_run record naming its controller: "
                          "give --controller NAME")
    veh = vehicle or exp.get("controller_vehicle") or exp.get("vehicle") or "bluerov2_heavy"
    from rov_description.vehicle import VehicleError, load_vehicle
    try:
        load_vehicle(veh)
    except (VehicleError, OSError, ValueError) as exc:
        raise ReplayError(f"--vehicle: {exc}") from None
    same = name == rec.get("controller")
    gains = {**rec.get("gains", {}), **params} if same else dict(params)
    spec = {"name": "replay", "controller": name, "gains": gains,
            "tc": None if same else exp.get("tc"), "controller_vehicle": veh, "vehicle": veh}
    try:
        resolved = resolved_gains(spec)
    except ExperimentError as exc:
        m = re.match(r"experiment .*?: field '(\w+)': (.*)$", str(exc), re.S)
        flag = {"controller": "--controller", "gains": "--param"}.get(m.group(1), m.group(1)) \
            if m else "--param"
        raise ReplayError(f"{flag}: {m.group(2) if m else exc}") from None
    init = exp.get("initial_state")
    seed = [float(v) for v in init[3:]] if isinstance(init, list) and len(init) == 6 else None
    return Setup(name, resolved, veh, seed, rec.get("controller", ""), rec.get("gains", {}),
                 rec.get("record", {}))


def make_core(setup: Setup):
    """The ControllerCore of the replay, built as the node builds its own."""
    from rov_control.controllers import load_controller
    from rov_control.core import ControllerCore
    from rov_description.model import VehicleModel
    from rov_description.vehicle import load_vehicle

    ctrl = load_controller(setup.controller)(VehicleModel(load_vehicle(setup.vehicle)),
                                             setup.gains)
    return ControllerCore(ctrl, euler_seed=setup.euler_seed, extra_state=True)


def warm_up(setup: Setup) -> None:
    """One step of a throwaway core on a still vehicle at the origin: the
    compiled kernels load from numba's cache here (~0.4 s on the first call of
    a process), not inside the timed loop."""
    from rov_control.controllers.base import Reference

    z = np.zeros(6)
    make_core(setup).step(0, z[:3], np.array([1.0, 0.0, 0.0, 0.0]), z, "ned", "frd",
                          Reference(z, z, z))


# ------------------------------------------------------------------ the replay
def _check_bag(reader, odom_topic: str, ref_topic: str) -> None:
    for topic, what in ((odom_topic, "odometry"), (ref_topic, "reference")):
        want = contract.TOPICS[contract.ODOM if what == "odometry" else contract.REFERENCE]
        flag = "--odom-topic" if what == "odometry" else "--reference-topic"
        info = reader.topics.get(topic)
        if info is None:
            raise ReplayError(f"BAG: no {what} topic {topic} in {str(reader.path)!r} (it has "
                              f"{', '.join(sorted(reader.topics)) or 'no topics'}); "
                              f"{flag} names another")
        if info.type != want:
            raise ReplayError(f"BAG: topic {topic} is {info.type}, the {what} must be {want}")
        if info.count == 0:
            raise ReplayError(f"BAG: topic {topic} holds no messages: nothing to replay")
    for t in REPLAY_TOPICS:
        if t in reader.topics:
            raise ReplayError(f"BAG: it already holds {t} (a replay's output): replay the "
                              "recorded bag instead")


def replay(bag, out: Path, controller: str | None = None, params: dict | None = None, *,
           vehicle: str | None = None, pairing: str = "auto",
           timeout: float = DEFAULT_TIMEOUT, odom_topic: str = contract.ODOM,
           ref_topic: str = contract.REFERENCE, stream="stdout") -> dict:
    """Replay ``bag`` into the new folder ``out`` -> the comparison (the numbers
    of report.md). ReplayError for bad input, before anything is created.
    ``stream``: where the short summary goes (default sys.stdout; None: nowhere)."""
    from rov_control.messages import run_encoder, wrench_from_cdr

    from rov_bringup.bag.writer import BagWriter
    from rov_bringup.experiment.spec import ExperimentError, check_out

    if pairing not in PAIRINGS:
        raise ReplayError(f"--pairing = {pairing!r}: must be one of {', '.join(PAIRINGS)}")
    if not (isinstance(timeout, (int, float)) and math.isfinite(timeout)
            and 1e-3 <= timeout <= 3600):
        raise ReplayError(f"--timeout = {timeout!r}: must be a number of seconds in [0.001, 3600] "
                          "(the node's range)")
    out = Path(out)
    try:
        check_out(out)
    except ExperimentError as exc:
        raise ReplayError(str(exc)) from None
    reader = open_bag(bag)
    try:
        _check_bag(reader, odom_topic, ref_topic)
        setup = resolve_setup(reader, controller, dict(params or {}), vehicle)
        why = "given"
        if pairing == "auto":
            sel = Selection((odom_topic, ref_topic), reader.start_ns, reader.end_ns)
            pairing, why = probe_pairing(ordered(reader, sel), odom_topic, ref_topic,
                                         {"engine": setup.record.get("engine", "")}, REORDER_NS)
        t_load = time.perf_counter()
        core = make_core(setup)
        warm_up(setup)
        t_load = time.perf_counter() - t_load
        pairer = Pairer(core, pairing, round(timeout * 1e9), REORDER_NS)
        cmp = Comparison(REORDER_NS)
        cmd_topic = contract.CMD_WRENCH if contract.CMD_WRENCH in reader.topics else None
        state_topic = (contract.CONTROLLER_STATE if contract.CONTROLLER_STATE in reader.topics
                       else None)
        out.mkdir(parents=True)
        writer = BagWriter(out / "bag")
        try:
            for name, info in reader.topics.items():
                writer.add_topic(name, info.type, info.qos or None,
                                 schema_text=reader.schemas.get(info.type),
                                 topic_type_hash=info.type_hash)
            for name, typ in REPLAY_TOPICS.items():
                src = reader.topics.get(contract.CMD_WRENCH if typ == REPLAY_TOPICS[REPLAY_CMD]
                                        else contract.CONTROLLER_STATE)
                writer.add_topic(name, typ, (src.qos or None) if src is not None else None)
            sel = Selection(tuple(reader.topics), reader.start_ns, reader.end_ns)
            counts = {"odometry": 0, "reference": 0, "commands": 0, "states": 0, "held": 0}
            held: dict[str, int] = {}
            write = writer.write
            enc = {}

            def emit(answers):
                for a in answers:
                    e = enc.get(a.frame)
                    if e is None:
                        e = enc[a.frame] = run_encoder(body_frame=a.frame,
                                                       state_names=core.state_names)
                    data = e.wrench(a.stamp, a.tau_out)
                    write(REPLAY_CMD, data, a.log, a.log)
                    counts["commands"] += 1
                    cmp.replayed_cmd(a.stamp, a.tau_out, a.frame, a.log)
                    if a.state is None:
                        counts["held"] += 1
                        held[a.reason] = held.get(a.reason, 0) + 1
                        continue
                    sdata = e.state(a.stamp, a.state.tolist())
                    write(REPLAY_STATE, sdata, a.log, a.log)
                    counts["states"] += 1
                    cmp.replayed_state(a.stamp, sdata, a.log)

            t0 = time.perf_counter()
            for topic, log, (pub, seq, data) in ordered(reader, sel, full=True):
                write(topic, data, log, pub, seq)
                if topic == odom_topic:
                    counts["odometry"] += 1
                    emit(pairer.feed_odom(log, data))
                elif topic == ref_topic:
                    counts["reference"] += 1
                    emit(pairer.feed_reference(log, data))
                elif topic == cmd_topic:
                    try:
                        stamp, frame, tau = wrench_from_cdr(data)
                    except ValueError:
                        continue
                    cmp.recorded_cmd(stamp, tau, frame, log)
                elif topic == state_topic:
                    try:
                        stamp = header_stamp(data)
                    except ValueError:
                        continue
                    cmp.recorded_state(stamp, data, log)
            emit(pairer.finish())
            cmp.finish()
            wall = time.perf_counter() - t0
            summary = {
                "source_bag": str(Path(bag)), "controller": setup.controller,
                "gains": setup.gains, "vehicle": setup.vehicle, "euler_seed": setup.euler_seed,
                "recorded_controller": setup.recorded_controller,
                "recorded_gains": setup.recorded_gains, "pairing": pairing,
                "pairing_why": why, "timeout": float(timeout), "counts": counts,
                "held": held, "rejected": dict(core.rejected),
                "unanswered": dict(pairer.unanswered),
                "skipped_republished": pairer.skipped_republished,
                "comparison": cmp.summary(), "wall_s": wall, "load_s": t_load,
                "steps_per_s": counts["commands"] / wall if wall > 0 else math.nan,
            }
            for a in reader.attachments:
                writer.add_attachment(a.name, a.data, a.media_type, a.log_time_ns,
                                      a.create_time_ns)
            for name, meta in reader.metadata.items():
                if name != "rosbag2" and name != "rov_replay":
                    writer.add_metadata(name, meta)
            writer.add_metadata("rov_replay", replay_record(summary, setup))
        finally:
            writer.close()
    finally:
        reader.close()
    (out / "comparison.json").write_text(json.dumps(summary, indent=1, sort_keys=True,
                                                    default=float) + "\n")
    (out / "report.md").write_text(report_md(summary))
    if stream == "stdout":
        stream = sys.stdout
    if stream is not None:
        print(brief(summary, out), file=stream, flush=True)
    return summary


def header_stamp(data) -> int:
    """The header stamp of a CDR JointState (ValueError if malformed)."""
    from rov_description import cdr
    global _STATE_DECODER
    if _STATE_DECODER is None:
        _STATE_DECODER = cdr.Decoder(cdr.JOINT_STATE)
    try:
        return _STATE_DECODER.decode(data)[0]["stamp"]
    except cdr.CdrError as exc:
        raise ValueError(str(exc)) from None


_STATE_DECODER = None


def replay_record(summary: dict, setup: Setup) -> dict:
    """The ``rov_replay`` metadata record (str -> str)."""
    from rov_bringup.experiment.record import versions
    c = summary["comparison"]
    return {
        "source_bag": summary["source_bag"],
        "source_label": setup.record.get("label", ""),
        "controller": setup.controller,
        "gains_json": json.dumps(setup.gains, sort_keys=True),
        "vehicle": setup.vehicle,
        "euler_seed_json": json.dumps(setup.euler_seed),
        "recorded_controller": setup.recorded_controller,
        "recorded_gains_json": json.dumps(setup.recorded_gains, sort_keys=True),
        "pairing": summary["pairing"],
        "timeout": repr(summary["timeout"]),
        "counts_json": json.dumps(summary["counts"], sort_keys=True),
        "held_json": json.dumps(summary["held"], sort_keys=True),
        "rejected_json": json.dumps(summary["rejected"], sort_keys=True),
        "unanswered_json": json.dumps(summary["unanswered"], sort_keys=True),
        "identical_fraction": repr(float(c["identical_fraction"])),
        "topics_json": json.dumps({"cmd_wrench": REPLAY_CMD, "controller_state": REPLAY_STATE}),
        "versions_json": json.dumps(versions(), sort_keys=True),
    }
