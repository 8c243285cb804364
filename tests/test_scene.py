"""/tf, /tf_static, /robot_description and the paths (rov_bringup.experiment.scene):
the TF tree has one parent per frame, a tf2-style lookup (the transforms composed
here, by hand) gives the odometry's pose in both conventions, the paths are rings
of poses sampled by stamp whose bytes an independent encoder (rosbags) gives
again, and a graph run publishes and records them."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
from rov_bringup.bag import BagReader, deserialize
from rov_bringup.experiment.scene import (PATH, PATH_PERIOD_NS, PATH_POSES, PATH_SAMPLE_NS,
                                         REFERENCE_PATH, ROBOT_DESCRIPTION, TF, TF_PERIOD_NS,
                                         TF_STATIC, PathRing, Scene, SceneRecorder,
                                         urdf_fixed_joints)
from rov_description.frames import euler_to_quat, quat_to_R


def _q(t):
    r = t.transform.rotation
    return np.array([r.w, r.x, r.y, r.z])


def _p(t):
    v = t.transform.translation
    return np.array([v.x, v.y, v.z])


class Tree:
    """A tf2 buffer's lookup for one instant: parent of each frame, the
    transform parent <- child (R, p); ``lookup(target, source)`` composes
    source -> common root -> target."""

    def __init__(self):
        self.edges = {}  # child -> (parent, R, p)

    def add(self, msg):
        for t in msg.transforms:
            child = t.child_frame_id
            old = self.edges.get(child)
            assert old is None or old[0] == t.header.frame_id, \
                f"{child} has two parents: {old[0]} and {t.header.frame_id}"
            self.edges[child] = (t.header.frame_id, quat_to_R(_q(t)), _p(t))

    def _to_root(self, frame):
        """(root, R, p): the pose of ``frame`` in the root frame."""
        R, p = np.eye(3), np.zeros(3)
        seen = set()
        while frame in self.edges:
            assert frame not in seen, f"a cycle through {frame}"
            seen.add(frame)
            parent, Re, pe = self.edges[frame]
            R, p = Re @ R, Re @ p + pe
            frame = parent
        return frame, R, p

    def lookup(self, target, source):
        """The pose of ``source`` in ``target`` (tf2's lookupTransform(target, source))."""
        rt, Rt, pt = self._to_root(target)
        rs, Rs, ps = self._to_root(source)
        assert rt == rs, f"{target} and {source} are not connected"
        return Rt.T @ Rs, Rt.T @ (ps - pt)


def _scene_tree(scene, pos, q):
    from std_msgs.msg import String
    tree = Tree()
    tree.add(deserialize("tf2_msgs/msg/TFMessage", scene.static_cdr(0)))
    tree.add(deserialize("tf2_msgs/msg/TFMessage", scene.tf_cdr(123, pos, q)))
    assert isinstance(deserialize("std_msgs/msg/String", scene.description_cdr()), String)
    return tree


def test_tree_lookups_give_the_pose_in_both_conventions():
    pos = np.array([20.0, 10.0, -10.0])
    q = euler_to_quat(math.radians(-10), math.radians(10), math.radians(10))
    tree = _scene_tree(Scene(), pos, q)
    # NED/FRD, Fossen's: the odometry's own numbers
    R, p = tree.lookup("odom_ned", "base_link_frd")
    np.testing.assert_allclose(R, quat_to_R(q), atol=1e-12)
    np.testing.assert_allclose(p, pos, atol=1e-12)
    # REP-105 ENU/FLU: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned
    R, p = tree.lookup("odom", "base_link")
    np.testing.assert_allclose(p, [pos[1], pos[0], -pos[2]], atol=1e-12)
    flip_world = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    np.testing.assert_allclose(R, flip_world @ quat_to_R(q) @ np.diag([1, -1, -1]), atol=1e-12)
    # the body twins differ by the fixed rotation by pi about x, at every pose
    R, p = tree.lookup("base_link", "base_link_frd")
    np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(p, 0.0, atol=1e-12)
    # a thruster of the URDF, in the world: its FRD position turned by the pose
    parent, child, xyz, _ = urdf_fixed_joints(Scene().urdf)[0]
    assert parent == "base_link_frd"
    R, p = tree.lookup("odom_ned", child)
    np.testing.assert_allclose(p, pos + quat_to_R(q) @ np.array(xyz), atol=1e-12)


def test_every_urdf_link_is_on_the_tree_once():
    import xml.etree.ElementTree as ET
    scene = Scene()
    tree = _scene_tree(scene, np.zeros(3), np.array([1.0, 0, 0, 0]))
    links = {e.get("name") for e in ET.fromstring(scene.urdf).findall("link")}
    for link in links:
        assert tree._to_root(link)[0] == "odom", link
    assert "base_link" not in links and "base_link_frd" in links


def test_tf_is_decimated_by_stamp_and_skips_bad_samples():
    from rov_description.cdr import Encoder
    enc = Encoder("odom_ned", "base_link_frd", ["x"], ["e.x"])
    scene = Scene()
    got = [scene.tf_from_odometry(enc.odometry(k * 1_000_000, [k, 0, 0], [1, 0, 0, 0], [0] * 6))
           for k in range(0, 100)]
    stamps = [g[0] for g in got if g is not None]
    assert stamps == list(range(0, 100 * 1_000_000, TF_PERIOD_NS))
    assert scene.tf_from_odometry(b"\x00\x01\x00\x00garbage") is None
    nan = enc.odometry(10**9, [math.nan, 0, 0], [1, 0, 0, 0], [0] * 6)
    assert scene.tf_from_odometry(nan) is None


def _rosbags_again(data: bytes, typ: str = "nav_msgs/msg/Path") -> bytes:
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    return bytes(ts.serialize_cdr(ts.deserialize_cdr(data, typ), typ))


def test_a_path_keeps_the_newest_poses_one_per_sample_span():
    ring = PathRing("odom_ned", size=5)
    for k in range(0, 1000):   # 1 kHz of stamps for 1 s: 10 samples, the last 5 kept
        ring.add(k * 1_000_000, [k, -k, 0.5], euler_to_quat(0.1, 0.2, k * 1e-3))
    assert [t for t, _ in ring.poses] == [k * PATH_SAMPLE_NS for k in range(5, 10)]
    assert not ring.add(10 * PATH_SAMPLE_NS, [math.nan, 0, 0], [1, 0, 0, 0])  # never a NaN
    data = ring.cdr(123_456_789)
    msg = deserialize("nav_msgs/msg/Path", data)
    assert msg.header.frame_id == "odom_ned" and len(msg.poses) == 5
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 123_456_789)
    p = msg.poses[-1]
    assert p.header.frame_id == "odom_ned" and p.header.stamp.nanosec == 900_000_000
    assert (p.pose.position.x, p.pose.position.y) == (900.0, -900.0)
    q = euler_to_quat(0.1, 0.2, 0.9)
    o = p.pose.orientation
    np.testing.assert_allclose([o.w, o.x, o.y, o.z], q, atol=1e-15)
    assert _rosbags_again(data) == data   # exact CDR, zeroed padding, any frame length
    for frame in ("x", "odom_ned_", "a_longer_frame_id"):
        r = PathRing(frame, size=3)
        for k in range(4):
            r.add(k * PATH_SAMPLE_NS, [k, 0, 0], [1, 0, 0, 0])
        assert _rosbags_again(r.cdr(1)) == r.cdr(1), frame
    assert _rosbags_again(PathRing("odom_ned").cdr(0)) == PathRing("odom_ned").cdr(0)
    assert PATH_POSES == PathRing("odom_ned").poses.maxlen


def test_the_recorder_sends_each_path_once_per_period_and_at_finish():
    from rov_description.cdr import Encoder
    from rov_control.controllers.base import Reference
    enc = Encoder("odom_ned", "base_link_frd", ["x", "y", "z", "roll", "pitch", "yaw"], ["e.x"])
    sent = []
    rec = SceneRecorder(tap=lambda topic, typ, data: sent.append((topic, data)))
    rec.start(0)
    n = 2500   # 2.5 s at 1 kHz
    for k in range(n):
        t = k * 1_000_000
        rec.odometry(enc.odometry(t, [k * 1e-3, 0, 1], [1, 0, 0, 0], [0] * 6))
        rec.reference(enc.reference(t, Reference([0, k * 1e-3, 2, 0, 0, 0.5], [0] * 6, [0] * 6)))
    rec.finish()
    for topic in (PATH, REFERENCE_PATH):
        msgs = [deserialize("nav_msgs/msg/Path", d) for t, d in sent if t == topic]
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
        # one per PATH_PERIOD_NS of stamps, and the last with the newest pose
        assert stamps == [0, PATH_PERIOD_NS, 2 * PATH_PERIOD_NS, 24 * PATH_SAMPLE_NS], stamps
        last = msgs[-1]
        assert len(last.poses) == 25 and last.header.frame_id == "odom_ned"
        got = [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in last.poses]
        if topic == PATH:
            assert got == [(k * 100 * 1e-3, 0.0, 1.0) for k in range(25)]
        else:
            assert got == [(0.0, k * 100 * 1e-3, 2.0) for k in range(25)]
            o = last.poses[0].pose.orientation
            np.testing.assert_allclose([o.w, o.x, o.y, o.z], euler_to_quat(0, 0, 0.5),
                                       atol=1e-15)
    assert rec.counts[PATH] == rec.counts[REFERENCE_PATH] == 4
    rec.finish()   # nothing new: nothing sent again
    assert rec.counts[PATH] == 4


def test_graph_run_records_tf_static_and_description(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration",
                        "0.3", "--out", str(out)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    with BagReader(out / "bag") as b:
        topics = b.topics
        assert topics[TF].type == topics[TF_STATIC].type == "tf2_msgs/msg/TFMessage"
        assert topics[TF_STATIC].qos[0]["durability"] == "transient_local"
        assert topics[ROBOT_DESCRIPTION].qos[0]["durability"] == "transient_local"
        assert topics[TF].type_hash == \
            "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
        odom = {}
        tree = Tree()
        tfs = []
        for topic, log, _, data in b.messages(["/rov/odom", TF, TF_STATIC, ROBOT_DESCRIPTION]):
            if topic == "/rov/odom":
                odom[log] = deserialize("nav_msgs/msg/Odometry", data)
            elif topic == TF_STATIC:
                tree.add(deserialize("tf2_msgs/msg/TFMessage", data))
            elif topic == ROBOT_DESCRIPTION:
                assert "<robot" in deserialize("std_msgs/msg/String", data).data
            else:
                tfs.append((log, deserialize("tf2_msgs/msg/TFMessage", data)))
    assert topics[TF_STATIC].count == topics[ROBOT_DESCRIPTION].count == 1
    assert len(tfs) == math.floor(0.3e9 / TF_PERIOD_NS) + 1, len(tfs)
    _check_paths_against_the_bag(out / "bag")
    for log, msg in tfs:
        tree.add(msg)
        o = odom[log].pose.pose
        R, p = tree.lookup("odom_ned", "base_link_frd")
        np.testing.assert_allclose(p, [o.position.x, o.position.y, o.position.z], atol=1e-12)
        q = [o.orientation.w, o.orientation.x, o.orientation.y, o.orientation.z]
        np.testing.assert_allclose(R, quat_to_R(q), atol=1e-12)


def _check_paths_against_the_bag(bag):
    """The bag's last /rov/path holds the odometry's pose at every sample stamp,
    its last /rov/reference_path the reference's eta_d there; both latched."""
    from rov_control.messages import odometry_from_cdr, reference_from_cdr
    with BagReader(bag) as b:
        for topic in (PATH, REFERENCE_PATH):
            assert b.topics[topic].type == "nav_msgs/msg/Path"
            assert b.topics[topic].qos[0]["durability"] == "transient_local"
        src = {"/rov/odom": {}, "/rov/reference": {}}
        last = {}
        for topic, log, _, data in b.messages(["/rov/odom", "/rov/reference", PATH,
                                               REFERENCE_PATH]):
            if topic in src:
                src[topic][log] = data
            else:
                last[topic] = deserialize("nav_msgs/msg/Path", data)
    for topic, source in ((PATH, "/rov/odom"), (REFERENCE_PATH, "/rov/reference")):
        poses = last[topic].poses
        stamps = [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec for p in poses]
        assert stamps == list(range(0, max(src[source]) + 1, PATH_SAMPLE_NS)), (topic, stamps)
        for st, p in zip(stamps, poses):
            if topic == PATH:
                want = odometry_from_cdr(src[source][st])[1]
            else:
                want = reference_from_cdr(src[source][st])[1][:3]
            np.testing.assert_allclose([p.pose.position.x, p.pose.position.y,
                                        p.pose.position.z], want, atol=1e-12)


def test_a_users_node_on_domain_sees_tf_and_description(tmp_path):
    """``run --domain N``: a user's own rclpy node on N (started before the run)
    gets the latched URDF and static transforms and the vehicle's /tf; the run
    prints the domain at the start."""
    import time

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from nav_msgs.msg import Path as PathMsg
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    from rov_bringup.graph.domains import claim_domain, graph_env

    with claim_domain() as c:   # a free id, released for the run to take (claim_exact)
        domain = c.domain_id
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("a_users_node", context=ctx)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    got = {"tf": [], "static": [], "urdf": [], PATH: [], REFERENCE_PATH: []}
    node.create_subscription(TFMessage, TF, got["tf"].append, 100)
    for topic in (PATH, REFERENCE_PATH):
        node.create_subscription(PathMsg, topic, got[topic].append, latched)
    node.create_subscription(TFMessage, TF_STATIC, got["static"].append, latched)
    node.create_subscription(String, ROBOT_DESCRIPTION, got["urdf"].append, latched)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke",
                            "--duration", "3", "--domain", str(domain), "--out", str(out)],
                           env=graph_env(domain), stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 240
        while run.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.05)
        output = run.communicate(timeout=30)[0]
    finally:
        if run.poll() is None:
            run.kill()
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert run.returncode == 0, output
    assert f"ROS 2 graph on ROS_DOMAIN_ID={domain} (shared (--domain))" in output, output
    assert got["urdf"] and "<robot" in got["urdf"][0].data
    frames = {(t.header.frame_id, t.child_frame_id) for m in got["static"] for t in m.transforms}
    assert ("odom", "odom_ned") in frames
    assert len(got["tf"]) >= 10, len(got["tf"])
    pairs = [(t.header.frame_id, t.child_frame_id) for t in got["tf"][-1].transforms]
    assert pairs == [("odom_ned", "base_link_frd"), ("odom", "base_link")]
    # the paths: one per second of stamps and the last at the end, in a frame /tf_static has
    for topic in (PATH, REFERENCE_PATH):
        assert len(got[topic]) >= 3, (topic, len(got[topic]))
        last = got[topic][-1]
        assert last.header.frame_id == "odom_ned" and ("odom", "odom_ned") in frames
        assert len(last.poses) == 30 + 1, len(last.poses)   # 3 s at 10 Hz, both ends


def test_domain_refused_outside_range_and_with_the_batch_engine(tmp_path):
    main = [sys.executable, "-m", "rov_bringup.commands.main"]
    for args, words in ((["run", "smoke", "--domain", "102"], ["--domain", "0..101"]),
                        (["run", "smoke", "--domain", "x"], ["--domain", "0..101"]),
                        (["run", "smoke", "--engine", "batch", "--domain", "5"],
                         ["--domain", "batch engine"]),
                        (["suite", "C", "--jobs", "2", "--domain", "5"], ["--jobs 2", "--jobs 1"])):
        out = tmp_path / "out"
        r = subprocess.run(main + args + ["--out", str(out)], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) <= 2, r.stderr  # argparse: usage + the line
        for w in words:
            assert w in r.stderr, r.stderr
        assert not out.exists()
