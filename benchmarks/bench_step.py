"""The one step, before and after: the node's cost per message and the compiled sweep,
measured for this tree and a baseline tree in the same run.

    python benchmarks/bench_step.py --base DIR [--messages N] [--repeat R]

``DIR`` is a checkout of the baseline commit (``git worktree add DIR <commit>``;
its own ``.venv`` if it has one, else this interpreter with ``DIR/src/*`` first
on ``PYTHONPATH``). Each tree is measured in its own subprocess, the two one
after the other and then again (A B A B, the best of each kept), so a load
change on a shared machine shows as a spread rather than as a ratio. Printed:

* controller node, per message: ``ControllerCore.step`` (what controller_node
  calls once per odometry message, between decoding and encoding) on the
  odometry and references of a paper_base run, NED/FRD and ENU/FLU;
* simulator node, per message: ``SimCore.check_command + accept + advance +
  odometry`` (what sim_node does per wrench message) for paper_base (one RK4
  step per period) and realistic (50 Hz, 20 RK4 steps, thrusters, sensing);
* the compiled sweep: ``batch.simulate`` of paper_base 10 s, realistic 60 s
  with PTNFTSMC and realistic 60 s as shipped (robust_ptnftsmc) with
  ``step='compiled'`` (make_cores included), us per control step, and the
  digest of the rows (equal digests: the same numbers to the last bit); "n/a"
  for a baseline whose compiled loop does not run that law.

Figures are the process's CPU time (``time.process_time``: the work, not the
waits of a loaded machine), best of R; the machine is shared, so compare the
ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

_MEASURE = r"""
import json, sys, time
import numpy as np
try:    # the layout of this tree, or of a baseline before the sub-packages
    from rov_bringup.step.loop import make_cores, simulate
    from rov_bringup.step.memory import MemoryRows
    from rov_bringup.experiment.spec import load_experiment, with_overrides
except ImportError:
    from rov_bringup.batch import MemoryRows, make_cores, simulate
    from rov_bringup.experiment import load_experiment, with_overrides
from rov_description import frames

N, R = int(sys.argv[1]), int(sys.argv[2])
out = {}

def best(fn, setup=lambda: None, repeat=R):
    # the best of repeat calls of fn(setup()) (setup not timed), us per item
    b = float("inf")
    for _ in range(repeat):
        arg = setup()
        t0 = time.process_time()
        n = fn(arg)
        b = min(b, (time.process_time() - t0) / n)
    return b * 1e6

# ---- the controller node's core ---------------------------------------------------------
exp = with_overrides(load_experiment("paper_base"), {"duration": N * 1e-3})
sim, core, traj = make_cores(exp)
msgs = []
for k in range(N):
    t_ns = sim.stamp_ns
    odom = sim.odometry()
    r = traj.sample(t_ns * 1e-9)
    msgs.append((t_ns, odom, r))
    st = core.step(t_ns, *odom, "ned", "frd", r)
    tau, reason, _ = sim.check_command(t_ns, sim.body_frame, st.tau_out)
    sim.accept(t_ns, tau)
    sim.advance(tau)
enu = [(t, (*frames.pose_from_ned_frd(o[0], o[1], "enu", "flu"),
            frames.twist_from_frd(o[2], "flu")), r) for t, o, r in msgs]
for name, seq, w, b in (("ctrl_ned_frd", msgs, "ned", "frd"), ("ctrl_enu_flu", enu, "enu", "flu")):
    def run(c, seq=seq, w=w, b=b):
        for t_ns, o, r in seq:
            c.step(t_ns, o[0], o[1], o[2], w, b, r)
        return len(seq)
    setup = lambda: make_cores(exp)[1]
    run(setup())
    out[name] = best(run, setup)

# ---- the simulator node's core ------------------------------------------------------------
for name, base, n in (("sim_paper_base", "paper_base", N),
                      ("sim_realistic", "realistic", max(50, N // 20))):
    e = with_overrides(load_experiment(base), {"duration": 1e5})   # does not end within the messages
    s0, c0, tr = make_cores(with_overrides(load_experiment(base), {"duration": n * e["control_period"]}))
    taus = []
    for k in range(n):
        t_ns = s0.stamp_ns
        o = s0.odometry()
        st = c0.step(t_ns, *o, s0.world, s0.body, tr.sample(t_ns * 1e-9))
        taus.append((t_ns, st.tau_out.copy()))
        tau, reason, _ = s0.check_command(t_ns, s0.body_frame, st.tau_out)
        s0.accept(t_ns, tau)
        s0.advance(tau)
    def run(s, taus=taus):
        for t_ns, tau_out in taus:
            tau, reason, _ = s.check_command(t_ns, s.body_frame, tau_out)
            s.accept(t_ns, tau)
            s.advance(tau)
            s.odometry()
        return len(taus)
    setup = lambda e=e: make_cores(e)[0]
    run(setup())
    out[name] = best(run, setup)

# ---- the compiled sweep --------------------------------------------------------------------
for name, e in (("sweep_paper_base_10s", with_overrides(load_experiment("paper_base"), {"duration": 10.0})),
                ("sweep_realistic_60s", with_overrides(load_experiment("realistic"),
                                                       {"controller": "ptnftsmc", "tc": 2.5})),
                ("sweep_realistic_robust_60s", load_experiment("realistic"))):
    steps = int(round(e["duration"] / e["control_period"]))
    digest = None
    def run(_, e=e, steps=steps):
        global digest
        m = MemoryRows(steps + 1)
        simulate(e, memory=m, step="compiled")
        digest = m.digest()
        return steps
    try:
        run(None)
    except Exception as exc:   # a baseline whose compiled loop lacks this law
        out[name], out[name + "_digest"] = None, f"n/a ({type(exc).__name__})"
        continue
    out[name] = best(run, repeat=max(2, R // 2))
    out[name + "_digest"] = digest
print(json.dumps(out))
"""

ROWS = (("ctrl_ned_frd", "controller node, per odometry message (NED/FRD), us"),
        ("ctrl_enu_flu", "controller node, per odometry message (ENU/FLU), us"),
        ("sim_paper_base", "simulator node, per wrench message (paper_base, 1 RK4 step), us"),
        ("sim_realistic", "simulator node, per wrench message (realistic, 20 RK4 steps, "
                          "thrusters, sensing), us"),
        ("sweep_paper_base_10s", "compiled sweep, paper_base 10 s, us per control step"),
        ("sweep_realistic_60s", "compiled sweep, realistic 60 s, us per control step"),
        ("sweep_realistic_robust_60s", "compiled sweep, realistic 60 s (robust_ptnftsmc), us "
                                       "per control step"))


def measure(tree: Path, messages: int, repeat: int) -> dict:
    """The figures of one tree, in a fresh process."""
    py = tree / ".venv" / "bin" / "python"
    env = dict(os.environ)
    if not py.exists():
        py = Path(sys.executable)
        env["PYTHONPATH"] = os.pathsep.join(
            [str(tree / "src" / p) for p in ("rov_description", "rov_sim", "rov_control",
                                             "rov_bringup")] + [env.get("PYTHONPATH", "")])
    r = subprocess.run([str(py), "-c", _MEASURE, str(messages), str(repeat)], env=env,
                       capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        raise RuntimeError(f"measuring {tree} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, type=Path, help="checkout of the baseline commit")
    ap.add_argument("--messages", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2, help="A B rounds (the best of each kept)")
    args = ap.parse_args(argv)
    here = Path(__file__).resolve().parents[1]
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    figs = {"base": [], "this": []}
    for _ in range(args.rounds):
        figs["base"].append(measure(args.base.resolve(), args.messages, args.repeat))
        figs["this"].append(measure(here, args.messages, args.repeat))
    def least(runs, k):
        v = [f[k] for f in runs if f.get(k) is not None]
        return min(v) if v else None

    b = {k: least(figs["base"], k) for k, _ in ROWS}
    t = {k: least(figs["this"], k) for k, _ in ROWS}
    print(f"{'':78s} {'baseline':>9s} {'this':>9s} {'this/base':>9s}")
    for k, label in ROWS:
        fb = "n/a" if b[k] is None else f"{b[k]:.2f}"
        ft = "n/a" if t[k] is None else f"{t[k]:.2f}"
        ratio = "n/a" if b[k] is None or t[k] is None else f"{t[k] / b[k]:.2f}"
        print(f"{label:78s} {fb:>9s} {ft:>9s} {ratio:>9s}")
    for k in ("sweep_paper_base_10s", "sweep_realistic_60s", "sweep_realistic_robust_60s"):
        same = figs["base"][0][k + "_digest"] == figs["this"][0][k + "_digest"]
        print(f"{k}: rows {'identical to the last bit' if same else 'DIFFERENT'} "
              f"(digest {figs['this'][0][k + '_digest']})")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
