"""Shared fixtures. Every test graph gets its own ROS_DOMAIN_ID (claimed with a
file lock, see rov_bringup.graph.domains) and localhost-only discovery."""
from __future__ import annotations


# LOAD_SENSITIVE: a few real-time tests (a simulator, a driver or a double in
# wall-clock time, several processes racing to arm before a deadline) are
# marked @pytest.mark.flaky(reruns=2) (pytest-rerunfailures, requirements-test.txt):
# on a 2-core machine at a load average of 10 or more their processes can miss a
# wall-clock deadline that a quiet machine meets with seconds to spare. A rerun
# repeats the whole test; a real defect fails all three runs. The marked tests
# are listed by `grep -rn "mark.flaky" tests/`.

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from pathlib import Path

import pytest

from rov_bringup.graph.domains import claim_domain, graph_env, use_graph_profiles
from rov_bringup.graph.forkserver import ForkedNode

BIN = Path(sys.executable).parent

# this process's own participants (rclpy_context, the in-process recorders) with
# the graphs' Fast DDS profile too (rosenv.FASTDDS_PROFILES): Fast DDS reads the
# file once, at a process's first participant
use_graph_profiles()

# A shell without job control starts a background command (`cmd &`, `nohup ...
# &`) with SIGINT ignored, and an ignored signal stays ignored through fork and
# exec, so every process a test started ignored the SIGINT the test sent it
# (seen: the suite run in the background failed every Ctrl-C test). A test
# process takes SIGINT as usual, however it was started (the master and each
# pytest-xdist worker import this file).
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _sigint_off() -> str:
    """'ignored' or 'blocked' if SIGINT is so for this thread (what a child it
    starts inherits: an ignored or blocked SIGINT survives exec), else ''."""
    try:
        text = Path("/proc/thread-self/status").read_text()
    except OSError:
        return ""
    bit = 1 << (signal.SIGINT - 1)
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("SigIgn", "SigBlk") and int(value.strip(), 16) & bit:
            return "ignored" if key == "SigIgn" else "blocked"
    return ""


@pytest.fixture(autouse=True)
def _sigint_restored(request):
    """Every test starts with SIGINT delivered as usual, in this process and so
    in the processes it starts: a test that left SIGINT ignored or blocked in
    its process (the processes it starts would inherit that) is named in a
    warning, and the
    disposition is reset for the next test (a guard; none is known to)."""
    yield
    off = _sigint_off()
    if off:
        import warnings

        warnings.warn(f"SIGINT left {off} by {request.node.nodeid}; reset for the next test")
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(session, config, items):
    """The tests marked ``slow`` first (in their order), then the rest: with
    them where the files put them, one worker ran the two driver tests
    (12 s each) alone at the end while the others were done (measured: 10 s
    of the 3-worker run's 165 s)."""
    items[:] = ([i for i in items if i.get_closest_marker("slow")] +
                [i for i in items if not i.get_closest_marker("slow")])


@pytest.fixture(autouse=True)
def _environ_restored():
    """Every test leaves this process's environment as it found it. A library
    can change it for good: distributed's nanny (a LocalCluster of processes)
    writes its pre-spawn settings (OMP_NUM_THREADS, MALLOC_TRIM_THRESHOLD_, ...)
    into os.environ, which every graph_env after it copied, so no later node
    of that test process could be forked (NodeForks.can_fork)."""
    before = dict(os.environ)
    yield
    if dict(os.environ) != before:
        current = os.environ.get("PYTEST_CURRENT_TEST")
        os.environ.clear()
        os.environ.update(before)
        if current is not None:
            os.environ["PYTEST_CURRENT_TEST"] = current


@pytest.fixture(scope="session")
def run_bag(tmp_path_factory):
    """A 0.5 s smoke run of the batch engine (1 kHz: 501 messages per topic), made
    once per test process and only read by the tests that take it."""
    out = tmp_path_factory.mktemp("batchsrc") / "run"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--duration",
                        "0.5", "--engine", "batch", "--out", str(out)],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    return out / "bag"


@pytest.fixture
def ros_domain():
    """A claimed domain id, held for the test's lifetime."""
    with claim_domain() as claim:
        yield claim.domain_id


@pytest.fixture
def ros_env(ros_domain):
    """Environment dict for subprocesses of this test's graph."""
    return graph_env(ros_domain)


@pytest.fixture
def rclpy_context(ros_domain):
    """An rclpy context in this process bound to the test's domain."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    try:
        rclpy.shutdown(context=ctx)
    except Exception:
        pass


class ForkedProcess(ForkedNode):
    """A node process forked by tests/forkserver.py: the fork server's ``ForkedNode``
    (``pid``, its own session: ``os.killpg(pid, sig)``; ``poll``,
    ``wait(timeout)``, ``returncode``, reported by the server, whose child it
    is) and ``communicate(timeout)`` -> (output, None), as ``Popen``."""

    def __init__(self, pid: int, log_path, own_log: bool):
        super().__init__("forked node", pid, None)
        self._log_path = None if own_log else log_path
        self._out_path = log_path

    def communicate(self, timeout=None):
        self.wait(timeout)
        return Path(self._out_path).read_text(errors="replace"), None


class NodeForks:
    """The test process's fork server (tests/forkserver.py), started once, at the
    first node a test starts; ``spawn(module, argv, env, log)`` -> ForkedProcess."""

    def __init__(self):
        self._lock = threading.Lock()
        self._dir = tempfile.mkdtemp(prefix="rov-forks-")
        self._pids: dict[str, threading.Event] = {}
        self._answers: dict[str, int] = {}
        self._procs: dict[int, ForkedProcess] = {}
        self._early: dict[int, int] = {}  # exits reported before the pid was handed out
        self._n = 0
        self.env = dict(os.environ)  # what the server's imports saw
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("forkserver.py"))],
            env={**self.env, "ROV_PARENT_PID": str(os.getpid()), "PYTHONUNBUFFERED": "1"},
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=None, text=True, bufsize=1,
            start_new_session=True)
        self._ready = threading.Event()
        threading.Thread(target=self._read, name="forkserver", daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            parts = line.split()
            if parts[:1] == ["ready"]:
                self._ready.set()
            elif len(parts) == 3 and parts[0] == "pid":
                with self._lock:
                    self._answers[parts[1]] = int(parts[2])
                    self._pids[parts[1]].set()
            elif len(parts) == 3 and parts[0] == "exit":
                pid, code = int(parts[1]), int(parts[2])
                with self._lock:
                    p = self._procs.get(pid)
                    if p is None:
                        self._early[pid] = code
                if p is not None:
                    p._exited(code)
        with self._lock:  # the server went away, and its children with it
            left = [p for p in self._procs.values() if p.returncode is None]
        for p in left:
            p._exited(-15)
        self._ready.set()

    def alive(self) -> bool:
        return self.proc.poll() is None

    #: what a child may have set differently from the server: read when used,
    #: not when imported (a different PYTHONPATH or NUMBA_DISABLE_JIT, say, is not);
    #: PYTEST_CURRENT_TEST is pytest's own, set anew for every test phase (a
    #: graph_env copies it: without it here every test after the first exec'd)
    RUNTIME_ENV = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY",
                   "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                   "PYTHONUNBUFFERED", "ROV_BATCH_STEP", "ROV_PARENT_PID", "PYTEST_CURRENT_TEST")

    def can_fork(self, env) -> bool:
        """Whether a child with ``env`` behaves as an exec'd one would
        (``ROV_TEST_FORK=0``: never; every process exec'd, as a user starts it)."""
        if os.environ.get("ROV_TEST_FORK", "1") == "0":
            return False
        keys = (set(env) | set(self.env)) - set(self.RUNTIME_ENV)
        return all(env.get(k) == self.env.get(k) for k in keys)

    def spawn(self, module, argv, env, log=None) -> ForkedProcess:
        if not self._ready.wait(60.0) or not self.alive():
            raise RuntimeError("the test fork server (tests/forkserver.py) did not start")
        with self._lock:
            self._n += 1
            rid = str(self._n)
            ev = self._pids[rid] = threading.Event()
            path = log if log is not None else os.path.join(self._dir, f"{rid}.log")
            open(path, "w").close()  # there when this returns (the child truncates it again)
            self.proc.stdin.write(json.dumps({"id": rid, "module": module, "argv": list(argv),
                                              "env": dict(env), "log": str(path)}) + "\n")
            self.proc.stdin.flush()
        if not ev.wait(30.0):
            raise RuntimeError(f"the test fork server did not fork {module}")
        with self._lock:
            pid = self._answers.pop(rid)
            p = self._procs[pid] = ForkedProcess(pid, path, own_log=log is None)
            early = self._early.pop(pid, None)
        if early is not None:
            p._exited(early)
        return p

    def close(self):
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self._dir, ignore_errors=True)


_forks: list[NodeForks] = []


def node_forks() -> NodeForks:
    """This test process's fork server (started at the first call)."""
    if not _forks or not _forks[0].alive():
        _forks[:] = [NodeForks()]
    return _forks[0]


def _node_module(args) -> tuple[str, list] | None:
    """(module, argv) when ``args`` starts a node (its console script, or
    ``python -m`` of its module), else None."""
    from forkserver import NODE_SCRIPTS
    args = [str(a) for a in args]
    if args and Path(args[0]).parent == BIN and Path(args[0]).name in NODE_SCRIPTS:
        return NODE_SCRIPTS[Path(args[0]).name], args[1:]
    if len(args) >= 3 and args[0] == sys.executable and args[1] == "-m" and \
            args[2] in NODE_SCRIPTS.values():
        return args[2], args[3:]
    return None


class Procs:
    """Start processes of a test graph; all are stopped at teardown.

    A node (a console script of the four nodes, or ``python -m`` of its module)
    is forked from the test process's fork server (tests/forkserver.py: the
    nodes' code as ``rov-bringup run`` starts it, without the ~0.85 s of CPU of
    a fresh interpreter's imports); ``fork=False`` execs it instead, for the
    tests that are about the console scripts themselves. Everything else is
    exec'd."""

    def __init__(self, env):
        self.env = env
        self.procs = []

    def start(self, args, log=None, fork=True, **kw):
        """``log``: a file for the output (read by ``output`` while it runs, and
        returned by ``stop``) instead of a pipe."""
        node = _node_module(args) if fork and not kw.keys() - {"env"} else None
        env = kw.get("env", self.env)
        if node is not None and node_forks().can_fork(env):
            p = node_forks().spawn(node[0], node[1], env, log)
            self.procs.append(p)
            return p
        out = open(log, "w") if log is not None else subprocess.PIPE
        p = subprocess.Popen(args, env=kw.pop("env", self.env), stdout=out,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True, **kw)
        p._log_path = log
        if log is not None:
            out.close()
        self.procs.append(p)
        return p

    @staticmethod
    def output(p) -> str:
        """What a process started with ``log=`` has written so far."""
        return Path(p._log_path).read_text(errors="replace")

    def wait_output(self, p, text: str, timeout: float = 30.0) -> bool:
        """Wait until a process started with ``log=`` has written ``text`` (False
        when it exits or ``timeout`` passes first)."""
        return bool(wait_for(lambda: text in self.output(p) or p.poll() is not None, timeout)
                    and text in self.output(p))

    def python(self, module, *args, **kw):
        return self.start([sys.executable, "-m", module, *args], **kw)

    def stop(self, p, sig=signal.SIGINT, timeout=10.0):
        """Send sig, wait; returns (returncode, output)."""
        if p.poll() is None:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        try:
            out, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, _ = p.communicate()
        if getattr(p, "_log_path", None) is not None:
            out = self.output(p)
        return p.returncode, out

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                self.stop(p, timeout=5.0)


@pytest.fixture(scope="session", autouse=True)
def _node_fork_server(request):
    """Start this test process's fork server with the session when a test of it
    starts processes (its imports and kernels, ~2 s, overlap the first tests),
    and stop it at the end."""
    if any("procs" in getattr(item, "fixturenames", ()) for item in request.session.items):
        node_forks()
    yield
    for f in _forks:
        f.close()


@pytest.fixture
def procs(ros_env):
    ps = Procs(ros_env)
    yield ps
    ps.close()


def call_service(client, req, timeout=10.0, resend_after=1.0):
    """Call a ROS service from a node another thread spins; -> the response.

    A request not answered within ``resend_after`` s is sent again: a service
    is "available" once its request reader matched the client, which can be
    before its response writer has matched the client's reader, and the
    answer to a request sent in between is lost (seen: a parameter set on a
    node forked a moment earlier never answered). The calls of these tests
    are idempotent (set a parameter, arm, disarm)."""
    assert client.wait_for_service(timeout_sec=20.0), "service not available"
    end = time.monotonic() + timeout
    while True:
        fut = client.call_async(req)
        until = min(end, time.monotonic() + resend_after)
        while not fut.done() and time.monotonic() < until:
            time.sleep(0.02)
        if fut.done():
            return fut.result()
        client.remove_pending_request(fut)
        assert time.monotonic() < end, f"no answer from {client.srv_name} in {timeout} s"


def wait_for(pred, timeout=10.0, period=0.02):
    """Poll pred() until truthy or timeout; returns its last value."""
    end = time.monotonic() + timeout
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v
        time.sleep(period)


def stop_spinning(executor, threads, node, timeout=5.0):
    """Shut ``executor`` down, wait for the ``threads`` that spin it (or publish
    from its node), then destroy ``node``. Destroyed while a thread is still in
    the executor or in a publish, rclpy raises InvalidHandle in that thread (seen
    on a loaded machine as a PytestUnhandledThreadExceptionWarning): a test's
    rclpy helper ends through this."""
    executor.shutdown(timeout_sec=timeout)
    for th in threads:
        if th is not None:
            th.join(timeout)
    node.destroy_node()


def signal_and_time(p, sig, timeout=60.0):
    """Send ``sig`` to the process ``p`` and wait for its end -> (stdout, stderr,
    seconds from the signal to the end); a process still running at ``timeout``
    (TimeoutExpired) or at an assertion is killed on the way out."""
    try:
        t0 = time.monotonic()
        p.send_signal(sig)
        out, err = p.communicate(timeout=timeout)
        return out, err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """The project's packages built with colcon (from pip) into a temporary install space;
    built once per test session, also when pytest-xdist runs it in several workers
    (the first builds under a file lock in the session's shared temporary folder,
    the others reuse that build)."""
    import fcntl

    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    if not os.path.exists(colcon):
        pytest.fail("colcon is not installed (requirements-test.txt installs colcon-common-extensions)")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = tmp_path_factory.getbasetemp().parent / "colcon_shared"
        shared.mkdir(exist_ok=True)
        with open(shared / "lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if (shared / "built").is_file():
                return shared / "install"
            install = _colcon_build(colcon, shared)
            (shared / "built").write_text("ok")
            return install
    return _colcon_build(colcon, tmp_path_factory.mktemp("colcon"))


def _colcon_build(colcon, base):
    r = subprocess.run(
        [colcon, "--log-base", str(base / "log"), "build", "--base-paths", str(ROOT / "src"),
         "--build-base", str(base / "build"), "--install-base", str(base / "install")],
        cwd=base, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    n = len(list((ROOT / "src").glob("*/package.xml")))   # src/interfaces is COLCON_IGNOREd
    assert f"{n} packages finished" in r.stdout, r.stdout[-2000:]
    return base / "install"
