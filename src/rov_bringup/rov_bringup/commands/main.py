"""rov-bringup: run experiments through the ROS 2 graph (or the batch engine).

    rov-bringup run [EXPERIMENT] [--controller NAME] [--tc S]
                    [--initial-state X Y Z PHI THETA PSI] [--duration S]
                    [--param NAME=VALUE]... [--out DIR] [--engine graph|batch]
                    [--foxglove [PORT]]
    rov-bringup suite A|B|C|paper|FILE --out DIR [--engine graph|batch] [--jobs N]
    rov-bringup sweep FILE --out DIR [--jobs N] [--max-runs N]
    rov-bringup play BAG [--rate R] [--topics T...] [--start S] [--duration D] [--loop] [--clock [HZ]]
    rov-bringup replay BAG [--controller NAME] [--param NAME=VALUE]... --out DIR
    rov-bringup vehicle [EXPERIMENT] [--controller NAME] [--arm] [--duration S] [--out DIR]
    rov-bringup list

EXPERIMENT is a shipped name (``rov-bringup list``) or a YAML path. Every
input is validated before anything starts (every run of a suite or sweep,
its gains and trajectory parameters included); an existing output folder is
refused, never overwritten. A bad file or flag gives one line
``rov-bringup: error: FILE: FIELD: what is allowed`` and exit status 2.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import time
from pathlib import Path

# Nothing of the project at module level: ``script`` starts the fork server of
# a graph run before the experiment, bag and model modules are imported (~1 s
# of CPU here, ~1.2 s there), so the two overlap; every function imports what
# it uses (tests/test_graph_forkserver.py runs the console script a user runs).


class _Parser(argparse.ArgumentParser):
    """argparse with one line on a bad flag (``rov-bringup: error: ...``, exit 2)
    instead of the usage text and the error."""

    def error(self, message):
        self.exit(2, f"rov-bringup: error: {message} (rov-bringup {self._sub_name()}--help "
                     f"lists the options)\n")

    def _sub_name(self):
        parts = self.prog.split()
        return " ".join(parts[1:]) + " " if len(parts) > 1 else ""


def _param(text: str):
    import yaml

    from rov_bringup.experiment.spec import parse_yaml, yaml_problem

    if "=" not in text or not text.split("=", 1)[0]:
        raise argparse.ArgumentTypeError(f"{text!r}: must be NAME=VALUE (a gain and its value)")
    k, v = text.split("=", 1)
    try:
        value = parse_yaml(v) if v else ""
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(
            f"{k}: {v!r}: {yaml_problem(exc)}; the value must be a YAML number, true/false "
            f"or a string") from None
    return k, value


def _overrides(args) -> dict:
    o = {}
    if getattr(args, "controller", None):
        o["controller"] = args.controller
    if getattr(args, "tc", None) is not None:
        o["tc"] = args.tc
    if getattr(args, "initial_state", None) is not None:
        o["initial_state"] = args.initial_state
    if getattr(args, "duration", None) is not None:
        o["duration"] = args.duration
    if getattr(args, "param", None):
        o["gains"] = dict(args.param)
    return o


def check_runs(runs, src: str) -> None:
    """Every run's gains (the plugin's Param table) and trajectory parameters
    (rov_control.reference), before the first run starts; each distinct
    setting once (a sweep repeats them). ExperimentError: 'SRC: LABEL: FIELD: ...'."""
    from rov_bringup.experiment.record import resolved_gains, resolved_trajectory_params
    from rov_bringup.experiment.spec import ExperimentError

    done: set = set()
    for label, exp in runs:
        key = json.dumps([exp["controller"], exp["tc"], exp["gains"], exp["vehicle"],
                          exp["controller_vehicle"], exp["trajectory"],
                          exp["trajectory_params"]], sort_keys=True, default=repr)
        if key in done:
            continue
        try:
            resolved_gains(exp)
            resolved_trajectory_params(exp)
        except ExperimentError as exc:
            m = re.match(r"experiment .*?: field '(\w+)': (.*)$", str(exc), re.S)
            why = f"{m.group(1)}: {m.group(2)}" if m else str(exc)
            raise ExperimentError(f"{src}: run {label}: {why}" if len(runs) > 1
                                  else f"{src}: {why}") from None
        done.add(key)


DOMAIN_HELP = ("put the ROS 2 graph on ROS_DOMAIN_ID N (0..101), to watch it with your own "
               "tools (rclpy, RViz, a Foxglove bridge). Default: a domain of its own, printed "
               "at the start (join it the same way). Risk of sharing: every node on that domain "
               "on this machine sees the run's topics and can publish on them; a stray "
               "publisher of /clock, /rov/odom or /rov/cmd_wrench there reaches the run, and "
               "a second run on it would mix with this one")


def add_domain_argument(p, help_text: str = DOMAIN_HELP) -> None:
    from rov_bringup.commands.args import domain_arg
    p.add_argument("--domain", type=domain_arg, default=None, metavar="N", help=help_text)


def check_domain_free(domain) -> int | None:
    """--domain N checked before anything starts: 0..101 and not held by another
    graph of this project (ExperimentError otherwise); None stays None."""
    from rov_bringup.experiment.spec import ExperimentError

    if domain is None:
        return None
    from rov_bringup.graph.domains import check_user_domain, claim_exact
    try:
        d = check_user_domain(domain)
        claim_exact(d).close()
    except (ValueError, RuntimeError) as exc:
        raise ExperimentError(str(exc)) from None
    return d


def _execute(runs, out: Path, suite: str, engine: str, single: bool, jobs: int | None = None,
             src: str = "command line", tap=None, domain: int | None = None) -> int:
    """runs: [(label, experiment)] -> exit code. jobs: runs at once; None = 1 for the
    graph, one per core for the batch engine; 0 = one per core. ``tap``: the
    live view of graph runs made one at a time (``run_graph``'s). ``domain``:
    --domain (graph runs one at a time on it)."""
    from rov_bringup.experiment.spec import (ExperimentError, check_out, check_run_folders,
                                             run_dir_name)

    if domain is not None:
        if engine == "batch":
            raise ExperimentError("--domain: the batch engine runs no ROS graph; use "
                                  "--engine graph")
        if jobs not in (None, 1):
            raise ExperimentError(f"--domain with --jobs {jobs}: runs sharing one domain would "
                                  "see each other; use --jobs 1")
        domain = check_domain_free(domain)
    check_runs(runs, src)  # validate everything before starting anything
    if not single:
        check_run_folders(runs, src)
    check_out(out)
    if engine == "batch":
        from rov_bringup.batch.driver import run_batch
        results = run_batch(runs, out, suite=suite, single=single, jobs=jobs or None)
    else:
        import os

        from rov_bringup.graph.run import run_graph, run_graphs

        def report(res):
            status = "ok" if res.ok else "FAILED"
            rtf = res.sim_s / res.wall_s if res.wall_s > 0 else 0.0
            print(f"[{res.label}] {status}: {res.message.splitlines()[0] if res.message else ''} "
                  f"({res.wall_s:.1f} s wall, RTF {rtf:.2f}); bag: {res.bag_dir}", flush=True)
            if not res.ok:
                print(res.message, file=sys.stderr)

        out.parent.mkdir(parents=True, exist_ok=True)
        if not single:
            out.mkdir()
        work = []
        for label, exp in runs:
            run_dir = out if single else out / run_dir_name(label)
            print(f"[{label}] {exp['controller']}, {exp['duration']:g} s -> {run_dir}", flush=True)
            work.append((exp, run_dir, label, suite))
        jobs = 1 if jobs is None else (jobs or os.cpu_count() or 1)
        jobs = max(1, min(jobs, len(work)))
        t0 = time.monotonic()
        if jobs == 1:
            results = []
            for w in work:
                results.append(run_graph(*w, tap=tap, shared_domain=domain))
                report(results[-1])
        else:
            results = run_graphs(work, jobs, report)
        if len(work) > 1:
            wall = time.monotonic() - t0
            sim = sum(r.sim_s for r in results)
            print(f"{len(work)} runs, {jobs} at a time: {sim:.1f} s sim in {wall:.1f} s wall "
                  f"(real-time factor {sim / wall:.2f} overall)", flush=True)
    failed = [r for r in results if not r.ok]
    if failed:
        print(f"{len(failed)} of {len(results)} runs failed: {', '.join(r.label for r in failed)}",
              file=sys.stderr)
        return 1
    print(f"all {len(results)} runs done; bags under {out}")
    return 0


def _sigterm(signum, frame):
    # SIGTERM unwinds like Ctrl-C, so every open bag is finalised.
    raise KeyboardInterrupt


#: --jobs at most this many per core: each job is a process holding a run (a batch
#: worker ~200-300 MB, a graph run four processes); --jobs 100000 started that many
JOBS_PER_CORE = 4


def _jobs(text: str) -> int:
    """--jobs: an integer >= 0 (0 = one per core), at most JOBS_PER_CORE per core."""
    most = JOBS_PER_CORE * (os.cpu_count() or 1)
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= most:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= 0 (0 = one per core) "
                                         f"and <= {most} ({JOBS_PER_CORE} per core here)")
    return n


def _max_runs(text: str) -> int:
    """--max-runs: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= 1")
    return n


def main(argv=None) -> int:
    """``rov-bringup`` with ``argv`` (default sys.argv[1:]) -> exit status."""
    from rov_bringup.bag.errors import BagDamaged, BagError
    from rov_bringup.experiment.spec import (MAX_RUNS, ExperimentError, check_out, load_experiment,
                                             load_suite, shipped_experiments, shipped_suites,
                                             with_overrides)

    signal.signal(signal.SIGTERM, _sigterm)
    ap = _Parser(prog="rov-bringup", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p):
        p.add_argument("--duration", type=float, help="s, overrides the experiment's duration")
        p.add_argument("--param", action="append", type=_param, metavar="NAME=VALUE",
                       help="set one controller gain (repeatable), e.g. cv_mode=tight")
        p.add_argument("--engine", choices=("graph", "batch"), default="graph",
                       help="graph: ROS 2 nodes over DDS in lockstep (default); batch: in-process")
        add_domain_argument(p)

    r = sub.add_parser("run", help="run one experiment")
    r.add_argument("experiment", nargs="?", default="paper_base",
                   help="shipped experiment name (rov-bringup list) or a YAML path (default paper_base)")
    r.add_argument("--controller", help="controller plugin by entry-point name (shipped: ptnftsmc, nftsmc, ftsmc, ptsmc)")
    r.add_argument("--tc", type=float, help="s, predefined time Tc")
    r.add_argument("--initial-state", type=float, nargs=6, metavar=("X", "Y", "Z", "PHI", "THETA", "PSI"),
                   help="m and rad, NED position and ZYX Euler angles")
    r.add_argument("--out", type=Path, help="run folder (default results/<name>-<time>)")
    r.add_argument("--from-sweep", nargs=2, metavar=("DIR", "RUN_ID"),
                   help="re-run one run of a sweep alone (batch engine, with a bag): DIR the "
                        "sweep's output folder, RUN_ID its run id (results.jsonl) or label; "
                        "its experiment is re-derived from the sweep's file and seeds and the "
                        "result compared with the recorded one")
    common(r)
    from rov_bringup.live.bridge import add_foxglove_argument
    add_foxglove_argument(r)
    from rov_bringup.commands.play import add_play_parser
    add_play_parser(sub)
    from rov_bringup.commands.replay import add_replay_parser
    add_replay_parser(sub, _param)
    s = sub.add_parser("suite", help="run a suite of experiments (A, B, C, paper)")
    s.add_argument("suite", help="A, B, C, paper, or a suite YAML path")
    s.add_argument("--out", type=Path, required=True, help="folder for the suite (must not exist)")
    s.add_argument("--jobs", type=_jobs, default=None,
                   help="runs at once, 0 = one per core. graph: each run its own nodes and DDS "
                        "domain, default 1 (2 finish a suite ~1.3x sooner on 2 cores); batch: "
                        "worker processes, default one per core")
    common(s)
    w = sub.add_parser("sweep", help="expand an experiment file with lists into runs; batch engine")
    w.add_argument("file", help="sweep YAML: base, sweep (field -> values), mode (README)")
    w.add_argument("--out", type=Path, required=True, help="folder for the sweep (must not exist)")
    w.add_argument("--jobs", type=_jobs, default=0,
                   help="worker processes, 0 = one per core (default)")
    w.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask cluster of this scheduler (tcp://HOST:PORT, a running "
                        "'dask scheduler') instead of local worker processes")
    w.add_argument("--bags", metavar="POLICY",
                   help="which runs write a bag: all, none, failed, 'first N' (overrides the "
                        "sweep file's 'bags'; default all)")
    w.add_argument("--step", choices=("auto", "compiled", "python"), default=None,
                   help="how runs without a bag step: auto (the compiled loop where it supports "
                        "the run, default; $ROV_BATCH_STEP), compiled (refuse a run it does "
                        "not support), python (the Python loop)")
    w.add_argument("--max-runs", type=_max_runs, default=MAX_RUNS, metavar="N",
                   help=f"refuse a sweep of more runs than this (default {MAX_RUNS:,})")
    sub.add_parser("list", help="list shipped experiments and suites")
    from rov_bringup.commands.hardware import add_vehicle_parser, main_vehicle
    add_vehicle_parser(sub)
    args = ap.parse_args(argv)

    try:
        if args.cmd == "vehicle":
            return main_vehicle(args)
        if args.cmd == "list":
            print("experiments:", ", ".join(shipped_experiments()))
            print("suites:", ", ".join(shipped_suites()))
            return 0
        if args.cmd == "run" and args.from_sweep:
            if _overrides(args) or args.experiment != "paper_base" or args.domain is not None:
                raise ExperimentError("--from-sweep: the run's experiment comes from the sweep; "
                                      "give no EXPERIMENT, --controller, --tc, --initial-state, "
                                      "--duration, --param or --domain with it")
            from rov_bringup.batch.rerun import rerun
            return rerun(Path(args.from_sweep[0]), args.from_sweep[1], args.out)
        if args.cmd == "run":
            exp = with_overrides(load_experiment(args.experiment), _overrides(args))
            out = args.out or Path("results") / f"{exp['name']}-{time.strftime('%Y%m%d-%H%M%S')}"
            if args.foxglove is not None and args.engine != "graph":
                raise ExperimentError("--foxglove watches the ROS graph: use --engine graph")
            from rov_bringup.live.bridge import graph_tap
            return _execute([(exp["name"], exp)], out, "", args.engine, single=True,
                            src=args.experiment, tap=graph_tap(args.foxglove), domain=args.domain)
        if args.cmd == "play":
            from rov_bringup.commands.play import run_play
            return run_play(args)
        if args.cmd == "replay":
            from rov_bringup.commands.replay import run_replay
            return run_replay(args)
        if args.cmd == "suite":
            name, runs = load_suite(args.suite)
            ov = _overrides(args)
            if ov:
                runs = [(lab, with_overrides(e, ov)) for lab, e in runs]
            return _execute(runs, args.out, name, args.engine, single=False, jobs=args.jobs,
                            src=args.suite, domain=args.domain)
        if args.cmd == "sweep":
            from rov_bringup.batch.driver import run_batch
            from rov_bringup.experiment.draws import bag_policy
            from rov_bringup.experiment.sweep import expand_sweep
            meta: dict = {}
            runs = expand_sweep(args.file, max_runs=args.max_runs, meta=meta)
            bags = args.bags if args.bags is not None else meta["bags"]
            bag_policy(bags)
            check_runs(runs, args.file)  # every run's gains and trajectory, before any starts
            check_out(args.out)
            info = dict(meta["sweep"], bags=bags,
                        engine=f"dask {args.scheduler}" if args.scheduler else "local")
            # run_batch reports each run (FAILED ones with their message)
            results = run_batch(runs, args.out, suite="sweep", jobs=args.jobs or None,
                                scheduler=args.scheduler, bags=bags, meta=meta["runs"],
                                sweep_info=info, settings=meta["settings"], step=args.step)
            bad = [r for r in results if not r.ok]
            print(f"{len(results) - len(bad)} of {len(results)} runs done; results in "
                  f"{args.out / 'results.jsonl'}")
            return 1 if bad else 0
    except ExperimentError as exc:
        print(f"rov-bringup: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rov-bringup: interrupted; bags recorded so far are finalised", file=sys.stderr)
        return 130
    except OSError as exc:   # the output cannot be written (a full disk, a removed folder)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"rov-bringup: error: {where}cannot write the output: {exc.strerror or exc}; "
              "stopped (the runs' own folders keep what they wrote)", file=sys.stderr)
        return 1
    except BagDamaged as exc:  # a bag being read (play, replay) whose bytes are damaged
        print(f"rov-bringup: error: BAG: {exc}", file=sys.stderr)
        return 2
    except BagError as exc:  # a bag outside a run (replay's output) that cannot be written
        print(f"rov-bringup: error: {exc}; stopped (what reached the disk is kept: BagReader "
              "reads it, rov_bringup.bag.recover finalises it)", file=sys.stderr)
        return 1
    return 2


def _graph_run(args) -> bool:
    """A ``run`` through the graph (not the batch engine, a re-run of a sweep or help)."""
    if not args or args[0] != "run":
        return False
    skip = {"-h", "--help", "--from-sweep"}
    if any(a in skip for a in args):
        return False
    for i, a in enumerate(args):
        if a == "--engine" and i + 1 < len(args) and args[i + 1] != "graph":
            return False
        if a.startswith("--engine=") and a != "--engine=graph":
            return False
    return True


def script() -> None:
    """The ``rov-bringup`` console script. For a graph ``run``, the node fork
    server (graph/forkserver.py) is started before anything else, so that its
    imports and kernel loading (~1.2 s of CPU) overlap this process's own
    imports, checks and recorder set-up (~1 s) instead of following them;
    then ``main``. After a graph run it exits without the interpreter's
    teardown of rclpy, numba and numpy (measured ~0.3 s of a 0.1 s run's wall
    time): by then the bag is closed, the nodes and the fork server have
    exited and the ROS context is shut down; the output streams are flushed
    here. Any other command exits normally."""
    args = sys.argv[1:]
    graph = _graph_run(args)
    try:
        if graph:
            from rov_bringup.graph import forkserver

            forkserver.prestart()
        code = main(args)
    except SystemExit as exc:  # argparse and the launcher's own exits
        code = exc.code
    if not isinstance(code, int):
        if code is not None:
            print(code, file=sys.stderr)
        code = 0 if code is None else 1
    if not graph:
        sys.exit(code)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
