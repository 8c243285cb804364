"""The ``main`` of every node process of the project: the controller, trajectory
and allocator nodes (rov_control), the vehicle drivers (rov_ardusub) and the
simulator (rov_sim, which ends by itself: ``run_node(done=...)``). One loop,
so that every node ends the same way:

* rclpy's own signal handlers are not installed (they shut the context down at
  SIGINT, before a node could publish its last zero wrench or send its last
  neutral override); SIGINT and SIGTERM raise KeyboardInterrupt instead
  (SIGTERM is what a dying parent sends, ``watch_parent``);
* a start-up error (``startup_errors``) or an unparsable command line is one
  line on stderr, exit 2;
* at the end the node says goodbye (``on_shutdown``, if it has one: the
  controller's zero wrench, a driver's neutral overrides and disarm), writes
  its stats (``write_stats(reason)``) and goes; exit 0;
* a stop is bounded: a node still running ``STOP_DEADLINE_S`` after its first
  SIGINT or SIGTERM is ended by the kernel (``signal.alarm``; SIGALRM's default
  action, exit -14). What that catches: a signal that lands while numba compiles a
  kernel (a cold cache: a fresh clone's first runs) has its KeyboardInterrupt
  dropped inside llvmlite's callbacks, and the node ran on until the compilation
  ended (under load longer than the 15 s in which a ``kill -9`` of rov-bringup
  must leave no node, tests/test_graph_forkserver.py), and a goodbye that hangs
  (a DDS call that never returns). Every goodbye of the project takes under 2 s
  (the controller's zero wrench waits 0.5 s for its acknowledgement, a driver's
  neutral overrides 0.3 s and each of its link threads up to 1 s); an alarm rather than a
  thread, as it needs neither the GIL nor the main thread to come back;

tests/test_executors.py holds the signal path; tests/test_ardusub_driver.py
(``test_shutdown``) a driver's goodbye; tests/test_sim_node.py the simulator's
exit codes and its stop at a signal the moment it has started. rclpy is imported here only when a
node runs.
"""
from __future__ import annotations

#: set by ``_interrupt``: a SIGINT or SIGTERM came
_interrupted = False

#: s from a node's first SIGINT or SIGTERM to its end by SIGALRM if it has not ended
STOP_DEADLINE_S = 10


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


def run_node(factory, startup_errors, name: str, argv=None, executor=None, done=None,
             check_args=None) -> int:
    """``main`` of a node: init, build (``factory()``; a startup error -> one line,
    exit 2), spin on ``executor(node)`` (default a SingleThreadedExecutor) until
    SIGINT, SIGTERM or shutdown, ``on_shutdown``, ``write_stats(reason)``, exit 0.

    A node that ends by itself (the simulator at its run's end) gives ``done``
    (node -> an rclpy Future whose result is the exit code): the executor is
    then polled on that future (``spin_done``), a SIGINT or SIGTERM only stops
    the polling (it never raises: one that lands during the node's construction
    or its stats still ends in a clean exit 0 with the stats written,
    tests/test_sim_node.py), and when the future is done its node's
    ``on_done()`` runs (the simulator's flush) and its result is the exit
    code. ``check_args(argv)`` raises one of ``startup_errors`` for a command
    line rcl would refuse with a traceback (checked before init)."""
    import signal
    import sys

    import rclpy
    import rclpy.executors
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.signals import SignalHandlerOptions

    from .ros_params import watch_parent

    watch_parent()
    try:
        if check_args is not None:
            check_args(sys.argv if argv is None else argv)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except startup_errors as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except RCLError as exc:  # an unparsable command line, e.g. '-p controller:='
        text = str(exc).split(", at ")[0]
        print(f"{name}: error: the command line cannot be parsed: {text} (an empty value is "
              f"written NAME:=\'\')", file=sys.stderr)
        return 2
    handler = _with_deadline(_interrupt if done is None else _note)
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    node = None
    reason = "shutdown"
    code = 0
    try:
        try:
            node = factory()
        except startup_errors as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            return 2
        ex = (executor or (lambda _n: rclpy.executors.SingleThreadedExecutor()))(node)
        ex.add_node(node)
        if done is None:
            spin(ex, logger=node.get_logger())
        else:
            fut = done(node)
            if spin_done(ex, fut):
                reason = "done"
                code = fut.result()
                if hasattr(node, "on_done"):
                    node.on_done()
            else:
                reason = "SIGINT" if _interrupted else "shutdown"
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
        signal.alarm(0)   # ended in time: no deadline left behind (a node run in-process)
    return code


def spin_done(executor, future, period: float = 0.25) -> bool:
    """Spin until ``future`` is done (-> True), the context shuts down or a SIGINT
    or SIGTERM came (-> False). Deviation from the obvious
    spin_until_future_complete(future) without a timeout: rclpy 7.1.6's
    EventsExecutor never returns from it (measured), so it is polled."""
    import rclpy

    while not future.done() and rclpy.ok() and not _interrupted:
        executor.spin_until_future_complete(future, timeout_sec=period)
    return future.done()


def _with_deadline(handler):
    """``handler`` for SIGINT and SIGTERM, the first of which also starts the
    stop's deadline (``STOP_DEADLINE_S``; module doc)."""
    import signal

    def on_signal(signum, frame):
        if not _interrupted:
            signal.alarm(max(1, int(STOP_DEADLINE_S)))
        handler(signum, frame)

    return on_signal


def _note(signum, frame):
    """SIGINT and SIGTERM for a node that ends by itself (``run_node(done=...)``):
    remembered only; ``spin_done`` stops polling."""
    global _interrupted
    _interrupted = True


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
