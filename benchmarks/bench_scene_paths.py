"""What the paths (/rov/path, /rov/reference_path: rov_bringup.experiment.scene)
cost a recorded batch run: steps/s and bag size of the same run with the
viewers' topics as shipped and without the two paths, alternated in one
process, and the paths' share of the bag's uncompressed bytes.

    python benchmarks/bench_scene_paths.py [--duration 20] [--pairs 3]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path


def _run(exp, folder: Path, with_paths: bool) -> tuple[float, int, dict]:
    from rov_bringup.bag import BagReader
    from rov_bringup.bag.writer import BagWriter
    from rov_bringup.experiment import scene
    from rov_bringup.step.loop import simulate

    init = scene.SceneRecorder.__init__
    if not with_paths:
        def without(self, *a, topics=None, **kw):
            init(self, *a, topics=[t for t in (topics or scene.TOPICS)
                                   if t not in (scene.PATH, scene.REFERENCE_PATH)], **kw)
        scene.SceneRecorder.__init__ = without
    try:
        w = BagWriter(folder)
        t0 = time.perf_counter()
        try:
            simulate(exp, writer=w)
        finally:
            w.close()
        wall = time.perf_counter() - t0
    finally:
        scene.SceneRecorder.__init__ = init
    raw: dict = {}
    with BagReader(folder) as b:
        for topic, _log, _pub, data in b.messages():
            raw[topic] = raw.get(topic, 0) + len(data)
    size = sum(p.stat().st_size for p in folder.glob("*.mcap"))
    return wall, size, raw


def main(argv=None) -> int:
    from rov_bringup.experiment.spec import load_experiment, with_overrides

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--pairs", type=int, default=3)
    args = ap.parse_args(argv)
    exp = with_overrides(load_experiment("paper_base"), {"duration": args.duration})
    steps = round(args.duration / exp["control_period"]) + 1
    rates = {True: [], False: []}
    sizes, raws = {}, {}
    with tempfile.TemporaryDirectory(prefix="bench_paths_") as tmp:
        _run(exp, Path(tmp) / "warm", True)   # kernels loaded, caches warm
        for k in range(args.pairs):
            for flag in ((True, False) if k % 2 == 0 else (False, True)):
                wall, size, raw = _run(exp, Path(tmp) / f"{flag}_{k}", flag)
                rates[flag].append(steps / wall)
                sizes[flag], raws[flag] = size, raw
    path_raw = sum(v for t, v in raws[True].items() if t in ("/rov/path", "/rov/reference_path"))
    print(f"paper_base, {args.duration:g} s, {steps} steps, batch engine with a bag")
    for flag, name in ((False, "without the paths"), (True, "with the paths")):
        print(f"  {name:18s}: steps/s {', '.join(f'{r:.0f}' for r in rates[flag])}; "
              f"bag {sizes[flag] / 1e6:.2f} MB")
    print(f"  ratio of median steps/s (with / without): "
          f"{statistics.median(rates[True]) / statistics.median(rates[False]):.3f}")
    print(f"  bag size ratio (with / without): {sizes[True] / sizes[False]:.3f}")
    print(f"  the paths' uncompressed bytes: {path_raw / 1e6:.2f} MB of "
          f"{sum(raws[True].values()) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
