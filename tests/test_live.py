"""Live view in Foxglove: a client speaking the Foxglove WebSocket
protocol connects to ``--foxglove PORT`` of ``play`` and ``run``, subscribes,
and decodes live messages whose values equal the bag's at the same stamps."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rov_bringup.bag import BagReader, deserialize
from rov_bringup.live.bridge import layout_path, urdf_path
from rov_bringup.live.probe import Probe

TYPES = {"/rov/odom": "nav_msgs/msg/Odometry", "/rov/cmd_wrench": "geometry_msgs/msg/WrenchStamped",
         "/rov/controller/state": "sensor_msgs/msg/JointState",
         "/rov/reference": "trajectory_msgs/msg/JointTrajectory"}
RAW = tuple(TYPES)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _by_stamp(bag, topic):
    """stamp ns -> (bytes, message) of a stamped topic (first per stamp)."""
    out = {}
    with BagReader(bag) as b:
        typ = b.topics[topic].type
        for _, _, _, data in b.messages([topic]):
            m = deserialize(typ, data)
            st = m.header.stamp
            out.setdefault(st.sec * 10**9 + st.nanosec, (bytes(data), m))
    return out


def _pump_until(probe, topics, n, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not probe.closed and \
            min(len(probe.messages.get(t, [])) for t in topics) < n:
        probe.pump(0.2)


def _check_against_bag(probe, bag, min_count):
    for topic in RAW:
        got = probe.messages.get(topic, [])
        assert len(got) >= min_count, (topic, len(got))
        ref = _by_stamp(bag, topic)
        for log, payload in got:
            m = deserialize(TYPES[topic], payload)
            st = m.header.stamp
            assert st.sec * 10**9 + st.nanosec == log  # the channel's log time is the stamp
            assert payload == ref[log][0], topic  # the recorded bytes
            if topic == "/rov/odom":  # and the decoded values, field by field
                p, q = m.pose.pose.position, ref[log][1].pose.pose.position
                assert (p.x, p.y, p.z) == (q.x, q.y, q.z)
                assert m.pose.pose.orientation == ref[log][1].pose.pose.orientation
                assert m.twist == ref[log][1].twist
            elif topic == "/rov/cmd_wrench":
                assert m.wrench == ref[log][1].wrench


def _check_tf_against_odometry(probe, bag):
    """Each live /tf is the bag's odometry at its stamp, in both conventions."""
    ref = _by_stamp(bag, "/rov/odom")
    for log, payload in probe.messages["/tf"]:
        m = deserialize("tf2_msgs/msg/TFMessage", payload)
        ned, enu = m.transforms
        assert (ned.header.frame_id, ned.child_frame_id) == ("odom_ned", "base_link_frd")
        assert (enu.header.frame_id, enu.child_frame_id) == ("odom", "base_link")
        st = ned.header.stamp
        assert st.sec * 10**9 + st.nanosec == log
        p, t = ref[log][1].pose.pose.position, ned.transform.translation
        assert (t.x, t.y, t.z) == (p.x, p.y, p.z)
        assert (enu.transform.translation.x, enu.transform.translation.z) == (p.y, -p.z)


def _check_time(probe, bag):
    """The server advertises time and broadcasts the run's clock: the stamps
    of the bag (sim seconds from 0), not the wall clock."""
    assert "time" in probe.server_info["capabilities"], probe.server_info
    assert len(probe.times) >= 5, probe.times
    with BagReader(bag) as b:
        stamps = [log for _, log, _, _ in b.messages(["/rov/odom"])]
    assert all(min(stamps) <= t <= max(stamps) for t in probe.times), (probe.times[:5], stamps[:3])


def test_play_foxglove_serves_the_bags_messages(run_bag, ros_env):
    port = _free_port()
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "play", str(run_bag),
                          "--loop", "--rate", "0.5", "--foxglove", str(port)],
                         env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        probe = Probe(port, timeout=60)
        chans = probe.subscribe([*RAW, "/tf", "/rov/path", "/rov/reference_path",
                                 "/robot_description"], timeout=30)
        _pump_until(probe, RAW + ("/tf",), 25, timeout=60)
        _pump_until(probe, ("/rov/path", "/robot_description"), 1, timeout=10)  # resent every 2 s
        probe.close()
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 130, err
    assert probe.subprotocol in Probe.SUBPROTOCOLS
    assert probe.server_info["name"] == "rov_ptsmc"
    for t in RAW:
        assert (chans[t]["encoding"], chans[t]["schemaEncoding"]) == ("cdr", "ros2msg")
    assert chans["/rov/odom"]["schemaName"] == "nav_msgs/msg/Odometry"
    assert chans["/rov/odom"]["schema"].startswith("# This represents an estimate of a position")
    # the vehicle as the bag has it: its /tf and URDF, as ROS messages
    assert chans["/tf"]["schemaName"] == "tf2_msgs/msg/TFMessage"
    assert chans["/rov/path"]["schemaName"] == "nav_msgs/msg/Path"   # as recorded
    _check_against_bag(probe, run_bag, min_count=25)
    assert len(probe.messages["/tf"]) >= 5 and probe.messages["/rov/path"]
    _check_tf_against_odometry(probe, run_bag)
    (_, desc), *_ = probe.messages["/robot_description"]
    assert deserialize("std_msgs/msg/String", desc).data == urdf_path().read_text()
    _check_time(probe, run_bag)


def test_dds_bridge_subscribes_to_any_graph(run_bag, ros_env):
    """The bridge on its own (``python -m rov_bringup.live.server``, source dds): it
    subscribes to the graph of its ROS_DOMAIN_ID, here a bag being played."""
    port = _free_port()
    br = subprocess.Popen([sys.executable, "-m", "rov_bringup.live.server", "--port", str(port)],
                          env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          start_new_session=True)
    pl = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "play", str(run_bag),
                           "--loop", "--wait-for-subscribers", "--topics", *RAW],
                          env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          start_new_session=True)
    try:
        probe = Probe(port, timeout=60)
        probe.subscribe(list(RAW), timeout=30)
        _pump_until(probe, RAW, 25, timeout=60)  # discovery may take a while on a loaded machine
        probe.close()
    finally:
        outs = []
        for p in (pl, br):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
            try:
                outs.append(p.communicate(timeout=20))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                outs.append(p.communicate())
    assert br.returncode == 0 and pl.returncode == 130, outs
    _check_against_bag(probe, run_bag, min_count=25)


def test_run_foxglove_streams_the_live_graph(tmp_path):
    """A viewer that connects while the run goes gets live samples equal to the
    bag's at the same stamps. The run is long (30 s of sim time) and stopped with
    Ctrl-C once every topic has shown 5 samples, so a slow start of the viewer on
    a loaded machine cannot leave it with too few; the interrupted run's bag is
    finalised and holds every sample the viewer saw."""
    port = _free_port()
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration",
                          "30", "--out", str(out), "--foxglove", str(port)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        probe = Probe(port, timeout=90)
        probe.subscribe([*RAW, "/tf"], timeout=60)
        end = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < end and not probe.closed and \
                min(len(probe.messages.get(t, [])) for t in RAW) < 5:
            probe.pump(0.2)
        assert not probe.closed, ("the server closed the viewer's connection", probe.close_reason,
                                  {t: len(probe.messages.get(t, [])) for t in RAW})
        assert p.poll() is None, ("the run ended before the viewer saw 5 samples of each topic",
                                  {t: len(probe.messages.get(t, [])) for t in RAW},
                                  probe.closed, probe.close_reason, probe.channels,
                                  p.communicate()[0][-3000:])
        os.killpg(p.pid, signal.SIGINT)
        log, _ = p.communicate(timeout=60)
        probe.close()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 130, log
    # live samples of the run, equal to what its bag recorded at the same stamps
    _check_against_bag(probe, out / "bag", min_count=5)
    # the vehicle's transform live, and the run's clock
    assert probe.messages.get("/tf"), "no /tf live"
    _check_tf_against_odometry(probe, out / "bag")
    _check_time(probe, out / "bag")


@pytest.mark.slow
def test_a_ws_protocol_client_sees_time_and_the_vehicle_live(tmp_path):
    """@foxglove/ws-protocol 0.8.0's client (tests/js/check.mjs, over the ``ws``
    socket) connects to ``run --foxglove`` while the run goes: the server
    advertises ``time`` and sends the run's clock, and the client decodes the
    vehicle's /tf (equal to the bag's odometry at its stamp) and /rov/path."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import js_check
    js_check.js_dir()   # skips before anything starts when node or npm is absent
    port = _free_port()
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke",
                          "--duration", "30", "--out", str(out), "--foxglove", str(port)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        end = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < end:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        got = js_check.run_check(["live", f"ws://127.0.0.1:{port}", 60], timeout=90)
        assert p.poll() is None, "the run ended before the client had seen enough"
        os.killpg(p.pid, signal.SIGINT)
        log, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 130, log
    assert got["versions"]["@foxglove/ws-protocol"] == "0.8.0"
    assert got["subprotocol"] == "foxglove.sdk.v1"
    assert "time" in got["server_info"]["capabilities"], got["server_info"]
    times = [int(t) for t in got["times"]]
    ref = _by_stamp(out / "bag", "/rov/odom")
    assert len(times) >= 5 and times == sorted(times), times
    assert all(min(ref) <= t <= max(ref) for t in times), (times[:5], min(ref), max(ref))
    tfs = got["messages"]["/tf"]
    assert len(tfs) >= 5, len(tfs)
    for m in tfs:
        ned, enu = m["transforms"]
        assert (ned["parent"], ned["child"]) == ("odom_ned", "base_link_frd")
        assert (enu["parent"], enu["child"]) == ("odom", "base_link")
        q = ref[int(ned["stamp_ns"])][1].pose.pose.position
        assert ned["translation"] == [q.x, q.y, q.z]
        assert enu["translation"] == [q.y, q.x, -q.z]
    assert got["channels"]["/rov/path"]["schemaName"] == "nav_msgs/msg/Path"
    assert got["messages"]["/rov/path"][0]["frame"] == "odom_ned"


def test_run_foxglove_ends_with_the_run(tmp_path):
    """A run with --foxglove that reaches its duration exits 0, and its bridge
    goes with it (the test above stops its run with Ctrl-C)."""
    port = _free_port()
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration",
                        "0.3", "--out", str(tmp_path / "run"), "--foxglove", str(port)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "foxglove bridge listening on" in r.stdout + r.stderr, r.stdout + r.stderr
    assert (tmp_path / "run" / "bag" / "metadata.yaml").is_file()
    with socket.socket() as s:   # the bridge is gone with the run
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_foxglove_needs_the_graph_engine(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--engine",
                        "batch", "--foxglove", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip() == ("rov-bringup: error: --foxglove watches the ROS graph: "
                                "use --engine graph")
    assert not (tmp_path / "x").exists()


def _panels(node):
    """The panels of a current-format layout's content tree."""
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []):
        yield from _panels(item["content"])


def _fig_paths(plots):
    paths = [s["value"] for c in plots for s in c["paths"]]
    # Fig. 7: position tracking error e per DOF = controller state position[0..5]
    assert [f"/rov/controller/state.position[{i}]" for i in range(6)] == \
        [p for p in paths if p.startswith("/rov/controller/state")]
    # Fig. 8: the control inputs tau = the wrench's force and torque
    assert [f"/rov/cmd_wrench.wrench.{a}.{c}" for a in ("force", "torque") for c in "xyz"] == \
        [p for p in paths if p.startswith("/rov/cmd_wrench")]
    assert all(s["timestampMethod"] == "headerStamp" for c in plots for s in c["paths"])


def test_layouts_have_the_scene_and_the_fig7_fig8_plots():
    """The Foxglove layout (current format, foxglove-sdk's layout API) and the
    Lichtblick one (configById, lichtblickPanelTitle) hold the same panels with
    titles; the 3-D panel follows the vehicle from /tf in ``odom`` with the URDF
    from /robot_description; both files are what live/layouts.py writes."""
    from rov_bringup.live import layouts
    from rov_control.messages import STATE_NAMES

    assert layout_path() == layouts.foxglove_path()
    fox = json.loads(layouts.foxglove_path().read_text())
    assert fox["version"] == 1
    panels = list(_panels(fox["content"]))
    assert [p["panelType"] for p in panels] == ["ThreeDee"] + ["Plot"] * 4
    assert all(p.get("title") for p in panels)
    scene = panels[0]["config"]
    assert scene["fixedFrame"] == "odom" and scene["layers"]["urdf"]["topic"] == "/robot_description"
    _fig_paths([p["config"] for p in panels[1:]])
    lb = json.loads(layouts.lichtblick_path().read_text())
    cfg = lb["configById"]
    assert [k.split("!")[0] for k in cfg] == ["3D"] + ["Plot"] * 4
    assert all(c["lichtblickPanelTitle"] for c in cfg.values())
    assert [c["lichtblickPanelTitle"] for c in cfg.values()] == [p["title"] for p in panels]
    assert cfg["3D!scene"]["layers"]["urdf"]["topic"] == "/robot_description"
    _fig_paths([c for k, c in cfg.items() if k.startswith("Plot!")])
    assert layouts.foxglove_path().read_text() == layouts.foxglove_layout()
    assert layouts.lichtblick_path().read_text() == layouts.lichtblick_layout()
    assert list(STATE_NAMES[:6]) == ["e.x", "e.y", "e.z", "e.roll", "e.pitch", "e.yaw"]


@pytest.mark.parametrize("cmd", ["run", "play"])
def test_port_in_use_is_one_line_exit_2(tmp_path, run_bag, cmd):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        args = (["run", "smoke", "--duration", "0.1", "--out", str(tmp_path / "r")] if cmd == "run"
                else ["play", str(run_bag)])
        r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", *args, "--foxglove",
                            str(port)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"rov-bringup: error: --foxglove {port}: "), r.stderr
    assert not (tmp_path / "r").exists()
