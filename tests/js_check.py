"""Foxglove's JavaScript readers for the tests (tests/js: check.mjs, with
@foxglove/ws-protocol, @mcap/core and the ROS 2 message decoder pinned by
package-lock.json).

``js_dir()`` installs the locked packages once with ``npm ci`` into a cache
keyed by the digest of package.json and package-lock.json (in this
interpreter's prefix, the project's .venv, beside the interface packages'
builds; ``ROV_JS_CACHE`` moves it), and skips the calling test, saying why,
only when node or npm is not on PATH. ``run_check(args)`` runs check.mjs there
and returns the JSON it prints."""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

JS = Path(__file__).resolve().parent / "js"
FILES = ("package.json", "package-lock.json")


def js_dir() -> Path:
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("the Foxglove JavaScript readers check needs node and npm on PATH "
                    f"(node: {node or 'absent'}, npm: {npm or 'absent'}); tests/js/package.json "
                    "names what it installs")
    digest = hashlib.sha256(b"".join((JS / f).read_bytes() for f in FILES)).hexdigest()[:16]
    root = Path(os.environ.get("ROV_JS_CACHE") or Path(sys.prefix) / "js-check")
    cache = root / digest
    stamp = cache / ".installed"
    if not stamp.is_file():
        cache.mkdir(parents=True, exist_ok=True)
        with open(root / f".{digest}.lock", "w") as lock:   # one npm ci for parallel workers
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not stamp.is_file():
                for f in FILES:
                    shutil.copy2(JS / f, cache / f)
                # --ignore-scripts: none of the locked packages needs an install script
                r = subprocess.run([npm, "ci", "--ignore-scripts", "--no-audit", "--no-fund"],
                                   cwd=cache, capture_output=True, text=True, timeout=600)
                assert r.returncode == 0, f"npm ci in {cache} failed:\n{r.stdout}{r.stderr}"
                stamp.write_text(digest + "\n")
    shutil.copy2(JS / "check.mjs", cache / "check.mjs")   # the script is not part of the key
    return cache


def run_check(args, timeout: float = 120.0) -> dict:
    cache = js_dir()
    r = subprocess.run(["node", str(cache / "check.mjs"), *map(str, args)], cwd=cache,
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"check.mjs {' '.join(map(str, args))}: {r.stderr}{r.stdout[-2000:]}"
    return json.loads(r.stdout)
