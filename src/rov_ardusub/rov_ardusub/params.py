"""The parameters ``ardusub_driver`` and ``mavros_bridge`` share, checked once.

A refused value stops the node at start with one line naming the parameter and
its allowed range (``StartupError``; the node's ``main`` prints it and exits 2,
rov_description.node_main). tests/test_ardusub_driver.py and
tests/test_mavros_bridge.py check the lines.
"""
from __future__ import annotations

from rov_description.ros_params import StartupError  # noqa: F401  (the one every node raises)

from .link import METHODS

#: float parameters: allowed range (both ends included)
FLOAT_RANGES = {"rate": (10.0, 200.0), "stream_rate": (1.0, 200.0),
                "cmd_timeout": (0.05, 3.0), "link_timeout": (1.2, 30.0)}


def check(name, value, ok, rule) -> None:
    if not ok:
        raise StartupError(f"parameter '{name}' = {value!r}: {rule}")


def check_shared(p: dict):
    """``method``, the float ranges (those of FLOAT_RANGES in ``p``), ``directions``
    (ArduSub's MOT_n_DIRECTION), ``vehicle`` and ``voltage`` -> the ThrusterModel."""
    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    check("method", p["method"], p["method"] in METHODS, f"one of {METHODS}")
    for k, (lo, hi) in FLOAT_RANGES.items():
        if k in p:
            check(k, p[k], isinstance(p[k], float) and lo <= p[k] <= hi,
                  f"a float in [{lo}, {hi}]")
    d = list(p["directions"])
    check("directions", d, len(d) == 8 and all(x in (1, -1) for x in d),
          "8 integers, each 1 or -1 (ArduSub's MOT_n_DIRECTION)")
    try:
        return ThrusterModel(load_vehicle(p["vehicle"]), voltage=p["voltage"])
    except (ValueError, OSError) as exc:
        raise StartupError(f"parameter 'vehicle'/'voltage': {exc}") from None


def declare_all(node, defaults: dict) -> dict:
    """Declare ``defaults`` read-only on ``node`` -> their values; a value of the wrong
    type ('sysid:=abc', 'rate:=50') -> StartupError naming it (rclpy raised a traceback).
    tests/test_ardusub_hostile.py."""
    from rcl_interfaces.msg import ParameterDescriptor

    p = {}
    for k, v in defaults.items():
        try:
            p[k] = node.declare_parameter(k, v, ParameterDescriptor(read_only=True)).value
        except Exception as exc:  # noqa: BLE001 - rclpy's InvalidParameterTypeException and kin
            kind = {int: "an integer", float: "a float (e.g. 50.0)", str: "a string",
                    list: "a list of integers"}[type(v)]
            raise StartupError(f"parameter '{k}': {exc}; must be {kind}") from None
    return p


def check_topics(p: dict, names) -> None:
    """Each of the topic parameters ``names`` a valid ROS name, no two the same."""
    from rov_description.ros_params import topic_name_error

    for k in names:
        bad = topic_name_error(k, p[k])
        if bad:
            raise StartupError(bad)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            check(b, p[b], p[a] != p[b], f"must differ from {a}")
