"""A fork server for the graph's node processes, so a graph run starts fast.

A node process started as a fresh interpreter imports rclpy, numpy, numba
and its own modules (1.1-1.8 s of CPU each, measured with
``python -X importtime``; on 2 cores the three at once plus the launcher take
~3 s of wall time). The fork server is one fresh interpreter that imports the
node modules once and then ``os.fork()``s the node processes: each child
starts with every module already imported and runs the node's own ``main()``,
which calls ``rclpy.init`` itself, so every child has its own rclpy context
and DDS participant, exactly as a process started by ``python -m``. Nothing of
ROS is initialised in the fork server before the fork (no context, no DDS thread),
and it is single-threaded when it forks (checked: ``threading.active_count()``).

Why a process of its own and not a fork of the launcher: the launcher (and a
test process calling ``run_graph``) may hold live rclpy contexts, whose DDS
threads and locks do not survive a fork.

Protocol (text lines; the launcher is ``ForkServer``):

* launcher -> fork server (stdin): first ``{"warm": experiment or null, "run":
  run folder}`` (``ForkServer.begin``; the fork server loads that experiment's kernels,
  ``warm``; a prestarted fork server loads the shipped default's while it waits
  for this line); then one JSON list of nodes
  ``{"name", "module", "argv", "env", "log"}``; the fork server forks them all.
* fork server -> launcher (stdout): ``ready`` after the imports and kernels, ``pid NAME PID``
  per child, ``exit PID CODE`` as each child ends (CODE as ``Popen``: -N for
  a signal), then the fork server exits when no child is left.

Each child: a session of its own (as ``Popen(start_new_session=True)``, so
``os.killpg(pid, SIGINT)`` reaches it alone), stdout and stderr to its log,
the given environment, ``sys.argv`` as ``python -m module argv...`` would
set it, and ``ROV_PARENT_PID`` = the fork server, so the node's ``watch_parent``
(``PR_SET_PDEATHSIG``) ties it to the fork server, and the fork server's to the
launcher: a ``kill -9`` of the launcher ends the fork server (SIGTERM), which
ends the nodes (SIGTERM).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

#: the modules every child gets already imported (the three lockstep nodes)
NODE_MODULES = ("rov_sim.sim_node", "rov_control.trajectory_node", "rov_control.controller_node")


# ---- the fork server process ------------------------------------------------------------
def _set_title(title: str) -> None:
    """The child's command line as ``ps`` and ``pgrep -f`` show it: what
    ``python -m <module> <argv>`` would show (a node is found by name and by
    its params file, as before). setproctitle (a well-kept library) rewrites
    the process's argv area; without it the fork server's command line stays."""
    try:
        import setproctitle
    except ImportError:  # pragma: no cover - a declared dependency
        return
    setproctitle.setproctitle(title)


def _child(spec: dict) -> None:
    """In the forked child: become the node process and never return."""
    code = 1
    try:
        # first: setproctitle needs the environment block as the process got it
        _set_title(" ".join([sys.executable, "-m", spec["module"], *spec["argv"]]))
        os.setsid()
        fd = os.open(spec["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.close(devnull)
        os.environ.clear()
        os.environ.update(spec["env"])
        os.environ["ROV_PARENT_PID"] = str(os.getppid())
        import importlib

        mod = importlib.import_module(spec["module"])
        sys.argv = [mod.__file__, *spec["argv"]]
        code = mod.main()
        code = 0 if code is None else int(code)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 - report, then leave as a process would
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def warm(exp: dict | None) -> float:
    """Load the compiled kernels the nodes call, before the fork, so that the
    children inherit them: two control steps of ``exp`` by the batch engine's
    Python loop (``step.loop.simulate``: the SimCore, ControllerCore and
    trajectory the nodes step, so the same compiled step functions), and the
    CDR conversions the nodes publish and read. Measured: the first compiled
    call of a process costs ~0.55 s (numba loads its cached code and, once, its
    target registries, scipy.linalg included), then 0.05 s for the next run.
    -> seconds."""
    t0 = time.perf_counter()
    if not exp:
        return 0.0
    import numpy as np

    from rov_bringup.experiment.spec import with_overrides
    from rov_bringup.step.loop import simulate
    from rov_bringup.step.memory import MemoryRows
    from rov_control.controllers.base import Reference
    from rov_control.messages import odometry_from_cdr, reference_from_cdr, run_encoder
    from rov_description import contract

    simulate(with_overrides(exp, {"duration": 2 * exp["control_period"]}),
             memory=MemoryRows(3), step="python")
    enc = run_encoder(contract.WORLD_FRAME, contract.BODY_FRAME)
    z = np.zeros(6)
    odometry_from_cdr(enc.odometry(0, z[:3], np.array([1.0, 0.0, 0.0, 0.0]), z))
    reference_from_cdr(enc.reference(0, Reference(z, z, z)))
    enc.wrench(0, z)
    enc.state(0, [0.0] * len(contract.STATE_NAMES))
    return time.perf_counter() - t0


def _line_waiting(stream) -> bool:
    """Whether a line can be read from ``stream`` (a pipe) without blocking."""
    import select

    try:
        return bool(select.select([stream], [], [], 0)[0])
    except (OSError, ValueError):  # not selectable: read it
        return True


def _try_warm(exp) -> float:
    """``warm(exp)`` (None: the shipped paper_base); a failure only costs time
    (each node then loads its own kernels) and is logged."""
    try:
        if exp is None:
            from rov_bringup.experiment.spec import load_experiment, with_overrides

            exp = with_overrides(load_experiment("paper_base"), {"duration": 0.01})
        return warm(exp)
    except Exception as exc:  # noqa: BLE001
        import traceback

        traceback.print_exc()
        print(f"fork server: warm-up failed ({type(exc).__name__}: {exc}); the nodes load "
              f"their kernels themselves", file=sys.stderr)
        return 0.0


def serve(modules=NODE_MODULES, stdin=None, stdout=None) -> int:
    """The fork server's main: import ``modules``, load the kernels for the
    experiment on the first line (JSON, or ``null``), say ``ready``, fork the
    nodes of the next line, report their pids and exits; -> 0 when all have
    exited."""
    from rov_description.ros_params import watch_parent

    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    watch_parent()  # follow the launcher (ROV_PARENT_PID)
    import importlib

    t0 = time.perf_counter()
    for m in modules:
        importlib.import_module(m)
    t_import = time.perf_counter() - t0
    t_warm = 0.0
    if not _line_waiting(stdin):
        # prestarted (commands.main.script): the launcher is still importing and
        # checking; load the kernels of the shipped default experiment meanwhile
        # (the model, plant and measurement kernels every run shares), so the
        # run's own warm-up below finds most of them loaded
        t_warm += _try_warm(None)
    run = json.loads(stdin.readline() or "null") or {}
    if run.get("run"):  # name the run in this process's command line (ps, pgrep -f)
        _set_title(" ".join([sys.executable, "-m", "rov_bringup.graph.forkserver", "--run", run["run"],
                             *modules]))
    if run.get("warm"):
        t_warm += _try_warm(run["warm"])
    print(f"fork server: imports {t_import:.2f} s, kernels {t_warm:.2f} s", file=sys.stderr,
          flush=True)
    print("ready", file=stdout, flush=True)
    line = stdin.readline()
    if not line.strip():
        return 0
    specs = json.loads(line)
    if threading.active_count() != 1:  # pragma: no cover - a module started a thread
        print(f"error the fork server has {threading.active_count()} threads; fork is unsafe",
              file=stdout, flush=True)
        return 1
    children = {}
    for spec in specs:
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            _child(spec)
        children[pid] = spec["name"]
        print(f"pid {spec['name']} {pid}", file=stdout, flush=True)
    while children:
        try:
            pid, status = os.waitpid(-1, 0)
        except ChildProcessError:
            break
        except InterruptedError:  # pragma: no cover - PEP 475 retries
            continue
        if pid in children:
            del children[pid]
            print(f"exit {pid} {os.waitstatus_to_exitcode(status)}", file=stdout, flush=True)
    return 0


# ---- the launcher's side -----------------------------------------------------------
class ForkedNode:
    """A node process forked by the fork server, with the part of ``Popen``'s API
    the launcher uses: ``pid``, ``poll()``, ``wait(timeout)``, ``returncode``
    (the fork server reports the exit; the launcher is not the parent)."""

    def __init__(self, name: str, pid: int, server: "ForkServer"):
        self.name, self.pid, self._server = name, pid, server
        self.returncode = None
        self._done = threading.Event()

    def _exited(self, code: int):
        self.returncode = code
        self._done.set()

    def poll(self):
        return self.returncode

    def wait(self, timeout=None):
        if not self._done.wait(timeout):
            raise subprocess.TimeoutExpired(f"{self.name} (pid {self.pid})", timeout)
        return self.returncode


class ForkServer:
    """Start the fork server (``python -m rov_bringup.graph.forkserver``) at once, so that its
    imports overlap the launcher's own start; ``begin(...)`` names the run and
    the experiment whose kernels it loads, ``fork(nodes)`` -> {name: ForkedNode}.

    ``env``: the fork server's own environment (default this process's); each node
    gets the environment of its fork request."""

    def __init__(self, env: dict | None = None, modules=NODE_MODULES):
        import tempfile

        self._log = tempfile.TemporaryFile("w+")  # copied to the run's log by close()
        self.log_path = None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "rov_bringup.graph.forkserver", *modules],
            env={**(os.environ if env is None else env), "ROV_PARENT_PID": str(os.getpid()),
                 "PYTHONUNBUFFERED": "1"},  # the nodes inherit its stdout and stderr objects
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True,
            bufsize=1, start_new_session=True)
        self._nodes: dict[int, ForkedNode] = {}

    def begin(self, log_path, warm: dict | None = None, run: str = "") -> None:
        """The run: its fork server log file, the experiment to load the kernels for
        (plain data; None: none), and its folder (shown in the fork server's command
        line, for ps and pgrep -f)."""
        self.log_path = log_path
        try:
            line = json.dumps({"warm": warm, "run": run})
        except (TypeError, ValueError):  # not plain data: no warm-up, only slower
            line = json.dumps({"warm": None, "run": run})
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def _expect(self, word: str) -> str:
        line = self.proc.stdout.readline()
        if not line.startswith(word):
            self.proc.poll()
            raise RuntimeError(f"the node fork server did not answer '{word}' "
                               f"(got {line.strip()!r}, exit code {self.proc.returncode}); "
                               f"see {self.log_path}")
        return line

    def fork(self, nodes: list[dict]) -> dict:
        """nodes: [{"name", "module", "argv", "env", "log"}] -> {name: ForkedNode}.
        Blocks until the fork server's imports are done (a start-up timeout is the
        caller's: a fork server that hangs is killed by ``close``)."""
        self._expect("ready")
        self.proc.stdin.write(json.dumps(nodes) + "\n")
        self.proc.stdin.flush()
        out = {}
        for _ in nodes:
            _, name, pid = self._expect("pid ").split()
            out[name] = self._nodes[int(pid)] = ForkedNode(name, int(pid), self)
        self._reader = threading.Thread(target=self._read_exits, name="forkserver", daemon=True)
        self._reader.start()
        return out

    def _read_exits(self):
        for line in self.proc.stdout:
            parts = line.split()
            if len(parts) == 3 and parts[0] == "exit":
                node = self._nodes.get(int(parts[1]))
                if node is not None:
                    node._exited(int(parts[2]))
        for node in self._nodes.values():  # the fork server went away: its children with it
            if node.returncode is None:
                node._exited(-15)

    def close(self, timeout: float = 5.0):
        """Let the fork server go (it exits once its children have) and copy its log."""
        try:
            if self.proc.stdin and not self.proc.stdin.closed:
                self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.log_path is not None:
            try:
                self._log.seek(0)
                with open(self.log_path, "w") as fh:
                    fh.write(self._log.read())
            except OSError:
                pass
        self._log.close()


_prestarted: list = []


def prestart() -> None:
    """Start a fork server now, for the next ``take()`` (``rov-bringup run`` calls it
    first, so the fork server's imports overlap the launcher's own imports and checks)."""
    if not _prestarted and hasattr(os, "fork"):
        _prestarted.append(ForkServer())


def take(env: dict | None = None) -> ForkServer:
    """The prestarted fork server if there is one, else a new one with ``env``."""
    return _prestarted.pop() if _prestarted else ForkServer(env)


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    return serve(tuple(args) or NODE_MODULES)


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # Nothing to clean up (no context, files flushed): skip the interpreter's
    # teardown of numba, numpy and rclpy (measured ~0.3 s), which the launcher
    # would wait for.
    os._exit(code)
