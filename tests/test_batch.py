"""The batch engine: same code as the graph, no middleware."""
from __future__ import annotations

import io
import json
import subprocess
import sys

import numpy as np
import pytest

from rov_bringup.bag.reader import BagReader, deserialize
from rov_bringup.experiment.scene import TOPICS as SCENE_TOPICS
from rov_bringup.step.rows import Trace
from rov_bringup.experiment.sweep import expand_sweep
from rov_bringup.step.loop import simulate
from rov_bringup.experiment.spec import ExperimentError, load_experiment, with_overrides

X0 = [11.0, 6.0, 1.0, 0.2, 0.1, -0.1]


def _series(bag_dir, topic):
    """stamp ns -> message (first one per stamp: the graph may re-publish a state)."""
    b = BagReader(bag_dir)
    typ = b.topics[topic].type
    out = {}
    for t, _, _, data in b.messages([topic]):
        m = deserialize(typ, data)
        st = m.clock if topic == "/clock" else m.header.stamp
        out.setdefault(st.sec * 10**9 + st.nanosec, m)
    return out


def _odom_vec(m):
    p, o, v, w = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist.linear, m.twist.twist.angular
    return np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z, v.x, v.y, v.z, w.x, w.y, w.z])


def _wrench_vec(m):
    f, t = m.wrench.force, m.wrench.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z])


def _ref_vec(m):
    pt = m.points[0]
    return np.array(list(pt.positions) + list(pt.velocities) + list(pt.accelerations))


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ptnftsmc", "ftsmc"])
def test_graph_and_batch_agree_at_every_step(tmp_path, controller):
    """One experiment through the ROS graph in lockstep and through the batch
    engine: recorded state, reference and wrench agree to 1e-9 at every step."""
    args = ["smoke", "--duration", "0.3", "--controller", controller,
            "--initial-state", *map(str, X0)]
    runs = {}
    for engine in ("graph", "batch"):
        out = tmp_path / engine
        r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", *args, "--engine", engine,
                            "--out", str(out)], capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[engine] = out / "bag"
    for topic, vec in (("/rov/odom", _odom_vec), ("/rov/reference", _ref_vec),
                       ("/rov/cmd_wrench", _wrench_vec)):
        g, b = _series(runs["graph"], topic), _series(runs["batch"], topic)
        assert len(b) == 301 and set(b) <= set(g), (topic, len(g), len(b))
        # the trajectory node publishes one tick ahead: at most one sample past the end
        assert all(k > max(b) for k in set(g) - set(b)) and len(g) - len(b) <= 1, topic
        worst = max(np.max(np.abs(vec(g[k]) - vec(b[k]))) for k in b)
        assert worst <= 1e-9, (topic, worst)
    rec = {e: BagReader(runs[e]).metadata["rov_run"] for e in runs}
    assert rec["batch"]["engine"] == "batch" and rec["graph"]["engine"] == "graph"
    for key in ("controller", "gains_json", "initial_state_json", "tc", "trajectory", "vehicle_json"):
        assert rec["batch"][key] == rec["graph"][key], key


def _split_scene(records):
    """(the step topics' records in file order, topic -> [(log, data)] of the
    viewers' topics)."""
    steps = [r for r in records if r[0] not in SCENE_TOPICS]
    scene = {}
    for t, log, _pub, _seq, data in records:
        if t in SCENE_TOPICS:
            scene.setdefault(t, []).append((log, data))
    return steps, scene


def test_batch_bag_has_the_graph_topics_and_types(tmp_path):
    out = tmp_path / "b"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration", "0.2",
                        "--engine", "batch", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from rosbags.rosbag2 import Reader
    with Reader(out / "bag") as rd:
        assert {c.topic: c.msgtype for c in rd.connections} == {
            "/clock": "rosgraph_msgs/msg/Clock", "/rov/odom": "nav_msgs/msg/Odometry",
            "/rov/reference": "trajectory_msgs/msg/JointTrajectory",
            "/rov/cmd_wrench": "geometry_msgs/msg/WrenchStamped",
            "/rov/controller/state": "sensor_msgs/msg/JointState", **SCENE_TOPICS}
        assert all(c.msgcount == 201 for c in rd.connections if c.topic not in SCENE_TOPICS)
        # /tf at 50 Hz of stamps (0, 20, ..., 200 ms), the latched two once, each path
        # at 1 Hz of stamps (0) and once more at the end (200 ms)
        assert {c.topic: c.msgcount for c in rd.connections if c.topic in SCENE_TOPICS} == {
            "/tf": 11, "/tf_static": 1, "/robot_description": 1, "/rov/path": 2,
            "/rov/reference_path": 2}
        # the QoS the graph's nodes offer, not []
        assert all(c.ext.offered_qos_profiles for c in rd.connections)


@pytest.mark.parametrize("block, controller", [(7, "ptnftsmc"), (512, "ptnftsmc"),
                                               (64, "robust_ptnftsmc")])
def test_block_written_bag_is_the_message_by_message_bag(tmp_path, block, controller):
    """StepBlocks + BagWriter.write_block write, record for record, what
    writer.write() of each encoded message writes: same topics, order, times,
    sequence and bytes; both bags read with the independent mcap reader too.
    robust_ptnftsmc's state row has its STATE_EXTRA columns (StepBlocks once
    refused any row but the four paper laws' width: a batch run of it with a
    bag and ideal actuators failed at its first step)."""
    from mcap.reader import make_reader

    from rov_bringup.bag.writer import BagWriter

    exp = with_overrides(load_experiment("smoke"), {"duration": 0.25, "initial_state": X0,
                                                    "controller": controller})
    bags = {}
    for name, steps in (("messages", 0), ("blocks", block)):
        w = BagWriter(tmp_path / name)
        simulate(exp, writer=w, block_steps=steps)
        w.close()
        bags[name] = list(BagReader(tmp_path / name).records())
        with open(w.mcap_path, "rb") as fh:   # the mcap package's own reader, with its index
            got = [(c.topic, m.log_time, m.data) for _, c, m in
                   make_reader(fh).iter_messages(log_time_order=False)]   # in file order
        assert [(t, log, d) for t, log, _, _, d in bags[name]] == got
    steps, scene = _split_scene(bags["blocks"])
    assert len(steps) == 5 * 251
    # the step topics record for record; the viewers' topics (written beside the
    # blocks, message by message) the same per topic
    assert (steps, scene) == _split_scene(bags["messages"])


def test_block_writing_keeps_what_an_exception_cut_short(tmp_path, monkeypatch):
    """An error inside a step (here the controller raising at t = 0.1 s) leaves
    the blocks written so far and that step's first three messages, as the
    message-by-message path does."""
    from rov_bringup.bag.writer import BagWriter
    from rov_control.core import ControllerCore

    exp = with_overrides(load_experiment("smoke"), {"duration": 0.25})
    real = ControllerCore.step
    calls = {"n": 0}

    def failing(self, *args):
        calls["n"] += 1
        if calls["n"] > 100:
            raise RuntimeError("boom")
        return real(self, *args)

    monkeypatch.setattr(ControllerCore, "step", failing)
    got = {}
    for name, steps in (("messages", 0), ("blocks", 16)):
        calls["n"] = 0
        w = BagWriter(tmp_path / name)
        with pytest.raises(RuntimeError, match="boom"):
            simulate(exp, writer=w, block_steps=steps)
        w.close()
        got[name] = _split_scene(list(BagReader(tmp_path / name).records()))
    assert got["blocks"] == got["messages"] and len(got["blocks"][0]) == 5 * 100 + 3


def test_simulate_is_deterministic_and_tracks():
    exp = with_overrides(load_experiment("smoke"), {"duration": 1.5})
    a, b = Trace(), Trace()
    simulate(exp, trace=a)
    simulate(exp, trace=b)
    assert np.array_equal(np.array(a.tau), np.array(b.tau))
    x = np.array(a.x)
    e0 = np.abs(x[0, :3] - np.array(a.eta_d[0][:3])).max()
    e1 = np.abs(x[-1, :3] - np.array(a.eta_d[-1][:3])).max()
    assert e1 < 0.05 < e0   # Tc = 1 s: converged within 1.5 s


def test_sweep_expansion(tmp_path):
    f = tmp_path / "sw.yaml"
    f.write_text("base: smoke\nsweep:\n  tc: [1.0, 2.0]\n  controller: [ptnftsmc, ptsmc]\n"
                 "  gains.k1: {linspace: [0.2, 0.4, 3]}\n")
    runs = expand_sweep(f)
    assert len(runs) == 2 * 2 * 3
    labels = [lab for lab, _ in runs]
    assert len(set(labels)) == len(labels)
    assert np.allclose(sorted({e["gains"]["k1"] for _, e in runs}), [0.2, 0.3, 0.4])
    f.write_text("base: smoke\nmode: zip\nsweep:\n  tc: [1.0, 2.0]\n  seed: [1, 2, 3]\n")
    with pytest.raises(ExperimentError, match="equal length"):
        expand_sweep(f)
    f.write_text("base: smoke\nsweep:\n  tc: [1.0, -2.0]\n")
    with pytest.raises(ExperimentError, match="run sw/tc=-2: tc: "):
        expand_sweep(f)


def test_sweep_ranges_are_exact_and_bad_ones_are_named(tmp_path):
    f = tmp_path / "sw.yaml"

    def values(spec):
        f.write_text(f"base: smoke\nsweep:\n  tc: {spec}\n")
        return [e["tc"] for _, e in expand_sweep(f)]
    # stop excluded as in Python's range; no float noise in the values (1.2, not 1.2000000000000002)
    assert values("{range: [1, 2, 0.1]}") == [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9]
    assert values("{range: [1, 4]}") == [1.0, 2.0, 3.0]
    assert values("{range: [4, 1, -1.5]}") == [4.0, 2.5]
    assert values("{linspace: [1, 2, 3]}") == [1.0, 1.5, 2.0]
    for spec, words in (("{range: [2, 1, 0.5]}", "has no values"),
                        ("{range: [1, 2, 0]}", "step must not be 0"),
                        ("{range: [1, x]}", "finite numbers"),
                        ("{range: [.nan, 2]}", "finite numbers"),
                        ("{linspace: [1, 2, 2.5]}", "integer >= 1"),
                        ("{linspace: [1, 2]}", "start, stop, count"),
                        ("[]", "non-empty list")):
        f.write_text(f"base: smoke\nsweep:\n  tc: {spec}\n")
        with pytest.raises(ExperimentError, match="sweep.tc") as e:
            expand_sweep(f)
        assert words in str(e.value), (spec, str(e.value))


def test_sweep_command_runs_on_all_cores(tmp_path):
    f = tmp_path / "sw.yaml"
    f.write_text("base: smoke\nsweep:\n  duration: [0.2]\n  tc: [1.0, 2.0, 3.0]\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "sweep", str(f), "--out", str(out)],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    bags = sorted(out.glob("*/bag"))
    assert len(bags) == 3
    tcs = sorted(float(BagReader(b).metadata["rov_run"]["tc"]) for b in bags)
    assert tcs == [1.0, 2.0, 3.0]
    for b in bags:
        assert json.loads(BagReader(b).metadata["rov_run"]["node_stats_json"])["batch"]["exit"] == \
            "duration reached"


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_sweep_progress_bar_in_one_process(tmp_path, monkeypatch):
    """--jobs 1 runs in this process and still shows the bar: runs done,
    steps per second, time left; then one line per run."""
    from rov_bringup.batch import driver as batch
    from rov_bringup.batch.driver import run_batch
    from rov_bringup.experiment.outcome import ProgressLine

    class EveryTick(ProgressLine):  # redraw at every report (the default waits 0.2 s)
        def __init__(self, stream, period=0.0):
            super().__init__(stream, 0.0)

    monkeypatch.setattr(batch, "ProgressLine", EveryTick)

    base = load_experiment("smoke")
    runs = [(f"p/tc={tc}", with_overrides(base, {"tc": tc, "duration": 2.0})) for tc in (1.0, 2.0)]
    term = _Terminal()
    res = run_batch(runs, tmp_path / "out", jobs=1, stream=term)
    assert [r.ok for r in res] == [True, True]
    text = term.getvalue()
    assert "\r[" in text and "runs 0/2" in text and "runs 1/2" in text
    assert "steps/s" in text and "s left" in text
    assert text.count("] ok: duration reached") == 2


def _joint_vec(m):
    return np.array(list(m.position) + list(m.effort))


@pytest.mark.slow
def test_graph_and_batch_agree_with_thrusters_and_sensing(tmp_path):
    """The realistic experiment (eight thrusters with lag and dead band, 50 Hz
    odometry with seeded noise and 20 ms latency, model error, current, waves)
    through the graph and the batch engine: every recorded topic agrees to 1e-9
    at every stamp, and the realised wrench is B times the thrusters' forces,
    each inside its limits."""
    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    runs = {}
    for engine in ("graph", "batch"):
        out = tmp_path / engine
        r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "realistic",
                            "--duration", "0.5", "--engine", engine, "--out", str(out)],
                           capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[engine] = out / "bag"
    for topic, vec in (("/rov/odom", _odom_vec), ("/rov/reference", _ref_vec),
                       ("/rov/cmd_wrench", _wrench_vec), ("/rov/applied_wrench", _wrench_vec),
                       ("/rov/ground_truth", _odom_vec),
                       ("/rov/thrusters", _joint_vec)):
        g, b = _series(runs["graph"], topic), _series(runs["batch"], topic)
        n = 25 if topic in ("/rov/applied_wrench", "/rov/thrusters") else 26
        assert len(b) == n and set(b) <= set(g), (topic, len(g), len(b))
        worst = max(np.max(np.abs(vec(g[k]) - vec(b[k]))) for k in b)
        assert worst <= 1e-9, (topic, worst)
    model = ThrusterModel(load_vehicle(), voltage=16.0)
    thr, app = _series(runs["batch"], "/rov/thrusters"), _series(runs["batch"], "/rov/applied_wrench")
    for k, m in thr.items():
        f = np.array(m.effort)
        assert np.all(f >= model.f_min - 1e-12) and np.all(f <= model.f_max + 1e-12)
        np.testing.assert_allclose(model.B @ f, _wrench_vec(app[k]), rtol=0, atol=1e-9)
    # the odometry carries noise (not the plant's exact state): seeded, so equal above
    od = _series(runs["batch"], "/rov/odom")
    z = np.array([_odom_vec(m)[2] for m in od.values()])
    assert np.std(np.diff(z)) > 1e-4


@pytest.mark.slow
def test_graph_and_batch_agree_on_the_arrival_timing(tmp_path):
    """realistic at 10 Hz / 150 ms with sensing.timing 'arrival' (each sample taken
    so that it arrives at a control step) from a YAML file: the graph's
    simulator node and the batch engine publish the same odometry and commands
    at every stamp (1e-9), and that odometry is not the grid timing's (the node
    took the field: a sample 150 ms old, not 200 ms)."""
    import yaml
    base = load_experiment("realistic")
    runs = {}
    for engine, timing in (("graph", "arrival"), ("batch", "arrival"), ("batch", "grid")):
        exp = dict(base, name=f"r10_{timing}", control_period=0.1, duration=1.0,
                   sensing=dict(base["sensing"], rate_hz=10.0, latency=0.15, timing=timing))
        f = tmp_path / f"{engine}_{timing}.yaml"
        f.write_text(yaml.safe_dump(exp, sort_keys=False))
        out = tmp_path / f"{engine}_{timing}"
        r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", str(f),
                            "--engine", engine, "--out", str(out)],
                           capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[engine, timing] = out / "bag"
    for topic, vec in (("/rov/odom", _odom_vec), ("/rov/cmd_wrench", _wrench_vec),
                       ("/rov/ground_truth", _odom_vec)):
        g, b = _series(runs["graph", "arrival"], topic), _series(runs["batch", "arrival"], topic)
        assert len(b) == 11 and set(b) <= set(g), (topic, len(g), len(b))
        worst = max(np.max(np.abs(vec(g[k]) - vec(b[k]))) for k in b)
        assert worst <= 1e-9, (topic, worst)
    a, gr = _series(runs["batch", "arrival"], "/rov/odom"), _series(runs["batch", "grid"], "/rov/odom")
    late = [k for k in a if k in gr][3:]   # from 0.3 s: both past their first sample
    assert late and all(np.max(np.abs(_odom_vec(a[k]) - _odom_vec(gr[k]))) > 1e-6 for k in late)


def test_a_run_too_long_for_memory_is_refused_before_anything_starts(tmp_path):
    """A valid but absurd duration (1e6 s at 1 kHz: a billion steps, whose rows
    for the metrics would need ~610 GiB) ended in numpy's MemoryError
    traceback; now one line naming the fields, exit 2, no folder made."""
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke",
                        "--engine", "batch", "--duration", "1e6", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "duration 1e+06 s at control_period 0.001 s" in lines[0]
    assert "1,000,000,000 steps in memory" in lines[0] and "GiB" in lines[0]
    assert not (tmp_path / "r").exists()


def test_memory_check_follows_the_machine_and_the_run():
    from rov_bringup.batch import run as batch
    e = load_experiment("smoke")
    gib = 2 ** 30
    long = with_overrides(e, {"duration": 3600.0})   # 3.6 M steps, ~2.4 GB of rows
    batch._check_memory([("a", long)], physical=64 * gib)           # fits a large machine
    with pytest.raises(ExperimentError) as exc:
        batch._check_memory([("ok", e), ("a", long)], physical=4 * gib)
    msg = str(exc.value)
    assert msg.startswith("a: duration 3600 s at control_period 0.001 s") and "4.0 GiB" in msg
    most = float(msg.split("at most about ")[1].split(" s")[0].replace(",", ""))
    assert 3000 < most < 3500    # half of 4 GiB at 658 B a step of 1 ms: ~3,260 s
    slow = with_overrides(long, {"control_period": 0.02})             # 20 x fewer rows
    batch._check_memory([("a", slow)], physical=4 * gib)
