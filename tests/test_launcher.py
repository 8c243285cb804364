"""rov-bringup through the real graph, and the bags it leaves."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from rov_bringup.experiment.scene import TOPICS as SCENE_TOPICS
from rov_bringup.commands import main as launcher
from rov_bringup.bag.reader import BagReader
from rov_description.frames import euler_to_quat

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/rov/odom": "nav_msgs/msg/Odometry",
    "/rov/reference": "trajectory_msgs/msg/JointTrajectory",
    "/rov/cmd_wrench": "geometry_msgs/msg/WrenchStamped",
    "/rov/controller/state": "sensor_msgs/msg/JointState",
}
X0 = [11.0, 6.0, 1.0, 0.2, 0.1, -0.1]


def bringup(*args, timeout=240, **kw):
    return subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", *args], capture_output=True,
                          text=True, timeout=timeout, **kw)


def read_all(bag_dir):
    """-> ({topic: [(log_ns, msg)]}, {topic: type}, {topic: messages read}) with the
    independent rosbags reader; the counts are of the messages actually read (rosbags'
    own msgcount comes from metadata.yaml, compared separately)."""
    out = {}
    with Reader(bag_dir) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, TYPESTORE.deserialize_cdr(raw, conn.msgtype)))
        types = {c.topic: c.msgtype for c in r.connections}
    counts = {t: len(out.get(t, [])) for t in types}
    return out, types, counts


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    r = bringup("run", "smoke", "--duration", "0.4", "--initial-state", *map(str, X0), "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def test_short_run_bag_opens_in_rosbags(short_run):
    out, stdout = short_run
    bag = out / "bag"
    assert str(bag) in stdout, "the launcher prints where the bag went"
    msgs, types, counts = read_all(bag)
    assert types == {**TOPICS, **SCENE_TOPICS}   # the run's, and the viewers' (experiment/scene.py)
    n = 401  # t = 0 .. 0.4 s at 1 ms, the final state included
    for topic in TOPICS:
        assert counts[topic] >= n, (topic, counts[topic])
    # stamps: consecutive control instants, identical across the topics of one step
    odom = msgs["/rov/odom"]
    stamps = sorted({m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in odom})
    assert stamps == [k * 1_000_000 for k in range(n)]
    first = min(odom, key=lambda tm: (tm[1].header.stamp.sec, tm[1].header.stamp.nanosec))[1]
    p, o = first.pose.pose.position, first.pose.pose.orientation
    assert [p.x, p.y, p.z] == X0[:3]
    assert np.allclose([o.w, o.x, o.y, o.z], euler_to_quat(*X0[3:]), atol=1e-15)
    assert first.header.frame_id == "odom_ned" and first.child_frame_id == "base_link_frd"
    for _, w in msgs["/rov/cmd_wrench"]:
        f, t = w.wrench.force, w.wrench.torque
        assert np.all(np.isfinite([f.x, f.y, f.z, t.x, t.y, t.z]))
        assert w.header.frame_id == "base_link_frd"
    # the wrench equals the controller's own report of it (state 'tau_raw' when not bounded)
    state = {(m.header.stamp.sec, m.header.stamp.nanosec): m for _, m in msgs["/rov/controller/state"]}
    for _, w in msgs["/rov/cmd_wrench"][:50]:
        s = state[(w.header.stamp.sec, w.header.stamp.nanosec)]
        names = list(s.name)
        if s.position[names.index("saturated")] == 0.0:
            tau = [s.position[names.index(f"tau_raw.{d}")] for d in ("x", "y", "z", "roll", "pitch", "yaw")]
            f, t = w.wrench.force, w.wrench.torque
            assert [f.x, f.y, f.z, t.x, t.y, t.z] == tau
    # the run record
    rec = BagReader(bag).metadata["rov_run"]
    assert rec["controller"] == "ptnftsmc" and rec["engine"] == "graph"
    assert json.loads(rec["initial_state_json"]) == X0
    assert float(rec["tc"]) == 1.0


def test_published_equals_recorded(short_run):
    out, _ = short_run
    _, _, counts = read_all(out / "bag")
    published = {}
    for f in (out / "stats").glob("*.json"):
        for topic, n in json.loads(f.read_text())["published"].items():
            published[topic] = published.get(topic, 0) + n
    assert set(published) == set(TOPICS)
    for topic in TOPICS:
        assert counts[topic] == published[topic], (topic, counts[topic], published[topic])
    # metadata.yaml says the same
    import yaml
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    per = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert per == counts


def test_lockstep_runs_are_deterministic(short_run, tmp_path):
    out1, _ = short_run
    out2 = tmp_path / "again"
    r = bringup("run", "smoke", "--duration", "0.4", "--initial-state", *map(str, X0), "--out", str(out2))
    assert r.returncode == 0, r.stderr

    def wrenches(out):
        msgs, _, _ = read_all(out / "bag")
        seen = {}
        for _, w in msgs["/rov/cmd_wrench"]:
            k = w.header.stamp.sec * 10**9 + w.header.stamp.nanosec
            f, t = w.wrench.force, w.wrench.torque
            seen.setdefault(k, (f.x, f.y, f.z, t.x, t.y, t.z))
        return [seen[k] for k in sorted(seen)]

    a, b = wrenches(out1), wrenches(out2)
    assert len(a) == 401 and a == b  # bit for bit


def _wait_progress(run_dir: Path, sim_s: float, timeout: float):
    """Wait until the sim has integrated sim_s (from the controller log... or the bag size)."""
    end = time.monotonic() + timeout
    mcap = run_dir / "bag" / "bag_0.mcap"
    while time.monotonic() < end:
        if mcap.exists() and mcap.stat().st_size > 200_000 * sim_s:
            return True
        time.sleep(0.2)
    return False


@pytest.mark.slow
def test_node_killed_mid_run(tmp_path):
    out = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration", "60",
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_progress(out, 1.0, 90.0), "the run did not progress"
        subprocess.run(["pkill", "-9", "-f", f"rov_control.controller_node .*{out}/params.yaml"], check=True)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode not in (0, None)
    assert "controller_node" in stderr and "died" in stderr, stderr
    b = BagReader(out / "bag")
    assert not b.truncated
    assert b.topics["/rov/odom"].count > 100
    msgs, _, counts = read_all(out / "bag")
    assert counts["/rov/cmd_wrench"] > 100


def _interrupt(args, ready, timeout=90):
    """Start rov-bringup with args, SIGINT it once ready() holds; -> (returncode, stderr)."""
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", *args],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert ready(), "the run did not progress"
        p.send_signal(signal.SIGINT)
        _, stderr = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
    return p.returncode, stderr


def test_ctrl_c_leaves_a_finalised_bag(tmp_path):
    out = tmp_path / "interrupted"
    rc, stderr = _interrupt(["run", "smoke", "--duration", "60", "--out", str(out)],
                            lambda: _wait_progress(out, 1.0, 90.0))
    assert rc == 130, stderr
    b = BagReader(out / "bag")
    assert not b.truncated and b.topics["/rov/odom"].count > 100
    read_all(out / "bag")  # rosbags opens it too
    # no node process is left behind
    left = subprocess.run(["pgrep", "-f", f"{out}/params.yaml"], capture_output=True, text=True)
    assert left.stdout.strip() == "", left.stdout


@pytest.mark.slow
def test_suite_runs_concurrently_with_jobs(short_run, tmp_path):
    """--jobs 2: two graphs at once, each in its own domain; every run's bag is
    complete (published == recorded) and a run gives bit for bit the wrenches
    it gives alone (lockstep does not depend on timing or neighbours)."""
    suite = tmp_path / "two.yaml"
    suite.write_text(
        "suite: two\nbase: smoke\nruns:\n"
        f"  - {{label: same, duration: 0.4, initial_state: {X0}}}\n"
        f"  - {{label: other, duration: 0.3, controller: ptsmc, initial_state: {X0}}}\n")
    out = tmp_path / "par"
    r = bringup("suite", str(suite), "--jobs", "2", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 runs, 2 at a time" in r.stdout, r.stdout
    for run in ("same", "other"):
        _, _, counts = read_all(out / run / "bag")
        published = {}
        for f in (out / run / "stats").glob("*.json"):
            for topic, n in json.loads(f.read_text())["published"].items():
                published[topic] = published.get(topic, 0) + n
        # the nodes' topics as they published them; the launcher's own (experiment/scene.py) beside
        assert {t: counts[t] for t in published} == published, (run, counts, published)
        assert set(counts) - set(published) == set(SCENE_TOPICS), counts
    assert read_all(out / "other" / "bag")[2]["/rov/cmd_wrench"] == 301

    def wrenches(bag):
        msgs, _, _ = read_all(bag)
        return sorted({(w.header.stamp.sec * 10**9 + w.header.stamp.nanosec,
                        w.wrench.force.x, w.wrench.torque.z) for _, w in msgs["/rov/cmd_wrench"]})

    assert wrenches(out / "same" / "bag") == wrenches(short_run[0] / "bag")


def test_negative_jobs_refused(tmp_path):
    r = bringup("suite", "C", "--jobs", "-1", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "--jobs" in r.stderr and ">= 0" in r.stderr
    assert not (tmp_path / "x").exists()
    r = bringup("sweep", str(tmp_path / "none.yaml"), "--jobs", "-1", "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "--jobs" in r.stderr and ">= 0" in r.stderr
    assert not (tmp_path / "y").exists()


def test_more_jobs_than_the_machine_can_hold_refused(tmp_path):
    """--jobs 100000 started a process per run (each a worker of ~200-300 MB):
    refused above 4 per core, the limit named."""
    most = launcher.JOBS_PER_CORE * (os.cpu_count() or 1)
    for cmd in (["suite", "C"], ["sweep", str(tmp_path / "none.yaml")]):
        r = bringup(*cmd, "--jobs", "100000", "--out", str(tmp_path / "z"))
        assert r.returncode == 2, r.stderr
        assert f"'100000': must be an integer >= 0 (0 = one per core) and <= {most}" in r.stderr
        assert not (tmp_path / "z").exists()
    assert launcher._jobs(str(most)) == most


@pytest.mark.slow
def test_ctrl_c_with_jobs_finalises_running_bags_and_starts_nothing_new(tmp_path):
    out = tmp_path / "par_int"
    rc, stderr = _interrupt(["suite", "C", "--jobs", "2", "--duration", "60", "--out", str(out)],
                            lambda: _wait_progress(out / "ptnftsmc", 1.0, 90.0)
                            and _wait_progress(out / "nftsmc", 1.0, 90.0))
    assert rc == 130, stderr
    for run in ("ptnftsmc", "nftsmc"):   # the two running: finalised, readable
        b = BagReader(out / run / "bag")
        assert not b.truncated and b.topics["/rov/odom"].count > 100
    assert not (out / "ftsmc").exists() and not (out / "ptsmc").exists()
    left = subprocess.run(["pgrep", "-f", f"{out}/"], capture_output=True, text=True)
    assert left.stdout.strip() == "", left.stdout


def test_missing_messages_compares_recorded_with_published():
    from rov_bringup.graph.run import missing_messages

    stats = {"sim_node": {"published": {"/rov/odom": 10, "/clock": 10}},
             "controller_node": {"published": {"/rov/cmd_wrench": 10}}, "broken": {"error": "x"}}
    assert missing_messages(stats, {"/rov/odom": 10, "/clock": 10, "/rov/cmd_wrench": 10}) == {}
    assert missing_messages(stats, {"/rov/odom": 9, "/clock": 10, "/rov/cmd_wrench": 10}) == {
        "/rov/odom": (9, 10)}


def test_progress_line_on_a_terminal_only_throttled_with_time_left():
    import io

    from rov_bringup.experiment.outcome import ProgressLine

    class Tty(io.StringIO):
        def isatty(self):
            return True

    quiet = io.StringIO()
    line = ProgressLine(quiet)
    line.show(1, 2, "half")
    line.newline()
    assert quiet.getvalue() == ""          # not a terminal: nothing
    tty = Tty()
    line = ProgressLine(tty, period=60.0)
    time.sleep(0.05)
    line.show(1.0, 3.0, "a third")          # rate ~20/s -> 2 left at that rate: ~0 s
    line.show(2.0, 3.0, "two thirds")      # within the period: not written
    line.newline()
    out = tty.getvalue()
    assert out.startswith("\ra third  ~") and " s left " in out and "two thirds" not in out
    assert out.endswith("\n")
