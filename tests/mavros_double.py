"""A MAVROS-like double (a test helper): the topics and services of MAVROS (mavlink/mavros,
ROS 2; plugins sys_status, rc_io, command, local_position) in front of the ArduSub double,
behaving as the facts gathered from MAVROS's source say:

* ``/mavros/state`` (mavros_msgs/State; reliable, transient local, depth 1): one per vehicle
  heartbeat, so an arm or a mode change shows up to 1 s late;
* ``/mavros/rc/override`` (OverrideRCIn; subscribed reliable, depth 10): each message becomes
  exactly one RC_CHANNELS_OVERRIDE, never repeated;
* ``/mavros/cmd/arming`` (CommandBool): MAV_CMD_COMPONENT_ARM_DISARM, answered after the ACK;
* ``/mavros/set_mode`` (SetMode): SET_MODE with ArduSub's mode number for the name, answered
  ``mode_sent`` at once, without waiting for the vehicle;
* ``/mavros/statustext/recv`` (StatusText);
* ``/mavros/local_position/odom`` (nav_msgs/Odometry, ``map`` ENU -> ``base_link`` FLU, best
  effort), stamped with the receive time (before MAVROS's time sync converges);
* MAVROS's own heartbeat at 1 Hz, as ``system_id`` (1 by default, like MAVROS: ArduSub then
  drops every override) and component 191; the streams it asks at 50 Hz stand for the
  rates a user configures (ArduPilot's MAVROS config asks none).
"""
from __future__ import annotations

import os
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

from rov_ardusub.rules import MODES  # noqa: E402

from conftest import stop_spinning  # noqa: E402

MODE_NUMBERS = {v: k for k, v in MODES.items()}


class MavrosDouble:
    def __init__(self, ctx, url: str, system_id: int = 1):
        import rclpy
        from mavros_msgs.msg import OverrideRCIn, State, StatusText
        from mavros_msgs.srv import CommandBool, SetMode
        from nav_msgs.msg import Odometry
        from pymavlink import mavutil
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                               qos_profile_sensor_data)

        self.m = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=191,
                                               dialect="ardupilotmega")
        self.State, self.StatusText, self.Odometry = State, StatusText, Odometry
        self.node = rclpy.create_node("mavros", namespace="/", context=ctx)
        cb = ReentrantCallbackGroup()
        self.state_pub = self.node.create_publisher(
            State, "/mavros/state", QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                               reliability=ReliabilityPolicy.RELIABLE,
                                               durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.text_pub = self.node.create_publisher(StatusText, "/mavros/statustext/recv", 10)
        self.odom_pub = self.node.create_publisher(Odometry, "/mavros/local_position/odom",
                                                   qos_profile_sensor_data)
        self.node.create_subscription(OverrideRCIn, "/mavros/rc/override", self._override,
                                      QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                                 reliability=ReliabilityPolicy.RELIABLE),
                                      callback_group=cb)
        self.node.create_service(CommandBool, "/mavros/cmd/arming", self._arming,
                                 callback_group=cb)
        self.node.create_service(SetMode, "/mavros/set_mode", self._set_mode, callback_group=cb)
        self.ack = {}
        self.att = None
        self.lpos = None
        self.overrides = 0
        self.send_lock = threading.Lock()
        self._stop = threading.Event()
        self.ex = MultiThreadedExecutor(num_threads=3, context=ctx)
        self.ex.add_node(self.node)
        self._threads = [threading.Thread(target=self.ex.spin, daemon=True),
                         threading.Thread(target=self._rx, daemon=True),
                         threading.Thread(target=self._heartbeat, daemon=True)]
        for th in self._threads:
            th.start()

    def _send(self, fn, *a):
        with self.send_lock:
            try:
                fn(*a)
            except OSError:
                pass

    def _override(self, msg):
        self.overrides += 1
        self._send(self.conn.mav.rc_channels_override_send, 1, 1, *[int(c) for c in msg.channels])

    def _arming(self, req, resp):
        cmd = self.m.MAV_CMD_COMPONENT_ARM_DISARM
        self.ack.pop(cmd, None)
        self._send(self.conn.mav.command_long_send, 1, 1, cmd, 0, 1.0 if req.value else 0.0,
                   0, 0, 0, 0, 0, 0)
        end = time.monotonic() + 3.0
        while cmd not in self.ack and time.monotonic() < end:
            time.sleep(0.01)
        res = self.ack.get(cmd)
        resp.success = res == self.m.MAV_RESULT_ACCEPTED
        resp.result = int(res) if res is not None else 255
        return resp

    def _set_mode(self, req, resp):
        num = MODE_NUMBERS.get(req.custom_mode)
        if num is not None:
            self._send(self.conn.mav.set_mode_send, 1, self.m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, num)
        resp.mode_sent = num is not None
        return resp

    def _heartbeat(self):
        while not self._stop.is_set():
            self._send(self.conn.mav.heartbeat_send, self.m.MAV_TYPE_ONBOARD_CONTROLLER,
                       self.m.MAV_AUTOPILOT_INVALID, 0, 0, self.m.MAV_STATE_ACTIVE)
            for mid in (31, 32):
                self._send(self.conn.mav.command_long_send, 1, 1,
                           self.m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 20000, 0, 0, 0, 0, 0)
            time.sleep(1.0)

    def _rx(self):
        from rov_description import frames
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except OSError:
                continue
            if msg is None or msg.get_srcSystem() != 1:
                continue
            t = msg.get_type()
            if t == "HEARTBEAT":
                s = self.State(connected=True,
                               armed=bool(msg.base_mode & self.m.MAV_MODE_FLAG_SAFETY_ARMED),
                               mode=MODES.get(msg.custom_mode, str(msg.custom_mode)))
                s.header.stamp = self.node.get_clock().now().to_msg()
                self.state_pub.publish(s)
            elif t == "COMMAND_ACK":
                self.ack[msg.command] = msg.result
            elif t == "STATUSTEXT":
                self.text_pub.publish(self.StatusText(text=msg.text))
            elif t == "LOCAL_POSITION_NED":
                self.lpos = msg
            elif t == "ATTITUDE_QUATERNION" and self.lpos is not None:
                q = np.array([msg.q1, msg.q2, msg.q3, msg.q4])
                lp = self.lpos
                from rov_description.frames import quat_to_R
                v_body = quat_to_R(q).T @ np.array([lp.vx, lp.vy, lp.vz])
                p_enu, q_enu = frames.pose_from_ned_frd(np.array([lp.x, lp.y, lp.z]), q,
                                                        "enu", "flu")
                tw = frames.twist_from_frd(np.concatenate(
                    [v_body, [msg.rollspeed, msg.pitchspeed, msg.yawspeed]]), "flu")
                o = self.Odometry()
                o.header.stamp = self.node.get_clock().now().to_msg()
                o.header.frame_id, o.child_frame_id = "map", "base_link"
                pp, oo = o.pose.pose.position, o.pose.pose.orientation
                pp.x, pp.y, pp.z = (float(c) for c in p_enu)
                oo.w, oo.x, oo.y, oo.z = (float(c) for c in q_enu)
                tl, ta = o.twist.twist.linear, o.twist.twist.angular
                tl.x, tl.y, tl.z, ta.x, ta.y, ta.z = (float(c) for c in tw)
                self.odom_pub.publish(o)

    def close(self):
        """Stop like a killed MAVROS: no heartbeat, no state, nothing forwarded (twice: no-op)."""
        if self._stop.is_set():
            return
        self._stop.set()
        # the executor shut down and its threads joined before the node goes (an
        # arming call can hold a callback for 3 s; shut down with 1 s, the guard
        # condition went while a spin thread was still in it: AttributeError there)
        stop_spinning(self.ex, self._threads, self.node)
        self.conn.close()
