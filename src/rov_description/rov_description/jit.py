"""``njit``: how every compiled function of the project is compiled, and where
the compiled code is cached.

numba's ``njit`` with its on-disk cache, no fast-math (IEEE operations in the
written order: the same numbers as the same lines run by CPython, which
``NUMBA_DISABLE_JIT=1`` does), the GIL released. Compiling everything takes
~5 s once; later processes load it in ~0.3 s.

numba checks a cached function against its own file only, not against the
files of the functions it calls (a changed ``switch_value`` in base.py would
leave the controllers' cached laws stale), so the cache directory is named by
a digest of every source file of the four packages that defines compiled
functions: any change there starts a fresh cache (``cache_dir``).

When it is set up: ``setup_cache()`` is called by the entry points that run
compiled code (the nodes' ``main``, ``rov-bringup``, ``batch.warm_up``); it
must happen before the first function is decorated (numba fixes a function's
cache location then), so a program that imports a compiled module without
going through an entry point (a test, a notebook) gets it at that first
decoration. Importing ``rov_description`` itself, its vehicle files, frames,
CDR or the run contract needs neither numba nor this set-up (``rov-analyze``
runs without numba). Old digests are removed only by ``prune_caches`` (run by
``batch.warm_up`` after installing), not on every start.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import time

#: the packages whose compiled functions share the cache (and its digest)
PACKAGES = ("rov_description", "rov_sim", "rov_control", "rov_bringup")
#: a digest directory unused for this long is removed by ``prune_caches``
PRUNE_AFTER_S = 7 * 86400

_state = {"dir": None, "done": False}


def sources_digest(roots) -> str:
    """sha256 (16 hex digits) over the .py files under ``roots`` that contain
    compiled functions (the text 'njit'), with their relative paths."""
    h = hashlib.sha256()
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
            for name in sorted(filenames):
                if name.endswith(".py"):
                    path = os.path.join(dirpath, name)
                    with open(path, "rb") as fh:
                        data = fh.read()
                    if b"njit" in data:
                        h.update(os.path.relpath(path, os.path.dirname(root)).encode())
                        h.update(b"\0" + data + b"\0")
    return h.hexdigest()[:16]


def _package_roots() -> list:
    roots = []
    for pkg in PACKAGES:
        try:
            spec = importlib.util.find_spec(pkg)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            roots.append(list(spec.submodule_search_locations)[0])
    return roots


def cache_base() -> str:
    """$NUMBA_CACHE_DIR, else $XDG_CACHE_HOME/rov_ptsmc/numba (~/.cache/...)."""
    return os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "rov_ptsmc", "numba")


def cache_dir() -> str | None:
    """Where the compiled functions are cached: <cache_base>/<sources_digest>;
    None if no such directory can be written (numba's own locations are used then)."""
    path = os.path.join(cache_base(), sources_digest(_package_roots()))
    try:
        os.makedirs(path, exist_ok=True)
        os.utime(path)
        if not os.access(path, os.W_OK):
            return None
    except OSError:
        return None
    return path


def setup_cache() -> str | None:
    """Point numba's cache at ``cache_dir()`` (once per process; the entry points
    call it first). -> the directory, or None."""
    if not _state["done"]:
        from numba import config

        _state["dir"] = cache_dir()
        if _state["dir"] is not None:
            config.CACHE_DIR = _state["dir"]  # read by numba when a cached function is made
        _state["done"] = True
    return _state["dir"]


def active_cache_dir() -> str | None:
    """The directory ``setup_cache`` chose (None before it ran or if none was writable)."""
    return _state["dir"]


def prune_caches(now: float | None = None) -> list[str]:
    """Remove digest directories unused for PRUNE_AFTER_S (not the active one).
    -> the removed paths."""
    base, keep = cache_base(), _state["dir"]
    now = time.time() if now is None else now
    removed = []
    try:
        names = os.listdir(base)
    except OSError:
        return removed
    for name in names:
        old = os.path.join(base, name)
        try:
            if old != keep and len(name) == 16 and now - os.path.getmtime(old) > PRUNE_AFTER_S:
                shutil.rmtree(old, ignore_errors=True)
                removed.append(old)
        except OSError:
            pass
    return removed


def njit(fn):
    """numba.njit with the on-disk cache (``setup_cache``), no fast-math, the GIL released."""
    from numba import njit as _numba_njit

    setup_cache()
    return _numba_njit(cache=True, nogil=True)(fn)
