"""The ``main`` of every real-time node process of the project that is not the
simulator: the controller, trajectory and allocator nodes (rov_control) and the
vehicle drivers (rov_ardusub). One loop, so that every node ends the same way:

* rclpy's own signal handlers are not installed (they shut the context down at
  SIGINT, before a node could publish its last zero wrench or send its last
  neutral override); SIGINT and SIGTERM raise KeyboardInterrupt instead
  (SIGTERM is what a dying parent sends, ``watch_parent``);
* a start-up error (``startup_errors``) or an unparsable command line is one
  line on stderr, exit 2;
* at the end the node says goodbye (``on_shutdown``, if it has one: the
  controller's zero wrench, a driver's neutral overrides and disarm), writes
  its stats (``write_stats(reason)``) and goes; exit 0.

tests/test_executors.py holds the signal path; tests/test_ardusub_driver.py
(``test_shutdown``) a driver's goodbye. rclpy is imported here only when a
node runs.
"""
from __future__ import annotations

#: set by ``_interrupt``: a SIGINT or SIGTERM came
_interrupted = False


def spin(executor, context=None, period: float = 0.1, logger=None) -> int:
    """Spin until the context shuts down (SIGINT raises KeyboardInterrupt here).

    A message that rclpy cannot take is dropped, logged and counted instead of
    killing the node: seen once in ~10 runs of tests/test_nodes.py, rclpy
    7.1.6's ``take_message`` raised "RuntimeError: Unable to convert call
    argument '0' to Python object" for one odometry sample. Only that error is
    absorbed; 100 in a row still stop the node. Returns the count."""
    import rclpy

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


def run_node(factory, startup_errors, name: str, argv=None, executor=None) -> int:
    """``main`` of a node: init, build (``factory()``; a startup error -> one line,
    exit 2), spin on ``executor(node)`` (default a SingleThreadedExecutor) until
    SIGINT, SIGTERM or shutdown, ``on_shutdown``, ``write_stats(reason)``, exit 0."""
    import signal
    import sys

    import rclpy
    import rclpy.executors
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.signals import SignalHandlerOptions

    from .ros_params import watch_parent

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
        ex = (executor or (lambda _n: rclpy.executors.SingleThreadedExecutor()))(node)
        ex.add_node(node)
        spin(ex, logger=node.get_logger())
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
