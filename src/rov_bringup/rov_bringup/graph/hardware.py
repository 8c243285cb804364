"""``rov-bringup vehicle``: the trajectory and controller nodes in real time
against whatever driver publishes ``/rov/odom``, every topic recorded
(``run_vehicle``; the command's arguments and their checks are
commands/hardware.py).

    rov-bringup vehicle [EXPERIMENT] [--controller NAME] [--arm] [--duration S]
                        [--out DIR] [--silence S] [--foxglove [PORT]]
                        [--driver ardusub --connect URL | --driver mavros]

``--driver mavros`` starts rov_ardusub's ``mavros_bridge`` instead, for a
MAVROS that is already running (the controller then takes
``/mavros/local_position/odom``). ``--driver ardusub`` starts rov_ardusub's ``ardusub_driver`` beside the two
nodes (MAVLink to ArduSub at ``--connect``, docs/ardusub.md) and records its
``/diagnostics`` too; ``--arm`` then arms the vehicle through the driver's
service (MANUAL, acknowledged; a refusal is printed with ArduSub's reason)
before the controller, once the controller answers the odometry and the
references flow (``READY_WITHIN_S``: the driver fails safe when no command
follows its arm within 3 s), and the end of the run disarms both, the controller
first. A fail-safe of the driver (its diagnostics say ``failsafe`` or the link
is down) after arming ends the run. Without ``--driver`` the nodes run
against whatever driver publishes ``/rov/odom``.

The experiment gives the controller, its gains, the trajectory and the
nominal vehicle (its initial state and duration are unused: the vehicle is
where it is). The nodes run on the caller's ROS_DOMAIN_ID (the driver's), as
child processes that follow this one (``ROV_PARENT_PID``: a ``kill -9`` of
rov-bringup sends them SIGTERM, rov_control.executors.watch_parent), and
the recorder runs here, as for ``run`` (rov_bringup/graph/run.py), with the odometry
subscribed best effort (a MAVROS-like driver's QoS).

With ``--arm`` the controller is armed (``/controller_node/arm``) as soon as it
accepts: after the first valid odometry and reference. Without it, it waits
for someone else to call the service. The run ends, disarmed (the zero wrench)
and with its bag finalised, on Ctrl-C / SIGTERM, after ``--duration`` s, or
when no odometry came for ``--silence`` s after the first (the driver went
silent). A bag left without metadata.yaml by a ``kill -9`` is finalised
(rov_bringup/bag/repair.py) by the next ``rov-bringup vehicle`` that writes
next to it: each run folder holds ``vehicle.pid`` while it runs.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from rov_description import contract

from rov_bringup.graph.processes import (PARENT_ENV, log_tail, read_node_stats, start_node,
                                         stop_node)
from rov_bringup.experiment.record import resolved_gains, resolved_trajectory_params, run_record
from rov_bringup.experiment.outcome import finish_bag, unfinished_bag_message
from rov_bringup.graph.domains import caller_domain

PID_FILE = "vehicle.pid"


#: the drivers ``--driver`` starts: node name, module, the topics they add to the bag
DRIVERS = {"ardusub": ("ardusub_driver", "rov_ardusub.driver_node",
                       {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}),
           "mavros": ("mavros_bridge", "rov_ardusub.mavros_bridge",
                      {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"})}
#: s: the controller's commands and the references count as flowing (the vehicle may
#: be armed) while the last of each came this recently
READY_WITHIN_S = 0.5
#: with --driver mavros the controller takes MAVROS's odometry as it is (it fits the
#: contract: ENU map -> FLU base_link, best effort)
MAVROS_ODOM = "/mavros/local_position/odom"


#: the gains that bound a controller's output to a box (robust_ptnftsmc's)
BOX_GAINS = ("envelope", "tau_limit")


def driver_output_bound(exp: dict, gains: dict, driver: str | None) -> dict:
    """The controller's gains with its output bounded to what the driver's
    default method can realise: for a controller with a box bound (``envelope``
    and ``tau_limit``, robust_ptnftsmc) and ``--driver ardusub`` or ``mavros``
    (both send the pilot axes through ArduSub's mixer), ``envelope: box`` and
    ``tau_limit`` = the mixer's reachable box (rov_ardusub.mixer.output_bound,
    at the drivers' default voltage and directions). The thrust envelope the
    controller bounds by otherwise is wider than the mixer's range: the
    start-up wrenches of a large error came back 38-47 % off (docs/ardusub.md).
    Left as they are: an experiment that sets ``envelope`` or ``tau_limit``
    itself, no driver of ours, and a controller without a box bound (the
    paper's four laws: the mixer inverse then gives its weighted least-squares
    answer). tests/test_ardusub_flight.py
    ``test_vehicle_command_bounds_the_controller_by_the_mixers_range``."""
    if driver not in DRIVERS or set(BOX_GAINS) & set(exp.get("gains") or {}) \
            or not set(BOX_GAINS) <= set(gains):
        return gains
    from rov_ardusub.mixer import output_bound

    box = output_bound(exp["vehicle"])
    return {**gains, "envelope": "box", "tau_limit": [float(x) for x in box]}


#: the gains a controller takes from the simulated disturbance (robust_ptnftsmc's
#: gains_from_run: its plan's current and wrench, its model's water current, its
#: filter's wave frequency): on a vehicle the water is not the experiment's
PLAN_GAINS = ("current_bound", "plan_wrench_bound", "plan_wrench_constant", "plan_wave_amplitude",
              "plan_wave_frequency", "plan_wave_phase", "water_current", "wave_frequency")


def vehicle_plan_gains(exp: dict, gains: dict) -> dict:
    """The gains with the plan's current and external wrench (and the model's
    water current) back at the controller's defaults (the plan's worst case it
    is shipped with; no current in the model), unless the
    experiment's ``gains`` set them: the experiment's ``disturbance`` describes
    the simulator's water, not the vehicle's."""
    from rov_control.controllers import default_params

    keep = set(exp.get("gains") or {})
    reset = [k for k in PLAN_GAINS if k in gains and k not in keep]
    if not reset:
        return gains
    d = default_params(exp["controller"])
    return {**gains, **{k: d[k] for k in reset}}


def vehicle_parameters(exp: dict, gains: dict, stats_dir: Path, timeout: float,
                       driver: str | None = None, connect: str | None = None) -> dict:
    """The params file of the two real-time nodes (and of the driver, if one)."""
    traj = {"trajectory": exp["trajectory"], "lockstep": False, "rate": 50.0,
            "stats_file": str(stats_dir / "trajectory_node.json")}
    tp = resolved_trajectory_params(exp)
    if tp:
        traj[exp["trajectory"]] = tp
    ctrl = {"controller": exp["controller"], "lockstep": False, "timeout": float(timeout),
            "vehicle": exp["controller_vehicle"] or exp["vehicle"], "euler_seed": [0.0],
            exp["controller"]: gains, "stats_file": str(stats_dir / "controller_node.json")}
    out = {"trajectory_node": {"ros__parameters": traj},
           "controller_node": {"ros__parameters": ctrl}}
    if driver == "ardusub":
        out["ardusub_driver"] = {"ros__parameters": {
            "connect": connect, "vehicle": exp["vehicle"], "cmd_timeout": float(timeout),
            "stats_file": str(stats_dir / "ardusub_driver.json")}}
    elif driver == "mavros":
        ctrl["odom_topic"] = MAVROS_ODOM
        out["mavros_bridge"] = {"ros__parameters": {
            "vehicle": exp["vehicle"], "cmd_timeout": float(timeout),
            "stats_file": str(stats_dir / "mavros_bridge.json")}}
    return out


def repair_orphans(parent: Path, out=sys.stdout) -> list[Path]:
    """Finalise the bags of earlier vehicle runs under ``parent`` whose process
    died without closing them (``vehicle.pid`` of a process that is gone)."""
    from rov_bringup.bag.repair import needs_recovery, recover

    fixed = []
    if not parent.is_dir():
        return fixed
    for pid_file in sorted(parent.glob(f"*/{PID_FILE}")):
        try:
            pid = int(pid_file.read_text().strip())
        except (OSError, ValueError):
            pid = -1
        if pid > 0 and _alive(pid):
            continue
        bag = pid_file.parent / "bag"
        if bag.is_dir() and needs_recovery(bag):
            counts = recover(bag)
            print(f"rov-bringup: finalised the bag of an interrupted run: {bag} "
                  f"({sum(counts.values())} messages)", file=out, flush=True)
            fixed.append(bag)
        pid_file.unlink(missing_ok=True)
    return fixed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Arm:
    """An arm service (SetBool) called from this process: the controller's
    (``/controller_node/arm``) or a driver's (``/<driver>/arm``)."""

    def __init__(self, ctx, service="/controller_node/arm", node=None, executor=None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import SetBool

        self.SetBool = SetBool
        self.own = node is None
        self.node = node or rclpy.create_node("rov_vehicle", context=ctx,
                                              start_parameter_services=False)
        self.client = self.node.create_client(SetBool, service)
        self.ex = executor or SingleThreadedExecutor(context=ctx)
        if self.own:
            self.ex.add_node(self.node)

    def call(self, data: bool, timeout: float = 2.0):
        """-> (success, message) or None when the service did not answer."""
        if not self.client.service_is_ready():
            return None
        fut = self.client.call_async(self.SetBool.Request(data=data))
        self.ex.spin_until_future_complete(fut, timeout_sec=timeout)
        if not fut.done() or fut.result() is None:
            return None
        r = fut.result()
        return r.success, r.message

    def close(self):
        if self.own:
            self.ex.shutdown(timeout_sec=1.0)
            self.node.destroy_node()


class _DriverWatch:
    """The driver's ``/diagnostics``: its state, reason and link, read in the
    run's loop (``poll`` spins the arm node's executor without blocking)."""

    def __init__(self, armer, name: str = "ardusub_driver"):
        from diagnostic_msgs.msg import DiagnosticArray

        self.armer = armer
        self.name = name
        self.values: dict = {}
        self.message = ""
        armer.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 10)

    def _on(self, msg):
        for st in msg.status:
            if st.name.startswith(self.name):
                self.values = {kv.key: kv.value for kv in st.values}
                self.message = st.message

    def poll(self):
        self.armer.ex.spin_once(timeout_sec=0.0)


def run_vehicle(exp: dict, out: Path, *, arm: bool = False, duration: float = 0.0,
                silence: float = 2.0, timeout: float = 0.5, stream=sys.stdout,
                driver: str | None = None, connect: str | None = None,
                domain: int | None = None) -> int:
    """Run the two nodes against the driver until Ctrl-C, ``duration`` (s, 0 =
    no limit) or ``silence`` s without odometry; -> exit code (0 ok, 1 a node died
    or the driver failed safe). ``driver``: one of DRIVERS, started here too.
    ``domain``: --domain (default this environment's ROS_DOMAIN_ID, the
    driver's). The run's record names the driver (or "external") as its
    actuators and sensing (``run_record``'s ``plant``), not the experiment's
    simulated ones."""
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from rov_bringup.bag.errors import BagError
    from rov_bringup.bag.writer import BagWriter
    from rov_bringup.graph.domains import domain_line
    from rov_bringup.graph.recorder import DrainThread, Recorder, recorder_qos
    from rov_bringup.experiment.scene import SceneRecorder

    def say(text):
        print(f"[vehicle] {text}", file=stream, flush=True)

    gains = driver_output_bound(exp, vehicle_plan_gains(exp, resolved_gains(exp)), driver)
    resolved_trajectory_params(exp)
    out = Path(out)
    repair_orphans(out.parent, stream)
    out.mkdir(parents=True, exist_ok=False)
    (out / PID_FILE).write_text(str(os.getpid()))
    logs, stats = out / "logs", out / "stats"
    logs.mkdir()
    stats.mkdir()
    params_file = out / "params.yaml"
    params_file.write_text(yaml.safe_dump(vehicle_parameters(exp, gains, stats, timeout,
                                                             driver, connect), sort_keys=True))
    env = dict(os.environ)
    env[PARENT_ENV] = str(os.getpid())
    shared = domain is not None
    if shared:
        env["ROS_DOMAIN_ID"] = str(int(domain))
    domain = caller_domain(env)
    print(domain_line("vehicle", domain, shared).replace("(its own)", "(this environment's)"),
          file=stream, flush=True)

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("rov_recorder", context=ctx, start_parameter_services=False)
    writer = BagWriter(out / "bag")
    # the driver's odometry is best effort (sensor data): a reliable reader would not match
    topics = dict(contract.REALTIME_TOPICS)
    odom_topic = contract.ODOM
    if driver:
        topics.update(DRIVERS[driver][2])
    if driver == "mavros":
        odom_topic = MAVROS_ODOM
        topics[MAVROS_ODOM] = topics.pop(contract.ODOM)
    qos = {t: recorder_qos() for t in topics}
    qos[odom_topic] = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                    reliability=ReliabilityPolicy.BEST_EFFORT)
    # log time = the stamp (wall clock in real time; the recorder drains without a
    # time source, recorder.py)
    # /tf, /tf_static, /robot_description and the paths from the driver's odometry and
    # the trajectory node's reference (experiment/scene.py)
    scene = SceneRecorder(node, writer)
    scene.start(time.time_ns())
    recorder = Recorder(node, writer, topics, qos, times="stamp",
                        taps={contract.ODOM: scene.odometry,
                              contract.REFERENCE: scene.reference})
    drain = DrainThread(recorder)
    armer = _Arm(ctx)
    # /rov/armed as the controller says it: a "disarmed" after its first one (at
    # its start) is an operator's disarm request; from then on nothing here re-arms
    armed_msgs: list[str] = []
    from std_msgs.msg import Header
    from rov_description.ros_params import armed_qos
    armer.node.create_subscription(Header, contract.ARMED,
                                   lambda m: armed_msgs.append(m.frame_id), armed_qos())
    operator_disarmed = False
    vehicle_armer = watch = None
    if driver:
        vehicle_armer = _Arm(ctx, f"/{DRIVERS[driver][0]}/arm", armer.node, armer.ex)
        watch = _DriverWatch(armer, DRIVERS[driver][0])
    vehicle_armed = driver is None       # with no driver of ours, only the controller arms
    refusal_said = None
    next_vehicle_try = 0.0
    procs: dict[str, subprocess.Popen] = {}
    code, reason = 0, ""
    t0 = time.monotonic()
    armed_at = None
    last_odom_count, last_odom_t = 0, None
    # the controller is ready when it answers odometry (a zero wrench while disarmed)
    # and the references flow: only then is the vehicle armed, since the driver fails
    # safe when no command follows its arm within first_command_timeout (3 s), and a
    # controller starting on a loaded machine (imports, compiled kernels) took longer
    # than that after the driver's first odometry
    flowing = {contract.CMD_WRENCH: [0, None], contract.REFERENCE: [0, None]}
    waiting_said = False
    try:
        nodes = [("trajectory_node", "rov_control.trajectory_node"),
                 ("controller_node", "rov_control.controller_node")]
        if driver:
            nodes.append(DRIVERS[driver][:2])
        for name, module in nodes:
            procs[name] = start_node(name, module, params_file, env, logs)
        say(f"{exp['controller']} on {exp['trajectory']}, domain {domain}, waiting for "
            f"odometry on {odom_topic}; bag: {out / 'bag'}")
        next_try = 0.0
        while True:
            now = time.monotonic()
            for name, p in procs.items():
                if p.poll() is not None:
                    raise RuntimeError(f"{name} exited with code {p.returncode}:\n"
                                       f"{log_tail(logs / (name + '.log'))}")
            if drain.errors:
                raise RuntimeError(f"the recorder failed: {drain.errors[0]}")
            n = recorder.counts.get(odom_topic, 0)
            if n != last_odom_count:
                if last_odom_t is None:
                    say(f"odometry from the driver after {now - t0:.1f} s")
                last_odom_count, last_odom_t = n, now
            for topic, seen in flowing.items():
                c = recorder.counts.get(topic, 0)
                if c != seen[0]:
                    seen[0], seen[1] = c, now
            controller_ready = all(t is not None and now - t < READY_WITHIN_S
                                   for _c, t in flowing.values())
            if watch is not None:
                watch.poll()
                if vehicle_armed and driver and armed_at is not None and (
                        watch.values.get("state") in ("failsafe", "no_link")):
                    raise RuntimeError(f"the driver failed safe: {watch.message}")
            if arm and not vehicle_armed and last_odom_t is not None and not controller_ready \
                    and not waiting_said:
                waiting_said = True
                say("waiting for the controller to answer the odometry before arming the "
                    "vehicle")
            if arm and not vehicle_armed and last_odom_t is not None and controller_ready \
                    and now >= next_vehicle_try:
                r = vehicle_armer.call(True, timeout=6.0)
                next_vehicle_try = time.monotonic() + 2.0
                if r is not None and r[0]:
                    vehicle_armed = True
                    say(f"vehicle armed: {r[1]}")
                elif r is not None and r[1] != refusal_said:
                    refusal_said = r[1]
                    say(f"the vehicle refused to arm (trying again every 2 s): {r[1]}")
            armer.ex.spin_once(timeout_sec=0.0)
            if arm and not operator_disarmed and armed_at is None \
                    and armed_msgs[1:].count("disarmed"):
                operator_disarmed = True
                say("disarmed by an operator before the arm took: not arming again (call "
                    "/controller_node/arm with data: true to arm)")
            if arm and vehicle_armed and armed_at is None and last_odom_t is not None \
                    and now >= next_try and not operator_disarmed:
                r = armer.call(True)
                next_try = now + 0.25
                if r is not None and r[0]:
                    armed_at = now
                    say(f"armed: {r[1]}")
            if duration > 0 and now - t0 >= duration:
                reason = f"duration {duration:g} s reached"
                break
            if last_odom_t is not None and now - last_odom_t > silence:
                reason = f"the driver went silent (no odometry for {silence:g} s)"
                break
            time.sleep(0.05)
    except KeyboardInterrupt:
        reason, code = "interrupted (Ctrl-C)", 130
    except RuntimeError as exc:
        reason, code = str(exc), 1
    finally:
        # Once stopping, a further Ctrl-C must not cut the disarm, the nodes' stop or
        # the bag's finalisation short (a KeyboardInterrupt inside rclpy's shutdown
        # aborts the process): it is acknowledged and the stop goes on.
        # tests/test_vehicle_bringup.py::test_two_sigints_finalise_the_vehicle_bag_and_exit_130
        signal.signal(signal.SIGINT, _stopping)
        try:
            if "controller_node" in procs and procs["controller_node"].poll() is None:
                r = armer.call(False)
                if r is not None:
                    say(f"disarmed: {r[1]}")
            if vehicle_armer is not None and procs.get(DRIVERS[driver][0]) is not None \
                    and procs[DRIVERS[driver][0]].poll() is None:
                r = vehicle_armer.call(False)
                if r is not None:
                    say(f"vehicle disarmed: {r[1]}")
        except KeyboardInterrupt:
            pass
        recorder.add_silent_topics()   # their QoS while the publishers are there
        for name in ("controller_node", "trajectory_node") + (
                (DRIVERS[driver][0],) if driver else ()):
            if name in procs:
                stop_node(procs[name])
        node_stats = read_node_stats(stats)
        bag_error = None
        try:
            time.sleep(0.2)
            drain.stop()
            recorder.stop()
            try:   # the paths' newest poses (the drain thread, which fed them, is done)
                scene.finish()
            except BagError:   # a full disk: finish_bag reports the bag as unfinished
                pass
        finally:
            by = driver or "external"   # --driver, or a driver started on its own
            plant = {"actuators": {"kind": "driver", "driver": by},
                     "sensing": {"kind": "driver", "driver": by, "odometry": contract.ODOM,
                                 "qos": "best_effort"}}
            bag_error = finish_bag(writer, "rov_run", run_record(exp, exp["name"], "", "vehicle",
                                                                 gains, node_stats, plant=plant))
            armer.close()
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            (out / PID_FILE).unlink(missing_ok=True)
    if bag_error is not None:   # a full disk: the vehicle was disarmed, the bag kept as written
        reason, code = unfinished_bag_message(bag_error, out / "bag", reason), 1
    say(f"stopped: {reason}; {sum(recorder.counts.values())} messages recorded "
        f"({', '.join(f'{t} {c}' for t, c in recorder.counts.items())}); bag: {out / 'bag'}")
    if code:
        print(reason, file=sys.stderr)
    return code


def _stopping(_signum, _frame):
    print("[vehicle] already stopping: disarming and finalising the bag", file=sys.stderr,
          flush=True)
