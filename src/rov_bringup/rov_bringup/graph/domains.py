"""The environment of one isolated ROS 2 graph.

Every graph (an experiment run, a test) gets its own ``ROS_DOMAIN_ID`` and
localhost-only discovery, so graphs on one machine never see each other and
nothing leaves the machine. Domain ids are claimed with an exclusive file
lock, so concurrent processes (parallel tests, two experiments) never pick the
same one; the lock is released when the claim is closed or the process dies.

A released id rests for ``COOLDOWN_S`` before it is handed out again. A graph
that just ended can leave traces in its domain for a while: endpoints of a
participant that did not say goodbye (killed, or its last discovery message
lost) stay known to the others until their lease runs out, and an in-process
node of a failed test lives on until its context is collected. Handing the
same id straight to the next test let those traces reach it (seen in CI: a
recorder test found a second offered QoS on a recorded topic, from the
odometry publisher a failed test before it had left). So claims prefer ids
that have rested; only when none has does the longest-resting free id go.
"""
from __future__ import annotations

import fcntl
import os
import sys
import tempfile
import time
from pathlib import Path

#: Domain ids that are safe on Linux with the default port mapping.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_LOCK_DIR = Path(tempfile.gettempdir()) / "rov_ros_domains"


#: Seconds a released id rests before it is preferred again; longer than the
#: Fast DDS participant lease (20 s by default) so stale endpoints have expired.
COOLDOWN_S = 30.0


class DomainClaim:
    """An exclusively held ROS_DOMAIN_ID; release with close() or a with-block."""

    def __init__(self, domain_id: int, fd: int, path: Path | None = None):
        self.domain_id = domain_id
        self._fd = fd
        self._path = path

    def close(self):
        if self._fd is not None:
            if self._path is not None:  # the release time is the lock file's mtime
                try:
                    os.utime(self._path)
                except OSError:
                    pass
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()


def _released_at(path: Path) -> float | None:
    try:
        return path.stat().st_mtime
    except FileNotFoundError:
        return None


def _try_claim(domain_id: int, lock_dir: Path) -> DomainClaim | None:
    """Take id ``domain_id``'s lock file (an exclusive flock, held while the claim
    is open; its mtime set to the claim time) or None when another process holds
    it: the one way both ``claim_domain`` and ``claim_exact`` claim an id."""
    path = lock_dir / f"{domain_id}.lock"
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    os.utime(path)
    return DomainClaim(domain_id, fd, path)


def claim_domain(preferred: int | None = None, *, cooldown_s: float = COOLDOWN_S,
                 lock_dir: Path | None = None) -> DomainClaim:
    """Claim a free domain id: ``preferred`` first if given and it has rested,
    else the first rested id from a per-process start; if every free id was
    released less than ``cooldown_s`` ago, the one released longest ago."""
    lock_dir = _LOCK_DIR if lock_dir is None else Path(lock_dir)
    lock_dir.mkdir(parents=True, exist_ok=True)
    start = preferred if preferred is not None else (os.getpid() % (DOMAIN_MAX - DOMAIN_MIN + 1)) + DOMAIN_MIN
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    ids = [DOMAIN_MIN + (start - DOMAIN_MIN + i) % span for i in range(span)]
    released = {d: _released_at(lock_dir / f"{d}.lock") for d in ids}  # None: never used
    now = time.time()

    def rested(d):  # (a release time in the future: a clock jump, counted as rested)
        return released[d] is None or not now - cooldown_s < released[d] <= now + 1.0
    # rested ids in the per-process order, then the resting ones, longest rested first;
    # a held id is skipped by its lock (its mtime, the claim time, puts it late anyway)
    order = [d for d in ids if rested(d)] + sorted((d for d in ids if not rested(d)),
                                                   key=released.get)
    for d in order:
        claim = _try_claim(d, lock_dir)
        if claim is not None:
            return claim
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX}")


#: ``--domain N``: the ids a user may name (0 included: ROS 2's default domain,
#: where their own tools run unless told otherwise); 0..101 are safe on Linux
#: with the default port mapping
USER_DOMAIN_MIN, USER_DOMAIN_MAX = 0, 101


def check_user_domain(value, option: str = "--domain") -> int:
    """``--domain`` as given -> the id; ValueError (one line) outside 0..101."""
    try:
        d = int(str(value), 10)
    except ValueError:
        d = -1
    if not USER_DOMAIN_MIN <= d <= USER_DOMAIN_MAX:
        raise ValueError(f"{option + ' ' if option else ''}{value!r}: a ROS_DOMAIN_ID must be an integer "
                         f"{USER_DOMAIN_MIN}..{USER_DOMAIN_MAX}")
    return d


#: the ROS_DOMAIN_ID values ROS 2 accepts on Linux (the DDS port arithmetic)
DOMAIN_ID_RANGE = (0, 232)


def caller_domain(env, error=ValueError) -> int:
    """The caller's ROS_DOMAIN_ID (unset or empty: 0), or ``error`` naming the
    variable and the allowed range (abc, -5: a ValueError or RuntimeError
    traceback from rclpy otherwise)."""
    text = (env.get("ROS_DOMAIN_ID") or "").strip()
    if not text:
        return 0
    lo, hi = DOMAIN_ID_RANGE
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not lo <= value <= hi:
        raise error(f"ROS_DOMAIN_ID = {env.get('ROS_DOMAIN_ID')!r}: must be an integer in "
                    f"[{lo}, {hi}] (unset: 0)")
    return value


def claim_exact(domain_id: int, *, lock_dir: Path | None = None) -> DomainClaim:
    """Claim exactly ``domain_id`` (``--domain``: the caller's domain, shared with
    their tools); RuntimeError when another graph of this project holds it."""
    lock_dir = _LOCK_DIR if lock_dir is None else Path(lock_dir)
    lock_dir.mkdir(parents=True, exist_ok=True)
    claim = _try_claim(int(domain_id), lock_dir)
    if claim is None:
        raise RuntimeError(f"ROS_DOMAIN_ID {domain_id} is in use by another graph of this "
                           f"project (a run, a test): choose another --domain")
    return claim


def venv_prefix() -> str:
    """The prefix that holds the wheels' share/ (the running interpreter's)."""
    return sys.prefix


#: Fast DDS defaults for every graph (faster discovery and acknowledgements; the
#: file says why, with the figures): FASTRTPS_DEFAULT_PROFILES_FILE, unless set
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_PROFILES = Path(__file__).resolve().parents[1] / "config" / "fastdds_graph.xml"


def use_graph_profiles(env=None) -> None:
    """Point ``env`` (default: this process's ``os.environ``) at FASTDDS_PROFILES,
    unless it names a profiles file already. For this process it must happen
    before its first DDS participant (Fast DDS reads the file once per process):
    ``run_graph`` calls it before ``rclpy.init``, tests/conftest.py at start."""
    env = os.environ if env is None else env
    if not env.get(PROFILES_ENV) and FASTDDS_PROFILES.is_file():
        env[PROFILES_ENV] = str(FASTDDS_PROFILES)


def graph_env(domain_id: int, base: dict | None = None) -> dict:
    """Environment for processes of one isolated graph."""
    env = dict(os.environ if base is None else base)
    use_graph_profiles(env)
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


def domain_line(label: str, domain_id: int, shared: bool) -> str:
    """What a command prints at the start: the graph's domain and how to join it."""
    how = "shared (--domain)" if shared else "its own"
    return (f"[{label}] ROS 2 graph on ROS_DOMAIN_ID={domain_id} ({how}); to watch it: "
            f"ROS_DOMAIN_ID={domain_id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
