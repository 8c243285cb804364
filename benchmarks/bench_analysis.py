"""Benchmark: rov-analyze on a suite-C-sized batch (four 60 s runs at 1 kHz).

The bags are synthetic (rov_bringup.analysis.synth: invented shapes, written
through BagWriter with rclpy's serializer, the controller state with all 39
names the controller publishes), so their size and layout are a real run's:
per run 60 000 messages on each of /clock, /rov/odom, /rov/reference,
/rov/cmd_wrench and /rov/controller/state.

Prints: the time to write the bags (not part of the target), the decode rate
of rclpy's deserialize_message against the analysis's vectorised CDR decoder
on the same messages (the baseline, same process), and the time of the whole
analysis (read, decode, metrics, claims, figures, report) with messages per
second. Target: under 20 s for the whole analysis, figures included.

    python benchmarks/bench_analysis.py [--keep DIR] [--duration 60] [--rate 1000]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_S = 20.0
CONTROLLERS = (("ptnftsmc", 10.0, 10.0, 0.5), ("nftsmc", None, 6.0, 8.0),
               ("ftsmc", None, 3.0, 1.0), ("ptsmc", 10.0, 14.0, 1.0))


def make_bags(root: Path, duration: float, rate: float) -> list[Path]:
    from rov_bringup.analysis import synth
    t = np.arange(0.0, duration, 1.0 / rate)
    x0 = [20.0, 10.0, -10.0, -10.0, 10.0, 10.0]
    e0 = np.array(x0) - synth.spiral36(np.zeros(1))[0]
    e0[3:] = x0[3:]
    bags = []
    for name, tc, tconv, chatter in CONTROLLERS:
        eta, eta_d, tau, st = synth.synthetic_run(t, e0, tconv, chatter=chatter, noise=1e-4)
        state = {n: np.zeros(t.size) for n in synth.state_names()}
        state.update(st)
        b = root / name / "bag"
        b.parent.mkdir(parents=True, exist_ok=True)
        synth.write_run_bag(b, t, eta, eta_d, tau, state,
                            synth.run_record(f"C/{name}", "C", name, tc, x0,
                                             gains={"p": 1.5, "q": 0.5} if name == "ftsmc" else None))
        bags.append(b)
    return bags


def decode_baseline(bag: Path, n: int = 4000):
    """us per message: rclpy deserialize_message vs cdr.decode_many, per topic."""
    from rclpy.serialization import deserialize_message

    from rov_bringup.analysis import cdr
    from rov_bringup.bag import BagReader, message_class
    rows = []
    with BagReader(str(bag)) as r:
        for topic in ("/rov/odom", "/rov/reference", "/rov/cmd_wrench", "/rov/controller/state"):
            ty = r.topics[topic].type
            datas = []
            for _, _, _, d in r.messages([topic]):
                datas.append(d)
                if len(datas) >= n:
                    break
            cls = message_class(ty)
            t0 = time.perf_counter()
            for d in datas:
                deserialize_message(d, cls)
            t_rclpy = (time.perf_counter() - t0) / len(datas)
            t0 = time.perf_counter()
            dec = cdr.decode_many(ty, datas)
            dec.stamp_ns()
            if ty == cdr.JOINT_STATE:
                dec.named("position", "name", ("e.x", "saturated"))
            elif ty == cdr.JOINT_TRAJECTORY:
                dec.named("positions", "joint_names", ("x", "y", "z", "roll", "pitch", "yaw"))
            elif ty == cdr.ODOMETRY:
                dec.f64("position", 3), dec.f64("orientation", 4)
            else:
                dec.f64("force", 3), dec.f64("torque", 3)
            t_vec = (time.perf_counter() - t0) / len(datas)
            rows.append((topic, len(datas), t_rclpy * 1e6, t_vec * 1e6))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, default=None,
                    help="folder for the bags (reused if it already holds them)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    args = ap.parse_args(argv)

    from rov_bringup.analysis.load import find_bags
    from rov_bringup.analysis.report import analyse

    tmp = None
    if args.keep is not None:
        root = args.keep
    else:
        tmp = Path(tempfile.mkdtemp(prefix="bench_analysis_"))
        root = tmp / "bags"
    try:
        bags = find_bags(root) if root.exists() else []
        if len(bags) != len(CONTROLLERS):
            if root.exists():
                shutil.rmtree(root)
            t0 = time.perf_counter()
            bags = make_bags(root, args.duration, args.rate)
            print(f"wrote {len(bags)} bags of {args.duration:g} s at {args.rate:g} Hz in "
                  f"{time.perf_counter() - t0:.1f} s (not part of the target)")
        else:
            print(f"reusing {len(bags)} bags under {root}")
        size = sum(f.stat().st_size for b in bags for f in b.iterdir())
        print(f"bags: {size / 1e6:.1f} MB")

        print("\ndecode, per message (first 4000 of each topic of one bag):")
        print(f"  {'topic':24s} {'rclpy deserialize':>18s} {'vectorised CDR':>15s} {'speed-up':>9s}")
        for topic, n, a, b in decode_baseline(bags[0]):
            print(f"  {topic:24s} {a:15.2f} us {b:12.2f} us {a / b:8.1f}x")

        out = (tmp or root.parent) / "analysis_out"
        if out.exists():
            shutil.rmtree(out)
        t0 = time.perf_counter()
        a = analyse([root], out)
        total = time.perf_counter() - t0
        n = a.messages_decoded
        tm = a.timings
        print(f"\nanalysed {len(a.runs)} runs, {n} messages decoded "
              f"(/clock is not read), {len(a.figures)} figures")
        print(f"  read + decode + align: {tm['load_s']:6.2f} s  ({n / tm['load_s']:,.0f} messages/s)")
        print(f"  metrics + claims:      {tm['metrics_s']:6.2f} s")
        print(f"  figures:               {tm['figures_s']:6.2f} s")
        print(f"  report files:          {tm['report_s']:6.2f} s")
        print(f"  total:                 {total:6.2f} s  ({n / total:,.0f} messages/s overall)")
        print(f"target: < {TARGET_S:g} s -> {'met' if total < TARGET_S else 'NOT met'} "
              f"({total / TARGET_S:.2f} of the budget)")
        if a.skipped:
            print("skipped:", a.skipped, file=sys.stderr)
        return 0
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
