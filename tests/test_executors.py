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
