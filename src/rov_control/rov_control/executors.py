"""Which rclpy executor a node spins, and how.

The lockstep graph runs faster with ``rclpy.experimental.EventsExecutor``
than with ``SingleThreadedExecutor`` (docs/architecture.md, design
measurements). But rclpy 7.1.6's EventsExecutor never dispatches anything
from a bare ``spin()``, so it is always driven by ``spin_once(timeout)`` in a
loop. The real-time controller and
trajectory nodes, whose safety depends on their watchdog timers, keep the
SingleThreadedExecutor. (The simulator, in rov_sim, which does not depend on
this package, has its own ``make_executor`` and ``main``: it picks the executor
with its ``executor`` parameter and polls a done-future; its real-time tick
timer runs under either, tests/test_sim_node.py.)
"""
from __future__ import annotations

from rov_description.node_main import _interrupt, spin  # noqa: F401  (tests/test_executors.py)
from rov_description.node_main import run_node as _run_node
from rov_description.ros_params import PARENT_ENV, watch_parent  # noqa: F401  (shared with rov_sim)
from rclpy.executors import SingleThreadedExecutor


def lockstep_executor(context=None):
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def make_executor(lockstep: bool, context=None):
    return lockstep_executor(context) if lockstep else SingleThreadedExecutor(context=context)


def run_node(factory, startup_errors, name: str, argv=None) -> int:
    """``main`` of a node of this package (rov_description.node_main.run_node, the
    one main loop): its executor by ``node.lockstep`` (``make_executor``).
    ``factory()`` returns a node with ``lockstep`` and ``write_stats(reason)``."""
    return _run_node(factory, startup_errors, name, argv,
                     executor=lambda node: make_executor(node.lockstep))
