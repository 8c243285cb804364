"""``rov-bringup play``: its arguments, the player's set-up and stop, and its
exit code (rov_bringup/offline/play.py holds the player)."""
from __future__ import annotations

import math
import sys
import time

from rov_bringup.offline.play import (CLOCK_HZ, CLOCK_TOPIC, MAX_CLOCK_HZ, Player, PlayError,
                                      check_seconds, check_types, open_bag, select)
from rov_bringup.offline.play import __doc__ as PLAY_DOC

from rov_bringup.commands.args import domain_arg


def _taps(taps):
    if not taps:
        return None
    if len(taps) == 1:
        return taps[0]

    def both(topic, type_str, data):
        for t in taps:
            t(topic, type_str, data)
    return both


class _PlayedScene:
    """What the viewers expect (experiment/scene.py) and a bag was recorded
    without: /tf and /rov/path from its odometry as played, /rov/reference_path
    from its reference, /tf_static and /robot_description published once at the
    start (latched)."""

    def __init__(self, node, topics, offer=None):
        from rov_bringup.experiment.scene import SceneRecorder
        from rov_description import contract
        self.rec = SceneRecorder(node, tap=offer, topics=topics)
        self.rec.start(0)
        self.feeds = {contract.ODOM: self.rec.odometry, contract.REFERENCE: self.rec.reference}

    def tap(self, topic, type_str, data):
        feed = self.feeds.get(topic)
        if feed is not None:
            feed(data)

    def finish(self):
        self.rec.finish()


def scene_for(reader, sel, node, offer=None):
    """A _PlayedScene making the viewer topics the bag lacks, when the selection
    plays what they are made from (odometry: /tf, /tf_static, /robot_description,
    /rov/path; the reference: /rov/reference_path); None when nothing is
    missing (``offer``: the live view's Bridge.offer, which gets its messages too)."""
    from rov_description import contract

    from rov_bringup.experiment.scene import REFERENCE_PATH, TOPICS
    from_odom = contract.ODOM in sel.topics
    made = [t for t in TOPICS if t not in reader.topics
            and (from_odom if t != REFERENCE_PATH else contract.REFERENCE in sel.topics)]
    if not made:
        return None
    return _PlayedScene(node, made, offer)


def add_play_parser(sub):
    """Register ``play`` on the launcher's sub-parsers."""
    from rov_bringup.live.bridge import add_foxglove_argument
    p = sub.add_parser("play", help="republish a bag's topics with their recorded QoS and timing",
                       description=PLAY_DOC.split("\n\n")[0])
    p.add_argument("bag", help="bag directory (metadata.yaml + .mcap) or one .mcap file")
    p.add_argument("--rate", type=float, default=1.0,
                   help="playback speed, > 0 (2 = twice as fast; default 1)")
    p.add_argument("--topics", nargs="+", metavar="T", help="play only these topics")
    p.add_argument("--start", type=float, default=0.0,
                   help="s from the bag's first message to start at (default 0)")
    p.add_argument("--duration", type=float, help="s of bag time to play, > 0 (default: to the end)")
    p.add_argument("--loop", action="store_true", help="play again and again until stopped")
    p.add_argument("--clock", type=float, nargs="?", const=CLOCK_HZ, default=None, metavar="HZ",
                   help=f"publish /clock with the bag time at HZ (default {CLOCK_HZ:g}); "
                        "the bag's own /clock is then not replayed")
    p.add_argument("--delay", type=float, default=0.0,
                   help="wall s to wait after creating the publishers (default 0)")
    p.add_argument("--domain", type=domain_arg, default=None, metavar="N",
                   help="publish on ROS_DOMAIN_ID N (0..101) instead of this environment's "
                        "(printed at the start). Every node on that domain on this machine "
                        "receives what is played, a controller there included")
    p.add_argument("--wait-for-subscribers", action="store_true",
                   help="start only once every played topic has a subscriber (the "
                        "latched /tf_static and /robot_description excepted)")
    add_foxglove_argument(p)
    return p


#: --rate's bounds: 1e-300 overflowed the clock arithmetic, 1e-9 played a 1 s bag
#: over 31 years; 0.01 plays it 100 times slower, 1000 times faster
RATE_RANGE = (0.01, 1000.0)


def run_play(args) -> int:
    """``rov-bringup play``: -> exit code (0 done, 2 bad input, 130 stopped by a signal)."""
    try:
        rate = float(args.rate)
        if not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:   # (NaN too)
            raise PlayError(f"--rate = {args.rate!r}: must be in [{RATE_RANGE[0]:g}, "
                            f"{RATE_RANGE[1]:g}] (1 = as recorded)")
        if args.clock is not None and not (math.isfinite(args.clock)
                                           and 0 < args.clock <= MAX_CLOCK_HZ):
            raise PlayError(f"--clock = {args.clock!r}: must be a frequency > 0 and "
                            f"<= {MAX_CLOCK_HZ:g} Hz")
        delay = check_seconds(args.delay, "--delay", allow_zero=True)
        reader = open_bag(args.bag)
    except PlayError as exc:
        print(f"rov-bringup: error: {exc}", file=sys.stderr)
        return 2
    node = ctx = bridge = player = None
    t0 = time.monotonic()
    loops = 0
    try:
        exclude = (CLOCK_TOPIC,) if args.clock is not None and not args.topics else ()
        if args.clock is not None and args.topics and CLOCK_TOPIC in args.topics:
            raise PlayError("--clock publishes /clock itself: leave /clock out of --topics")
        sel = select(reader, args.topics, args.start, args.duration, exclude=exclude)
        check_types(reader, sel.topics)
        if getattr(args, "foxglove", None) is not None:
            from rov_bringup.live.bridge import check_port, start_bridge
            try:
                check_port(args.foxglove)
                bridge = start_bridge(args.foxglove, source="pipe")
            except (ValueError, RuntimeError) as exc:
                raise PlayError(str(exc)) from None
        import os

        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        from rov_bringup.graph.domains import caller_domain, domain_line
        shared = getattr(args, "domain", None) is not None
        domain = args.domain if shared else caller_domain(os.environ, PlayError)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("rov_bag_player", context=ctx, start_parameter_services=False)
        print(domain_line("play", domain, shared).replace("(its own)", "(this environment's)"),
              flush=True)
        taps = [bridge.offer] if bridge is not None else []
        scene = scene_for(reader, sel, node, bridge.offer if bridge is not None else None)
        if scene is not None:   # a bag without /tf: derived from its odometry (experiment/scene.py)
            taps.append(scene.tap)
        player = Player(node, reader, sel, rate=rate, clock_hz=args.clock, tap=_taps(taps))
        if args.clock is not None and CLOCK_TOPIC in reader.topics and not args.topics:
            print("rov-bringup play: the bag's /clock is not replayed (--clock publishes it)",
                  file=sys.stderr)
        if args.wait_for_subscribers:
            player.wait_for_subscribers()
        if delay:
            time.sleep(delay)
        print(f"playing {len(sel.topics)} topics, {sel.span_s:.3f} s of bag time at rate "
              f"{rate:g}{' (loop)' if args.loop else ''}", flush=True)
        t0 = time.monotonic()
        while True:
            player.play_once()
            loops += 1
            if not args.loop:
                break
        if scene is not None:
            scene.finish()   # the derived paths' newest poses
        player.wait_acked()
        print(f"played {player.published} messages on {len(sel.topics)} topics"
              f"{f' and {player.clocks} /clock' if player.clocks else ''} in "
              f"{time.monotonic() - t0:.2f} s", flush=True)
        return 0
    except PlayError as exc:
        print(f"rov-bringup: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        n = player.published if player else 0
        print(f"rov-bringup: play stopped by a signal after {n} messages "
              f"({loops} full passes)", file=sys.stderr)
        return 130
    finally:
        reader.close()
        if node is not None:
            node.destroy_node()
        if ctx is not None:
            try:
                rclpy.shutdown(context=ctx)
            except Exception:  # noqa: BLE001 - already shut down
                pass
        if bridge is not None:
            bridge.stop()
