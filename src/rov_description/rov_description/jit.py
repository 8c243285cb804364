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

When numba comes in: not at import. ``njit`` returns a ``CompiledFunction``,
which holds the Python function until the first compiled function of the
process is used (called, or typed by numba while compiling a caller). Then
numba is imported, ``setup_cache()`` points it at the cache, every function
decorated so far is made a numba dispatcher at once, and the project's
module globals that held a ``CompiledFunction`` are given its dispatcher
(callers that look a kernel up by name call it directly); a function
decorated after that is a dispatcher from the start. So a process that only
imports the compiled modules (``rov-bringup`` validating an experiment, or
starting a graph whose nodes are other processes; an argument error) never
imports numba: ~0.35 s of CPU and ~0.2 s of wall time less for each. Importing
``rov_description`` itself, its vehicle files, frames, CDR or the run
contract needs neither (``rov-analyze`` runs without numba). Old digests are
removed only by ``prune_caches`` (run by ``batch.warm_up`` after installing),
not on every start.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import shutil
import sys
import threading
import time

#: the packages whose compiled functions share the cache (and its digest)
PACKAGES = ("rov_description", "rov_sim", "rov_control", "rov_bringup", "rov_ardusub")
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
    """Point numba's cache at ``cache_dir()`` (once per process, before the first
    dispatcher is made: ``_make_all`` calls it). -> the directory, or None."""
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


class CompiledFunction:
    """A compiled function made on first use (module docstring): calling it,
    or numba typing it inside a compiled caller (``_numba_type_``), makes
    every pending function a numba dispatcher, which it then forwards to.

    Identity is kept: it pickles and copies as a reference to itself by name
    (``__reduce__``), so a controller holding its law compares equal in
    another process. Compare functions by ``py_func`` (a dispatcher has the
    same), not by ``is``: a module global is replaced by its dispatcher."""

    def __init__(self, fn, opts=None):
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self._opts = opts
        self._dispatcher = None

    def dispatcher(self):
        """The numba dispatcher (the Python function under NUMBA_DISABLE_JIT=1)."""
        if self._dispatcher is None:
            _make_all()
        return self._dispatcher

    def __call__(self, *args, **kwargs):
        d = self._dispatcher
        return (d if d is not None else self.dispatcher())(*args, **kwargs)

    def __getattr__(self, name):
        # only for what this object lacks: numba's _numba_type_, overloads, _cache, ...
        if name.startswith("__") or name in ("py_func", "_dispatcher", "_opts"):
            raise AttributeError(name)
        return getattr(self.dispatcher(), name)

    def __reduce__(self):
        return _by_name, (self.__module__, self.__qualname__)

    def __repr__(self):
        state = "pending" if self._dispatcher is None else "made"
        return f"<CompiledFunction {self.__module__}.{self.__qualname__} ({state})>"


def _by_name(module: str, qualname: str):
    import importlib

    obj = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


_pending: list = []          # CompiledFunctions not yet made, in decoration order
_made = {"numba": None}      # numba's njit once _make_all ran
_lock = threading.RLock()


def _numba_njit(fn, opts=None):
    return _made["numba"](cache=True, nogil=True, **(opts or {}))(fn)


def _make_all() -> None:
    """Import numba, set the cache up, make every pending function a dispatcher
    and give the project's modules the dispatchers in place of the proxies."""
    with _lock:
        if _made["numba"] is None:
            from numba import njit as numba_njit

            setup_cache()
            _made["numba"] = numba_njit
        pending, _pending[:] = list(_pending), []
        for f in pending:
            if f._dispatcher is None:
                f._dispatcher = (f._make() if isinstance(f, _Made)
                                 else _numba_njit(f.py_func, f._opts))
        if not pending:
            return
        made = {id(f): f for f in pending}
        for name, mod in list(sys.modules.items()):
            if mod is None or name.split(".")[0] not in PACKAGES:
                continue
            space = getattr(mod, "__dict__", None)
            if not isinstance(space, dict):
                continue
            for key, value in list(space.items()):
                f = made.get(id(value))
                if f is not None and f is value:
                    space[key] = f._dispatcher


class _Made(CompiledFunction):
    """A ``CompiledFunction`` whose numba object is not ``njit`` of a Python
    function but what ``make()`` returns when numba comes in (``made_by``)."""

    def __init__(self, fn, make):
        super().__init__(fn)
        self._make = make


def made_by(make):
    """Decorator: the Python function it decorates stands for the object
    ``make()`` returns once numba is imported (a numba intrinsic, say), made
    and put in the modules' globals with every other compiled function
    (``_make_all``); ``make`` itself imports numba, so importing the module
    that uses it still does not. Under NUMBA_DISABLE_JIT=1 ``make`` returns
    the Python function."""
    def wrap(fn):
        with _lock:
            if _made["numba"] is not None:
                return make()
            f = _Made(fn, make)
            _pending.append(f)
            return f
    return wrap


def py_func(f):
    """The Python function behind a compiled function (a ``CompiledFunction``,
    a numba dispatcher, or, under NUMBA_DISABLE_JIT=1, the function itself)."""
    return getattr(f, "py_func", f)


def njit(fn=None, *, inline: str | None = None, refcounts: bool = True):
    """numba.njit with the on-disk cache (``setup_cache``), no fast-math, the GIL
    released; made when first used (``CompiledFunction``), a dispatcher at once
    once numba is in. ``inline="always"``: numba inlines the function's body
    into every compiled caller (its own call stays a dispatcher).

    ``refcounts=False``: compiled without numba's reference counting (its
    ``_nrt`` option), for a function that allocates no array (numba refuses to
    compile one that does), returns no array, keeps no view beyond its call and
    is called with arrays (a Python list needs the counting: numba refuses it).
    numba counts a reference for every array argument at a call's entry and
    exit, one atomic operation each; the one step hands 20-30 arrays through
    its parts, and those counts cost the paper_base sweep about a fifth of its
    step (docs/architecture.md, "Design measurements"). Every other function is
    compiled with reference counting set explicitly: numba would otherwise
    compile a callee with its caller's setting, and one that allocates would
    not compile."""
    if fn is None:
        return functools.partial(njit, inline=inline, refcounts=refcounts)
    opts = {"_nrt": bool(refcounts)}
    if inline is not None:
        opts["inline"] = inline
    with _lock:
        if _made["numba"] is not None:
            return _numba_njit(fn, opts)
        f = CompiledFunction(fn, opts)
        _pending.append(f)
        return f
