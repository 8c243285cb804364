"""What the Foxglove live view costs a lockstep run: steps/s with and without it.

    python benchmarks/bench_foxglove.py [--duration S] [--pairs N] [--rate HZ]

Runs the ``smoke`` experiment through ``rov_bringup.graph.run.run_graph`` (the
three nodes, the recorder, the bag: what ``rov-bringup run`` does), in
alternating pairs: once plain, once with a ``rov_bringup.live.bridge.LiveTap``
(``--foxglove``; ``--source dds``: the bridge subscribing in the run's domain instead) with a viewer
connected, a protocol client (``live.Probe``) in this process subscribed to
every channel of the run. Control steps/s over a run = steps /
wall time from the simulator's "graph ready" to "duration reached" (its log
lines), so start-up is not counted. Prints each run, the medians and the
ratio with/without (target: >= 0.90).
"""
from __future__ import annotations

import argparse
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _steps_per_s(run_dir: Path, steps: int) -> float:
    log = (run_dir / "logs" / "sim_node.log").read_text()

    def wall(marker):
        for line in log.splitlines():
            if marker in line:
                return float(line.split("[")[2].split("]")[0])
        raise RuntimeError(f"sim_node log has no {marker!r}:\n{log}")
    return steps / (wall("duration reached") - wall("graph ready"))


def _viewer(port: int, stop: threading.Event, seen: dict):
    from rov_bringup.live.probe import Probe
    try:
        probe = Probe(port, timeout=60)
        # every channel of a run; the raw ones appear with the run's first messages
        probe.subscribe(["/rov/odom", "/rov/reference", "/rov/cmd_wrench", "/rov/controller/state",
                         "/tf", "/rov/path", "/rov/reference_path", "/robot_description"],
                        timeout=60)
        while not stop.is_set() and not probe.closed:
            probe.pump(0.2)
        seen.update({t: len(v) for t, v in probe.messages.items()})
        probe.close()
    except Exception as exc:  # noqa: BLE001 - reported by the caller
        seen["error"] = repr(exc)


def one_run(duration: float, foxglove: bool, rate: float, tmp: Path, i: int,
            source: str = "pipe") -> tuple[float, dict]:
    from rov_bringup.live import bridge as live
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.graph.run import run_graph

    exp = with_overrides(load_experiment("smoke"), {"duration": duration})
    run_dir = tmp / f"run{i}_{'fox' if foxglove else 'plain'}"
    seen: dict = {}
    if not foxglove:
        res = run_graph(exp, run_dir, "bench")
    else:
        port = _free_port()
        stop = threading.Event()
        th = threading.Thread(target=_viewer, args=(port, stop, seen), daemon=True)
        th.start()
        try:
            res = run_graph(exp, run_dir, "bench", tap=live.LiveTap(port, rate, source))
        finally:
            stop.set()
            th.join(timeout=10)
    if not res.ok:  # a recorder starved by other load loses samples: the rate still counts
        if "misses messages" not in res.message:
            raise RuntimeError(f"run failed: {res.message}")
        print(f"  (note: {res.message})", flush=True)
    steps = int(round(duration / exp["control_period"]))
    return _steps_per_s(run_dir, steps), seen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=5.0, help="sim s per run (default 5)")
    ap.add_argument("--pairs", type=int, default=2, help="plain/foxglove pairs (default 2)")
    ap.add_argument("--rate", type=float, default=None, help="bridge rate, Hz (default live.RATE_HZ)")
    ap.add_argument("--source", choices=("pipe", "dds"), default="pipe",
                    help="pipe: fed by the run's bag writer (what --foxglove does, default); "
                         "dds: the bridge subscribes to the graph")
    args = ap.parse_args(argv)
    from rov_bringup.live import bridge as live
    rate = args.rate or live.RATE_HZ
    tmp = Path(tempfile.mkdtemp(prefix="bench_foxglove_"))
    plain, fox = [], []
    for k in range(args.pairs):
        for foxglove in ((False, True) if k % 2 == 0 else (True, False)):
            sps, seen = one_run(args.duration, foxglove, rate, tmp, len(plain) + len(fox),
                                source=args.source)
            (fox if foxglove else plain).append(sps)
            extra = ""
            if foxglove:
                if "error" in seen:
                    raise RuntimeError(f"the viewer failed: {seen['error']}")
                extra = ("  viewer got " + ", ".join(f"{t} {n}" for t, n in sorted(seen.items())))
            print(f"{'with foxglove' if foxglove else 'plain        '}: {sps:7.0f} steps/s{extra}",
                  flush=True)
    mp, mf = statistics.median(plain), statistics.median(fox)
    print(f"lockstep run ({args.duration:g} s sim, smoke): median {mp:.0f} steps/s plain, "
          f"{mf:.0f} steps/s with the live view ({args.source}) and a viewer (bridge {rate:g} Hz): "
          f"ratio {mf / mp:.3f} (target >= 0.90)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
