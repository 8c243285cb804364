"""rov_control.executors: a Ctrl-C is never lost (the controller, trajectory and
allocator nodes' SIGINT and SIGTERM handler)."""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

import pytest
from rclpy.executors import SingleThreadedExecutor

from rov_control import executors
from conftest import signal_and_time
from rov_description import node_main


def test_a_sigint_lost_in_a_ctypes_callback_still_stops_the_spin(rclpy_context, monkeypatch):
    """The KeyboardInterrupt the handler raises is dropped when the signal lands
    in a ctypes callback (numba compiling a kernel through llvmlite's callbacks
    at a node's first step: a Ctrl-C then left the node running until SIGKILL).
    spin() raises it again. Without that, the spin here would only end when the
    guard below shuts the context down, 3 s later, and without KeyboardInterrupt."""
    monkeypatch.setattr(node_main, "_interrupted", False)   # the one main loop's flag
    lost = []
    monkeypatch.setattr(sys, "unraisablehook", lost.append)  # where Python drops it
    previous = signal.signal(signal.SIGINT, executors._interrupt)
    ex = SingleThreadedExecutor(context=rclpy_context)
    guard = threading.Timer(3.0, rclpy_context.try_shutdown)
    try:
        def callback():
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10_000):  # the handler runs (and raises) in here
                pass
        ctypes.CFUNCTYPE(None)(callback)()   # Python: "Exception ignored on calling ctypes callback"
        assert [u.exc_type for u in lost] == [KeyboardInterrupt]   # the Ctrl-C was lost there
        guard.start()
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            executors.spin(ex, context=rclpy_context, period=0.05)
        assert time.monotonic() - t0 < 1.0
    finally:
        guard.cancel()
        signal.signal(signal.SIGINT, previous)
        ex.shutdown()


def test_a_node_whose_parent_died_unreaped_before_it_watched_follows_it(tmp_path):
    """watch_parent when the process to follow died before the prctl and is a
    zombie nobody reaped yet (its pid still answers kill(pid, 0)): the node
    must not run on (seen once: a kill -9 of rov-bringup left a node running).
    The parent starts the child and exits at once; this test, its parent, does
    not reap it until the end, so it is a zombie when the child, once it sees
    it has been orphaned, calls watch_parent: it must get SIGTERM there."""
    import subprocess
    import sys

    child = ("import os, sys, time\n"
             "first = int(os.environ['ROV_PARENT_PID'])\n"
             "end = time.monotonic() + 10\n"
             "while os.getppid() == first and time.monotonic() < end:\n"
             "    time.sleep(0.01)\n"   # until the parent has exited
             "from rov_description.ros_params import watch_parent\n"
             "watch_parent()\n"
             "open(sys.argv[1], 'w').write('ran on')\n")
    parent = ("import os, subprocess, sys\n"
              "env = dict(os.environ, ROV_PARENT_PID=str(os.getpid()))\n"
              "c = subprocess.Popen([sys.executable, '-c', sys.argv[1], sys.argv[2]], env=env)\n"
              "print(c.pid, flush=True)\n"
              "os._exit(0)\n")
    flag = tmp_path / "ran_on"

    def state(pid):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().rsplit(") ", 1)[1].split()[0]
        except OSError:
            return "gone"

    p = subprocess.Popen([sys.executable, "-c", parent, child, str(flag)], stdout=subprocess.PIPE,
                         text=True)
    try:
        pid = int(p.stdout.readline())
        end = time.monotonic() + 20
        while time.monotonic() < end and state(pid) not in ("Z", "gone") and not flag.exists():
            time.sleep(0.02)
        assert state(p.pid) == "Z"          # the parent: dead, and not reaped all along
        assert not flag.exists(), "the child ran on after its parent had died"
        assert state(pid) in ("Z", "gone"), "the child neither ended nor ran on"
    finally:
        p.wait()


_STUCK_NODE = """
import ctypes, sys, time
from rclpy.node import Node
from rov_description import node_main

node_main.STOP_DEADLINE_S = int(sys.argv[2])
lost = []
sys.unraisablehook = lost.append       # where Python drops the KeyboardInterrupt

class Stuck(Node):
    def __init__(self):
        super().__init__("stuck_node")
        self.create_timer(0.05, self.tick)
    def tick(self):
        # as numba compiling a kernel: native code calling back into Python
        # (llvmlite's callbacks) many times; the signal's KeyboardInterrupt is
        # dropped inside one callback, and the compilation goes on
        step = ctypes.CFUNCTYPE(None)(lambda: time.sleep(0.01))
        open(sys.argv[1], "w").write("compiling")
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            step()
        open(sys.argv[1], "w").write(f"ran on after the signal: {len(lost)} lost")
    def write_stats(self, reason):
        pass

sys.exit(node_main.run_node(Stuck, (ValueError,), "stuck_node", argv=[]))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_node_whose_stop_hangs_is_ended_by_the_deadline(tmp_path, sig):
    """A SIGTERM (what a dead launcher's node gets, watch_parent) or SIGINT that
    lands inside a ctypes callback that runs on for a minute (numba compiling a
    kernel on a cold cache: seen as a node left running 15 s after a kill -9 of
    rov-bringup in a fresh clone's CI): the node is ended by
    node_main.STOP_DEADLINE_S (here 2 s) by SIGALRM, not a minute later."""
    import subprocess

    flag = tmp_path / "stage"
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    p = subprocess.Popen([sys.executable, "-c", _STUCK_NODE, str(flag), "2"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not flag.exists() and p.poll() is None:
            time.sleep(0.02)
        assert flag.exists(), p.communicate(timeout=5)[0]
        time.sleep(0.2)                         # inside the callback
        out, _, took = signal_and_time(p, sig, timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    print(f"ended {took:.2f} s after the signal, exit {p.returncode}")
    assert p.returncode == -signal.SIGALRM, out
    assert 1.5 < took < 2.0 + 8.0, took         # the deadline, not the minute
    assert flag.read_text() == "compiling", flag.read_text()


def test_a_node_that_stops_in_time_leaves_no_deadline_behind(rclpy_context, monkeypatch):
    """run_node run in-process ends in time after a SIGINT: the alarm it set is
    cancelled on the way out (a pending one would end this pytest process)."""
    from rclpy.node import Node

    monkeypatch.setattr(node_main, "_interrupted", False)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    class Quick(Node):
        def __init__(self):
            super().__init__("quick_node", context=rclpy_context)
            self.create_timer(0.05, lambda: os.kill(os.getpid(), signal.SIGINT))

        def write_stats(self, reason):
            self.reason = reason

    made = []

    def factory():
        made.append(Quick())
        return made[-1]

    try:
        import rclpy
        monkeypatch.setattr(rclpy, "init", lambda **kw: None)     # the fixture's context
        monkeypatch.setattr(rclpy, "ok", lambda context=None: rclpy_context.ok())
        monkeypatch.setattr(rclpy, "shutdown", lambda **kw: None)
        code = node_main.run_node(factory, (ValueError,), "quick_node", argv=[],
                                  executor=lambda n: SingleThreadedExecutor(context=rclpy_context))
        assert code == 0 and made[0].reason == "SIGINT"
        assert signal.alarm(0) == 0, "an alarm was left pending"
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
