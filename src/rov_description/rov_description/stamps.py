"""The real-time stamp rule, ROS-free: one rule for every node that judges a
stamp against its clock (docs/interfaces.md, "Time and stamps").

A message stamped ``stamp_ns`` that arrives when the node's clock reads
``now_ns`` is refused, with its reason, when it is

    future   stamp - now > future tolerance   (ahead of the clock: a clock
                                               offset larger than NTP's ~ms)
    stale    now - stamp > timeout            (older than the timeout)

and accepted otherwise. The controller's odometry (rov_control.core.StampCheck)
and the simulator's commands (rov_sim.core.SimCore) both call ``clock_check``;
each adds its own order rule (not newer than the last accepted stamp). Held by
tests/test_core_realtime.py.

``sample_age`` is the simulated odometry's age at a control step, one rule for
the sensor (rov_sim.sensing.SensingConfig.sample_age) and the law told it
(rov_control's robust_ptnftsmc.gains_from_run).
"""
from __future__ import annotations

import math


def sample_age(latency: float, period: float, timing: str = "grid") -> float:
    """The age (s) of the newest odometry sample at a control step of a loop of
    ``period`` s stepping at the odometry's rate (rov_sim.sensing, ``timing``):
    the latency with 'arrival' (each sample arrives at a step) or when it is a
    whole number of periods, else ('grid': sampled at the steps) the latency
    rounded up to whole periods (10 Hz, 150 ms: 0.2 s); 0 for no latency."""
    if latency <= 0.0 or timing == "arrival":
        return max(float(latency), 0.0)
    return math.ceil(latency / period - 1e-9) * period


def clock_check(stamp_ns: int, now_ns: int | None, timeout_ns: int | None,
                future_ns: int) -> tuple[str, str] | None:
    """-> None (accepted, or no clock: ``now_ns`` None in lockstep) or (reason, text)
    with reason 'future' or 'stale' (module docstring); ``timeout_ns`` None: no
    stale rule."""
    if now_ns is None:
        return None
    age = now_ns - stamp_ns
    if -age > future_ns:
        return "future", (f"stamp {stamp_ns * 1e-9:.3f} s is {-age * 1e-9:.3f} s ahead of "
                          f"the clock (tolerance {future_ns * 1e-9:g} s)")
    if timeout_ns is not None and age > timeout_ns:
        return "stale", (f"stamp {stamp_ns * 1e-9:.3f} s is {age * 1e-9:.3f} s older than "
                         f"the clock (timeout {timeout_ns * 1e-9:g} s)")
    return None
