"""sim_node: the simulated ROV (``ros2 run rov_sim sim_node``).

Wires ``rov_sim.plant.Plant`` to ROS 2: subscribes the body wrench
(geometry_msgs/WrenchStamped, ``/rov/cmd_wrench``), publishes
nav_msgs/Odometry (``/rov/odom``: pose in the world frame, twist in the body
frame) and, in lockstep, ``/clock``. Parameters, topics, frames and the
lockstep protocol: docs/sim.md and docs/architecture.md.

Lockstep (sim time): publish odometry stamped t_k, then /clock = t_k; wait
for the wrench stamped t_k (in the body frame); integrate one control period;
repeat. Real time: a wall-clock timer at the control period, the last command
held, a stale command zeroed; no /clock.

Exit codes: 0 duration reached or SIGINT; 1 run error (command timeout, plant
diverged); 2 bad parameters.
"""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from rosgraph_msgs.msg import Clock

from rov_description import cdr, contract, frames
from rov_description.ros_params import (NamesUndeclared, qos_overrides, topic_qos,
                                        undeclared_overrides)
from rov_description.vehicle import VehicleError, load_vehicle
from rov_description.ros_params import StartupError

from . import schema
from .core import SimCore
from .plant import Disturbance, PlantDiverged, Uncertainty

QOS = topic_qos()  # every topic of the sim, as the contract says
CLOCK_TOPIC = contract.CLOCK
NS = 1_000_000_000
#: real time: a command stamped further ahead of the wall clock is refused
FUTURE_TOLERANCE_NS = 50_000_000


class RunError(RuntimeError):
    """The run cannot go on (command timeout, plant diverged)."""


def _frange(lo, hi):
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _desc(text, lo=None, hi=None, ilo=None, ihi=None):
    d = ParameterDescriptor(description=text, read_only=True)
    if lo is not None:
        d.floating_point_range = _frange(lo, hi)
        d.description += f" [{lo:g}, {hi:g}]"
    if ilo is not None:
        d.integer_range = [IntegerRange(from_value=int(ilo), to_value=int(ihi), step=1)]
        d.description += f" [{ilo}, {ihi}]"
    return d


def _params() -> dict:
    """name -> (default, descriptor), generated from ``rov_sim.schema.SimNodeParams``
    (the one schema of the plant and simulator fields). Floats are floats (ROS
    types a parameter by its default and refuses 1 for a double)."""
    out = {}
    for name, default, text, rng, rule in schema.flat_fields(schema.SimNodeParams):
        if isinstance(default, int) and not isinstance(default, bool):
            d = _desc(text, ilo=rng[0], ihi=rng[1]) if rng else _desc(text)
        elif isinstance(default, float) and rng:
            d = _desc(text, rng[0], rng[1])
        else:
            d = _desc(text)
        if not rng and rule not in ("true or false",):
            d.description += f": {rule}"
        out[name] = (default, d)
    return out


#: name -> (default, descriptor), from the schema
PARAMS = _params()


def _rule(name: str) -> str:
    """What parameter ``name`` allows, in words (from the schema)."""
    return schema.allowed(schema.SimNodeParams, tuple(name.split(".", 1)))


def build_config(values: dict) -> dict:
    """Validate raw parameter values (name -> value) into the run's configuration.

    Pure (no ROS); every rule is ``rov_sim.schema.SimNodeParams``'s; raises
    StartupError naming the parameter, the rule and the value."""
    try:
        spec = schema.check(schema.SimNodeParams, schema.nest(dict(values)))
    except schema.SchemaError as exc:
        name = exc.field.split("[", 1)[0]
        raise StartupError(f"parameter '{name}': "
                           + (exc.rule if exc.field == name else str(exc))) from None
    c = dict(values)
    for name, _d, _t, _r, _w in schema.flat_fields(schema.SimNodeParams):
        head, _, sub = name.partition(".")
        c[name] = getattr(getattr(spec, head), sub) if sub else getattr(spec, head)
    dt, cp = c["dt"], c["control_period"]
    c["n_sub"], c["cp_ns"] = round(cp / dt), round(cp * NS)
    dur = c["duration"]
    # the run ends at the first control instant at or after duration
    c["k_end"] = math.ceil(dur / cp - 1e-9) if dur > 0 else 0
    c["spec"] = spec
    c["uncertainty"] = Uncertainty(**spec.uncertainty.model_dump())
    c["disturbance"] = Disturbance(**spec.disturbance.model_dump())
    c["world"] = frames.world_convention(c["world_frame"])
    c["body"] = frames.body_convention(c["body_frame"])
    try:
        c["vehicle_obj"] = load_vehicle(c["vehicle"])
    except VehicleError as exc:  # pragma: no cover - the schema loaded it already
        raise StartupError(f"parameter 'vehicle': {exc}") from None
    return c


def _given(node, name):
    """The value given for ``name`` on the command line or in a params file."""
    p = (getattr(node, "_parameter_overrides", None) or {}).get(name)
    return None if p is None else p.value


def _refused(name, default, given, exc) -> StartupError:
    """One line for a value rclpy refused at declaration (wrong type, out of range)."""
    shown = schema.show(list(given) if given is not None and not isinstance(
        given, (str, bool, int, float)) else given)
    hint = ""
    floaty = isinstance(default, float) or (isinstance(default, list) and default
                                            and isinstance(default[0], float))
    if floaty and (isinstance(given, int) and not isinstance(given, bool)
                   or (given is not None and not isinstance(given, (str, bool, int, float))
                       and any(isinstance(x, int) and not isinstance(x, bool) for x in given))):
        hint = " (ROS reads 1 as an integer: write floats as floats, 1.0, not 1)"
    if given is None:
        return StartupError(f"parameter '{name}': must be {_rule(name)}; rclpy refused the "
                            f"given value ({str(exc).splitlines()[0]})")
    return StartupError(f"parameter '{name}': must be {_rule(name)}, got {shown}{hint}")


class SimNode(NamesUndeclared, Node):  # a run-time set of an unknown name is refused naming it
    def __init__(self, **kw):
        super().__init__("sim_node", **kw)
        values = {}
        for name, (default, desc) in PARAMS.items():
            try:
                values[name] = self.declare_parameter(name, default, desc).value
            except Exception as exc:  # wrong type or out of range (command line, params file)
                raise _refused(name, default, _given(self, name), exc) from None
            if values[name] is None:
                # '-p initial_eta:=[]': ROS cannot type an empty list and leaves it unset
                raise StartupError(f"parameter '{name}': must be {_rule(name)}, got an empty "
                                   f"value (ROS leaves [] untyped)")
        if self.get_parameter("use_sim_time").value:
            raise StartupError("parameter 'use_sim_time': the simulator makes the clock; "
                               "it must run on the wall clock (use_sim_time false)")
        # ... and at run time: on sim time its real-time tick and its lockstep
        # watchdog would wait on a clock nobody publishes (odometry stops, silently)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        c = self.cfg = build_config(values)
        self.lockstep = bool(c["lockstep"])
        # the step itself, ROS-free (rov_sim.core): this node decodes commands,
        # calls the core and encodes its odometry
        self.core = SimCore.build(c["spec"], c["vehicle_obj"], c["initial_eta"], c["initial_nu"],
                                  c["world_frame"], c["body_frame"])
        self.plant = self.core.plant
        self.world_frame, self.body_frame = c["world_frame"], c["body_frame"]
        self.odom_topic, self.cmd_topic = c["odom_topic"], c["cmd_topic"]
        self.done = Future()
        self.exit_reason = None
        self.exit_code = 0

        qo = qos_overrides()   # qos_overrides.<topic>.<publisher|subscription>.<policy>
        self.pub_odom = self.create_publisher(Odometry, self.odom_topic, QOS, qos_overriding_options=qo)
        # with a sensor model the exact state as well (contract.GROUND_TRUTH)
        self.pub_truth = None
        if self.core.sensor is not None:
            self.pub_truth = self.create_publisher(Odometry, contract.GROUND_TRUTH, QOS, qos_overriding_options=qo)
            self._enc_truth = cdr.Encoder(contract.WORLD_FRAME, contract.BODY_FRAME, (), ())
        # what the actuator model did over each control period (contract.ACTUATOR_TOPICS)
        act = self.core.actuators
        self.pub_applied = self.pub_thrust = None
        if act is not None:
            self.pub_applied = self.create_publisher(WrenchStamped, contract.APPLIED_WRENCH, QOS, qos_overriding_options=qo)
            self._enc_applied = cdr.Encoder(self.world_frame, contract.BODY_FRAME, (), ())
            if act.kind == "thrusters":
                self.pub_thrust = self.create_publisher(JointState, contract.THRUSTERS, QOS, qos_overriding_options=qo)
                self._enc_thrust = cdr.JointStateEncoder(contract.BODY_FRAME, act.names)
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, QOS, qos_overriding_options=qo) if self.lockstep else None
        # raw CDR in and out (rov_description.cdr says why)
        if c["command_input"] == "thrusters":
            self.sub_cmd = self.create_subscription(JointState, c["thruster_command_topic"],
                                                    self._on_thrust_cmd, QOS, raw=True, qos_overriding_options=qo)
            self._joint = cdr.Decoder(cdr.JOINT_STATE)
            self.cmd_topic = c["thruster_command_topic"]
        else:
            self.sub_cmd = self.create_subscription(WrenchStamped, self.cmd_topic, self._on_cmd,
                                                    QOS, raw=True, qos_overriding_options=qo)
        self.published = {self.odom_topic: 0}
        for pub in (self.pub_applied, self.pub_thrust, self.pub_truth):
            if pub is not None:
                self.published[pub.topic_name] = 0
        if self.lockstep:
            self.published[CLOCK_TOPIC] = 0
        self.received = {self.cmd_topic: 0}
        self.rejected: dict[str, int] = {}
        self.duplicates = 0
        self.stale_periods = 0

        self.awaited_ns = None          # lockstep: stamp of the state waiting for its command
        self.last_cmd_wall = None       # real time: monotonic time of the last accepted command
        self.started = False
        self.t_ready = None
        self.wait_for_topics = [t.strip() for t in c["wait_for_topics"].split(",") if t.strip()]
        self.t_start = time.monotonic()
        self.t_pub = self.t_wait = self.t_start
        # odometry and /clock as CDR bytes; the reference and state names are unused here
        self._enc = cdr.Encoder(self.world_frame, self.body_frame, (), ())
        self._wrench = cdr.Decoder(cdr.WRENCH_STAMPED)
        if self.lockstep:
            wd = min(0.05, c["republish_period"] / 2.0, c["command_timeout"] / 4.0)
            self.create_timer(wd, self._watchdog)
        else:
            self.create_timer(c["control_period"], self._realtime_tick)
        self.get_logger().info(
            f"sim_node: vehicle {c['vehicle_obj'].name}, dt {c['dt']} s x {c['n_sub']} per "
            f"control period, {'lockstep (sim time, /clock)' if self.lockstep else 'real time'}, "
            f"{self.cmd_topic} -> {self.odom_topic} [{self.world_frame} / {self.body_frame}], "
            f"duration {c['duration'] or 'forever'}")
        for w in undeclared_overrides(self):
            self.get_logger().warn(w)

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for p in params:
            if p.name == "use_sim_time" and p.value:
                return SetParametersResult(successful=False, reason=(
                    "parameter 'use_sim_time': the simulator makes the clock and runs on the "
                    "wall clock; it cannot be switched to sim time"))
        return SetParametersResult(successful=True)

    # ---- output -------------------------------------------------------------------
    def _publish_state(self, ns: int):
        # counted before each publish: a SIGINT (KeyboardInterrupt, raised between any
        # two bytecodes) after a publish and before its count would report one message
        # fewer than a subscriber received; counted first, the stats are never below
        # what was delivered
        data = self._enc.odometry(ns, *self.core.odometry())
        self.published[self.odom_topic] += 1
        self.pub_odom.publish(data)
        if self.pub_truth is not None:
            data = self._enc_truth.odometry(ns, *self.core.truth())
            self.published[contract.GROUND_TRUTH] += 1
            self.pub_truth.publish(data)
        # /clock after the odometry: the odometry is on the critical path of the
        # lockstep loop (the controller answers it), the tick is not (the
        # trajectory node publishes its samples one tick ahead; docs/architecture.md,
        # design measurements). Nodes on sim time see the tick just after the odometry.
        if self.pub_clock is not None:
            data = self._enc.clock(ns)
            self.published[CLOCK_TOPIC] += 1
            self.pub_clock.publish(data)
        self.t_pub = time.monotonic()

    # ---- input ----------------------------------------------------------------------
    def _reject(self, reason: str, text: str):
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warn(f"command rejected ({reason}): {text} "
                               f"[{self.rejected[reason]} so far]", throttle_duration_sec=1.0)

    def _on_cmd(self, data: bytes):
        self.received[self.cmd_topic] += 1
        if self.done.done():
            return
        try:
            values, info = self._wrench.decode(data)
        except cdr.CdrError as exc:
            return self._reject("malformed", f"wrench: {exc}")
        ns = values["stamp"]
        tau, reason, text = self.core.check_command(ns, info["frame_id"],
                                                    values["force"] + values["torque"],
                                                    **self._clock_rules())
        self._command(ns, tau, None, reason, text)

    def _on_thrust_cmd(self, data: bytes):
        """Per-thruster forces (command_input thrusters): JointState effort by name."""
        topic = self.cfg["thruster_command_topic"]
        self.received[topic] += 1
        if self.done.done():
            return
        try:
            values, info = self._joint.decode(data)
        except cdr.CdrError as exc:
            return self._reject("malformed", f"thruster command: {exc}")
        ns = values["stamp"]
        f, reason, text = self.core.check_thrust_command(ns, info["name"], values["effort"],
                                                         **self._clock_rules())
        tau = None if f is None else self.core.actuators.model.B @ f
        self._command(ns, tau, f, reason, text)

    def _clock_rules(self) -> dict:
        """Lockstep: none (the awaited stamp decides). Real time: a command's stamp
        is judged against the wall clock (no lock-out by a future stamp)."""
        if self.lockstep:
            return {}
        return {"now_ns": self.get_clock().now().nanoseconds,
                "future_tolerance_ns": FUTURE_TOLERANCE_NS,
                "timeout_ns": int(self.cfg["command_timeout"] * NS)}

    def _command(self, ns, tau, forces, reason, text):
        """A checked command (wrench, or per-thruster forces with their wrench B f)."""
        if reason == "duplicate":
            self.duplicates += 1  # an answer to a re-published state: already applied
            return
        if reason is not None:
            return self._reject(reason, text)
        if not self.lockstep:
            self.core.accept(ns, tau, forces)
            self.last_cmd_wall = time.monotonic()
            return
        if ns != self.awaited_ns:
            what = "the state is not published yet" if self.awaited_ns is None else (
                f"awaiting {self.awaited_ns * 1e-9:.9f} s")
            reason = "stamp_in_past" if self.awaited_ns is not None and ns < self.awaited_ns \
                else "not_awaited_stamp"
            return self._reject(reason, f"stamp {ns * 1e-9:.9f} s, {what}")
        self.core.accept(ns, tau, forces)
        try:
            self.core.advance(tau, forces)
        except PlantDiverged as exc:
            return self._finish(1, f"error: {exc}")
        self._publish_actuators(ns)
        if self.core.finished:
            self._publish_state(self.core.stamp_ns)
            return self._finish(0, "duration_reached")
        self.awaited_ns = self.core.stamp_ns
        self._publish_state(self.awaited_ns)
        self.t_wait = self.t_pub

    def _publish_actuators(self, ns: int):
        """The realised wrench and thruster forces of the period that started at ``ns``."""
        core = self.core
        if self.pub_applied is not None:
            self.pub_applied.publish(self._enc_applied.wrench(ns, core.applied))
            self.published[contract.APPLIED_WRENCH] += 1
        if self.pub_thrust is not None:
            self.pub_thrust.publish(self._enc_thrust.encode(ns, core.actuators.f_cmd, core.thrust))
            self.published[contract.THRUSTERS] += 1

    # ---- lockstep watchdog --------------------------------------------------------------
    def _watchdog(self):
        if self.done.done():
            return
        now = time.monotonic()
        c = self.cfg
        if not self.started:
            n_sub = self.pub_odom.get_subscription_count()
            n_pub = self.sub_cmd.get_publisher_count()   # matched, not just discovered
            n_clk = self.pub_clock.get_subscription_count() if self.pub_clock is not None else 0
            missing = [t for t in self.wait_for_topics if self.count_publishers(t) < 1]
            matched = (n_sub >= c["min_odom_subscribers"] and n_pub >= 1
                       and n_clk >= c["min_clock_subscribers"])
            ready = matched and not missing
            # discovery -> matching: 0.2 s after this node's own endpoints matched,
            # for the command publisher's side to match this subscription too
            # (counted from the match, not from the start gate, which comes later:
            # the two waits overlap)
            if matched and self.t_ready is None:
                self.t_ready = now
            if not matched:
                self.t_ready = None
            if ready and now - self.t_ready >= (0.2 if self.wait_for_topics else 0.0):
                self.started = True
                self.awaited_ns = 0
                self._publish_state(0)
                self.t_wait = self.t_pub
                self.get_logger().info(f"graph ready ({n_sub} odometry subscriber(s), {n_pub} "
                                       f"command publisher(s)): lockstep started")
            elif now - self.t_start > c["startup_timeout"]:
                self._finish(1, f"error: graph not ready after startup_timeout = "
                             f"{c['startup_timeout']} s: {n_sub} of {c['min_odom_subscribers']} "
                             f"odometry subscribers matched on {self.odom_topic}, {n_pub} "
                             f"publisher(s) on {self.cmd_topic} (need >= 1), {n_clk} of "
                             f"{c['min_clock_subscribers']} /clock subscribers"
                             + (f", no publisher on {', '.join(missing)}" if missing else ""))
            return
        first = self.core.last_applied_ns is None
        limit = c["startup_timeout"] if first else c["command_timeout"]
        if now - self.t_wait > limit:
            which = "startup_timeout" if first else "command_timeout"
            self._finish(1, f"error: no command stamped {self.awaited_ns * 1e-9:.9f} s on "
                         f"{self.cmd_topic} within {which} = {limit} s (wall); last command "
                         f"{np.asarray(self.core.last_tau).tolist()}")
        elif now - self.t_pub > c["republish_period"]:
            self._publish_state(self.awaited_ns)

    # ---- real time ----------------------------------------------------------------------
    def _realtime_tick(self):
        if self.done.done():
            return
        fresh = (self.last_cmd_wall is not None
                 and time.monotonic() - self.last_cmd_wall <= self.cfg["command_timeout"])
        forces = None
        if fresh:
            tau, forces = self.core.last_tau, self.core.last_forces
        else:
            if self.last_cmd_wall is not None:
                if self.stale_periods == 0:
                    self.get_logger().warn(f"command older than command_timeout = "
                                           f"{self.cfg['command_timeout']} s: zero wrench")
                self.stale_periods += 1
            tau = np.zeros(6)
        now_ns = self.get_clock().now().nanoseconds
        try:
            self.core.advance(tau, forces)
        except PlantDiverged as exc:
            return self._finish(1, f"error: {exc}")
        self._publish_actuators(now_ns)
        self._publish_state(self.get_clock().now().nanoseconds)
        if self.core.finished:
            self._finish(0, "duration_reached")

    # ---- end --------------------------------------------------------------------------------
    def _finish(self, code: int, reason: str):
        if self.done.done():
            return
        self.exit_code, self.exit_reason = code, reason
        if code == 0:
            self.get_logger().info(f"duration reached: t = {self.plant.t:.6f} s, "
                                   f"{self.core.k} control steps")
        else:
            self.get_logger().error(reason)
        self.done.set_result(code)

    def flush(self, timeout_s: float = 5.0):
        """Wait until every subscriber acknowledged what we published (reliable QoS)."""
        from rclpy.duration import Duration
        for pub in (self.pub_clock, self.pub_odom):
            if pub is not None:
                try:
                    pub.wait_for_all_acked(Duration(seconds=timeout_s))
                except Exception:  # noqa: BLE001 - best effort at exit
                    pass

    def stats(self) -> dict:
        return {"node": "sim_node", "published": dict(self.published),
                "received": dict(self.received), "rejected": dict(self.rejected),
                "duplicates": self.duplicates, "stale_periods": self.stale_periods,
                "control_steps": self.core.k, "final_time": self.plant.t,
                "exit": self.exit_reason or "unknown"}

    def on_done(self):
        """The run's end (node_main.run_node, ``done``): wait for the subscribers."""
        self.flush()

    def write_stats(self, reason: str = "done"):
        """The stats file; a stop other than the run's end (``reason``: a signal, a
        shutdown, node_main.run_node's) is recorded as exit 'sigint'."""
        if reason != "done":
            self.exit_reason = self.exit_reason or "sigint"
        path = self.cfg["stats_file"] if hasattr(self, "cfg") else ""
        if path:
            with open(path, "w") as fh:
                json.dump(self.stats(), fh, indent=1)


def make_executor(kind: str = "events", context=None):
    """rclpy's EventsExecutor (measured faster than SingleThreadedExecutor for the
    lockstep loop, benchmarks/bench_sim_node.py); SingleThreadedExecutor on request
    or if absent."""
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:  # pragma: no cover - older rclpy
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def _yaml_problem(exc) -> str:
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}: " if mark is not None else ""
    return where + (getattr(exc, "problem", None) or str(exc).splitlines()[0])


def check_ros_args(argv) -> None:
    """StartupError for what rcl would refuse at ``rclpy.init`` with a traceback
    (and a log line of its own): an empty or unparsable ``-p NAME:=VALUE``, a
    list of mixed types, and a ``--params-file`` that cannot be read or is
    not YAML. rcl reads values as YAML 1.2, as here (rov_description.yaml12)."""
    import yaml

    from rov_description.yaml12 import parse_yaml

    args = list(argv)
    if "--ros-args" not in args:
        return
    args = args[args.index("--ros-args") + 1:]
    for i, a in enumerate(args):
        nxt = args[i + 1] if i + 1 < len(args) else None
        if a in ("-p", "--param") and nxt is not None and ":=" in nxt:
            name, _, value = nxt.partition(":=")
            rule = _rule(name) if name in PARAMS else "a value"
            if value == "":
                raise StartupError(f"parameter '{name}': empty value in '{a} {nxt}': must be "
                                   f"{rule}")
            try:
                v = parse_yaml(value)   # as rcl reads it: 1.5e3 a float
            except yaml.YAMLError as exc:
                raise StartupError(f"parameter '{name}': {value!r} is not a YAML value "
                                   f"({_yaml_problem(exc)}): must be {rule}") from None
            if isinstance(v, list) and len({type(x) for x in v}) > 1:
                raise StartupError(f"parameter '{name}': a list must hold values of one type "
                                   f"(floats as floats: 1.0, not 1), got {value}: must be {rule}")
        if a == "--params-file" and nxt is not None:
            try:
                with open(nxt, "rb") as fh:
                    raw = fh.read()
            except OSError as exc:
                raise StartupError(f"--params-file {nxt}: cannot be read "
                                   f"({exc.strerror or exc}): give a readable ROS 2 "
                                   f"parameters YAML file") from None
            try:
                yaml.safe_load(raw)
            except yaml.YAMLError as exc:
                raise StartupError(f"--params-file {nxt}: not valid YAML "
                                   f"({_yaml_problem(exc)})") from None


def main(argv=None):
    """The node's process (rov_description.node_main.run_node, the loop every node
    shares): the ROS arguments checked before rclpy.init (``check_ros_args``), the
    executor of the ``executor`` parameter, polled until the run's end (``done``:
    its exit code, after the subscribers have what was published) or a SIGINT or
    SIGTERM (exit 0, the stats' exit 'sigint'); a start-up error is one line,
    exit 2."""
    from rov_description.node_main import run_node

    return run_node(SimNode, StartupError, "sim_node", argv,
                    executor=lambda node: make_executor(node.cfg["executor"]),
                    done=lambda node: node.done, check_args=check_ros_args)


if __name__ == "__main__":
    sys.exit(main())
