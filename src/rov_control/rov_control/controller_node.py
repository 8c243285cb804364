"""controller_node: runs one controller plugin between odometry and the wrench.

``ros2 run rov_control controller_node --ros-args -p controller:=ptnftsmc``

Subscribes odometry (``/rov/odom``) and the reference (``/rov/reference``),
publishes the body wrench (``/rov/cmd_wrench``, in the odometry's body frame)
and the controller's internals (``/rov/controller/state``). The plugin is
chosen by name (entry-point group ``rov_control.controllers``, the Nav2
controller-server pattern); every gain is the ROS parameter
``<controller>.<gain>``. Topics, frames, QoS, time, arming and timeouts:
docs/interfaces.md.

Real time (``lockstep:=false``, a real vehicle): nothing but the zero wrench
is commanded before the arm service ``/controller_node/arm``
(std_srvs/srv/SetBool) is called with ``data: true``; every odometry stamp is
judged against the node clock (``rov_control.core.StampCheck``), the command
is the one for the odometry's stamp (``ReferenceTrack``) and is bounded by the
vehicle's envelope (``envelope``); disarm, shutdown, stale or rejected input
give the zero wrench within ``timeout``.
"""
from __future__ import annotations

import json
import sys

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from rov_description import contract, frames
from rov_description.contract import BODY_FRAME
from rov_description.model import VehicleModel
from rov_description.ros_params import (NamesUndeclared, ReasonThrottle, armed_qos,
                                        qos_override_error, qos_overrides,
                                        realtime_odometry_qos, topic_name_error, topic_qos,
                                        undeclared_overrides)
from rov_description.vehicle import VehicleError, load_vehicle
from rov_description.ros_params import StartupError

from .controllers import available_controllers, default_params, load_controller
from .controllers.base import ControllerConfigError, Reference
from .core import FUTURE_TOLERANCE_S, ControllerCore, ThrustEnvelope
from .executors import run_node
from .messages import (FrameError, MessageError, NonFiniteError, odometry_from_cdr,
                       reference_from_cdr, run_encoder)
from .param_descriptors import declare_plugin_params
from .realtime import Answer, RealtimeController

QOS = topic_qos()  # every topic of the node, as the contract says (real time: odometry aside)


def _desc(text, read_only=False, lo=None, hi=None, dynamic=False):
    d = ParameterDescriptor(description=text, read_only=read_only, dynamic_typing=dynamic)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def euler_seed_value(value):
    """The ``euler_seed`` parameter -> None (no seed) or 3 finite floats;
    StartupError naming the rule. [] or one value (the default [0.0]) = none."""
    seq = [] if value is None else value
    if isinstance(seq, (str, bytes, bool, int, float)):
        seq = [seq] if not isinstance(seq, (str, bytes)) else None
    if seq is None or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                              for v in seq):
        raise StartupError(f"parameter 'euler_seed': must be [] (none) or 3 finite angles "
                           f"[phi, theta, psi] in rad, got {value!r}")
    seq = [float(v) for v in seq]
    if len(seq) <= 1:
        return None
    if len(seq) != 3 or not all(np.isfinite(seq)):
        raise StartupError(f"parameter 'euler_seed': must be [] (none) or 3 finite angles "
                           f"[phi, theta, psi] in rad, got {seq}")
    return seq


class ControllerNode(NamesUndeclared, Node):
    def __init__(self, **kw):
        super().__init__("controller_node", **kw)
        name = self._declare("controller", "ptnftsmc", _desc(
            "controller plugin, by entry-point name: " + ", ".join(available_controllers()),
            read_only=True))
        vehicle = self._declare("vehicle", "bluerov2_heavy", _desc(
            "nominal vehicle model (shipped name or YAML path)", read_only=True))
        self.lockstep = self._declare("lockstep", True, _desc(
            "true: compute once per odometry stamp with the reference for exactly that stamp; "
            "false: real time (arming, stamps judged against the clock, envelope bound)",
            read_only=True))
        self.timeout = self._declare("timeout", 0.5, _desc(
            "s; real time: odometry or reference older than this (by stamp, node clock) -> zero "
            "wrench [0.001, 3600]", lo=1e-3, hi=3600.0), "a float in [0.001, 3600] s")
        self.future_tolerance = self._declare("future_tolerance", FUTURE_TOLERANCE_S, _desc(
            "s; real time: a stamp further ahead of the node clock than this is refused "
            "[0, 60]", read_only=True, lo=0.0, hi=60.0), "a float in [0, 60] s")
        self.use_envelope = self._declare("envelope", True, _desc(
            "real time: bound every command by the vehicle's thrust envelope (the wrench "
            "its thrusters can give, B alloc(tau); the per-axis Vehicle.tau_max for a vehicle "
            "file without a thrust curve); lockstep ignores it (the paper's ideal actuators)",
            read_only=True))
        seed = euler_seed_value(self._declare("euler_seed", [0.0], _desc(
            "initial Euler angles [phi, theta, psi] used to pick the unwrapped branch at the "
            "first sample (e.g. the experiment's initial state); [] or one value = none",
            read_only=True, dynamic=True)))
        topics = {k: self._declare(f"{k}_topic", v, _desc(f"{k} topic", read_only=True))
                  for k, v in (("odom", contract.ODOM), ("reference", contract.REFERENCE),
                               ("cmd", contract.CMD_WRENCH), ("state", contract.CONTROLLER_STATE))}
        self.stats_file = self._declare("stats_file", "", _desc(
            "if set, write published/received/rejected counts here (JSON) on exit",
            read_only=True))
        if not isinstance(self.lockstep, bool):
            raise StartupError(f"parameter 'lockstep': must be true or false, got {self.lockstep!r}")
        if not self.lockstep and self.get_parameter("use_sim_time").value:
            raise StartupError("parameter 'use_sim_time': real time (lockstep false) runs on the "
                               "wall clock; use_sim_time must be false")
        for k, t in topics.items():
            _check_topic(f"{k}_topic", t)
        seen = {}
        for k, t in topics.items():   # e.g. cmd_topic:=/rov/odom, its own input
            if t in seen:
                raise StartupError(f"parameter '{k}_topic' = {t!r}: the same topic as "
                                   f"'{seen[t]}_topic'; the node's four topics must differ")
            seen[t] = k
        err = qos_override_error(self)
        if err is not None:
            raise StartupError(err)

        if not name:
            raise StartupError("parameter 'controller': empty; must be one of "
                               + ", ".join(available_controllers()))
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
        # odometry with its reference, calls the core and encodes its answer.
        # Real time: the output bound (until the thruster allocation lands, the
        # per-axis Vehicle.tau_max: the output_saturation semantics)
        envelope = None
        if not self.lockstep and self.use_envelope:
            try:   # the thrusters' envelope when the vehicle file has a thrust curve
                envelope = ThrustEnvelope(model.vehicle)
            except (ValueError, TypeError):   # no curve or voltage: the per-axis box
                envelope = model.vehicle.tau_max
        self.envelope = envelope
        # extra_state: the plugin's own STATE_EXTRA after STATE_NAMES (robust_ptnftsmc's
        # plan.tc, plan.tc_min, plan.t, d_hat.*; none for the paper's four laws)
        self.core = ControllerCore(self.ctrl, euler_seed=seed, envelope=envelope,
                                   extra_state=True)
        if not self.lockstep:
            self._warm_up(seed)
        qo = qos_overrides()
        try:   # a QoS override the checks above let through still ends in one line
            self.pub_cmd = self.create_publisher(WrenchStamped, topics["cmd"], QOS,
                                                 qos_overriding_options=qo)
            self.pub_state = self.create_publisher(JointState, topics["state"], QOS,
                                                   qos_overriding_options=qo)
            # raw CDR in and out (rov_description.cdr: a third of the step was message
            # objects); the bytes are those rclpy would send for the same values
            self.create_subscription(Odometry, topics["odom"], self._on_odom,
                                     QOS if self.lockstep else realtime_odometry_qos(), raw=True,
                                     qos_overriding_options=qo)
            self.create_subscription(JointTrajectory, topics["reference"], self._on_reference, QOS,
                                     raw=True, qos_overriding_options=qo)
        except (RuntimeError, ValueError, TypeError) as exc:
            raise StartupError(f"the topics' QoS (qos_overrides.*): "
                               f"{str(exc).splitlines()[0]}") from None
        self.refs: dict[int, Reference] = {}  # lockstep: stamp ns -> reference for it
        self.pending = None                  # lockstep: odometry waiting for its reference
        self.last_stamp = None               # lockstep: stamp of the last odometry answered
        self.last_body_frame = BODY_FRAME
        # real time: stamps, references by stamp, arming and freshness, ROS-free
        # (rov_control.realtime; lockstep is simulation: always armed, no policy)
        self.rt = None if self.lockstep else RealtimeController(self.core, self.timeout,
                                                                self.future_tolerance)
        self.published = {topics["cmd"]: 0, topics["state"]: 0}
        self.received = {topics["odom"]: 0, topics["reference"]: 0}
        self.topics = topics
        self.throttle = ReasonThrottle(self.get_logger())
        # Real time: a staleness watchdog on a steady clock (a use_sim_time flip
        # cannot stop it), re-created when ``timeout`` changes. Lockstep has none:
        # a command is computed only for odometry and reference of the same stamp,
        # and a missing one stops the simulator (its command_timeout).
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._publishers_checked_ns = 0
        self._watchdog_timer = None
        if not self.lockstep:
            self._start_watchdog()
            self.pub_armed = self.create_publisher(Header, contract.ARMED, armed_qos(),
                                                   qos_overriding_options=qo)
            self.create_service(SetBool, "~/arm", self._on_arm)
            self._publish_armed()
        self.get_logger().info(
            f"controller '{name}' on {topics['odom']} + {topics['reference']} -> {topics['cmd']} "
            + ("(lockstep)" if self.lockstep else
               f"(real time, disarmed: call {self.get_fully_qualified_name()}/arm; envelope "
               f"{'off' if envelope is None else 'the thrusters' if hasattr(envelope, 'project') else 'per-axis tau_max'})"))
        for w in undeclared_overrides(self):
            self.get_logger().warn(w)

    def _warm_up(self, seed):
        """Real time: one step on a dummy state before anything can be armed, so
        the first real command does not wait for the compiled kernels to load
        (or, with a stale cache, compile: seconds)."""
        z = np.zeros(6)
        self.core.step(0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), z, "ned", "frd",
                       Reference(z, z, z))
        self.core.reset(seed)

    # ---- parameters -------------------------------------------------------------
    def _declare(self, name, default, desc, rule=None):
        """declare_parameter, a refused value as one line naming the parameter."""
        try:
            value = self.declare_parameter(name, default, desc).value
        except Exception as exc:  # wrong type, out of range (command line, params file)
            want = rule or ("true or false" if isinstance(default, bool)
                            else f"a {type(default).__name__}")
            raise StartupError(f"parameter '{name}': {exc}; must be {want}") from None
        if isinstance(default, bool) and not isinstance(value, bool):
            raise StartupError(f"parameter '{name}': must be true or false, got {value!r}")
        return value

    def _on_set_parameters(self, params):
        changes = {}
        for p in params:
            if p.name.startswith(self.prefix + "."):
                changes[p.name[len(self.prefix) + 1:]] = p.value
            if p.name == "use_sim_time" and p.value and not self.lockstep:
                return SetParametersResult(successful=False, reason=(
                    "parameter 'use_sim_time': real time (lockstep false) runs on the wall "
                    "clock; it cannot be switched to sim time"))
        if changes:
            try:
                self.ctrl.configure(changes)   # atomic: all or nothing
            except ControllerConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for p in params:
            if p.name == "timeout":
                self.timeout = p.value
                if not self.lockstep:
                    self.rt.set_timeout(p.value)
                    self._start_watchdog()
        return SetParametersResult(successful=True)

    # ---- arming (real time) ---------------------------------------------------------
    def _odometry_publishers(self) -> str | None:
        """Real time: why the odometry cannot be trusted (more than one publisher on it:
        a simulator left running beside the vehicle's driver, a bag played on the
        topic; the two states in turn would each be answered), or None."""
        n = self.count_publishers(self.topics["odom"])
        if n > 1:
            return (f"{n} publishers on {self.topics['odom']}: one vehicle must be measured "
                    "(a simulator left running, a bag played on it?); disarmed, arming "
                    "refused until one is left")
        return None

    def _on_arm(self, request, response):
        now = self._now_ns()
        if request.data:
            bad = self._odometry_publishers()
            if bad:
                response.success, response.message = False, f"not armed: {bad}"
                return response
        if not request.data:
            was = self._disarm("disarm requested")
            if not was:   # on /rov/armed too: a launcher retrying its arm sees the operator's no
                self._publish_armed()
            response.success, response.message = True, "disarmed" if was else "already disarmed"
            return response
        was = self.rt.armed
        response.success, response.message = self.rt.arm(now, self.topics["odom"],
                                                          self.topics["reference"])
        if response.success and not was:
            self._publish_armed()
            self.get_logger().info(f"armed at {now * 1e-9:.3f} s: the reference starts (t = 0)")
        return response

    def _disarm(self, why: str) -> bool:
        was, zero = self.rt.disarm(self._now_ns())
        if zero is not None:
            self._answer(zero)
        if was:
            self._publish_armed()
            self.get_logger().info(f"disarmed ({why}): zero wrench")
        return was

    def _publish_armed(self):
        h = Header()
        h.stamp = Clock(clock_type=ClockType.SYSTEM_TIME).now().to_msg() if self.rt.arm_ns is None \
            else _time_msg(self.rt.arm_ns)
        h.frame_id = "armed" if self.rt.armed else "disarmed"
        self.pub_armed.publish(h)

    def on_shutdown(self):
        """Called by run_node before the node goes: real time, zero wrench once
        more (if anything could have been commanded), delivered before exit."""
        if self.lockstep or not self.rt.seen:
            return
        from rclpy.duration import Duration
        _was, zero = self.rt.disarm(self._now_ns())
        self._answer(zero)
        try:
            self.pub_cmd.wait_for_all_acked(Duration(seconds=0.5))
        except Exception:  # noqa: BLE001 - best effort at exit
            pass

    # ---- inputs -------------------------------------------------------------------
    def _reject(self, reason: str, detail: str):
        self.core.count(reason)
        self._log_reject(reason, detail)

    def _log_reject(self, reason: str, detail: str):
        self.throttle.warn(reason, f"rejected input ({reason}): {detail}",
                           self.core.rejected.get(reason))

    def _on_reference(self, data: bytes):
        self.received[self.topics["reference"]] += 1
        if not self.lockstep:   # real time: kept by stamp (realtime.RealtimeController)
            bad = self.rt.on_reference(data, self._now_ns())
            if bad is not None:
                self._log_reject(*bad)
            return
        try:
            stamp, eta_d, eta_d_dot, eta_d_ddot = reference_from_cdr(data)
        except FrameError as exc:
            self._reject("reference_frame", str(exc))
            return
        except MessageError as exc:
            self._reject("reference", str(exc))
            return
        self.refs[stamp] = Reference(eta_d, eta_d_dot, eta_d_ddot)
        if self.pending is not None and self.pending[0] == stamp:
            self._compute(*self.pending)

    def _on_odom(self, data: bytes):
        self.received[self.topics["odom"]] += 1
        if not self.lockstep:   # real time: stamps, arming, freshness (realtime.py)
            out = self.rt.on_odometry(data, self._now_ns())
            if isinstance(out, Answer):
                self._answer(out)
            elif out is not None:
                self._log_reject(*out)
            return
        try:
            item = odometry_from_cdr(data)
        except FrameError as exc:
            self._reject("frame_id", str(exc))
            return
        except NonFiniteError as exc:  # NaN/Inf: keep the last safe output
            step = self.core.hold(exc.stamp_ns, frames.body_convention(exc.child_frame_id),
                                  "odometry", str(exc))
            self._answer(Answer(step.stamp_ns, step.tau_out, exc.child_frame_id, None,
                                step.reason, step.detail))
            return
        except MessageError as exc:  # malformed bytes: no stamp to answer
            self._reject("odometry", str(exc))
            return
        stamp = item[0]
        if stamp == self.last_stamp:
            return  # a re-published state we already answered
        if stamp in self.refs:
            self._compute(*item)
        else:
            self.pending = item

    # ---- the step (lockstep) ------------------------------------------------------------
    def _compute(self, stamp, pos, quat, nu, world, body, _frame_id, child):
        self.pending = None
        ref = self.refs.pop(stamp)
        for k in [k for k in self.refs if k < stamp]:
            del self.refs[k]
        step = self.core.step(stamp, pos, quat, nu, world, body, ref)
        if step.reason is not None:  # rejected: the last safe command, held
            self._answer(Answer(stamp, step.tau_out, child, None, step.reason, step.detail))
            return
        self.last_body_frame = child
        self.last_stamp = stamp
        self._answer(Answer(stamp, step.tau_out, child, step.state))

    def _answer(self, ans: Answer):
        """Publish an Answer: the wrench in the odometry's body frame, and the
        controller state for a computed one (a rejected input is logged instead)."""
        self.pub_cmd.publish(run_encoder(body_frame=ans.frame_id).wrench(ans.stamp_ns,
                                                                          ans.tau_out))
        self.published[self.topics["cmd"]] += 1
        if ans.reason is not None:
            self._log_reject(ans.reason, ans.detail)
        if ans.state is None:
            return
        self.pub_state.publish(run_encoder(body_frame=ans.frame_id,
                                           state_names=self.core.state_names).state(
            ans.stamp_ns, ans.state.tolist()))
        self.published[self.topics["state"]] += 1

    # ---- staleness --------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _start_watchdog(self):
        if self._watchdog_timer is not None:
            self.destroy_timer(self._watchdog_timer)
        # timeout / 10 (at most 0.1 s): the zero follows the timeout within 10 %
        self._watchdog_timer = self.create_timer(min(max(self.timeout / 10.0, 0.005), 0.1),
                                                 self._watchdog, clock=self._steady)

    def _watchdog(self):
        if self.rt.armed:   # a second odometry publisher: disarm (at most every 0.1 s)
            t = self._steady.now().nanoseconds
            if t - self._publishers_checked_ns >= 100_000_000:
                self._publishers_checked_ns = t
                bad = self._odometry_publishers()
                if bad:
                    self.get_logger().warn(bad)
                    self._disarm(bad)
                    return
        was = self.rt.zeroed
        out = self.rt.watchdog(self._now_ns())
        if out is None:
            return
        ans, what = out
        if not was:
            self.get_logger().warn(f"{what} older than {self.timeout} s: commanding zero wrench")
        self._answer(ans)

    @property
    def rejected(self):
        return self.core.rejected

    def write_stats(self, exit_reason: str):
        if not self.stats_file:
            return
        with open(self.stats_file, "w") as fh:
            json.dump({"node": "controller_node", "published": self.published,
                       "received": self.received, "rejected": self.rejected,
                       "exit": exit_reason}, fh)


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _check_topic(param: str, topic) -> None:
    err = topic_name_error(param, topic)
    if err is not None:
        raise StartupError(err)


def main(argv=None):
    return run_node(ControllerNode, StartupError, "controller_node", argv)


if __name__ == "__main__":
    sys.exit(main())
