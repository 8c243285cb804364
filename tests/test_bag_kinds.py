"""A bag of each kind (run, sweep, vehicle, replay, play re-recorded) describes
its run: the vehicle's /tf, /tf_static and /robot_description are in it, every
topic has its offered QoS, the ``rov_run`` record holds the whole vehicle file
(and a vehicle run's actuators and sensing are the driver's), and every message
is exactly what an independent reader (rosbags) re-serialises: no trailing
bytes, no stray padding."""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from rov_bringup.bag import BagReader, BagWriter
from rov_bringup.experiment.scene import QOS as SCENE_QOS, TOPICS as SCENE_TOPICS, rclpy_qos

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import js_check  # noqa: E402  (tests/js_check.py)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MAIN = [sys.executable, "-m", "rov_bringup.commands.main"]
X0 = "[11.0, 6.0, 1.0, 0.2, 0.1, -0.1]"


def _bag_under(folder: Path) -> Path:
    found = sorted(p.parent for p in Path(folder).rglob("metadata.yaml"))
    assert found, f"no bag under {folder}"
    return found[0]


def _run(args, timeout=300, **kw):
    r = subprocess.run(MAIN + args, capture_output=True, text=True, timeout=timeout, **kw)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def _play_rerecorded(src: Path, out: Path) -> Path:
    """``play SRC`` recorded again by the project's recorder (stamp times) on a
    domain of its own; the latched topics subscribed transient local."""
    import rclpy
    from rclpy.context import Context

    from rov_bringup.graph.domains import claim_domain, graph_env
    from rov_bringup.graph.recorder import Recorder, recorder_qos

    with BagReader(src) as b:
        topics = {t: i.type for t, i in b.topics.items()}
    with claim_domain() as claim:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=claim.domain_id)
        node = rclpy.create_node("rerecorder", context=ctx, start_parameter_services=False)
        writer = BagWriter(out)
        qos = {t: rclpy_qos({**SCENE_QOS[t], "depth": 100}) if t in SCENE_QOS and
               SCENE_QOS[t]["durability"] == "transient_local" else recorder_qos()
               for t in topics}
        rec = Recorder(node, writer, topics, qos, times="stamp")
        stop = threading.Event()
        th = threading.Thread(target=rec.spin_drain, args=(stop,), daemon=True)
        th.start()
        try:
            r = subprocess.run(MAIN + ["play", str(src), "--wait-for-subscribers"],
                               env=graph_env(claim.domain_id), capture_output=True, text=True,
                               timeout=180)
            assert r.returncode == 0, r.stdout + r.stderr
            time.sleep(1.0)
        finally:
            stop.set()
            th.join(timeout=5)
            rec.stop()
            writer.close()
            QOS_WAITS.update(rec.qos_wait)   # how long samples waited for their QoS
            node.destroy_node()
            rclpy.shutdown(context=ctx)
    return out


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    base = tmp_path_factory.mktemp("kinds")
    out = {}
    _run(["run", "smoke", "--duration", "0.4", "--out", str(base / "run")])
    out["run"] = base / "run" / "bag"
    sweep = base / "sweep.yaml"
    sweep.write_text("base: {controller: ptnftsmc, tc: 1.0, duration: 0.3, initial_state: "
                     f"{X0}}}\nsweep: {{tc: [1.0]}}\nbags: all\n")
    _run(["sweep", str(sweep), "--out", str(base / "sweep"), "--jobs", "1"])
    out["sweep"] = _bag_under(base / "sweep")
    _run(["replay", str(out["run"]), "--out", str(base / "replay")])
    out["replay"] = _bag_under(base / "replay")
    # the run ends when the driver goes silent, however late it started (a loaded machine)
    drv = subprocess.Popen([sys.executable, str(HERE / "mavros_driver.py"), "--log",
                            str(base / "driver.jsonl"), "--silent-after", "12", "--run-for", "40"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        _run(["vehicle", "--arm", "--silence", "1.5", "--out", str(base / "vehicle")],
             timeout=150)
    finally:
        drv.kill()
        drv.wait(timeout=10)
    out["vehicle"] = base / "vehicle" / "bag"
    out["play"] = _play_rerecorded(out["run"], base / "played")
    return out


KINDS = ("run", "sweep", "vehicle", "replay", "play")
#: play re-recorded: topic -> wall s its first sample waited for the publisher's QoS
QOS_WAITS: dict = {}


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_every_message_reserialises_to_its_bytes(bags, kind):
    bad, n = [], 0
    with Reader(bags[kind]) as r:
        for conn, _t, raw in r.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            again = TYPESTORE.serialize_cdr(msg, conn.msgtype)
            n += 1
            if bytes(again) != bytes(raw):
                bad.append((conn.topic, len(raw), len(again)))
    assert n > 0
    assert not bad, f"{len(bad)} of {n} messages differ (topic, stored, re-serialised): {bad[:5]}"


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_the_bag_holds_the_vehicle_and_its_qos(bags, kind):
    with Reader(bags[kind]) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        types = {c.topic: c.msgtype for c in r.connections}
        # every topic this project's writers add (run, sweep, replay), and on the
        # DDS-recorded kinds (vehicle, play) every topic that got a message: a
        # topic whose publisher never came (a vehicle's controller that never
        # started on a loaded machine) has no QoS to record. On play re-recorded a
        # sample can come before the player's endpoint is in the recorder's graph
        # cache; the recorder holds it until the QoS shows (graph/recorder.py)
        need = [c for c in r.connections if kind not in ("vehicle", "play") or c.msgcount]
        assert all(c.ext.offered_qos_profiles for c in need), \
            [(c.topic, QOS_WAITS.get(c.topic)) for c in need if not c.ext.offered_qos_profiles]
    assert counts.get("/rov/odom", 0) > 0, ("no odometry recorded", counts)
    for topic, typ in SCENE_TOPICS.items():
        assert types.get(topic) == typ and counts[topic] >= 1, (topic, counts)
    assert counts["/tf"] >= 5, counts


@pytest.mark.slow
@pytest.mark.parametrize("kind", ("run", "sweep", "vehicle", "replay"))
def test_the_run_record_holds_the_whole_vehicle_file(bags, kind):
    from rov_description.vehicle import vehicle_from_dict, vehicle_path

    with BagReader(bags[kind]) as b:
        rec = b.metadata["rov_run"]
    text = rec["vehicle_file"]
    assert text == vehicle_path("bluerov2_heavy").read_text()
    assert "thrusters" in yaml.safe_load(text)
    vehicle_from_dict(yaml.safe_load(text))   # loads as a vehicle file, thrusters included
    exp = yaml.safe_load(rec["experiment_yaml"])
    if kind == "vehicle":   # what moved the vehicle: its driver, not a simulated model
        assert exp["actuators"]["kind"] == "driver" and exp["sensing"]["kind"] == "driver"
    else:
        assert exp["actuators"]["kind"] == "ideal"


def _last_by_rosbags(bag, topics):
    """topic -> the decoded message with the latest log time (rosbags)."""
    out = {}
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic in topics]
        for c, _t, raw in r.messages(conns):
            out[c.topic] = TYPESTORE.deserialize_cdr(raw, c.msgtype)
    return out


@pytest.mark.slow
def test_foxglove_js_readers_open_every_kind(bags):
    """@mcap/core's indexed reader opens a bag of each kind and the ROS 2 decoder
    of @foxglove/rosmsg2-serialization decodes every message from the bag's own
    schema text; the vehicle (/tf, /tf_static, the URDF), the odometry and the
    paths it reads equal what rosbags reads."""
    got = js_check.run_check(["bags", *(bags[k] for k in KINDS)], timeout=180)
    v = got["versions"]
    assert (v["@foxglove/ws-protocol"], v["@mcap/core"]) == ("0.8.0", "2.2.2"), v
    for kind in KINDS:
        js = got["bags"][str(bags[kind])]
        with Reader(bags[kind]) as r:
            want = {c.topic: (c.msgtype, c.msgcount) for c in r.connections}
            qos = {c.topic: bool(c.ext.offered_qos_profiles) for c in r.connections}
        assert {t: (i["type"], i["count"]) for t, i in js["topics"].items()} == want, kind
        assert js["decoded"] == sum(n for _, n in want.values()), kind
        assert js["header"]["profile"] == "ros2"
        assert {t: i["offered_qos_profiles"] not in (None, "", "[]")
                for t, i in js["topics"].items()} == qos, kind
        last = _last_by_rosbags(bags[kind], ["/tf", "/rov/odom", "/robot_description",
                                             "/rov/path", "/rov/reference_path"])
        tf = [(t.header.frame_id, t.child_frame_id,
               [t.transform.translation.x, t.transform.translation.y,
                t.transform.translation.z]) for t in last["/tf"].transforms]
        assert [(t["parent"], t["child"], t["translation"]) for t in js["tf_last"]] == tf, kind
        assert ("odom", "odom_ned") in {(t["parent"], t["child"]) for t in js["tf_static"]}
        assert js["robot_description"] == {"length": len(last["/robot_description"].data),
                                           "root_link": "base_link_frd"}, kind
        p = last["/rov/odom"].pose.pose.position
        assert js["odom_last"]["position"] == [p.x, p.y, p.z], kind
        for topic in ("/rov/path", "/rov/reference_path"):
            m = last[topic]
            pos = [[q.pose.position.x, q.pose.position.y, q.pose.position.z] for q in m.poses]
            assert js["paths"][topic] == {
                "frame": "odom_ned", "poses": len(m.poses), "first": pos[0], "last": pos[-1],
                "stamp_ns": str(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
                "last_stamp_ns": str(m.poses[-1].header.stamp.sec * 10**9
                                     + m.poses[-1].header.stamp.nanosec)}, (kind, topic)
        if kind != "play":   # a re-recording has no run record of its own
            assert "rov_run" in js["metadata"], (kind, js["metadata"])
