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

from rov_description.ros_params import PARENT_ENV, watch_parent  # noqa: F401  (shared with rov_sim)
import rclpy
import rclpy.executors
from rclpy.executors import SingleThreadedExecutor


def lockstep_executor(context=None):
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def make_executor(lockstep: bool, context=None):
    return lockstep_executor(context) if lockstep else SingleThreadedExecutor(context=context)


def spin(executor, context=None, period: float = 0.1, logger=None) -> int:
    """Spin until the context shuts down (SIGINT raises KeyboardInterrupt here).

    A message that rclpy cannot take is dropped, logged and counted instead of
    killing the node: seen once in ~10 runs of tests/test_nodes.py, rclpy
    7.1.6's ``take_message`` raised "RuntimeError: Unable to convert call
    argument '0' to Python object" for one odometry sample. Only that error is
    absorbed; 100 in a row still stop the node. Returns the count."""
    dropped = consecutive = 0
    while rclpy.ok(context=context):
        if _interrupted:  # a SIGINT or SIGTERM whose KeyboardInterrupt was lost (_interrupt)
            raise KeyboardInterrupt
        try:
            executor.spin_once(timeout_sec=period)
            consecutive = 0
        except RuntimeError as exc:
            if "Unable to convert call argument" not in str(exc) or consecutive >= 100:
                raise
            dropped += 1
            consecutive += 1
            if logger is not None:
                logger.error(f"a message could not be taken and was dropped ({exc})",
                             throttle_duration_sec=2.0)
    return dropped


def run_node(factory, startup_errors, name: str, argv=None) -> int:
    """``main`` of a node: init, build (a startup error -> one line, exit 2),
    spin until SIGINT, SIGTERM or shutdown, let the node say goodbye
    (``on_shutdown``, if it has one: the real-time controller's zero wrench),
    write the node's stats, exit 0.

    rclpy's own signal handlers are not installed: they shut the context down
    at SIGINT, before the node could publish its last zero wrench; SIGINT and
    SIGTERM raise KeyboardInterrupt here instead (SIGTERM is what a dying
    parent sends, ``watch_parent``).

    ``factory()`` returns a node with ``lockstep`` and ``write_stats(reason)``."""
    import signal
    import sys

    from rclpy.signals import SignalHandlerOptions

    from rclpy._rclpy_pybind11 import RCLError

    watch_parent()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:  # an unparsable command line, e.g. '-p controller:='
        text = str(exc).split(", at ")[0]
        print(f"{name}: error: the command line cannot be parsed: {text} (an empty value is "
              f"written NAME:=\'\')", file=sys.stderr)
        return 2
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    node = None
    reason = "shutdown"
    try:
        try:
            node = factory()
        except startup_errors as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            return 2
        executor = make_executor(node.lockstep)
        executor.add_node(node)
        spin(executor, logger=node.get_logger())
    except KeyboardInterrupt:
        reason = "SIGINT"
    except rclpy.executors.ExternalShutdownException:
        reason = "external shutdown"
    finally:
        if node is not None:
            if hasattr(node, "on_shutdown") and rclpy.ok():
                try:
                    node.on_shutdown()
                except KeyboardInterrupt:
                    pass
            node.write_stats(reason)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


#: set by ``_interrupt``: a SIGINT or SIGTERM came
_interrupted = False


def _interrupt(signum, frame):
    """SIGINT and SIGTERM: raise KeyboardInterrupt, and remember it. The
    exception is lost when the signal lands inside a ctypes callback (Python
    prints "Exception ignored on calling ctypes callback function" and goes
    on): numba compiles a kernel the first time a node calls it through
    llvmlite's callbacks, and a Ctrl-C during that compilation (seen: a
    colcon install space's first start, whose kernel cache is empty) left the
    node running until SIGKILL. ``spin`` raises it again."""
    global _interrupted
    _interrupted = True
    raise KeyboardInterrupt

