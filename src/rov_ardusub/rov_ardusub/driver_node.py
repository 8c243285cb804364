"""ardusub_driver: a BlueROV2 Heavy through ArduSub, in sim_node's place (docs/ardusub.md).

``ros2 run rov_ardusub ardusub_driver --ros-args -p connect:=udpin:0.0.0.0:14550``

* publishes ``/rov/odom`` (nav_msgs/Odometry, ``odom_ned`` / ``base_link_frd``,
  best effort depth 1, as drivers do: docs/interfaces.md) from
  ATTITUDE_QUATERNION (attitude, body rates) and LOCAL_POSITION_NED (position;
  its NED velocity turned into the body frame), one per attitude sample, stamped
  at the measurement's boot time on this node's clock (rov_ardusub.clock).
  Without LOCAL_POSITION_NED (no DVL / USBL) nothing is published, the
  diagnostics say so, and arming is refused;
* takes ``/rov/cmd_wrench`` (geometry_msgs/WrenchStamped, FRD or FLU body frame)
  and sends RC_CHANNELS_OVERRIDE at ``rate`` Hz: ``method`` ``pilot`` (default:
  channels 1-6 through the inverse of ArduSub's mixer; ArduSub's own failsafes
  stop every thruster when this driver dies) or ``passthrough`` (channels 9-16,
  one ESC pulse per thruster; nothing on the vehicle stops them when this
  driver dies: docs/ardusub.md says what that needs);
* ``~/arm`` (std_srvs/SetBool): arm (MANUAL, acknowledged, confirmed by the
  heartbeat; a refusal with ArduSub's STATUSTEXT) or disarm. ``/rov/armed``
  going to disarmed (the controller disarmed) disarms the vehicle too;
* fails safe (rov_ardusub.rules): neutral overrides and a disarm on a disarm
  request, SIGINT / SIGTERM / its launcher's death, a command older than
  ``cmd_timeout``, no heartbeat of the vehicle for ``link_timeout``, a mode
  changed by someone else, the vehicle disarming itself, a reboot, a second
  publisher on ``cmd_topic`` (checked at 10 Hz; arming refused while there are two);
* publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz and at
  every change of state: link, mode, armed, stream rates, time offset and
  jitter, the last STATUSTEXT, the override channels sent, SERVO_OUTPUT_RAW.

tests/test_ardusub_driver.py runs it against tests/ardusub_double.py.
"""
from __future__ import annotations

import json
import math
import os
import sys

os.environ.setdefault("MAVLINK20", "1")

from rov_description import contract  # noqa: E402
from rov_description.node_main import run_node  # noqa: E402

from . import mixer  # noqa: E402
from .diagnostics import DIAGNOSTICS, diagnostic_array  # noqa: E402
from .params import StartupError, check, check_shared, check_topics, declare_all  # noqa: E402
from .rules import command_wrench  # noqa: E402
#: ArduSub's heartbeat is 1 Hz: 2.5 s is two and a half missed beats
DEFAULTS = {"connect": "udpin:0.0.0.0:14550", "method": "pilot", "sysid": 255, "compid": 190,
            "target_system": 1, "vehicle": "bluerov2_heavy",
            "voltage": mixer.DRIVER_VOLTAGE, "directions": [1, 1, 1, 1, 1, 1, 1, 1],
            "rate": 50.0, "stream_rate": 50.0,
            "cmd_timeout": 0.5, "link_timeout": 2.5, "odom_topic": contract.ODOM,
            "cmd_topic": contract.CMD_WRENCH, "stats_file": ""}


def make_node(argv=None):
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from std_msgs.msg import Header
    from std_srvs.srv import SetBool

    from rov_description.ros_params import armed_qos, realtime_odometry_qos, topic_qos

    from . import rules
    from .link import ArduSubLink

    class DriverNode(Node):
        def __init__(self):
            super().__init__("ardusub_driver")
            p = declare_all(self, DEFAULTS)
            tm = check_shared(p)
            bad = rules.connect_problem(p["connect"])
            check("connect", p["connect"], bad is None, f"{bad}: a pymavlink connection "
                   "string, udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device")
            check_topics(p, ("odom_topic", "cmd_topic"))
            folder = os.path.dirname(os.path.abspath(p["stats_file"])) if p["stats_file"] else "."
            check("stats_file", p["stats_file"], os.path.isdir(folder),
                   f"its folder {folder} does not exist")
            for k in ("sysid", "compid", "target_system"):
                check(k, p[k], 1 <= p[k] <= 255, "an integer in [1, 255]")
            d = list(p["directions"])
            self.p = p
            self.odom_pub = self.create_publisher(Odometry, p["odom_topic"],
                                                  realtime_odometry_qos())
            self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
            self.Odometry = Odometry
            self.np = np
            self.odom_count = 0
            self.rejected = 0
            log = self.get_logger()

            def say(level, text):
                # one call site per severity (rclpy's logger refuses a site that changes it)
                if level == "warn":
                    log.warning(text)
                else:
                    log.info(text)
            try:
                self.link = ArduSubLink(
                    p["connect"], thrusters=tm, method=p["method"], sysid=p["sysid"],
                    compid=p["compid"], target_system=p["target_system"], directions=d,
                    rate=p["rate"], stream_rate=p["stream_rate"], cmd_timeout=p["cmd_timeout"],
                    link_timeout=p["link_timeout"], on_odometry=self._odometry,
                    clock=lambda: self.get_clock().now().nanoseconds * 1e-9, log=say)
            except (OSError, ValueError, ImportError, OverflowError) as exc:
                raise StartupError(f"parameter 'connect' = {p['connect']!r}: {exc}") from None
            self.create_subscription(WrenchStamped, p["cmd_topic"], self._command, topic_qos())
            self.create_subscription(Header, contract.ARMED, self._controller_armed, armed_qos())
            self.create_service(SetBool, "~/arm", self._arm)
            self.create_timer(1.0, self._diagnostics)
            self._last_state = None
            self.create_timer(0.1, self._watch_state)
            self.controller_armed = None
            self.link.start()
            log.info(f"ArduSub over {p['connect']} as sysid {p['sysid']}, method {p['method']}"
                     + (" (PASS-THROUGH: a dead driver leaves the thrusters at their last "
                        "pulse, docs/ardusub.md)" if p["method"] == "passthrough" else ""))

        # -- ROS in
        def _command(self, msg):
            tau = command_wrench(msg)
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            # unstamped, stale (a bag played on the topic) or future: not a command, so a
            # stream of them ends in the stale-command failsafe
            if tau is None or rules.command_problem(stamp, self.link.clock()):
                self.rejected += 1
                return
            if not self.link.set_wrench(tau, stamp):
                self.rejected += 1

        def _controller_armed(self, msg):
            armed = msg.frame_id == "armed"
            if self.controller_armed and not armed:
                self.link.disarm("the controller disarmed")
            self.controller_armed = armed

        def _arm(self, req, resp):
            bad = self._command_publishers() if req.data else None
            if bad:
                ok, text = False, bad
            elif req.data:
                ok, text = self.link.arm()
            else:
                ok, text = self.link.disarm("disarm requested")
            resp.success, resp.message = bool(ok), text
            self._diagnostics()
            return resp

        # -- ROS out
        def _odometry(self, stamp, pos, q, v_body, w):
            m = self.Odometry()
            sec = int(math.floor(stamp))
            m.header.stamp.sec, m.header.stamp.nanosec = sec, int((stamp - sec) * 1e9) % 1_000_000_000
            m.header.frame_id, m.child_frame_id = contract.WORLD_FRAME, contract.BODY_FRAME
            pp, o = m.pose.pose.position, m.pose.pose.orientation
            pp.x, pp.y, pp.z = (float(c) for c in pos)
            o.w, o.x, o.y, o.z = (float(c) for c in q)
            tl, ta = m.twist.twist.linear, m.twist.twist.angular
            tl.x, tl.y, tl.z = (float(c) for c in v_body)
            ta.x, ta.y, ta.z = (float(c) for c in w)
            self.odom_pub.publish(m)
            self.odom_count += 1

        def _command_publishers(self):
            """Why the command topic has too many publishers, or None (rules)."""
            return rules.publishers_problem(self.p["cmd_topic"],
                                            self.count_publishers(self.p["cmd_topic"]))

        def _watch_state(self):
            if self.link.rules.state in ("armed", "arming"):
                bad = self._command_publishers()
                if bad:
                    self.link.fault(bad)
            s = (self.link.rules.state, self.link.rules.reason)
            if s != self._last_state:
                self._last_state = s
                self._diagnostics()

        def _diagnostics(self):
            try:
                self._publish_diagnostics()
            except Exception as exc:  # noqa: BLE001 - diagnostics never stop the driver
                self.get_logger().error(f"diagnostics not published: {exc}",
                                        throttle_duration_sec=5.0)

        def _publish_diagnostics(self):
            st = dict(self.link.status(), odometry_published=self.odom_count,
                      rejected_commands=self.rejected)
            self.diag_pub.publish(diagnostic_array(
                self, "ardusub_driver: vehicle", self.p["connect"], st,
                "no position source (no LOCAL_POSITION_NED): no odometry, arming refused"))

        def on_shutdown(self):
            self.link.close()

        def write_stats(self, reason):
            if self.p["stats_file"]:
                try:
                    with open(self.p["stats_file"], "w") as fh:
                        json.dump({"node": "ardusub_driver", "reason": reason,
                                   "odometry_published": self.odom_count,
                                   "rejected_commands": self.rejected,
                                   "link": self.link.status()}, fh, default=str)
                except OSError as exc:   # after the neutral overrides and the disarm
                    print(f"ardusub_driver: error: stats_file {self.p['stats_file']}: "
                          f"{exc.strerror or exc}", file=sys.stderr)

    return DriverNode()


def main(argv=None):
    return run_node(make_node, StartupError, "ardusub_driver", argv)


if __name__ == "__main__":
    sys.exit(main())
