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
