"""rov-bringup play: a bag played back and recorded again by the
project's recorder holds the same messages, byte for byte, with the same
stamps and order per topic; selection, /clock, timing, QoS, errors, signals."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import pytest
from conftest import wait_for

from rov_bringup.bag import BagReader, BagWriter, qos_profile
from rov_bringup.offline import play as playmod
from rov_bringup.offline.play import Pacer, Player, open_bag, ordered, select
from rov_bringup.experiment.scene import QOS as SCENE_QOS, TOPICS as SCENE_TOPICS, rclpy_qos

ALL = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/rov/odom": "nav_msgs/msg/Odometry",
    "/rov/reference": "trajectory_msgs/msg/JointTrajectory",
    "/rov/cmd_wrench": "geometry_msgs/msg/WrenchStamped",
    "/rov/controller/state": "sensor_msgs/msg/JointState",
}

#: and what a run records for the viewers (rov_bringup.experiment.scene), as played
EVERY = {**ALL, **SCENE_TOPICS}


@pytest.fixture(scope="session")
def graph_bag(tmp_path_factory):
    """A 0.3 s run through the ROS graph: its bag holds the offered QoS as discovered."""
    out = tmp_path_factory.mktemp("playgraph") / "run"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration",
                        "0.3", "--out", str(out)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    return out / "bag"


def _per_topic(bag, topics=None):
    """topic -> [(log_ns, bytes)] in file order."""
    out = {}
    with BagReader(bag) as b:
        for t, log, _pub, data in b.messages(topics):
            out.setdefault(t, []).append((log, bytes(data)))
    return out


class _Recording:
    """The project's Recorder (stamp times, drain loop) on a node of the test's domain."""

    def __init__(self, ctx, bag_dir, topics, times="stamp"):
        import rclpy
        from rov_bringup.graph.recorder import Recorder
        self.node = rclpy.create_node("test_rerecorder", context=ctx, start_parameter_services=False)
        self.writer = BagWriter(bag_dir)
        from rov_bringup.graph.recorder import recorder_qos
        # the latched topics (/tf_static, /robot_description, the paths) transient
        # local: a volatile reader that matches after the player published them gets
        # nothing; 100 deep, since a path has a message per second of the run and a
        # reader of depth 1 keeps only the newest of those it has not taken yet
        qos = {t: rclpy_qos({**SCENE_QOS[t], "depth": 100})
               if SCENE_QOS.get(t, {}).get("durability") == "transient_local" else recorder_qos()
               for t in topics}
        self.rec = Recorder(self.node, self.writer, topics, qos, times=times)
        self.stop_ev = threading.Event()
        self.thread = threading.Thread(target=self.rec.spin_drain, args=(self.stop_ev,), daemon=True)
        self.thread.start()

    def close(self):
        self.stop_ev.set()
        self.thread.join(timeout=5)
        self.rec.stop()
        self.writer.close()
        self.node.destroy_node()


def _play(procs, *args):
    return procs.start([sys.executable, "-m", "rov_bringup.commands.main", "play", *map(str, args)])


@pytest.mark.slow
@pytest.mark.parametrize("which", ["batch", "graph"])
def test_play_then_record_gives_the_same_messages(tmp_path, request, which, rclpy_context, procs):
    run_bag = request.getfixturevalue("run_bag" if which == "batch" else "graph_bag")
    if which == "graph":  # the recorded QoS: the graph's reliable, volatile publishers
        with BagReader(run_bag) as b:
            assert all(q["reliability"] == "reliable" for t in b.topics.values() for q in t.qos)
            assert all(t.qos for t in b.topics.values())
    rec = _Recording(rclpy_context, tmp_path / "again", EVERY)
    try:
        p = _play(procs, run_bag, "--wait-for-subscribers", "--rate", "2")
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0, out
        want = {t: len(v) for t, v in _per_topic(run_bag).items()}
        assert wait_for(lambda: rec.rec.counts == want, timeout=20), (rec.rec.counts, want)
    finally:
        rec.close()
    assert f"played {sum(want.values())} messages on {len(EVERY)} topics" in out
    orig, again = _per_topic(run_bag), _per_topic(tmp_path / "again")
    assert set(orig) == set(again) == set(EVERY)
    for t in EVERY:  # same bytes, same stamps (log time = stamp in both), same order
        if t == "/robot_description":   # no stamp: logged at the latest stamp seen
            assert [d for _, d in again[t]] == [d for _, d in orig[t]], t
            continue
        assert again[t] == orig[t], t


def test_selection_by_start_duration_and_topics(tmp_path, run_bag, rclpy_context, procs):
    rec = _Recording(rclpy_context, tmp_path / "sel", ALL)
    try:
        p = _play(procs, run_bag, "--wait-for-subscribers", "--start", "0.2", "--duration", "0.1",
                  "--topics", "/rov/odom", "/rov/cmd_wrench")
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, out
        orig = _per_topic(run_bag)
        t0 = orig["/clock"][0][0]
        lo, hi = t0 + 200_000_000, t0 + 300_000_000
        want = {t: [m for m in orig[t] if lo <= m[0] <= hi] for t in ("/rov/odom", "/rov/cmd_wrench")}
        assert all(len(v) == 101 for v in want.values())  # 1 kHz, both ends included
        assert wait_for(lambda: all(rec.rec.counts[t] == len(v) for t, v in want.items()), 20)
        time.sleep(0.3)
    finally:
        rec.close()
    again = _per_topic(tmp_path / "sel")
    assert {t for t, v in again.items() if v} == set(want)
    for t, v in want.items():
        assert again[t] == v


def test_clock_publishes_bag_time(tmp_path, run_bag, rclpy_context, procs):
    rec = _Recording(rclpy_context, tmp_path / "clk", {"/clock": ALL["/clock"],
                                                      "/rov/odom": ALL["/rov/odom"]})
    try:
        p = _play(procs, run_bag, "--wait-for-subscribers", "--clock", "200", "--topics", "/rov/odom")
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, out
        assert wait_for(lambda: rec.rec.counts["/rov/odom"] == 501, 20)
        time.sleep(0.3)
    finally:
        rec.close()
    with BagReader(run_bag) as b:
        begin, end = b.start_ns, b.end_ns
    clocks = [log for log, _ in _per_topic(tmp_path / "clk")["/clock"]]
    # the first is the selection's start and the last its end; in between the
    # playback time, never backwards, never outside the bag
    assert clocks[0] == begin and clocks[-1] == end
    assert clocks == sorted(clocks)
    assert all(begin <= c <= end for c in clocks)
    # 0.5 s at 200 Hz is ~100 ticks; a starved player publishes fewer, never more
    assert 10 <= len(clocks) <= 0.5 * 200 + 3, len(clocks)
    m = out.split("played ")[1]
    assert m.startswith(f"501 messages on 1 topics and {len(clocks)} /clock")


class _FakeTime:
    """time.monotonic/time.sleep of a clock that only sleeping advances."""

    def __init__(self):
        self.now = 1000.0

    def monotonic(self):
        return self.now

    def sleep(self, dt):
        self.now += max(dt, 0.0)


class _FakePub:
    def __init__(self, log, topic, clock):
        self.log, self.topic, self.clock = log, topic, clock

    def publish(self, data):
        self.log.append((self.topic, self.clock.now, data))


def test_rate_schedules_each_message_at_its_scaled_log_time(run_bag, monkeypatch):
    """Timing checked against the schedule, not the machine's wall clock: with a
    clock that only sleep() advances, message k goes out at wall0 + (log_k -
    begin) / rate, in log-time order, every one of them."""
    fake = _FakeTime()
    monkeypatch.setattr(playmod.time, "monotonic", fake.monotonic)
    monkeypatch.setattr(playmod.time, "sleep", fake.sleep)
    sent = []
    node = SimpleNamespace(create_publisher=lambda cls, topic, qos: _FakePub(sent, topic, fake))
    reader = open_bag(run_bag)
    try:
        sel = select(reader, ["/rov/odom", "/rov/cmd_wrench"], start=0.1, duration=0.2)
        wall0 = fake.now
        player = Player(node, reader, sel, rate=4.0)
        assert player.play_once() == 2 * 201
        expected = list(ordered(reader, sel))
    finally:
        reader.close()
    assert [(t, d) for t, _, d in sent] == [(t, d) for t, _, d in expected]
    for (_t, at, _d), (_t2, log, _d2) in zip(sent, expected):
        assert at == pytest.approx(wall0 + (log - sel.begin_ns) * 1e-9 / 4.0, abs=1e-9)
    assert sent[-1][1] - wall0 == pytest.approx(0.2 / 4.0, abs=1e-9)


def test_ordered_sorts_by_log_time_ties_in_file_order(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    bag = tmp_path / "shuffled"
    with BagWriter(bag) as w:
        w.add_topic("/a", "std_msgs/msg/String")
        for i, t in enumerate([5, 1, 3, 3, 2, 9, 4]):
            w.write("/a", serialize_message(String(data=str(i))), t * 10**8, 0)
    r = open_bag(bag)
    try:
        got = [(log, d) for _, log, d in ordered(r, select(r))]
    finally:
        r.close()
    from rclpy.serialization import deserialize_message
    assert [log // 10**8 for log, _ in got] == [1, 2, 3, 3, 4, 5, 9]
    assert [deserialize_message(d, String).data for _, d in got] == ["1", "4", "2", "3", "6", "0", "5"]


def test_pacer():
    p = Pacer(10**9, 2.0, clock=lambda: 50.0)
    assert p.due(10**9) == 50.0 and p.due(3 * 10**9) == 51.0 and p.now_bag() == 10**9


def test_player_offers_the_recorded_qos(tmp_path, rclpy_context):
    import rclpy
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    bag = tmp_path / "qos"
    with BagWriter(bag) as w:
        w.add_topic("/latched", "std_msgs/msg/String",
                    [qos_profile(reliability="best_effort", durability="transient_local",
                                 history="unknown", depth=0)])
        w.add_topic("/plain", "std_msgs/msg/String", [qos_profile()])
        w.write("/latched", serialize_message(String(data="x")), 1, 1)
        w.write("/plain", serialize_message(String(data="y")), 2, 2)
    node = rclpy.create_node("qos_probe", context=rclpy_context, start_parameter_services=False)
    r = open_bag(bag)
    try:
        player = Player(node, r, select(r))
        # as the graph sees them (discovery), and the depth, which discovery does not carry
        info = {t: node.get_publishers_info_by_topic(t)[0].qos_profile for t in ("/latched", "/plain")}
        depth = {t: p.qos_profile.depth for t, p in player.publishers.items()}
    finally:
        r.close()
        node.destroy_node()
    assert info["/latched"].reliability == ReliabilityPolicy.BEST_EFFORT
    assert info["/latched"].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert info["/plain"].reliability == ReliabilityPolicy.RELIABLE
    assert info["/plain"].durability == DurabilityPolicy.VOLATILE
    assert depth["/latched"] == 5000  # depth unknown (discovered): the project's
    assert depth["/plain"] == 100  # a keep_last depth the profile names


def _cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "play", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def test_unknown_type_is_refused_naming_topic_and_type(tmp_path):
    bag = tmp_path / "foreign"
    with BagWriter(bag) as w:
        w.add_topic("/sonar/ping", "foo_sonar_msgs/msg/Ping", schema_text="int32 range\n")
        w.write("/sonar/ping", b"\x00\x01\x00\x00\x07\x00\x00\x00", 1, 1)
    r = _cli(bag)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("rov-bringup: error: topic /sonar/ping: ")
    assert "foo_sonar_msgs/msg/Ping" in lines[0]


@pytest.mark.parametrize("args, words", [
    (["{missing}"], "does not exist"),
    (["{folder}"], "no .mcap file"),
    (["{bag}", "--rate", "0"], "--rate"),
    (["{bag}", "--rate", "-2"], "--rate"),
    (["{bag}", "--start", "7"], "beyond the bag's end"),
    (["{bag}", "--start", "-1"], "--start"),
    (["{bag}", "--duration", "0"], "--duration"),
    (["{bag}", "--topics", "/rov/odom", "/nope"], "/nope not in the bag"),
    (["{bag}", "--clock", "--topics", "/clock"], "/clock"),
    # finite but absurd: were OverflowError tracebacks, or a player busy with /clock
    (["{bag}", "--start", "1e308"], "--start = 1e+308: must be a finite number of seconds >= 0 "
                                    "and <= 1e+09"),
    (["{bag}", "--delay", "1e308"], "--delay = 1e+308"),
    (["{bag}", "--duration", "1e308"], "--duration = 1e+308"),
    (["{bag}", "--clock", "1e9"], "--clock = 1000000000.0: must be a frequency > 0 and <= 10000 Hz"),
])
def test_bad_input_one_line_exit_2(tmp_path, run_bag, args, words):
    (tmp_path / "folder").mkdir()
    subs = {"missing": tmp_path / "missing", "folder": tmp_path / "folder", "bag": run_bag}
    r = _cli(*[a.format(**subs) for a in args])
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rov-bringup: error: ") and words in lines[0], r.stderr
    assert r.stdout == ""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_with_130(run_bag, ros_env, sig):
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "play", str(run_bag),
                          "--loop"], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        line = p.stdout.readline()  # the domain, then "playing ..." once the publishers exist
        assert line.startswith("[play] ROS 2 graph on ROS_DOMAIN_ID="), line
        line = p.stdout.readline()
        assert line.startswith(f"playing {len(EVERY)} topics"), line
        time.sleep(0.7)  # past the first pass (0.5 s of bag time)
        os.killpg(p.pid, sig)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 130, err
    assert "play stopped by a signal after" in err and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("rov-bringup: play stopped")
