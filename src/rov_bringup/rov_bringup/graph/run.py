"""One experiment through the real ROS 2 graph, recorded to a rosbag2 bag.

The simulator, trajectory and controller nodes run as separate processes
(the real graph over DDS, in a domain of their own, localhost discovery
only). The recorder runs in this process. The run folder holds:

    <run>/bag/         the rosbag2 bag (metadata.yaml + bag_0.mcap)
    <run>/params.yaml  the parameters every node was started with
    <run>/logs/        each node's output
    <run>/stats/       each node's published/received/rejected counts
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml
from rov_description import contract

from rov_bringup.graph.domains import (claim_domain, claim_exact, domain_line, graph_env,
                                       use_graph_profiles)
from rov_bringup.experiment.outcome import (ProgressLine, RunResult, finish_bag,
                                            unfinished_bag_message)
from rov_bringup.graph.forkserver import take as take_fork_server
from rov_bringup.graph.processes import log_tail, read_node_stats, start_node, stop_nodes
from rov_bringup.experiment.record import resolved_gains, resolved_trajectory_params, run_record
TOPICS = contract.TOPICS  # the run's topics, recorded
#: a topic the launcher offers (and never publishes on) once its recorder is
#: matched to every node's publishers: the simulator's start gate (run_graph)
GRAPH_READY = "/rov/bringup/graph_ready"
NODES = {  # name -> (module, published topics)
    "sim_node": ("rov_sim.sim_node", contract.PUBLISHERS["sim_node"]),
    "trajectory_node": ("rov_control.trajectory_node", contract.PUBLISHERS["trajectory_node"]),
    "controller_node": ("rov_control.controller_node", contract.PUBLISHERS["controller_node"]),
}


#: topics whose publishers send nothing before their own subscribers are matched
#: (sim_node's min_odom_subscribers / min_clock_subscribers, trajectory_node's
#: min_subscribers): the recorder's settle (``_wait_matched``) skips them
SELF_GATED = (contract.ODOM, contract.CLOCK, contract.REFERENCE)


class RunFailed(RuntimeError):
    """A node died or stalled; the message names it and says why."""


def node_parameters(exp: dict, gains: dict, stats_dir: Path) -> dict:
    """The params file (rcl YAML) for the three nodes of a lockstep run."""
    d, u = exp["disturbance"], exp["uncertainty"]
    sim = {
        "vehicle": exp["vehicle"], "dt": exp["dt"], "control_period": exp["control_period"],
        "initial_eta": [float(v) for v in exp["initial_state"]],
        "initial_nu": [float(v) for v in exp["initial_velocity"]],
        "uncertainty": {k: float(v) for k, v in u.items()},
        "disturbance": {k: [float(x) for x in v] for k, v in d.items()},
        "saturate": exp["saturate"], "lockstep": True, "duration": exp["duration"],
        "actuators": dict(exp["actuators"]), "sensing": dict(exp["sensing"]),
        "min_odom_subscribers": 2,  # the controller and the recorder
        # started with the other two: it waits for them itself (run_graph)
        "min_clock_subscribers": 2,  # the trajectory node and the recorder
        "wait_for_topics": GRAPH_READY,
        "stats_file": str(stats_dir / "sim_node.json"),
    }
    # Lockstep: neither node needs a ROS clock (the trajectory answers /clock
    # messages, the controller matches stamps), so no TimeSource callback per step.
    traj = {"trajectory": exp["trajectory"], "lockstep": True, "period": exp["control_period"],
            "lookahead": 1, "min_subscribers": 2,  # the controller and the recorder
            "stats_file": str(stats_dir / "trajectory_node.json")}
    tp = resolved_trajectory_params(exp)
    if tp:
        traj[exp["trajectory"]] = tp
    ctrl = {"controller": exp["controller"], "lockstep": True,
            "vehicle": exp["controller_vehicle"] or exp["vehicle"],
            "euler_seed": [float(v) for v in exp["initial_state"][3:]],
            exp["controller"]: gains, "stats_file": str(stats_dir / "controller_node.json")}
    return {"sim_node": {"ros__parameters": sim},
            "trajectory_node": {"ros__parameters": traj},
            "controller_node": {"ros__parameters": ctrl}}


class _Progress:
    """One graph run: sim time and real-time factor."""

    def __init__(self, label, duration, stream=sys.stderr):
        self.label, self.duration = label, duration
        self.line = ProgressLine(stream)

    def update(self, sim_t):
        self.line.show(sim_t, self.duration, f"{self.label}: sim {sim_t:7.2f}/{self.duration:.1f} s  "
                       f"RTF {self.line.rate(sim_t):5.2f}")

    def done(self):
        self.line.newline()


def _fork_spec(name, params_file, env, log_dir) -> dict:
    """What the fork server needs to fork node ``name`` as ``start_node`` would start it."""
    return {"name": name, "module": NODES[name][0], "env": env,
            "argv": ["--ros-args", "--params-file", str(params_file)],
            "log": str(log_dir / f"{name}.log")}


def run_graph(exp: dict, run_dir: Path, label: str, suite: str = "", *,
              startup_timeout: float = 60.0, stall_timeout: float = 30.0,
              domain_id: int | None = None, progress=None, fork: bool = True,
              tap=None, shared_domain: int | None = None,
              stream=sys.stdout) -> RunResult:
    """Run one experiment through the graph; always leaves a finalised bag.

    The graph gets a domain of its own (``claim_domain``, ``domain_id`` the
    preferred one) unless ``shared_domain`` names one (``--domain N``: exactly
    that id, shared with the caller's tools; RuntimeError if another graph of
    this project holds it). Either way the id is printed on ``stream`` at the start,
    so anyone can join the graph (ROS_DOMAIN_ID, localhost discovery).

    ``fork``: the node processes are forked by one fork server
    (rov_bringup/graph/forkserver.py: the imports once, not once per node); False
    starts each as ``python -m <module>`` (``start_node``).

    ``progress``: an object with ``update(sim_t)`` and ``done()`` (default: a
    progress line on stderr when it is a terminal).

    ``tap``: a live view of the run (``rov_bringup.live.bridge.LiveTap``):
    ``tap.watch(env)`` once the domain is claimed, the bag written by
    ``tap.writer(bag_dir)``, ``tap.stop()`` when the domain is released."""
    import rclpy
    from rclpy.context import Context

    from rov_bringup.bag.errors import BagError
    from rov_bringup.bag.writer import BagWriter
    from rov_bringup.graph.recorder import DrainThread, Recorder
    from rov_bringup.experiment.scene import SceneRecorder

    t0, t0_unix = time.monotonic(), time.time()
    phases: dict[str, float] = {}   # wall s since the call, where start-up time goes

    def mark(name):
        phases[name] = time.monotonic() - t0

    gains = resolved_gains(exp)  # validates before anything starts
    run_dir = Path(run_dir)
    # the launcher checked a --domain is free; another graph taking it since is a RunFailed
    claim = claim_exact(shared_domain) if shared_domain is not None else claim_domain(domain_id)
    try:
        run_dir.mkdir(parents=True, exist_ok=False)
    except BaseException:
        claim.close()
        raise
    logs, stats = run_dir / "logs", run_dir / "stats"
    logs.mkdir()
    stats.mkdir()
    params_file = run_dir / "params.yaml"
    params_file.write_text(yaml.safe_dump(node_parameters(exp, gains, stats), sort_keys=True))
    bag_dir = run_dir / "bag"

    env = graph_env(claim.domain_id)
    print(domain_line(label, claim.domain_id, shared_domain is not None), file=stream, flush=True)
    if tap is not None:
        try:
            tap.watch(env)
        except BaseException:
            claim.close()
            raise
    # the node processes come from one fork server (rov_bringup/graph/forkserver.py), whose
    # imports and kernel loading run while this process sets up its recorder
    fork_server = None
    if fork:
        fork_server = take_fork_server(env)   # prestarted by rov-bringup run, or started now
        fork_server.begin(logs / "forkserver.log", warm=exp, run=str(run_dir))
    use_graph_profiles()  # this process's participant too (domains.FASTDDS_PROFILES)
    try:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=claim.domain_id)
        # no executor spins this node (parameter services would go unanswered)
        node = rclpy.create_node("rov_recorder", context=ctx, start_parameter_services=False)
        writer = BagWriter(bag_dir) if tap is None else tap.writer(bag_dir)
        # /tf, /tf_static, /robot_description and the paths: published and recorded by
        # this process, from the recorded odometry and reference (rov_bringup.experiment.scene)
        scene = SceneRecorder(node, writer)
        scene.start(0)
        # log/publish time = the message's stamp (sim time in lockstep), see recorder.py
        recorder = Recorder(node, writer, contract.run_topics(exp["actuators"]["kind"],
                                                          exp["sensing"]["enabled"]),
                            times="stamp", taps={contract.ODOM: scene.odometry,
                                                 contract.REFERENCE: scene.reference})
    except BaseException:  # the fork server goes too (it forked nothing yet)
        if fork_server is not None:
            fork_server.close()
        if tap is not None:
            tap.stop()
        raise
    mark("recorder_ready")
    # the recorder's own drain loop: ~1/3 of an executor's CPU per message (recorder.py)
    drain = DrainThread(recorder)

    procs: dict[str, subprocess.Popen] = {}
    t_start = time.monotonic()
    ok, message = False, ""
    progress = progress or _Progress(label, exp["duration"])
    interrupted = False
    last_t = -1.0  # latest recorded /clock, s
    try:
        # The three start at once (their imports take most of the start-up). The
        # simulator publishes nothing before its own subscribers are matched
        # (min_*_subscribers: the controller, the trajectory node, this
        # recorder) and a publisher of GRAPH_READY exists, which this process
        # offers once the recorder is matched to every node's publishers; the
        # trajectory node answers no tick before its subscribers are matched
        # (min_subscribers). So no node publishes before all its readers listen.
        order = ("trajectory_node", "controller_node", "sim_node")
        if fork_server is not None:
            try:
                procs.update(fork_server.fork([_fork_spec(n, params_file, env, logs) for n in order]))
            except RuntimeError as exc:
                raise RunFailed(f"the nodes could not be started: {exc}") from None
            mark("nodes_forked")
        else:
            for name in order:
                procs[name] = start_node(name, NODES[name][0], params_file, env, logs)
        _wait_matched(recorder, procs, logs, [t for n in procs for t in NODES[n][1]],
                      startup_timeout, settle_exempt=SELF_GATED)
        from std_msgs.msg import Empty

        node.create_publisher(Empty, GRAPH_READY, 1)
        mark("publishers_matched")
        last_change = time.monotonic()
        while True:
            sim = procs["sim_node"]
            t = recorder.last_clock_s()
            if "first_clock" not in phases and recorder.counts.get(contract.CLOCK):
                mark("first_clock")
            if t != last_t:
                last_t, last_change = t, time.monotonic()
            progress.update(max(t, 0.0))
            rc = sim.poll()
            if rc is not None:
                if rc != 0:
                    raise RunFailed(f"sim_node exited with code {rc}:\n{log_tail(logs / 'sim_node.log')}")
                break
            for name in ("trajectory_node", "controller_node"):
                rc = procs[name].poll()
                if rc is not None:
                    raise RunFailed(f"{name} died (exit code {rc}) at sim time {max(t, 0):.3f} s:\n"
                                    f"{log_tail(logs / (name + '.log'))}")
            if drain.errors:
                raise RunFailed(f"the recorder failed: {type(drain.errors[0]).__name__}: "
                                f"{drain.errors[0]}")
            limit = stall_timeout if last_t > 0 else max(stall_timeout, startup_timeout)
            if time.monotonic() - last_change > limit:
                raise RunFailed(f"the graph stalled: no sim-time progress for {limit:.0f} s at "
                                f"t = {max(t, 0):.3f} s (logs in {logs})")
            time.sleep(0.05)
        mark("sim_done")
        # let the controller answer the final state (and the trajectory node the
        # final tick) before stopping them
        cp_ns = round(exp["control_period"] * 1e9)
        final = recorder.last_ns[contract.CLOCK]
        # (the look-ahead sample: stamped one control period after the final tick)
        _quiesce(recorder, {contract.CMD_WRENCH: final, contract.REFERENCE: final + cp_ns // 2})
        mark("quiesced")
        ok, message = True, "duration reached"
    except RunFailed as exc:
        message = str(exc)
    except KeyboardInterrupt:
        message, interrupted = "interrupted (Ctrl-C)", True
    finally:
        progress.done()
        recorder.add_silent_topics()   # their QoS while the publishers are there
        stop_nodes([procs[n] for n in ("sim_node", "controller_node", "trajectory_node")
                   if n in procs])
        if fork_server is not None:
            fork_server.close()
        mark("nodes_stopped")
        node_stats = read_node_stats(stats)
        bag_error = None
        try:
            drain.stop()
            recorder.stop()  # adds the topics that never got a message
            try:   # the paths' newest poses (the drain thread, which fed them, is done)
                scene.finish()
            except BagError:   # a full disk: finish_bag reports the bag as unfinished
                pass
        finally:
            bag_error = finish_bag(writer, "rov_run",
                                   run_record(exp, label, suite, "graph", gains, node_stats))
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            if tap is not None:
                tap.stop()
            claim.close()
            mark("bag_closed")
    # where the start-up time went (benchmarks/bench_startup.py reads it): wall
    # seconds since this call, and the call's Unix time to place the node logs
    try:
        (logs / "phases.json").write_text(json.dumps({"t0_unix": t0_unix, "phases": phases}))
    except OSError:
        pass
    if bag_error is not None:
        ok = False
        message = unfinished_bag_message(bag_error, bag_dir,
                                         "" if message == "duration reached" else message)
    if ok:
        missing = missing_messages(node_stats, recorder.counts)
        if missing:
            ok = False
            message = ("the bag misses messages the nodes published (recorded / published): "
                       + ", ".join(f"{t} {r} / {p}" for t, (r, p) in missing.items()))
    res = RunResult(label, run_dir, bag_dir, ok, message, time.monotonic() - t_start,
                    max(last_t, 0.0), dict(recorder.counts), node_stats, phases=phases)
    if interrupted:
        raise KeyboardInterrupt
    return res


def missing_messages(node_stats: dict, recorded: dict) -> dict:
    """Topics whose recorded count is below what the nodes' stats say they
    published: topic -> (recorded, published)."""
    published: dict[str, int] = {}
    for st in node_stats.values():
        for topic, n in (st.get("published") or {}).items():
            published[topic] = published.get(topic, 0) + int(n)
    return {t: (recorded.get(t, 0), n) for t, n in sorted(published.items())
            if t in recorded and recorded.get(t, 0) < n}


def _wait_matched(recorder, procs, logs, topics, timeout, settle=0.2, settle_exempt=()):
    """Until the recorder's subscription of every topic has a matched publisher,
    and ``settle`` s have passed since each topic not in ``settle_exempt`` matched
    (discovery -> matching: the publisher's side matches a moment after this
    subscription did; the exempt topics' publishers wait for their own matched
    subscribers before they publish)."""
    matched = recorder.matched_publishers
    since: dict[str, float] = {}
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for name, p in procs.items():
            if p.poll() is not None:
                raise RunFailed(f"{name} exited during start-up (code {p.returncode}):\n"
                                f"{log_tail(logs / (name + '.log'))}")
        now = time.monotonic()
        for t in topics:
            if t not in since and matched(t) >= 1:
                since[t] = now
        if len(since) == len(set(topics)):
            wait = max([since[t] + settle - now for t in since if t not in settle_exempt],
                       default=0.0)
            if wait > 0:
                time.sleep(wait)
            return
        time.sleep(0.01)
    missing = [t for t in topics if matched(t) < 1]
    raise RunFailed(f"start-up timed out after {timeout:.0f} s: no publisher on {', '.join(missing)}")


def _quiesce(recorder, expected: dict | None = None, quiet=0.3, settled=0.05, limit=5.0):
    """Wait until no message arrived for ``quiet`` s (at most ``limit`` s), or only
    ``settled`` s once every topic of ``expected`` (topic -> stamp, ns) has a
    message stamped at or after it: the answers to the simulator's final state
    (the controller's wrench, then its state right after it; the trajectory
    node's last look-ahead sample). Whatever arrives later than that is still
    caught by the count check (``missing_messages``) and fails the run."""
    end = time.monotonic() + limit
    last = sum(recorder.counts.values())
    last_change = time.monotonic()
    while time.monotonic() < end:
        time.sleep(0.01)
        n = sum(recorder.counts.values())
        now = time.monotonic()
        if n != last:
            last, last_change = n, now
            continue
        answered = bool(expected) and all(recorder.last_ns.get(t, -1) >= ns
                                          for t, ns in expected.items())
        if now - last_change > (settled if answered else quiet):
            return


# ---- several graph runs at once ---------------------------------------------------
class _SharedProgress:
    """A worker's progress: its run's sim time into one slot of a shared array."""

    def __init__(self, slot, array):
        self.slot, self.array = slot, array

    def update(self, sim_t):
        self.array[self.slot] = sim_t

    def done(self):
        pass


_SLOTS = _STOP = None


def _init_worker(slots, stop):
    global _SLOTS, _STOP
    _SLOTS, _STOP = slots, stop
    # A session of its own: with the kernel's autogroup scheduling, every session
    # gets a fair share of the CPU, and each node process already has its own
    # (graph._start); workers sharing the parent's session would share one share.
    try:
        os.setsid()
    except OSError:  # already a session leader
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides: SIGTERM below
    signal.signal(signal.SIGTERM, _raise_interrupt)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _graph_worker(i, exp, run_dir, label, suite):
    if _STOP.value:  # interrupted before this run began: it is not started at all
        return RunResult(label, Path(run_dir), Path(run_dir) / "bag", False,
                         "not started (interrupted)", 0.0, 0.0)
    try:
        return run_graph(exp, Path(run_dir), label, suite, progress=_SharedProgress(i, _SLOTS))
    except KeyboardInterrupt:  # the bag is finalised by run_graph's finally
        return RunResult(label, Path(run_dir), Path(run_dir) / "bag", False,
                         "interrupted", 0.0, float(_SLOTS[i]))


def run_graphs(work, jobs: int, on_result, stream=sys.stderr) -> list[RunResult]:
    """Run [(exp, run_dir, label, suite)] through the graph, ``jobs`` at a time.

    Each run is a worker process with its own recorder, nodes and DDS domain
    (domains.claim_domain), so concurrent runs never see each other. Measured
    on this 2-core machine: one lockstep graph uses ~1.3 cores and waits on
    DDS wake-ups the rest of the time, so two at once finish ~1.3x sooner
    than one after the other (docs/bags.md). ``on_result(res)`` is called as
    runs finish; the results come back in ``work`` order. Ctrl-C / SIGTERM
    stops every run; each leaves a finalised bag."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")  # rclpy and forked DDS state do not mix
    slots = ctx.Array("d", len(work), lock=False)
    stop = ctx.Value("b", 0, lock=False)
    total = sum(float(w[0]["duration"]) for w in work)
    line = ProgressLine(stream)
    results: dict[int, RunResult] = {}
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                               initargs=(slots, stop))
    futs = {pool.submit(_graph_worker, i, *w): i for i, w in enumerate(work)}
    try:
        pending = set(futs)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                i = futs[f]
                results[i] = f.result()
                line.newline()
                on_result(results[i])
            if pending:
                sim = sum(slots[:])
                line.show(sim, total, f"runs {len(results)}/{len(work)} ({jobs} at a time): sim "
                          f"{sim:7.1f}/{total:.0f} s  RTF {line.rate(sim):4.2f} overall")
    except KeyboardInterrupt:
        stop.value = 1  # queued runs return at once; running ones get SIGTERM
        for f in futs:
            f.cancel()
        for p in list(getattr(pool, "_processes", {}).values()):
            try:
                p.terminate()  # SIGTERM: the worker's run finalises its bag
            except Exception:  # noqa: BLE001 - already gone
                pass
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return [results[i] for i in range(len(work))]
