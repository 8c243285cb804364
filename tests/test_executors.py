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


def test_a_sigint_lost_in_a_ctypes_callback_still_stops_the_spin(rclpy_context, monkeypatch):
    """The KeyboardInterrupt the handler raises is dropped when the signal lands
    in a ctypes callback (numba compiling a kernel through llvmlite's callbacks
    at a node's first step: a Ctrl-C then left the node running until SIGKILL).
    spin() raises it again. Without that, the spin here would only end when the
    guard below shuts the context down, 3 s later, and without KeyboardInterrupt."""
    monkeypatch.setattr(executors, "_interrupted", False, raising=False)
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
