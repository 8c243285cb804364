"""``rov-bringup vehicle``: its arguments, their checks and its exit code
(graph/hardware.py runs the vehicle: the nodes, the driver, arming, the
recorder). A bad value is one line naming the option and the allowed range,
exit 2, before anything starts (tests/test_vehicle_bringup.py)."""
from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

from rov_bringup.commands.args import domain_arg
from rov_bringup.graph.domains import caller_domain
from rov_bringup.graph.hardware import DRIVERS, run_vehicle


def add_vehicle_parser(sub, common_out_help="run folder (default results/vehicle-<time>)"):
    """Register ``vehicle`` on the launcher's sub-parsers (commands/main.py)."""
    v = sub.add_parser("vehicle", help="real time: trajectory + controller against a vehicle "
                                       "driver on /rov/odom, recorded")
    v.add_argument("experiment", nargs="?", default="vehicle_helix",
                   help="shipped experiment name or YAML path (default vehicle_helix)")
    v.add_argument("--controller", help="controller plugin by entry-point name")
    v.add_argument("--arm", action="store_true",
                   help="arm the controller after the first valid odometry")
    v.add_argument("--duration", type=float, default=0.0,
                   help="s to run, then disarm and stop (default: until Ctrl-C or silence)")
    v.add_argument("--silence", type=float, default=2.0,
                   help="s without odometry after which the run stops (default 2)")
    v.add_argument("--out", type=Path, help=common_out_help)
    v.add_argument("--driver", choices=sorted(DRIVERS),
                   help="start this vehicle driver too (ardusub: rov_ardusub's ardusub_driver, "
                        "MAVLink to ArduSub at --connect; mavros: rov_ardusub's mavros_bridge "
                        "to a running MAVROS; docs/ardusub.md); default: none, the driver "
                        "runs on its own")
    v.add_argument("--connect", help="--driver ardusub: pymavlink connection string "
                                     "(udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, a "
                                     "serial device; default udpin:0.0.0.0:14550)")
    v.add_argument("--domain", type=domain_arg, default=None, metavar="N",
                   help="ROS_DOMAIN_ID N (0..101) of the driver and the two nodes (default: this "
                        "environment's, printed at the start). Every node on that domain on "
                        "this machine sees the vehicle's topics, and a publisher of "
                        "/rov/cmd_wrench there reaches the driver")
    from rov_bringup.live.bridge import add_foxglove_argument
    add_foxglove_argument(v)   # --foxglove [PORT]: a live view of the driver's graph
    return v


def main_vehicle(args) -> int:
    """Run the parsed ``vehicle`` sub-command; ExperimentError for bad input."""
    from rov_bringup.experiment.spec import ExperimentError, load_experiment, with_overrides

    if not (math.isfinite(args.duration) and args.duration >= 0):   # nan ran without a limit
        raise ExperimentError(f"--duration = {args.duration}: must be a finite number >= 0 s "
                              "(0 = no limit)")
    if not args.silence > 0:
        raise ExperimentError(f"--silence = {args.silence}: must be > 0 s")
    driver = getattr(args, "driver", None)
    connect = getattr(args, "connect", None)
    if connect is not None and driver != "ardusub":
        raise ExperimentError("--connect: only with --driver ardusub")
    if driver == "ardusub":
        connect = connect or "udpin:0.0.0.0:14550"
        if not re.fullmatch(r"(udpin|udpout|udp|tcp|tcpin):[^:\s]+:\d{1,5}|/dev/\S+(,\d+)?|"
                            r"COM\d+(,\d+)?", connect):
            raise ExperimentError(f"--connect = {connect!r}: must be udpin:HOST:PORT, "
                                  "udpout:HOST:PORT, tcp:HOST:PORT or a serial device "
                                  "(/dev/ttyACM0[,BAUD])")
        port = connect.rsplit(":", 1)[-1] if connect[:3] in ("udp", "tcp") else None
        if port is not None and not 1 <= int(port) <= 65535:
            raise ExperimentError(f"--connect = {connect!r}: the port must be in [1, 65535]")
    caller_domain(os.environ, ExperimentError)   # before anything is created
    exp = load_experiment(args.experiment)
    if args.controller:
        exp = with_overrides(exp, {"controller": args.controller})
    out = args.out or Path("results") / f"vehicle-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists():
        raise ExperimentError(f"output folder {out} already exists: choose a new one")
    bridge = None
    if getattr(args, "foxglove", None) is not None:
        # the live view subscribes the driver's graph (this environment's domain)
        from rov_bringup.live.bridge import check_port, start_bridge
        try:
            check_port(args.foxglove)
        except ValueError as exc:
            raise ExperimentError(str(exc)) from None
        env = None
        if getattr(args, "domain", None) is not None:   # the graph the vehicle runs on
            env = {**os.environ, "ROS_DOMAIN_ID": str(args.domain)}
        bridge = start_bridge(args.foxglove, env, source="dds")
    try:
        return run_vehicle(exp, out, arm=args.arm, duration=args.duration,
                           silence=args.silence, driver=driver, connect=connect,
                           domain=getattr(args, "domain", None))
    finally:
        if bridge is not None:
            bridge.stop()
