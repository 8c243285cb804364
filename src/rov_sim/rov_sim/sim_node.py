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
from rosgraph_msgs.msg import Clock

from rov_description import cdr, contract, frames
from rov_description.ros_params import (NamesUndeclared, qos_overrides, topic_qos,
                                        undeclared_overrides)
from rov_description.vehicle import VehicleError, load_vehicle

from .core import SimCore
from .plant import Disturbance, Plant, PlantDiverged, Uncertainty

QOS = topic_qos()  # every topic of the sim, as the contract says
CLOCK_TOPIC = contract.CLOCK
NS = 1_000_000_000
#: real time: a command stamped further ahead of the wall clock is refused
FUTURE_TOLERANCE_NS = 50_000_000


class StartupError(RuntimeError):
    """Bad parameters: the message names the parameter and the allowed range."""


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


#: name -> (default, descriptor). Floats are written as floats (ROS is strict).
PARAMS = {
    "vehicle": ("bluerov2_heavy", _desc("true plant's vehicle: shipped name or YAML path")),
    "dt": (0.001, _desc("RK4 step, s", 1e-6, 0.1)),
    "control_period": (0.001, _desc(
        "s between published states (an integer multiple of dt; the wrench is held over it)",
        1e-6, 10.0)),
    "initial_eta": ([0.0] * 6, _desc(
        "initial pose [x y z phi theta psi], m and rad, NED / ZYX Euler (any real angles)")),
    "initial_nu": ([0.0] * 6, _desc("initial body velocity [u v w p q r], m/s and rad/s, FRD")),
    "uncertainty.dM": (0.0, _desc("true M = (1 + dM) M (relative error, > -1)", -1.0, 100.0)),
    "uncertainty.dC": (0.0, _desc("true C(nu) = (1 + dC) C(nu) (> -1)", -1.0, 100.0)),
    "uncertainty.dD": (0.0, _desc("true D(nu) = (1 + dD) D(nu) (> -1)", -1.0, 100.0)),
    "uncertainty.dg": (0.0, _desc("true g = (1 + dg) g (> -1)", -1.0, 100.0)),
    "disturbance.constant": ([0.0] * 6, _desc(
        "constant part of tau_d, body [X Y Z K M N], N and N m")),
    "disturbance.amplitude": ([0.0] * 6, _desc(
        "amplitude of the sinusoidal part of tau_d (>= 0), per axis")),
    "disturbance.frequency_hz": ([0.0] * 6, _desc("frequency of the sinusoid (>= 0), Hz")),
    "disturbance.phase": ([0.0] * 6, _desc("phase of the sinusoid, rad")),
    "disturbance.current_ned": ([0.0] * 3, _desc(
        "constant irrotational water current, NED m/s (enters C_A and D via nu_r)")),
    "saturate": (False, _desc("clip the wrench per axis to the vehicle's thruster limits")),
    "lockstep": (True, _desc(
        "true: sim time, publish /clock, wait for each command; false: real time (wall clock)")),
    "duration": (0.0, _desc("sim s to run, then publish the final state and exit; 0 = forever",
                            0.0, 1e7)),
    "command_timeout": (5.0, _desc(
        "wall s; lockstep: stop with an error if the awaited command does not come; "
        "real time: a command older than this is zeroed", 1e-3, 3600.0)),
    "startup_timeout": (60.0, _desc(
        "wall s to wait for the graph and for the first command (lockstep)", 1e-3, 3600.0)),
    "republish_period": (0.5, _desc(
        "wall s; lockstep: publish the current /clock + odometry again if no command came",
        1e-3, 3600.0)),
    "world_frame": (contract.WORLD_FRAME, _desc(
        "odometry header.frame_id: " + ", ".join(frames.NED_WORLD_FRAMES + frames.ENU_WORLD_FRAMES)
        + " (NED or ENU pose)")),
    "body_frame": (contract.BODY_FRAME, _desc(
        "odometry child_frame_id and the required command frame: "
        + ", ".join(frames.FRD_BODY_FRAMES + frames.FLU_BODY_FRAMES) + " (FRD or FLU)")),
    "odom_topic": (contract.ODOM, _desc("nav_msgs/Odometry output")),
    "cmd_topic": (contract.CMD_WRENCH, _desc("geometry_msgs/WrenchStamped input")),
    "min_odom_subscribers": (1, _desc(
        "lockstep: matched odometry subscribers (and >= 1 command publisher) to wait for "
        "before the first publication", ilo=0, ihi=1000)),
    "stats_file": ("", _desc("if set, JSON counts written here on exit")),
    "executor": ("events", _desc(
        "rclpy executor: 'events' (rclpy.experimental.EventsExecutor, the faster one) or "
        "'single' (SingleThreadedExecutor)")),
}


def _num(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise StartupError(f"parameter '{name}': must be a finite number, got {v!r}")
    return float(v)


def build_config(values: dict) -> dict:
    """Validate raw parameter values (name -> value) into the run's configuration.

    Pure (no ROS); raises StartupError naming the parameter and the rule."""
    c = dict(values)
    dt, cp = _num("dt", c["dt"]), _num("control_period", c["control_period"])
    n_sub = round(cp / dt)
    if n_sub < 1 or abs(n_sub * dt - cp) > 1e-9 * cp:
        raise StartupError(f"parameter 'control_period' = {cp}: must be an integer multiple "
                           f"of dt = {dt} (>= dt)")
    cp_ns = round(cp * NS)
    if abs(cp_ns - cp * NS) > 1e-3:
        raise StartupError(f"parameter 'control_period' = {cp}: must be a whole number of ns")
    c["n_sub"], c["cp_ns"] = n_sub, cp_ns
    dur = _num("duration", c["duration"])
    if dur < 0:
        raise StartupError(f"parameter 'duration' = {dur}: must be >= 0 (0 = run forever)")
    # the run ends at the first control instant at or after duration
    c["k_end"] = math.ceil(dur / cp - 1e-9) if dur > 0 else 0
    for name in ("initial_eta", "initial_nu"):
        a = list(c[name])
        if len(a) != 6 or not all(isinstance(v, float) and math.isfinite(v) for v in a):
            raise StartupError(f"parameter '{name}': must be 6 finite doubles, got {a}")
    try:
        c["uncertainty"] = Uncertainty(**{k: c[f"uncertainty.{k}"] for k in ("dM", "dC", "dD", "dg")})
        c["disturbance"] = Disturbance(**{k: list(c[f"disturbance.{k}"]) for k in (
            "constant", "amplitude", "frequency_hz", "phase", "current_ned")})
    except ValueError as exc:
        name = str(exc).split(":")[0].split(" ")[0]
        pname = name.replace("Uncertainty.", "uncertainty.").replace("Disturbance.", "disturbance.")
        raise StartupError(f"parameter '{pname}': {exc}") from None
    try:
        c["world"] = frames.world_convention(c["world_frame"])
    except ValueError as exc:
        raise StartupError(f"parameter 'world_frame': {exc}") from None
    try:
        c["body"] = frames.body_convention(c["body_frame"])
    except ValueError as exc:
        raise StartupError(f"parameter 'body_frame': {exc}") from None
    if c["executor"] not in ("events", "single"):
        raise StartupError(f"parameter 'executor' = {c['executor']!r}: must be 'events' or 'single'")
    for name in ("odom_topic", "cmd_topic"):
        if not c[name] or not c[name].startswith("/"):
            raise StartupError(f"parameter '{name}' = {c[name]!r}: must be an absolute topic name")
    try:
        c["vehicle_obj"] = load_vehicle(c["vehicle"])
    except VehicleError as exc:
        raise StartupError(f"parameter 'vehicle': {exc}") from None
    return c


class SimNode(NamesUndeclared, Node):  # a run-time set of an unknown name is refused naming it
    def __init__(self, **kw):
        super().__init__("sim_node", **kw)
        values = {}
        for name, (default, desc) in PARAMS.items():
            try:
                values[name] = self.declare_parameter(name, default, desc).value
            except Exception as exc:  # wrong type or out of range from a params file
                floaty = isinstance(default, float) or (
                    isinstance(default, list) and isinstance(default[0], float))
                hint = " (write floats as floats: 1.0, not 1)" if floaty else ""
                raise StartupError(f"parameter '{name}': {exc}{hint}; "
                                   f"{desc.description}") from None
        if self.get_parameter("use_sim_time").value:
            raise StartupError("parameter 'use_sim_time': the simulator makes the clock; "
                               "it must run on the wall clock (use_sim_time false)")
        c = self.cfg = build_config(values)
        self.lockstep = bool(c["lockstep"])
        plant = Plant(c["vehicle_obj"], dt=c["dt"], uncertainty=c["uncertainty"],
                      disturbance=c["disturbance"], saturate=c["saturate"])
        plant.reset(c["initial_eta"], c["initial_nu"], t0=0.0)
        # the step itself, ROS-free (rov_sim.core): this node decodes commands,
        # calls the core and encodes its odometry
        self.core = SimCore(plant, c["n_sub"], c["cp_ns"], c["k_end"], c["world_frame"],
                            c["body_frame"])
        self.plant = plant
        self.world_frame, self.body_frame = c["world_frame"], c["body_frame"]
        self.odom_topic, self.cmd_topic = c["odom_topic"], c["cmd_topic"]
        self.done = Future()
        self.exit_reason = None
        self.exit_code = 0

        qo = qos_overrides()   # qos_overrides.<topic>.<publisher|subscription>.<policy>
        self.pub_odom = self.create_publisher(Odometry, self.odom_topic, QOS,
                                              qos_overriding_options=qo)
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, QOS, qos_overriding_options=qo) \
            if self.lockstep else None
        # raw CDR in and out (rov_description.cdr says why)
        self.create_subscription(WrenchStamped, self.cmd_topic, self._on_cmd, QOS, raw=True,
                                 qos_overriding_options=qo)
        self.published = {self.odom_topic: 0}
        if self.lockstep:
            self.published[CLOCK_TOPIC] = 0
        self.received = {self.cmd_topic: 0}
        self.rejected: dict[str, int] = {}
        self.duplicates = 0
        self.stale_periods = 0

        self.awaited_ns = None          # lockstep: stamp of the state waiting for its command
        self.last_cmd_wall = None       # real time: monotonic time of the last accepted command
        self.started = False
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

    # ---- output -------------------------------------------------------------------
    def _publish_state(self, ns: int):
        self.pub_odom.publish(self._enc.odometry(ns, *self.core.odometry()))
        self.published[self.odom_topic] += 1
        # /clock after the odometry: the odometry is on the critical path of the
        # lockstep loop (the controller answers it), the tick is not (the
        # trajectory node publishes its samples one tick ahead; docs/architecture.md,
        # design measurements). Nodes on sim time see the tick just after the odometry.
        if self.pub_clock is not None:
            self.pub_clock.publish(self._enc.clock(ns))
            self.published[CLOCK_TOPIC] += 1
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
        if self.lockstep:
            tau, reason, text = self.core.check_command(ns, info["frame_id"],
                                                        values["force"] + values["torque"])
        else:  # real time: the stamp judged against the wall clock (no lock-out)
            tau, reason, text = self.core.check_command(
                ns, info["frame_id"], values["force"] + values["torque"],
                now_ns=self.get_clock().now().nanoseconds,
                future_tolerance_ns=FUTURE_TOLERANCE_NS,
                timeout_ns=int(self.cfg["command_timeout"] * NS))
        if reason == "duplicate":
            self.duplicates += 1  # an answer to a re-published state: already applied
            return
        if reason is not None:
            return self._reject(reason, text)
        if not self.lockstep:
            self.core.accept(ns, tau)
            self.last_cmd_wall = time.monotonic()
            return
        if ns != self.awaited_ns:
            what = "the state is not published yet" if self.awaited_ns is None else (
                f"awaiting {self.awaited_ns * 1e-9:.9f} s")
            reason = "stamp_in_past" if self.awaited_ns is not None and ns < self.awaited_ns \
                else "not_awaited_stamp"
            return self._reject(reason, f"stamp {ns * 1e-9:.9f} s, {what}")
        self.core.accept(ns, tau)
        try:
            self.core.advance(tau)
        except PlantDiverged as exc:
            return self._finish(1, f"error: {exc}")
        if self.core.finished:
            self._publish_state(self.core.stamp_ns)
            return self._finish(0, "duration_reached")
        self.awaited_ns = self.core.stamp_ns
        self._publish_state(self.awaited_ns)
        self.t_wait = self.t_pub

    # ---- lockstep watchdog --------------------------------------------------------------
    def _watchdog(self):
        if self.done.done():
            return
        now = time.monotonic()
        c = self.cfg
        if not self.started:
            n_sub = self.pub_odom.get_subscription_count()
            n_pub = self.count_publishers(self.cmd_topic)
            if n_sub >= c["min_odom_subscribers"] and n_pub >= 1:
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
                             f"publisher(s) on {self.cmd_topic} (need >= 1)")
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
        if fresh:
            tau = self.core.last_tau
        else:
            if self.last_cmd_wall is not None:
                if self.stale_periods == 0:
                    self.get_logger().warn(f"command older than command_timeout = "
                                           f"{self.cfg['command_timeout']} s: zero wrench")
                self.stale_periods += 1
            tau = np.zeros(6)
        try:
            self.core.advance(tau)
        except PlantDiverged as exc:
            return self._finish(1, f"error: {exc}")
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

    def write_stats(self):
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


def main(argv=None):
    rclpy.init(args=argv)
    node = None
    code = 0
    try:
        try:
            node = SimNode()
        except StartupError as exc:
            print(f"sim_node: error: {exc}", file=sys.stderr)
            return 2
        executor = make_executor(node.cfg["executor"])
        executor.add_node(node)
        # Deviation from the obvious spin_until_future_complete(done): rclpy 7.1.6's
        # EventsExecutor never returns from it without a timeout (measured), so poll.
        while not node.done.done() and rclpy.ok():
            executor.spin_until_future_complete(node.done, timeout_sec=0.25)
        if node.done.done():
            code = node.exit_code
            node.flush()
        else:
            node.exit_reason = node.exit_reason or "sigint"
    except KeyboardInterrupt:
        if node is not None:
            node.exit_reason = node.exit_reason or "sigint"
    except rclpy.executors.ExternalShutdownException:
        if node is not None:
            node.exit_reason = node.exit_reason or "sigint"
    finally:
        if node is not None:
            node.write_stats()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
