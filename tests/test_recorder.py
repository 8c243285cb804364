"""The recorder in a real graph: a publisher process publishes N messages on
three topics; the Recorder, in this process's own context and node, records
every one of them into a bag that the independent reader opens."""
from __future__ import annotations

import threading
import time

import pytest
from conftest import wait_for

from rov_bringup.bag import BagReader, BagWriter, deserialize
from rov_bringup.graph.recorder import Recorder, recorder_qos

N = 300
TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/rov/odom": "nav_msgs/msg/Odometry",
    "/rov/controller/state": "sensor_msgs/msg/JointState",
}

PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

n = int(sys.argv[1])
rclpy.init()
node = Node("test_publisher")
# reliable like the graph's publishers (docs/architecture.md); the history is
# as deep as the test is long, so nothing the publisher sent can be dropped
# on its side before delivery: any loss would be the recorder's
q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=n,
               reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
pubs = {"/clock": node.create_publisher(Clock, "/clock", q),
        "/rov/odom": node.create_publisher(Odometry, "/rov/odom", q),
        "/rov/controller/state": node.create_publisher(JointState, "/rov/controller/state", q)}
deadline = time.monotonic() + 20
while any(p.get_subscription_count() == 0 for p in pubs.values()):
    if time.monotonic() > deadline:
        print("NO SUBSCRIBER", flush=True)
        sys.exit(2)
    time.sleep(0.02)
sent = {t: 0 for t in pubs}
for i in range(n):
    t_ns = 10**9 + i * 10**6                       # sim time 1.000 s + i ms
    c = Clock()
    c.clock.sec, c.clock.nanosec = divmod(t_ns, 10**9)
    pubs["/clock"].publish(c); sent["/clock"] += 1
    o = Odometry()
    o.header.stamp, o.header.frame_id, o.child_frame_id = c.clock, "odom_ned", "base_link_frd"
    o.pose.pose.position.x = float(i)
    pubs["/rov/odom"].publish(o); sent["/rov/odom"] += 1
    s = JointState()
    s.header.stamp = c.clock
    s.name = ["e.x", "phase"]
    s.position = [-float(i), float(i % 2)]
    pubs["/rov/controller/state"].publish(s); sent["/rov/controller/state"] += 1
print("PUBLISHED", " ".join(f"{t}={k}" for t, k in sent.items()), flush=True)
while True:
    time.sleep(0.1)
'''


@pytest.fixture
def recorder_node(rclpy_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    node = Node("recorder", context=rclpy_context,
                parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    yield node, ex
    ex.remove_node(node)
    node.destroy_node()
    ex.shutdown()


def test_recorder_records_every_published_message(tmp_path, recorder_node, procs):
    import sys
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    node, ex = recorder_node
    bag = tmp_path / "recorded"
    writer = BagWriter(bag, chunk_size=16384)
    rec = Recorder(node, writer, TOPICS)
    try:
        pub = procs.start([sys.executable, "-u", "-c", PUBLISHER, str(N)])
        t0_wall = time.time_ns()

        def all_in():
            ex.spin_once(timeout_sec=0.05)
            return all(c == N for c in rec.counts.values())
        assert wait_for(all_in, timeout=40.0, period=0.0), rec.counts
        for _ in range(5):  # anything beyond N would show up now
            ex.spin_once(timeout_sec=0.05)
    finally:
        rec.stop()
        writer.close()
    code, out = procs.stop(pub)
    line = next(x for x in out.splitlines() if x.startswith("PUBLISHED"))
    published = dict(kv.split("=") for kv in line.split()[1:])
    # published == recorded, per topic
    assert {t: int(k) for t, k in published.items()} == rec.counts == {t: N for t in TOPICS}
    assert rec.dropped == {t: 0 for t in TOPICS}
    assert rec.last_clock_ns == 10**9 + (N - 1) * 10**6  # progress of sim time, for the launcher

    r = BagReader(bag)
    assert not r.truncated and r.notes == []
    assert {t: (i.type, i.count) for t, i in r.topics.items()} == {t: (ty, N) for t, ty in TOPICS.items()}
    for t, info in r.topics.items():
        (q,) = info.qos  # the one publisher's offered QoS, as discovered
        assert (q["reliability"], q["durability"], q["liveliness"]) == ("reliable", "volatile",
                                                                        "automatic")
    last_clock = 10**9 + (N - 1) * 10**6
    per_topic = {t: [] for t in TOPICS}
    for topic, log, pubt, data in r.messages():
        per_topic[topic].append((log, pubt, deserialize(TOPICS[topic], data)))
    for topic, rows in per_topic.items():
        logs = [x[0] for x in rows]
        # log time = the recorder's ROS clock (sim time from /clock), never ahead
        # of what was published, and monotonic per topic
        assert all(0 <= t <= last_clock for t in logs) and logs == sorted(logs)
        # sim time (from 1 s on), not wall time or 0. How far the last one lags the
        # last tick is not bounded by one tick: rclpy's time source takes /clock
        # through its own best-effort, depth-1 subscription, which under CPU load
        # lags the recorder's (measured: 0.13 s behind at the end of this run)
        assert logs[-1] >= 10**9
        # publish time = the publisher's source timestamp (wall clock)
        assert all(t0_wall - 60 * 10**9 < x[1] < time.time_ns() for x in rows)
    assert [m.pose.pose.position.x for _, _, m in per_topic["/rov/odom"]] == [float(i) for i in range(N)]
    assert [list(m.position) for _, _, m in per_topic["/rov/controller/state"]] == \
        [[-float(i), float(i % 2)] for i in range(N)]
    assert [m.clock.sec * 10**9 + m.clock.nanosec for _, _, m in per_topic["/clock"]] == \
        [10**9 + i * 10**6 for i in range(N)]

    # the independent reader: counts, and its strict CDR decoder on the recorded
    # wire bytes (exact CDR, unlike rclpy.serialize_message output, see test_bag)
    with Reader(bag) as rb:
        assert {c.topic: c.msgcount for c in rb.connections} == {t: N for t in TOPICS}
        store = get_typestore(Stores.EMPTY)
        for c in rb.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        xs = [store.deserialize_cdr(raw, c.msgtype).pose.pose.position.x
              for c, _, raw in rb.messages([c for c in rb.connections if c.topic == "/rov/odom"])]
        assert xs == [float(i) for i in range(N)]
        ps = [list(store.deserialize_cdr(raw, c.msgtype).position)
              for c, _, raw in rb.messages([c for c in rb.connections if c.topic == "/rov/controller/state"])]
        assert ps == [[-float(i), float(i % 2)] for i in range(N)]


def test_recorder_adds_silent_topics_at_stop_and_refuses_bad_topics(tmp_path, recorder_node):
    node, ex = recorder_node
    with pytest.raises(ValueError, match="'/x'.*nav_msgs/msg/Nope"):
        Recorder(node, BagWriter(tmp_path / "unused"), {"/x": "nav_msgs/msg/Nope"})
    with pytest.raises(ValueError, match="depth"):
        recorder_qos(0)
    writer = BagWriter(tmp_path / "silent")
    rec = Recorder(node, writer, {"/rov/odom": "nav_msgs/msg/Odometry"})
    ex.spin_once(timeout_sec=0.05)
    rec.stop()
    rec.stop()
    writer.close()
    r = BagReader(tmp_path / "silent")
    assert r.topics["/rov/odom"].count == 0 and r.topics["/rov/odom"].type == "nav_msgs/msg/Odometry"


def _late_graph(rec, after_s: float | None):
    """Make ``rec`` see no publisher of any topic until ``after_s`` wall s after
    its first question (None: never), as a loaded machine's graph cache does."""
    real, first = rec.offered_qos, []

    def offered(topic):
        now = time.monotonic()
        first.append(now)
        if after_s is None or now - first[0] < after_s:
            return []
        return real(topic)
    rec.offered_qos = offered


def _publish_odometry(node, n, period):
    from nav_msgs.msg import Odometry
    pub = node.create_publisher(Odometry, "/rov/odom", recorder_qos(100))
    assert wait_for(lambda: pub.get_subscription_count() > 0, timeout=20.0)
    for i in range(n):
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = 1, i * 1000
        o.header.frame_id, o.child_frame_id = "odom_ned", "base_link_frd"
        o.pose.pose.position.x = float(i)
        pub.publish(o)
        time.sleep(period)
    return pub


@pytest.mark.parametrize("drain", [True, False], ids=["drain_loop", "executor"])
def test_a_topic_whose_publisher_shows_late_gets_its_qos_and_every_sample(
        tmp_path, rclpy_context, drain):
    """Samples that arrive before their publisher is in the graph cache are held,
    not recorded without QoS: once the publisher shows (here 1.5 s after the
    first sample, longer than the 1 s the recorder used to wait) the topic is
    added with its offered QoS and every held sample is written, in order."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from rov_bringup.graph.recorder import DrainThread
    node = Node("late_qos", context=rclpy_context)
    writer = BagWriter(tmp_path / "late")
    rec = Recorder(node, writer, {"/rov/odom": "nav_msgs/msg/Odometry"}, times="stamp")
    _late_graph(rec, 1.5)
    stop = threading.Event()
    if drain:   # the launcher's loop: it asks again at each wake-up
        loop = DrainThread(rec)
    else:       # any executor: it asks again at each sample
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(node)

        def spin():
            while not stop.is_set():
                ex.spin_once(timeout_sec=0.05)
        spin = threading.Thread(target=spin, daemon=True)
        spin.start()
    try:
        _publish_odometry(node, 40, 0.05)   # 2 s of samples
        assert wait_for(lambda: rec.counts["/rov/odom"] == 40, timeout=20.0), \
            (rec.counts, {t: len(v) for t, v in rec.pending.items()})
    finally:
        if drain:
            loop.stop()
        else:
            stop.set()
            spin.join(timeout=10)
            ex.shutdown()
        rec.stop()
        writer.close()
        node.destroy_node()
    with BagReader(tmp_path / "late") as b:
        assert len(b.topics["/rov/odom"].qos) == 1, b.topics["/rov/odom"].qos
        (q,) = b.topics["/rov/odom"].qos
        assert (q["reliability"], q["durability"]) == ("reliable", "volatile")
        xs = [deserialize("nav_msgs/msg/Odometry", d).pose.pose.position.x
              for _, _, _, d in b.messages(["/rov/odom"])]
    assert xs == [float(i) for i in range(40)]
    assert rec.qos_wait["/rov/odom"] >= 1.5 and not rec.pending


def test_a_topic_whose_publisher_never_shows_is_kept_without_qos(tmp_path, rclpy_context,
                                                                monkeypatch):
    """Held at most QOS_WAIT s: then (and at stop) the samples are written
    without QoS rather than lost."""
    from rclpy.node import Node

    from rov_bringup.graph import recorder as recorder_mod
    monkeypatch.setattr(recorder_mod, "QOS_WAIT", 0.5)
    node = Node("never_qos", context=rclpy_context)
    writer = BagWriter(tmp_path / "never")
    rec = Recorder(node, writer, {"/rov/odom": "nav_msgs/msg/Odometry"}, times="stamp")
    _late_graph(rec, None)
    loop = recorder_mod.DrainThread(rec)
    try:
        _publish_odometry(node, 20, 0.05)
        assert wait_for(lambda: rec.counts["/rov/odom"] == 20, timeout=20.0), rec.counts
    finally:
        loop.stop()
        rec.stop()
        writer.close()
        node.destroy_node()
    assert rec.qos_wait["/rov/odom"] >= 0.5
    with BagReader(tmp_path / "never") as b:
        assert b.topics["/rov/odom"].qos == [] and b.topics["/rov/odom"].count == 20
