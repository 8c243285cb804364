"""Which rclpy executor a node spins, and how.

Measured on the pip wheels of rclpy 7.1.6 (tests/bench): the lockstep graph runs
about 35 % more steps per second with ``rclpy.experimental.EventsExecutor``
than with ``SingleThreadedExecutor`` (whose wait-set rebuild costs ~200 us per
callback here). But this EventsExecutor never dispatches anything from a bare
``spin()`` (measured: a 50 ms timer never fired in 20 s), so it is always
driven by ``spin_once(timeout)`` in a loop. Real-time nodes, whose safety
depends on their watchdog timers, keep the SingleThreadedExecutor.
"""
from __future__ import annotations

import rclpy
from rclpy.executors import SingleThreadedExecutor


def lockstep_executor(context=None):
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def make_executor(lockstep: bool, context=None):
    return lockstep_executor(context) if lockstep else SingleThreadedExecutor(context=context)


def spin(executor, context=None, period: float = 0.1) -> None:
    """Spin until the context shuts down (SIGINT raises KeyboardInterrupt here)."""
    while rclpy.ok(context=context):
        executor.spin_once(timeout_sec=period)
