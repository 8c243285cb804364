"""trajectory_node: publishes the reference eta_d, eta_d_dot, eta_d_ddot.

``ros2 run rov_control trajectory_node --ros-args -p trajectory:=spiral36``

Lockstep (default): one sample per ``/clock`` tick, stamped with that sim
time, so the controller gets the reference for exactly the odometry's time.
Real time: a wall-clock timer at ``rate`` Hz. Message layout: docs/interfaces.md.
"""
from __future__ import annotations

import json
import sys

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from rov_description import contract
from rov_description.ros_params import topic_qos, undeclared_overrides

from .controllers.base import ControllerConfigError
from .executors import run_node
from .messages import MessageError, clock_from_cdr, run_encoder
from .reference import TRAJECTORIES, make_trajectory
from .rosparams import declare_plugin_params

QOS = topic_qos()  # every topic of the node, as the contract says


def _desc(text, read_only=False):
    return ParameterDescriptor(description=text, read_only=read_only)


class StartupError(RuntimeError):
    pass


class TrajectoryNode(Node):
    def __init__(self, **kw):
        super().__init__("trajectory_node", **kw)
        dp = self.declare_parameter
        name = dp("trajectory", "spiral36", _desc(
            "reference: " + ", ".join(TRAJECTORIES), read_only=True)).value
        self.lockstep = dp("lockstep", True, _desc(
            "true: one sample per /clock tick; false: wall-clock timer at 'rate'", read_only=True)).value
        rate = dp("rate", 50.0, _desc("Hz, publication rate in real-time mode", read_only=True)).value
        self.period_ns = int(round(dp("period", 0.0, _desc(
            "s, lockstep: the control period; with lookahead > 0 the samples for the next "
            "ticks are published ahead (0 = learn it from consecutive /clock ticks)",
            read_only=True)).value * 1e9))
        self.lookahead = dp("lookahead", 1, _desc(
            "lockstep: also publish the samples of this many following ticks, so the "
            "reference is waiting when the odometry arrives (takes this node off the "
            "critical path of the lockstep loop)", read_only=True)).value
        self.min_subscribers = dp("min_subscribers", 0, _desc(
            "lockstep: answer no /clock tick before the reference publisher has this many "
            "matched subscribers (e.g. the controller and a recorder); a tick left "
            "unanswered is answered when the simulator publishes it again", read_only=True)).value
        self.frame_id = dp("frame_id", contract.WORLD_FRAME, _desc("world frame of eta_d", read_only=True)).value
        topic = dp("topic", contract.REFERENCE, _desc("reference topic", read_only=True)).value
        self.stats_file = dp("stats_file", "", _desc("write counts here (JSON) on exit", read_only=True)).value
        if name not in TRAJECTORIES:
            raise StartupError(f"parameter 'trajectory': unknown trajectory {name!r} "
                               f"(available: {', '.join(TRAJECTORIES)})")
        if not rate > 0:
            raise StartupError(f"parameter 'rate' must be > 0 Hz, got {rate}")
        if self.period_ns < 0 or not 0 <= self.lookahead <= 100:
            raise StartupError("parameter 'period' must be >= 0 s and 'lookahead' in 0..100")
        if not 0 <= self.min_subscribers <= 1000:
            raise StartupError(f"parameter 'min_subscribers' must be in 0..1000, got "
                               f"{self.min_subscribers}")
        cls = TRAJECTORIES[name]
        try:
            values = declare_plugin_params(self, name, cls.PARAMS, {})
            self.traj = make_trajectory(name, values)
        except (ControllerConfigError, ValueError) as exc:
            raise StartupError(f"trajectory '{name}': {exc}") from None
        self.prefix = name
        self.add_on_set_parameters_callback(self._on_set)
        self.pub = self.create_publisher(JointTrajectory, topic, QOS)
        self.topic = topic
        self.last_tick_ns = None   # lockstep: the latest /clock tick
        self.last_sent_ns = -1     # lockstep: the latest stamp published
        self.published = {topic: 0}
        self.received = {contract.CLOCK: 0}
        if self.lockstep:
            # raw CDR in and out (rov_description.cdr says why)
            self.create_subscription(Clock, contract.CLOCK, self._on_clock, QOS, raw=True)
        else:
            self.create_timer(1.0 / rate, self._on_timer)
        self.get_logger().info(f"trajectory '{name}' on {topic} ({'lockstep' if self.lockstep else f'{rate} Hz'})")
        for w in undeclared_overrides(self):
            self.get_logger().warn(w)

    def _on_set(self, params):
        changes = {p.name[len(self.prefix) + 1:]: p.value for p in params
                   if p.name.startswith(self.prefix + ".")}
        if changes:
            try:
                self.traj = make_trajectory(self.prefix, {**self.traj.params, **changes})
            except (ControllerConfigError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def publish_at(self, t_ns: int):
        r = self.traj.sample(t_ns * 1e-9)
        self.pub.publish(run_encoder(self.frame_id).reference(t_ns, r))
        self.published[self.topic] += 1

    def _on_clock(self, data: bytes):
        """One sample per tick, stamped with the tick's time; plus the next
        ``lookahead`` ticks ahead when the period is known. A re-published tick
        (the simulator waiting for a command) is not answered twice."""
        self.received[contract.CLOCK] += 1
        try:
            t = clock_from_cdr(data)
        except MessageError as exc:
            self.get_logger().warn(f"/clock sample ignored: {exc}", throttle_duration_sec=2.0)
            return
        if self.period_ns <= 0 and self.last_tick_ns is not None and t > self.last_tick_ns:
            self.period_ns = t - self.last_tick_ns
        self.last_tick_ns = t
        if self.pub.get_subscription_count() < self.min_subscribers:
            return  # not everyone would get it: wait for the tick's re-publication
        if t > self.last_sent_ns:
            self.publish_at(t)
            self.last_sent_ns = t
        if self.period_ns > 0:
            for j in range(1, self.lookahead + 1):
                tj = t + j * self.period_ns
                if tj > self.last_sent_ns:
                    self.publish_at(tj)
                    self.last_sent_ns = tj

    def _on_timer(self):
        self.publish_at(self.get_clock().now().nanoseconds)

    def write_stats(self, exit_reason):
        if self.stats_file:
            with open(self.stats_file, "w") as fh:
                json.dump({"node": "trajectory_node", "published": self.published,
                           "received": self.received, "rejected": {}, "exit": exit_reason}, fh)


def main(argv=None):
    return run_node(TrajectoryNode, StartupError, "trajectory_node", argv)


if __name__ == "__main__":
    sys.exit(main())
