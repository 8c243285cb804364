"""mavros_bridge: the controller's wrench to a BlueROV2 Heavy through a running MAVROS
(docs/ardusub.md, "Through MAVROS").

``ros2 run rov_ardusub mavros_bridge``

For users who already run MAVROS (mavlink/mavros, ROS 2) against ArduSub. It shares
the mixer inverse (rov_ardusub.mixer) and the failure rules (rov_ardusub.rules) with
``ardusub_driver``:

* ``/rov/cmd_wrench`` -> ``/mavros/rc/override`` (mavros_msgs/OverrideRCIn, reliable:
  MAVROS subscribes it reliable, depth 10), at ``rate`` Hz: neutral unless armed; the
  newest wrench by ``method`` (``pilot``: channels 1-6 through the inverse of
  ArduSub's mixer, the default; ``passthrough``: channels 9-16). MAVROS sends each
  message once and never repeats it: ArduSub's pilot-input failsafe (3 s) is the
  second line when this node dies. A wrench unstamped, stamped more than 2 s ago or
  ahead of the clock (``rules.command_problem``, the driver's rule) is no command: a
  stream of them ends in the stale-command failsafe;
* ``~/arm`` (std_srvs/SetBool): MANUAL through ``/mavros/set_mode`` (which answers
  before the vehicle switches: confirmed on ``/mavros/state``), then
  ``/mavros/cmd/arming`` (waits for ArduSub's ACK), confirmed by ``/mavros/state``;
  a refusal carries the last ``/mavros/statustext/recv``. Refused while the odometry
  (``/mavros/local_position/odom``, which fits the controller's contract as it is)
  is older than 1 s: no position source, no arming;
* watches ``/mavros/state`` (reliable, transient local; one per vehicle heartbeat):
  not connected or silent for ``link_timeout`` -> lost link; a mode that is not MANUAL
  or a disarm by someone else -> fail safe; ``/rov/armed`` going to disarmed disarms;
  a second publisher on ``cmd_topic`` -> fail safe, arming refused (the driver's rule);
* every fault: neutral overrides and ``/mavros/cmd/arming`` false, as the driver;
* ``/diagnostics`` at 1 Hz and at every change of state, as the driver's
  (rov_ardusub.diagnostics): link, state and reason, mode, armed, whether MAVROS
  is connected, position, the last STATUSTEXT, the last refusal, the method, the
  override channels sent, counts.

MAVROS's own ``system_id`` must be SYSID_MYGCS (255): ArduSub drops overrides from any
other sysid without a word (docs/ardusub.md). tests/test_mavros_bridge.py runs it
against a MAVROS-like double (tests/mavros_double.py) in front of the ArduSub double.
"""
from __future__ import annotations

import sys
import threading
import time

from rov_description import contract
from rov_description.node_main import run_node

from . import mixer
from .diagnostics import DIAGNOSTICS, diagnostic_array
from .params import StartupError, check_shared, check_topics, declare_all
from .rules import (MANUAL, Rules, command_problem, command_wrench, mode_name,
                    publishers_problem)

DEFAULTS = {"method": "pilot", "vehicle": "bluerov2_heavy",
            "voltage": mixer.DRIVER_VOLTAGE, "directions": [1, 1, 1, 1, 1, 1, 1, 1],
            "rate": 50.0, "cmd_timeout": 0.5,
            "link_timeout": 2.5, "mavros": "/mavros", "cmd_topic": contract.CMD_WRENCH,
            "odom_topic": "/mavros/local_position/odom", "stats_file": ""}


def make_node(argv=None):
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from mavros_msgs.msg import OverrideRCIn, State, StatusText
    from mavros_msgs.srv import CommandBool, SetMode
    from nav_msgs.msg import Odometry
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.node import Node
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                           qos_profile_sensor_data)
    from std_msgs.msg import Header
    from std_srvs.srv import SetBool

    from rov_description.ros_params import armed_qos, topic_qos

    class Bridge(Node):
        lockstep = False

        def __init__(self):
            super().__init__("mavros_bridge")
            p = declare_all(self, DEFAULTS)
            check_topics(p, ("mavros", "odom_topic", "cmd_topic"))
            self.tm = check_shared(p)
            d = list(p["directions"])
            self.p, self.np = p, np
            self.inverse = mixer.PilotInverse(self.tm, d)
            self.passthrough = p["method"] == "passthrough"
            self.rules = Rules(cmd_timeout=p["cmd_timeout"], link_timeout=p["link_timeout"])
            self.lock = threading.RLock()
            self.tau = np.zeros(6)
            self.last_odom = None
            self.statustexts: list[str] = []
            self.OverrideRCIn, self.SetMode, self.CommandBool = OverrideRCIn, SetMode, CommandBool
            self.channels_for(np.array([1.0, 0, 0, 0, 0, 0]))     # load the kernels now
            ns = p["mavros"].rstrip("/")
            cb = ReentrantCallbackGroup()
            self.override_pub = self.create_publisher(
                OverrideRCIn, f"{ns}/rc/override",
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE))
            state_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(State, f"{ns}/state", self._state, state_qos,
                                     callback_group=cb)
            self.create_subscription(StatusText, f"{ns}/statustext/recv", self._text, 10,
                                     callback_group=cb)
            self.create_subscription(Odometry, p["odom_topic"], self._odom,
                                     qos_profile_sensor_data, callback_group=cb)
            self.create_subscription(WrenchStamped, p["cmd_topic"], self._command, topic_qos(),
                                     callback_group=cb)
            self.create_subscription(Header, contract.ARMED, self._controller_armed,
                                     armed_qos(), callback_group=cb)
            self.arming = self.create_client(CommandBool, f"{ns}/cmd/arming", callback_group=cb)
            self.set_mode = self.create_client(SetMode, f"{ns}/set_mode", callback_group=cb)
            self.create_service(SetBool, "~/arm", self._arm, callback_group=cb)
            self.create_timer(1.0 / p["rate"], self._tick, callback_group=cb)
            self.controller_armed = None
            self.last_channels = mixer.neutral_override(self.passthrough)
            self.last_refusal = ""
            self.mavros_connected = None
            self.counts = {"override": 0, "command": 0, "rejected_command": 0}
            self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
            self._diag_state = None
            self.create_timer(1.0, self._diagnostics, callback_group=cb)
            self.get_logger().info(f"MAVROS at {ns}, method {p['method']}")

        # -- the wrench
        def channels_for(self, tau):
            if not self.passthrough:
                ch6, _, _ = self.inverse.solve(tau)
                return ch6 + [mixer.LEAVE, mixer.LEAVE] + [mixer.RELEASE_LOW] * 10
            out = mixer.neutral_override(True)
            out[8:16] = mixer.passthrough_pwm(self.tm, tau, self.inverse.pairs,
                                              self.inverse.directions)
            return out

        def _command(self, msg):
            tau = command_wrench(msg)
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            # unstamped, stale (a bag played on the topic) or future: not a command, so a
            # stream of them ends in the stale-command failsafe (the driver's rule)
            now = self.get_clock().now().nanoseconds * 1e-9
            if tau is None or command_problem(stamp, now):
                self.counts["rejected_command"] += 1
                return
            self.counts["command"] += 1
            tau = self.np.asarray(tau, dtype=float)
            with self.lock:
                self.tau = tau
                self.rules.command(time.monotonic())

        def _publish(self, ch):
            self.override_pub.publish(self.OverrideRCIn(channels=[int(c) for c in ch]))
            self.last_channels = ch
            self.counts["override"] += 1

        # -- diagnostics (rov_ardusub.diagnostics, as the driver's)
        def status(self) -> dict:
            r = self.rules
            now = time.monotonic()
            with self.lock:
                return {
                    **r.status(),
                    "mavros.connected": self.mavros_connected,
                    "position": self.last_odom is not None and now - self.last_odom < 1.0,
                    "statustext": self.statustexts[-1] if self.statustexts else "",
                    "last_refusal": self.last_refusal,
                    "method": self.p["method"],
                    "override": [int(c) for c in self.last_channels],
                    "counts": dict(self.counts),
                }

        def _diagnostics(self):
            try:
                self.diag_pub.publish(diagnostic_array(
                    self, "mavros_bridge: vehicle", self.p["mavros"], self.status(),
                    f"no position source (no odometry on {self.p['odom_topic']}): arming "
                    "refused"))
            except Exception as exc:  # noqa: BLE001 - diagnostics never stop the bridge
                self.get_logger().error(f"diagnostics not published: {exc}",
                                        throttle_duration_sec=5.0)

        def _command_publishers(self):
            """Why the command topic has too many publishers, or None (rules)."""
            return publishers_problem(self.p["cmd_topic"],
                                      self.count_publishers(self.p["cmd_topic"]))

        def _tick(self):
            now = time.monotonic()
            self._n_ticks = getattr(self, "_n_ticks", 0) + 1
            bad = None
            if self._n_ticks % 5 == 0 and self.rules.state in ("armed", "arming"):
                bad = self._command_publishers()      # a second controller: fail safe (the driver's rule)
            with self.lock:
                before = self.rules.state
                if bad:
                    self.rules.fault(now, bad)
                self.rules.tick(now)
                if self.rules.state != before:
                    self.get_logger().warning(f"{before} -> {self.rules.state}: "
                                              f"{self.rules.reason}")
                driving, tau = self.rules.driving, self.tau.copy()
                disarm = self.rules.disarm_due(now)
            ch = mixer.neutral_override(self.passthrough)
            if driving:
                try:
                    ch = self.channels_for(tau)
                except ValueError:
                    pass
            self._publish(ch)
            if disarm and self.arming.service_is_ready():
                self.arming.call_async(self.CommandBool.Request(value=False))
            state = (self.rules.state, self.rules.reason)
            if state != self._diag_state:     # at every change of state, too
                self._diag_state = state
                self._diagnostics()

        # -- MAVROS in
        def _state(self, msg):
            self.mavros_connected = bool(msg.connected)
            if not msg.connected:
                return                    # no heartbeat: the link timeout runs on
            with self.lock:
                before = self.rules.state
                self.rules.heartbeat(time.monotonic(), msg.mode, msg.armed)
                if self.rules.state != before:
                    self.get_logger().info(f"{before} -> {self.rules.state}: "
                                           f"{self.rules.reason}")

        def _text(self, msg):
            self.statustexts.append(msg.text)
            del self.statustexts[:-20]

        def _odom(self, msg):
            self.last_odom = time.monotonic()

        def _controller_armed(self, msg):
            armed = msg.frame_id == "armed"
            if self.controller_armed and not armed:
                with self.lock:
                    self.rules.request_disarm(time.monotonic(), "the controller disarmed")
            self.controller_armed = armed

        # -- arming
        def _wait(self, fut, timeout):
            end = time.monotonic() + timeout
            while not fut.done() and time.monotonic() < end:
                time.sleep(0.01)
            return fut.result() if fut.done() else None

        def _arm(self, req, resp):
            now = time.monotonic()
            if not req.data:
                with self.lock:
                    self.rules.request_disarm(now, "disarm requested")
                self._publish(mixer.neutral_override(self.passthrough))
                if self.arming.service_is_ready():
                    self.arming.call_async(self.CommandBool.Request(value=False))
                resp.success, resp.message = True, "disarmed: neutral overrides and a disarm sent"
                return resp
            refusal = None
            if self.last_odom is None or now - self.last_odom > 1.0:
                refusal = (f"no position source: no odometry on {self.p['odom_topic']} "
                           "(a DVL or USBL is needed); arming refused")
            refusal = self._command_publishers() or refusal
            with self.lock:
                refusal = self.rules.request_arm(now, refusal)
            n_text = len(self.statustexts)
            ok, text = (False, refusal) if refusal else self._arm_vehicle(n_text)
            if not ok and not refusal:
                with self.lock:
                    self.rules.arm_failed(time.monotonic(), text)
            if not ok:
                self.last_refusal = text
            resp.success, resp.message = ok, text
            self._diagnostics()
            return resp

        def _arm_vehicle(self, n_text):
            def why(reason):
                texts = self.statustexts[n_text:]
                return reason + (": " + "; ".join(texts) if texts else "")
            if self.rules.mode != "MANUAL":
                if not self.set_mode.wait_for_service(timeout_sec=2.0):
                    return False, "no /mavros/set_mode service"
                self._wait(self.set_mode.call_async(self.SetMode.Request(custom_mode="MANUAL")), 3.0)
                end = time.monotonic() + 3.0      # set_mode answers before the vehicle switches
                while self.rules.mode != "MANUAL" and time.monotonic() < end:
                    time.sleep(0.02)
                if self.rules.mode != "MANUAL":
                    return False, why(f"the vehicle did not switch to MANUAL (mode "
                                      f"{mode_name(self.rules.mode)})")
            if not self.arming.wait_for_service(timeout_sec=2.0):
                return False, "no /mavros/cmd/arming service"
            r = self._wait(self.arming.call_async(self.CommandBool.Request(value=True)), 5.0)
            if r is None or not r.success:
                time.sleep(0.2)
                return False, why(f"ArduSub refused to arm (result {getattr(r, 'result', None)})")
            end = time.monotonic() + 3.0           # /mavros/state shows it up to 1 s late
            while self.rules.state != "armed" and time.monotonic() < end:
                time.sleep(0.02)
            if self.rules.state != "armed":
                return False, why("no confirmation of arming on /mavros/state")
            return True, "armed in MANUAL (acknowledged, confirmed on /mavros/state)"

        def on_shutdown(self):
            with self.lock:
                self.rules.shutdown(time.monotonic())
            for _ in range(5):
                self._publish(mixer.neutral_override(self.passthrough))
                time.sleep(0.02)
            if self.arming.service_is_ready():
                fut = self.arming.call_async(self.CommandBool.Request(value=False))
                self._wait(fut, 0.3)

        def write_stats(self, reason):
            if self.p["stats_file"]:
                import json
                with open(self.p["stats_file"], "w") as fh:
                    json.dump({"node": "mavros_bridge", "reason": reason,
                               "state": self.rules.state, "rule": self.rules.reason}, fh)

    return Bridge()


def main(argv=None):
    from rclpy.executors import MultiThreadedExecutor

    # multi-threaded: its arm service waits on MAVROS's services
    return run_node(make_node, StartupError, "mavros_bridge", argv,
                    executor=lambda _node: MultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    sys.exit(main())
