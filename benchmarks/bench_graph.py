"""Lockstep throughput of the real graph and the odometry-to-command latency.

    python benchmarks/bench_graph.py [--duration S] [--controller NAME] [--no-recorder]

Starts sim_node, trajectory_node and controller_node as processes (the
launcher's parameters), plus an in-process observer that subscribes to
/rov/odom and /rov/cmd_wrench and notes the wall time each stamp arrives.
Prints control steps per second over the run and the latency from an
odometry sample to the command answering it (median, 99th percentile), as
seen by the observer. Target: >= 1000 steps/s.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml


def run(duration: float, controller: str, observer: bool = True) -> dict:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.graph.processes import start_node as _start
    from rov_bringup.graph.processes import stop_node as _stop
    from rov_bringup.graph.run import node_parameters
    from rov_bringup.graph.domains import claim_domain, graph_env
    from rov_bringup.experiment.record import resolved_gains

    exp = with_overrides(load_experiment("smoke"), {"duration": duration, "controller": controller})
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    params = node_parameters(exp, resolved_gains(exp), tmp)
    params["sim_node"]["ros__parameters"]["min_odom_subscribers"] = 2 if observer else 1
    # the start gates count the launcher's recorder among the readers; here there is
    # none: the trajectory's reader is the controller alone
    params["trajectory_node"]["ros__parameters"]["min_subscribers"] = 1
    pfile = tmp / "params.yaml"
    pfile.write_text(yaml.safe_dump(params))
    claim = claim_domain()
    env = graph_env(claim.domain_id)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=claim.domain_id)
    node = rclpy.create_node("bench_observer", context=ctx)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    t_odom, t_cmd = {}, {}

    def stamp(m):
        return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec

    if observer:
        node.create_subscription(Odometry, "/rov/odom", lambda m: t_odom.setdefault(stamp(m), time.perf_counter()), qos)
        node.create_subscription(WrenchStamped, "/rov/cmd_wrench",
                                 lambda m: t_cmd.setdefault(stamp(m), time.perf_counter()), qos)
    # the start gate sim_node waits for (graph.GRAPH_READY, which the launcher offers
    # once its recorder is subscribed): offered here once the observer is
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Empty

    from rov_bringup.graph.run import GRAPH_READY
    node.create_publisher(Empty, GRAPH_READY, 1)
    node.create_subscription(Clock, "/clock", lambda m: None, qos)   # as the recorder does
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    procs = {n: _start(n, m, pfile, env, tmp) for n, m in (
        ("trajectory_node", "rov_control.trajectory_node"), ("controller_node", "rov_control.controller_node"))}
    time.sleep(2.0)
    procs["sim_node"] = _start("sim_node", "rov_sim.sim_node", pfile, env, tmp)
    procs["sim_node"].wait(timeout=600)
    time.sleep(0.5)
    for p in procs.values():
        _stop(p)
    ex.shutdown(timeout_sec=2)
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    claim.close()
    log = (tmp / "sim_node.log").read_text()
    # sim_node logs wall times of "graph ready" and "duration reached"
    def wall(marker):
        for line in log.splitlines():
            if marker in line:
                return float(line.split("[")[2].split("]")[0])
        raise RuntimeError(f"sim_node log has no {marker!r}:\n{log}")
    steps = int(round(duration / exp["control_period"]))
    wall_s = wall("duration reached") - wall("graph ready")
    out = {"steps": steps, "wall_s": wall_s, "steps_per_s": steps / wall_s}
    if observer:
        lat = np.array([t_cmd[k] - t_odom[k] for k in t_odom if k in t_cmd]) * 1e6
        out.update(latency_median_us=float(np.median(lat)), latency_p99_us=float(np.percentile(lat, 99)),
                   latency_samples=int(lat.size))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--controller", default="ptnftsmc")
    args = ap.parse_args(argv)
    r = run(args.duration, args.controller)
    print(f"lockstep graph ({args.controller}, {r['steps']} steps, observer subscribed): "
          f"{r['steps_per_s']:.0f} control steps/s (target >= 1000)")
    print(f"odometry -> command latency: median {r['latency_median_us']:.0f} us, "
          f"p99 {r['latency_p99_us']:.0f} us ({r['latency_samples']} samples)")
    r2 = run(args.duration, args.controller, observer=False)
    print(f"same graph without the observer: {r2['steps_per_s']:.0f} control steps/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
