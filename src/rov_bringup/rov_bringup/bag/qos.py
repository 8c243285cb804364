"""QoS profiles as rosbag2 (metadata version 9) writes them.

One profile is a mapping with exactly these keys (rosbag2_storage, Jazzy)::

    history: keep_last | keep_all | system_default | unknown
    depth: <int >= 0>
    reliability: reliable | best_effort | system_default | best_available | unknown
    durability: volatile | transient_local | system_default | best_available | unknown
    deadline: {sec: <int>, nsec: <int>}
    lifespan: {sec: <int>, nsec: <int>}
    liveliness: automatic | manual_by_topic | system_default | best_available | unknown
    liveliness_lease_duration: {sec: <int>, nsec: <int>}
    avoid_ros_namespace_conventions: <bool>

metadata.yaml holds the list as a YAML sequence; the MCAP channel metadata
``offered_qos_profiles`` holds the same list dumped to a YAML string.
"""
from __future__ import annotations

import yaml

from .errors import BagError

HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
              "best_available")
KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
        "liveliness_lease_duration", "avoid_ros_namespace_conventions")
_TIME_KEYS = ("deadline", "lifespan", "liveliness_lease_duration")
_ENUMS = {"history": HISTORY, "reliability": RELIABILITY, "durability": DURABILITY,
          "liveliness": LIVELINESS}

#: rmw's "infinite" duration (RMW_DURATION_INFINITE = INT64_MAX ns) as {sec, nsec}.
INFINITE = {"sec": 9223372036, "nsec": 854775807}
#: rmw's "unspecified" duration.
UNSPECIFIED = {"sec": 0, "nsec": 0}


def qos_profile(history="keep_last", depth=100, reliability="reliable", durability="volatile",
                deadline=None, lifespan=None, liveliness="automatic",
                liveliness_lease_duration=None, avoid_ros_namespace_conventions=False) -> dict:
    """A complete, checked profile; durations default to rmw's 'infinite'."""
    return check_profile({
        "history": history, "depth": depth, "reliability": reliability,
        "durability": durability,
        "deadline": dict(INFINITE) if deadline is None else deadline,
        "lifespan": dict(INFINITE) if lifespan is None else lifespan,
        "liveliness": liveliness,
        "liveliness_lease_duration": (dict(INFINITE) if liveliness_lease_duration is None
                                      else liveliness_lease_duration),
        "avoid_ros_namespace_conventions": avoid_ros_namespace_conventions,
    })


def check_profile(p, where="qos profile") -> dict:
    """Validate one profile; returns a normalised copy (keys in rosbag2's order)."""
    if not isinstance(p, dict):
        raise BagError(f"{where}: expected a mapping with keys {list(KEYS)}, got {p!r}")
    missing = [k for k in KEYS if k not in p]
    extra = [k for k in p if k not in KEYS]
    if missing or extra:
        raise BagError(f"{where}: missing keys {missing}, unknown keys {extra}; "
                       f"a profile has exactly {list(KEYS)}")
    out = {}
    for k in KEYS:
        v = p[k]
        if k in _ENUMS:
            if v not in _ENUMS[k]:
                raise BagError(f"{where}: {k} = {v!r}, allowed {list(_ENUMS[k])}")
        elif k == "depth":
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise BagError(f"{where}: depth = {v!r}, must be an integer >= 0")
        elif k in _TIME_KEYS:
            if (not isinstance(v, dict) or set(v) != {"sec", "nsec"}
                    or any(isinstance(v[x], bool) or not isinstance(v[x], int) or v[x] < 0
                           for x in ("sec", "nsec"))):
                raise BagError(f"{where}: {k} = {v!r}, must be {{sec: int >= 0, nsec: int >= 0}}")
            v = {"sec": v["sec"], "nsec": v["nsec"]}
        elif k == "avoid_ros_namespace_conventions":
            if not isinstance(v, bool):
                raise BagError(f"{where}: {k} = {v!r}, must be true or false")
        out[k] = v
    return out


def check_profiles(profiles, where="offered_qos_profiles") -> list[dict]:
    if profiles is None:
        return []
    if not isinstance(profiles, (list, tuple)):
        raise BagError(f"{where}: expected a list of QoS profiles, got {type(profiles).__name__}")
    return [check_profile(p, f"{where}[{i}]") for i, p in enumerate(profiles)]


def dump_profiles(profiles: list[dict]) -> str:
    """The YAML string stored in the channel metadata (``[]`` when empty)."""
    if not profiles:
        return "[]"
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False).rstrip("\n")


def load_profiles(text: str, where="offered_qos_profiles") -> list[dict]:
    """Parse the channel-metadata YAML string back to a list of profiles."""
    if text is None or text.strip() == "":
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f"{where}: not valid YAML: {exc}") from None
    return check_profiles(data, where)


def _duration(d) -> dict:
    ns = int(d.nanoseconds)
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _enum_name(value, allowed) -> str:
    name = getattr(value, "name", str(value)).lower()
    return name if name in allowed else "unknown"


def from_rclpy(qos) -> dict:
    """Convert an ``rclpy.qos.QoSProfile`` (e.g. a TopicEndpointInfo's) to a profile.

    Discovered remote endpoints report ``history: unknown, depth: 0`` (DDS does
    not transmit them); rosbag2 writes exactly that, and so do we.
    """
    return check_profile({
        "history": _enum_name(qos.history, HISTORY),
        "depth": int(qos.depth),
        "reliability": _enum_name(qos.reliability, RELIABILITY),
        "durability": _enum_name(qos.durability, DURABILITY),
        "deadline": _duration(qos.deadline),
        "lifespan": _duration(qos.lifespan),
        "liveliness": _enum_name(qos.liveliness, LIVELINESS),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    })
