"""The README's commands: a missing or unsupported Python is one clear line."""
from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_unsupported_python_is_one_clear_line(tmp_path):
    fake = tmp_path / "python2"
    fake.write_text("#!/bin/sh\nexit 1\n")   # fails the version check, like Python 2 / 3.9
    fake.chmod(0o755)
    for script in ("test.sh", "experiment.sh"):
        r = subprocess.run(["bash", str(ROOT / "scripts" / script)], capture_output=True, text=True,
                           env={"PATH": "/usr/bin:/bin", "ROV_VENV": str(tmp_path / "venv"),
                                "ROV_PYTHON": str(fake)}, timeout=60)
        assert r.returncode != 0
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1, r.stderr
        assert "CPython 3.10-3.13" in lines[0] and "Traceback" not in r.stderr
        assert not (tmp_path / "venv").exists()


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    assert "scripts/test.sh" in ci and "scripts/test.sh" in readme
    assert "scripts/experiment.sh" in readme
