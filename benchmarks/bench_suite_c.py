"""Suite C end to end through the graph, with recording.

    python benchmarks/bench_suite_c.py [--duration S] [--jobs N]

Four runs (PTNFTSMC, NFTSMC, FTSMC, PTSMC) of 60 s at a 1 ms control period
through the real ROS 2 graph, each recorded to a bag, ``--jobs`` at a time
(default 2, as scripts/experiment.sh runs it; 1 = one after the other);
prints the wall time, per-run times and the overall real-time factor.
Target: under 4 minutes (real-time factor >= 1 overall).
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="bench_suite_c_")) / "C"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "suite", "C", "--out", str(out),
                        "--duration", str(args.duration), "--jobs", str(args.jobs)],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    print(r.stdout.strip())
    if r.returncode != 0:
        print(r.stderr, file=sys.stderr)
        return 1
    sim = 4 * args.duration
    print(f"suite C: 4 runs x {args.duration:g} s sim, {args.jobs} at a time, in {wall:.1f} s wall "
          f"(real-time factor {sim / wall:.2f}; target: < 240 s, RTF >= 1)")
    for m in re.finditer(r"\[(C/\w+)\] ok: .*?\(([\d.]+) s wall, RTF ([\d.]+)\)", r.stdout):
        print(f"  {m.group(1):12s} {float(m.group(2)):7.1f} s wall, RTF {m.group(3)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
