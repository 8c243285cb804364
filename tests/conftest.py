"""Shared fixtures. Every test graph gets its own ROS_DOMAIN_ID (claimed with a
file lock, see rov_bringup.rosenv) and localhost-only discovery."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

from pathlib import Path

import pytest

from rov_bringup.rosenv import claim_domain, graph_env, use_graph_profiles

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


@pytest.fixture(scope="session")
def run_bag(tmp_path_factory):
    """A 0.5 s smoke run of the batch engine (1 kHz: 501 messages per topic), made
    once per test process and only read by the tests that take it."""
    out = tmp_path_factory.mktemp("batchsrc") / "run"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.launcher", "run", "smoke", "--duration",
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


class Procs:
    """Start processes of a test graph; all are stopped at teardown."""

    def __init__(self, env):
        self.env = env
        self.procs = []

    def start(self, args, log=None, **kw):
        """``log``: a file for the output (read by ``output`` while it runs, and
        returned by ``stop``) instead of a pipe."""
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


@pytest.fixture
def procs(ros_env):
    ps = Procs(ros_env)
    yield ps
    ps.close()


def wait_for(pred, timeout=10.0, period=0.02):
    """Poll pred() until truthy or timeout; returns its last value."""
    end = time.monotonic() + timeout
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v
        time.sleep(period)


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """The four packages built with colcon (from pip) into a temporary install space;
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
    assert "4 packages finished" in r.stdout, r.stdout[-2000:]
    return base / "install"
