"""A MAVROS-for-ArduSub-like vehicle driver around the project's Plant (a test helper).

    python tests/mavros_driver.py --log LOG.jsonl [--rate 50] [--silent-after S]
                                  [--silent-after-command S] [--run-for S]
                                  [--wait-for-subscribers N]
                                  [--initial-eta X Y Z PHI THETA PSI]

Behaves as the issue describes a MAVROS driver: nav_msgs/Odometry on
/rov/odom in REP-103 frames (header.frame_id ``odom`` = ENU, child_frame_id
``base_link`` = FLU), published with the sensor-data QoS (best effort,
keep_last 5) at ``rate`` Hz, with noise (position 1 cm, attitude 0.5 deg,
velocities 1 cm/s and 0.5 deg/s, 1 sigma), stamped with the wall clock, no
/clock; it consumes geometry_msgs/WrenchStamped on /rov/cmd_wrench in
``base_link`` (FLU), holding the latest for 0.5 s (then zero), and moves the
true plant (rov_sim.plant.Plant, 1 ms RK4 steps) in real time.

``--silent-after S``: stop publishing odometry after S s (the driver goes
silent) but keep listening (and logging) until ``--run-for``.
``--silent-after-command S``: go silent S s after the first non-zero command
(however long the graph took to start and arm: a loaded machine's start-up is
not the test's business), then listen 2 s more and end (``--run-for`` still caps
the whole run).
``--wait-for-subscribers N``: publish no odometry (and hold the plant) until
/rov/odom has N subscribers (a vehicle run's recorder and its controller: 2), so
that what follows the first odometry does not depend on how long the
controller took to start.
Log: one JSON line per event: {"ev": "cmd", "t": wall s, "stamp": s,
"frame": id, "tau": [6]}, {"ev": "odom", "t", "eta": [6]}, {"ev": "silent", "t"}.
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--log", required=True)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--silent-after", type=float, default=0.0)
    ap.add_argument("--silent-after-command", type=float, default=0.0)
    ap.add_argument("--run-for", type=float, default=30.0)
    ap.add_argument("--wait-for-subscribers", type=int, default=0)
    ap.add_argument("--initial-eta", type=float, nargs=6, default=[2.3, 0.2, 1.2, 0.0, 0.0, 1.4])
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)

    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    from rov_description import frames
    from rov_description.vehicle import load_vehicle
    from rov_sim.plant import Plant

    rclpy.init()
    node = rclpy.create_node("mavros")
    pub = node.create_publisher(Odometry, "/rov/odom", qos_profile_sensor_data)
    lock = threading.Lock()
    log = open(a.log, "w")
    state = {"tau": np.zeros(6), "t_cmd": -1e9, "t_first": None}

    def write(rec):
        log.write(json.dumps(rec) + "\n")
        log.flush()

    def on_cmd(msg: WrenchStamped):
        f, m = msg.wrench.force, msg.wrench.torque
        tau = [f.x, f.y, f.z, m.x, m.y, m.z]
        now = time.time()
        with lock:
            write({"ev": "cmd", "t": now, "stamp": msg.header.stamp.sec + msg.header.stamp.nanosec
                   * 1e-9, "frame": msg.header.frame_id, "tau": tau})
            if msg.header.frame_id == "base_link" and np.all(np.isfinite(tau)):
                state["tau"] = frames.wrench_to_frd(np.array(tau), "flu")
                state["t_cmd"] = time.monotonic()
                if state["t_first"] is None and any(tau):
                    state["t_first"] = state["t_cmd"]

    node.create_subscription(WrenchStamped, "/rov/cmd_wrench", on_cmd, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()

    plant = Plant(load_vehicle("bluerov2_heavy"), dt=0.001)
    plant.reset(a.initial_eta, [0.0] * 6, t0=0.0)
    rng = np.random.default_rng(a.seed)
    period = 1.0 / a.rate
    n_sub = max(1, int(round(period / 0.001)))
    t_start = time.monotonic()
    while pub.get_subscription_count() < a.wait_for_subscribers \
            and time.monotonic() - t_start < a.run_for:
        time.sleep(0.02)
    next_t = time.monotonic()
    silent = False
    t_silent = None
    try:
        while time.monotonic() - t_start < a.run_for:
            with lock:
                fresh = time.monotonic() - state["t_cmd"] < 0.5
                tau = state["tau"] if fresh else np.zeros(6)
                t_first = state["t_first"]
            plant.step(tau, n_sub)
            x = plant.state_array
            now = time.monotonic()
            due = (a.silent_after > 0 and now - t_start >= a.silent_after) or (
                a.silent_after_command > 0 and t_first is not None
                and now - t_first >= a.silent_after_command)
            if due and not silent:
                silent, t_silent = True, now
                with lock:
                    write({"ev": "silent", "t": time.time()})
            if a.silent_after_command > 0 and silent and now - t_silent >= 2.0:
                break
            if not silent:
                eta = frames.quat_to_euler(x[3:7])
                p = x[0:3] + rng.normal(0.0, 0.01, 3)
                q = frames.euler_to_quat(*(np.asarray(eta) + rng.normal(0.0, np.deg2rad(0.5), 3)))
                nu = x[7:13] + np.concatenate([rng.normal(0.0, 0.01, 3),
                                               rng.normal(0.0, np.deg2rad(0.5), 3)])
                p_enu, q_enu = frames.pose_from_ned_frd(p, q, "enu", "flu")
                v = frames.twist_from_frd(nu, "flu")
                m = Odometry()
                m.header.stamp = node.get_clock().now().to_msg()
                m.header.frame_id, m.child_frame_id = "odom", "base_link"
                pp, o = m.pose.pose.position, m.pose.pose.orientation
                pp.x, pp.y, pp.z = (float(c) for c in p_enu)
                o.w, o.x, o.y, o.z = (float(c) for c in q_enu)
                tl, ta = m.twist.twist.linear, m.twist.twist.angular
                tl.x, tl.y, tl.z, ta.x, ta.y, ta.z = (float(c) for c in v)
                pub.publish(m)
                with lock:
                    write({"ev": "odom", "t": time.time(),
                           "eta": [*x[0:3].tolist(), *[float(e) for e in eta]]})
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
