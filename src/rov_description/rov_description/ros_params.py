"""What the three nodes (simulator, controller, trajectory) share about ROS:
the QoS of the topic contract, and the parameters given to a node that it
never declared. Here because rov_sim and rov_control both use it and this is
the package they all depend on (as ``cdr.py``); rclpy is imported only by
``topic_qos``, which only the nodes call.

ROS ignores a parameter override whose name the node does not declare, so a
typo (``-p timout:=1.0``) or a missing prefix (``-p Tc:=5.0`` for
``ptnftsmc.Tc``) leaves the default in place without a word: every node warns
about them at start (``undeclared_overrides``).
"""
from __future__ import annotations

import difflib

from .contract import QOS, TOPIC_DEPTH  # noqa: F401


class StartupError(RuntimeError):
    """A node cannot start: the message names the parameter, the rule and the
    value (each node's ``main`` prints it as one line and exits 2)."""


def topic_qos():
    """The QoS of every topic of the contract (``contract.QOS``) as an rclpy profile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy[QOS["history"].upper()],
                      depth=QOS["depth"],
                      reliability=ReliabilityPolicy[QOS["reliability"].upper()],
                      durability=DurabilityPolicy[QOS["durability"].upper()])

#: set by rclpy or the middleware, not by this project's nodes
_FOREIGN = ("use_sim_time", "start_type_description_service", "qos_overrides.")


def undeclared_overrides(node) -> list[str]:
    """Warnings for parameters given to ``node`` (command line, params file) that
    it never declared, with the nearest declared names. Call after every
    declaration. Reads rclpy's ``Node._parameter_overrides``
    (rclpy 7, Jazzy: no public accessor); [] if that is not there."""
    given = getattr(node, "_parameter_overrides", None) or {}
    declared = set(node.list_parameters([], 0).names)
    out = []
    for name in sorted(given):
        if name in declared or name.startswith(_FOREIGN):
            continue
        near = difflib.get_close_matches(name, sorted(declared), n=3, cutoff=0.5)
        near += [d for d in sorted(declared) if d.endswith("." + name) and d not in near]
        out.append(f"parameter '{name}' was given but this node has no such parameter: ignored"
                   + (f" (did you mean {', '.join(near)}?)" if near else ""))
    return out


#: the values each standard QoS override may take (rclpy's QoSOverridingOptions
#: policies; depth as the project bounds it: at least one sample, at most 100,000)
QOS_OVERRIDE_VALUES = {
    "history": ("keep_last", "keep_all", "system_default"),
    "reliability": ("reliable", "best_effort", "system_default"),
    "durability": ("volatile", "transient_local", "system_default"),
}
QOS_DEPTH_RANGE = (1, 100_000)


def qos_override_error(node) -> str | None:
    """The first ``qos_overrides.<topic>.<publisher|subscription>.<policy>``
    given to ``node`` whose value rclpy or the middleware would refuse with a
    traceback (a depth below 1: rcl's "invalid allocator"; an unknown
    reliability: a RuntimeError), as one line naming it and the allowed
    values; None when all are valid. Call before creating publishers."""
    given = getattr(node, "_parameter_overrides", None) or {}
    for name in sorted(given):
        if not name.startswith("qos_overrides."):
            continue
        policy = name.rsplit(".", 1)[-1]
        value = given[name].value
        if policy == "depth":
            lo, hi = QOS_DEPTH_RANGE
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                return (f"parameter '{name}': must be an integer in [{lo}, {hi:,}], "
                        f"got {value!r}")
        elif policy in QOS_OVERRIDE_VALUES:
            allowed = QOS_OVERRIDE_VALUES[policy]
            if not isinstance(value, str) or value.lower() not in allowed:
                return (f"parameter '{name}': must be one of {', '.join(allowed)}, "
                        f"got {value!r}")
    return None


def topic_name_error(param: str, topic) -> str | None:
    """One line for a topic parameter that is not a valid ROS topic name
    (rclpy would raise InvalidTopicNameException at the publisher), else None."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    try:
        if not isinstance(topic, str) or not topic:
            raise InvalidTopicNameException(topic, "empty", 0)
        validate_topic_name(topic)
    except InvalidTopicNameException:
        return (f"parameter '{param}' = {topic!r}: not a valid ROS topic name "
                "(letters, digits, '_' and '/', not starting with a digit)")
    return None


def qos_overrides():
    """``qos_overriding_options`` for every publisher and subscription of the
    nodes: the standard ``qos_overrides.<topic>.<publisher|subscription>.<policy>``
    parameters (history, depth, reliability, durability) act on it. Without it
    rclpy ignores them without a word (ros2-facts.md)."""
    from rclpy.qos_overriding_options import QoSOverridingOptions

    return QoSOverridingOptions.with_default_policies()


def realtime_odometry_qos():
    """The odometry subscription in real time: best effort (matches best-effort
    and reliable publishers: MAVROS uses the sensor-data QoS), keep_last 1 (only
    the newest sample is ever answered, no queue of minutes-old ones)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def armed_qos():
    """/rov/armed: reliable, transient local, depth 1 (a late subscriber gets
    the current state)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class NamesUndeclared:
    """Mixin for a Node: a run-time set of a parameter the node does not have
    is refused naming it (rclpy's own reason, "Invalid access to undeclared
    parameter(s): []", names nothing), with the nearest declared names."""

    def set_parameters_atomically(self, parameter_list):
        from rcl_interfaces.msg import SetParametersResult

        declared = set(self.list_parameters([], 0).names)
        unknown = [p.name for p in parameter_list if p.name not in declared]
        if unknown and not self._allow_undeclared_parameters:
            texts = []
            for name in unknown:
                near = difflib.get_close_matches(name, sorted(declared), n=3, cutoff=0.5)
                texts.append(f"parameter '{name}' is not a parameter of this node"
                             + (f" (did you mean {', '.join(near)}?)" if near else ""))
            return SetParametersResult(successful=False, reason="; ".join(texts))
        return super().set_parameters_atomically(parameter_list)


class ReasonThrottle:
    """One log throttle per reject reason (rclpy's ``throttle_duration_sec`` is
    one per call site, so a frequent reason hid every other)."""

    def __init__(self, logger, period_s: float = 2.0):
        import time

        self._time = time.monotonic
        self.logger, self.period = logger, period_s
        self.last: dict[str, float] = {}

    def warn(self, reason: str, text: str, count: int | None = None) -> bool:
        now = self._time()
        if now - self.last.get(reason, -1e18) < self.period:
            return False
        self.last[reason] = now
        self.logger.warn(text + (f" [{count} so far]" if count is not None else ""))
        return True


#: the environment variable a launcher sets to have its node processes follow it
#: (value: the launcher's pid)
PARENT_ENV = "ROV_PARENT_PID"


def watch_parent(parent_pid: int | None = None) -> None:
    """If started by a launcher that set ROV_PARENT_PID: get SIGTERM when it dies
    (Linux ``prctl(PR_SET_PDEATHSIG)`` through ctypes), so a ``kill -9`` of
    rov-bringup does not leave nodes running; if the launcher is already gone
    (it died between fork and here), SIGTERM now. ROV_PARENT_PID is this
    process's direct parent (the launcher's ``Popen``, the fork server's fork: both
    set it so), as PR_SET_PDEATHSIG follows the direct parent. A no-op
    elsewhere (not set, or not a pid). ``parent_pid``: the parent to follow
    instead of ROV_PARENT_PID's (a batch worker's pool is given it)."""
    import os
    import signal

    want = str(parent_pid) if parent_pid is not None else os.environ.get(PARENT_ENV)
    if not want:
        return
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux
        return
    try:
        parent = int(want)
    except ValueError:
        return
    # The launcher died before prctl: follow it now. Asked as "is it still my
    # parent", not "does its pid exist": a launcher killed a moment earlier can
    # still be a zombie nobody has reaped (its pid answers os.kill(pid, 0)), and
    # a node that asked that way ran on after a kill -9 of rov-bringup (seen
    # once, tests/test_vehicle_bringup.py); an orphan's parent is no longer it.
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)
