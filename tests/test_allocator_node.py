"""allocator_node as a process in its own ROS domain: forces and PWM for known
wrenches, FLU conversion, rejection of non-finite wrenches."""
from __future__ import annotations

import json
import threading

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from conftest import stop_spinning, wait_for
from rov_control.messages import wrench_to_msg
from rov_description import frames, load_vehicle
from rov_description.thrusters import ThrusterModel

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
TAU = np.array([20.0, -10.0, 30.0, 2.0, -1.5, 0.8])


class Peer:
    """Publishes wrenches; collects the node's two outputs by stamp."""

    def __init__(self, ctx):
        self.node = rclpy.create_node("alloc_peer", context=ctx)
        self.pub = self.node.create_publisher(WrenchStamped, "/rov/cmd_wrench", QOS)
        self.lock = threading.Lock()
        self.forces, self.pwms = {}, {}
        self.node.create_subscription(JointState, "/rov/thrusters/command",
                                      lambda m: self._got(self.forces, m), QOS)
        self.node.create_subscription(JointState, "/rov/thrusters/pwm",
                                      lambda m: self._got(self.pwms, m), QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self.ex.spin, daemon=True)
        self.thread.start()

    def _got(self, d, m):
        with self.lock:
            d[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m

    def matched(self):
        return (self.pub.get_subscription_count() >= 1
                and self.node.count_publishers("/rov/thrusters/command") >= 1
                and self.node.count_publishers("/rov/thrusters/pwm") >= 1)

    def both(self, stamp):
        with self.lock:
            return stamp in self.forces and stamp in self.pwms

    def close(self):
        stop_spinning(self.ex, [self.thread], self.node)


def test_forces_and_pwm_for_known_wrenches(procs, rclpy_context, tmp_path):
    stats = tmp_path / "alloc.json"
    p = procs.python("rov_control.allocator_node", "--ros-args", "-p", "voltage:=12.0",
                     "-p", f"stats_file:={stats}")
    peer = Peer(rclpy_context)
    try:
        assert wait_for(peer.matched, timeout=30), "allocator_node did not come up"
        model = ThrusterModel(load_vehicle(), voltage=12.0)
        big = np.array([500.0, 0, 0, 0, 0, 0])   # beyond the thrusters: saturated
        flu = frames.wrench_from_frd(TAU, "flu")
        cases = [(1_000, TAU, "base_link_frd"), (2_000, big, "base_link_frd"), (3_000, flu, "base_link")]
        peer.pub.publish(wrench_to_msg(500, [0, 0, float("nan"), 0, 0, 0], "base_link_frd"))
        for stamp, tau, fid in cases:
            peer.pub.publish(wrench_to_msg(stamp, tau, fid))
        assert wait_for(lambda: all(peer.both(s) for s, _, _ in cases), timeout=20)
        for stamp, tau, fid in cases:
            mf, mp = peer.forces[stamp], peer.pwms[stamp]
            assert list(mf.name) == list(mp.name) == [f"t{i}" for i in range(1, 9)]
            assert mf.header.frame_id == mp.header.frame_id == "base_link_frd"
            f = np.array(mf.effort)
            tau_frd = frames.wrench_to_frd(tau, frames.body_convention(fid))
            np.testing.assert_allclose(f, model.alloc(tau_frd), rtol=0, atol=1e-12)
            assert np.all(f >= -29.0) and np.all(f <= 35.0)
            np.testing.assert_allclose(np.array(mp.position), model.pwm(f), rtol=0, atol=1e-9)
            assert np.all((np.array(mp.position) >= 1100) & (np.array(mp.position) <= 1900))
        # FRD and the same wrench in FLU give the same forces
        np.testing.assert_allclose(peer.forces[3_000].effort, peer.forces[1_000].effort, atol=1e-12)
        # the feasible one exactly, the saturated one at the limits
        np.testing.assert_allclose(model.B @ np.array(peer.forces[1_000].effort), TAU, atol=1e-9)
        fb = np.array(peer.forces[2_000].effort)
        np.testing.assert_allclose(fb[:4], [35.0, 35.0, -29.0, -29.0], atol=1e-9)
        pw = np.array(peer.pwms[2_000].position)
        np.testing.assert_allclose(pw[:4], [1900, 1900, 1100, 1100], atol=1e-9)
        assert 500 not in peer.forces and 500 not in peer.pwms   # NaN: no output
    finally:
        rc, out = procs.stop(p)
        peer.close()
    assert rc == 0, out
    s = json.loads(stats.read_text())
    assert s["rejected"] == {"non_finite": 1}
    assert s["received"]["/rov/cmd_wrench"] == 4
    assert s["published"] == {"/rov/thrusters/command": 3, "/rov/thrusters/pwm": 3}
    assert s["saturated"] >= 1


@pytest.mark.parametrize("args, words", [
    (["-p", "voltage:=30.0"], ["voltage", "[10.0, 20.0]"]),
    (["-p", "voltage:=16"], ["voltage", "16.0, not 16"]),
    (["-p", "vehicle:=nope"], ["vehicle", "nope"]),
])
def test_startup_errors_one_line(procs, args, words):
    p = procs.python("rov_control.allocator_node", "--ros-args", *args)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 2, out
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("allocator_node: error:"), out
    for w in words:
        assert w in out, out
