"""controller_node: runs one controller plugin between odometry and the wrench.

``ros2 run rov_control controller_node --ros-args -p controller:=ptnftsmc``

Subscribes odometry (``/rov/odom``) and the reference (``/rov/reference``),
publishes the body wrench (``/rov/cmd_wrench``, in the odometry's body frame)
and the controller's internals (``/rov/controller/state``). The plugin is
chosen by name (entry-point group ``rov_control.controllers``, the Nav2
controller-server pattern); every gain is the ROS parameter
``<controller>.<gain>``. Topics, frames, QoS and timeouts: docs/interfaces.md.
"""
from __future__ import annotations

import json
import sys

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from rov_description import contract, frames
from rov_description.contract import BODY_FRAME
from rov_description.model import VehicleModel
from rov_description.ros_params import topic_qos, undeclared_overrides
from rov_description.vehicle import VehicleError, load_vehicle

from .controllers import available_controllers, default_params, load_controller
from .controllers.base import ControllerConfigError, Reference
from .executors import run_node
from .core import ControllerCore
from .messages import (FrameError, MessageError, NonFiniteError, odometry_from_cdr,
                       reference_from_cdr, run_encoder)
from .rosparams import declare_plugin_params

QOS = topic_qos()  # every topic of the node, as the contract says


class StartupError(RuntimeError):
    """The node cannot start: the message says which parameter and why."""


def _desc(text, read_only=False):
    return ParameterDescriptor(description=text, read_only=read_only)


class ControllerNode(Node):
    def __init__(self, **kw):
        super().__init__("controller_node", **kw)
        dp = self.declare_parameter
        name = dp("controller", "ptnftsmc", _desc(
            "controller plugin, by entry-point name: " + ", ".join(available_controllers()),
            read_only=True)).value
        vehicle = dp("vehicle", "bluerov2_heavy", _desc(
            "nominal vehicle model (shipped name or YAML path)", read_only=True)).value
        self.lockstep = dp("lockstep", True, _desc(
            "true: compute once per odometry stamp with the reference for exactly that stamp; "
            "false: real time, latest reference", read_only=True)).value
        timeout_desc = _desc("s; real time: odometry or reference older than this -> zero "
                             "wrench (node clock) [0.001, 3600]")
        # the range is on the descriptor, so rclpy enforces it at start-up and at every set
        timeout_desc.floating_point_range = [FloatingPointRange(from_value=1e-3, to_value=3600.0,
                                                                step=0.0)]
        try:
            self.timeout = dp("timeout", 0.5, timeout_desc).value
        except Exception as exc:  # out of range or not a float, from the command line / file
            raise StartupError(f"parameter 'timeout': {exc}; must be a float in [0.001, 3600] s") \
                from None
        seed = list(dp("euler_seed", [0.0], _desc(
            "initial Euler angles [phi, theta, psi] used to pick the unwrapped branch at the "
            "first sample (e.g. the experiment's initial state); [] or one value = none",
            read_only=True)).value)
        topics = {k: dp(f"{k}_topic", v, _desc(f"{k} topic", read_only=True)).value for k, v in (
            ("odom", contract.ODOM), ("reference", contract.REFERENCE),
            ("cmd", contract.CMD_WRENCH), ("state", contract.CONTROLLER_STATE))}
        self.stats_file = dp("stats_file", "", _desc(
            "if set, write published/received/rejected counts here (JSON) on exit",
            read_only=True)).value

        try:
            cls = load_controller(name)
        except (KeyError, ValueError, LookupError) as exc:
            raise StartupError(f"parameter 'controller': {exc}") from None
        try:
            model = VehicleModel(load_vehicle(vehicle))
        except VehicleError as exc:
            raise StartupError(f"parameter 'vehicle': {exc}") from None
        self.prefix = name
        try:
            gains = declare_plugin_params(self, name, cls.PARAMS, default_params(name))
        except Exception as exc:  # rclpy refuses out-of-range declarations
            raise StartupError(f"controller '{name}': {exc}") from None
        try:
            self.ctrl = cls(model, gains)
        except ControllerConfigError as exc:
            raise StartupError(f"controller '{name}': {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # the step itself, ROS-free (rov_control.core): this node decodes, pairs
        # odometry with its reference, calls the core and encodes its answer
        self.core = ControllerCore(self.ctrl, euler_seed=seed if len(seed) == 3 else None)
        self.pub_cmd = self.create_publisher(WrenchStamped, topics["cmd"], QOS)
        self.pub_state = self.create_publisher(JointState, topics["state"], QOS)
        # raw CDR in and out (rov_description.cdr: a third of the step was message
        # objects); the bytes are those rclpy would send for the same values
        self.create_subscription(Odometry, topics["odom"], self._on_odom, QOS, raw=True)
        self.create_subscription(JointTrajectory, topics["reference"], self._on_reference, QOS,
                                 raw=True)
        self.refs: dict[int, Reference] = {}  # lockstep: stamp ns -> reference for it
        self.pending = None                  # lockstep: odometry waiting for its reference
        self.latest_ref = None               # (stamp ns, Reference, wall ns received)
        self.last_stamp = None               # stamp of the last odometry we answered
        self.last_odom_ns = None
        self.last_body_frame = BODY_FRAME
        self.zeroed = False
        self.published = {topics["cmd"]: 0, topics["state"]: 0}
        self.received = {topics["odom"]: 0, topics["reference"]: 0}
        self.rejected = self.core.rejected  # reason -> count (the core counts)
        self.topics = topics
        # Real time: a staleness watchdog on the node clock. Lockstep has none: a
        # command is computed only for odometry and reference of the same stamp,
        # and a missing one stops the simulator (its command_timeout).
        if not self.lockstep:
            self.create_timer(max(self.timeout / 4.0, 0.01), self._watchdog)
        self.get_logger().info(
            f"controller '{name}' on {topics['odom']} + {topics['reference']} -> {topics['cmd']} "
            f"({'lockstep' if self.lockstep else 'real time'})")
        for w in undeclared_overrides(self):
            self.get_logger().warn(w)

    # ---- parameters -------------------------------------------------------------
    def _on_set_parameters(self, params):
        changes = {}
        for p in params:
            if p.name.startswith(self.prefix + "."):
                changes[p.name[len(self.prefix) + 1:]] = p.value
        if changes:
            try:
                self.ctrl.configure(changes)   # atomic: all or nothing
            except ControllerConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for p in params:
            if p.name == "timeout":
                self.timeout = p.value
        return SetParametersResult(successful=True)

    # ---- inputs -------------------------------------------------------------------
    def _reject(self, reason: str, detail: str):
        self.core.count(reason)
        self.rejected = self.core.rejected
        self._log_reject(reason, detail)

    def _log_reject(self, reason: str, detail: str):
        self.get_logger().warn(f"rejected input ({reason}): {detail}", throttle_duration_sec=2.0)

    def _on_reference(self, data: bytes):
        self.received[self.topics["reference"]] += 1
        try:
            stamp, eta_d, eta_d_dot, eta_d_ddot = reference_from_cdr(data)
        except MessageError as exc:
            self._reject("reference", str(exc))
            return
        ref = Reference(eta_d, eta_d_dot, eta_d_ddot)
        self.latest_ref = (stamp, ref, self._now_ns())
        if self.lockstep:
            self.refs[stamp] = ref
            if self.pending is not None and self.pending[0] == stamp:
                self._compute(*self.pending)

    def _on_odom(self, data: bytes):
        self.received[self.topics["odom"]] += 1
        try:
            item = odometry_from_cdr(data)
        except FrameError as exc:
            self._reject("frame_id", str(exc))
            return
        except NonFiniteError as exc:  # NaN/Inf: keep the last safe output
            self._answer(self.core.hold(self._out_stamp(exc.stamp_ns),
                                        frames.body_convention(exc.child_frame_id), "odometry",
                                        str(exc)), exc.child_frame_id)
            return
        except MessageError as exc:  # malformed bytes: no stamp to answer
            self._reject("odometry", str(exc))
            return
        stamp = item[0]
        if self.lockstep and stamp == self.last_stamp:
            return  # a re-published state we already answered
        if self.lockstep:
            if stamp in self.refs:
                self._compute(*item)
            else:
                self.pending = item
        else:
            self._compute(*item)

    # ---- the step ---------------------------------------------------------------------
    def _compute(self, stamp, pos, quat, nu, world, body, _frame_id, child):
        self.pending = None
        if self.lockstep:
            ref = self.refs.pop(stamp)
            for k in [k for k in self.refs if k < stamp]:
                del self.refs[k]
        else:
            ref = self.latest_ref[1] if self.latest_ref is not None else None
            if ref is None or self._stale(self.latest_ref[2]):
                self._seen(child)
                return  # the watchdog sends zeros
        step = self.core.step(stamp, pos, quat, nu, world, body, ref)
        if step.reason is not None:  # rejected: the last safe command, held
            self._answer(step._replace(stamp_ns=self._out_stamp(stamp)), child)
            return
        self._seen(child)
        self.last_stamp = stamp
        self.zeroed = False
        self._answer(step, child)

    def _seen(self, child):
        """A valid odometry sample arrived from a vehicle with this body frame."""
        self.last_body_frame = child
        self.last_odom_ns = self._now_ns()

    def _out_stamp(self, stamp_ns: int) -> int:
        """Lockstep answers the odometry's stamp; real time stamps a held command now."""
        return stamp_ns if self.lockstep else self._now_ns()

    def _answer(self, step, body_frame: str):
        """Publish a Step of the core: the wrench in the odometry's body frame, and
        the controller state for a computed one (a held one is logged instead)."""
        self.rejected = self.core.rejected
        self._publish(step.stamp_ns, step.tau_out, body_frame)
        if step.state is None:
            self._log_reject(step.reason, step.detail)
            return
        self.pub_state.publish(run_encoder(body_frame=body_frame).state(
            step.stamp_ns, step.state.tolist()))
        self.published[self.topics["state"]] += 1

    def _publish(self, stamp_ns, tau, body_frame=None):
        frame = self.last_body_frame if body_frame is None else body_frame
        self.pub_cmd.publish(run_encoder(body_frame=frame).wrench(stamp_ns, tau))
        self.published[self.topics["cmd"]] += 1

    # ---- staleness --------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _stale(self, t_ns) -> bool:
        return t_ns is None or (self._now_ns() - t_ns) > self.timeout * 1e9

    def _watchdog(self):
        if self.last_odom_ns is None:
            # no odometry yet: nothing was commanded, and the body frame a
            # zero would be stamped in is unknown (a reference alone used to
            # send zeros in the default base_link_frd to a base_link vehicle)
            return
        odom_stale = self._stale(self.last_odom_ns)
        ref_stale = self.latest_ref is None or self._stale(self.latest_ref[2])
        if odom_stale or ref_stale:
            if not self.zeroed:
                what = "odometry" if odom_stale else "reference"
                self.get_logger().warn(f"{what} older than {self.timeout} s: commanding zero wrench")
            self.zeroed = True
            self.core.zero()
            self._publish(self._now_ns(), np.zeros(6))

    def write_stats(self, exit_reason: str):
        if not self.stats_file:
            return
        with open(self.stats_file, "w") as fh:
            json.dump({"node": "controller_node", "published": self.published,
                       "received": self.received, "rejected": self.rejected,
                       "exit": exit_reason}, fh)


def main(argv=None):
    return run_node(ControllerNode, StartupError, "controller_node", argv)


if __name__ == "__main__":
    sys.exit(main())
