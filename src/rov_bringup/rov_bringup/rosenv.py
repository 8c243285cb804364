"""The environment of one isolated ROS 2 graph.

Every graph (an experiment run, a test) gets its own ``ROS_DOMAIN_ID`` and
localhost-only discovery, so graphs on one machine never see each other and
nothing leaves the machine. Domain ids are claimed with an exclusive file
lock, so concurrent processes (parallel tests, two experiments) never pick the
same one; the lock is released when the claim is closed or the process dies.
"""
from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

#: Domain ids that are safe on Linux with the default port mapping.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_LOCK_DIR = Path(tempfile.gettempdir()) / "rov_ros_domains"


class DomainClaim:
    """An exclusively held ROS_DOMAIN_ID; release with close() or a with-block."""

    def __init__(self, domain_id: int, fd: int):
        self.domain_id = domain_id
        self._fd = fd

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()


def claim_domain(preferred: int | None = None) -> DomainClaim:
    """Claim a free domain id (``preferred`` first if given)."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = preferred if preferred is not None else (os.getpid() % (DOMAIN_MAX - DOMAIN_MIN + 1)) + DOMAIN_MIN
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    for i in range(span):
        d = DOMAIN_MIN + (start - DOMAIN_MIN + i) % span
        fd = os.open(_LOCK_DIR / f"{d}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainClaim(d, fd)
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX}")


def venv_prefix() -> str:
    """The prefix that holds the wheels' share/ (the running interpreter's)."""
    return sys.prefix


def graph_env(domain_id: int, base: dict | None = None) -> dict:
    """Environment for processes of one isolated graph."""
    env = dict(os.environ if base is None else base)
    prefix = venv_prefix()
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if prefix not in paths:
        paths.insert(0, prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(paths)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env
