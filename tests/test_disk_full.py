"""A run whose output cannot be written (a full disk; here a file-size limit,
RLIMIT_FSIZE, which makes the writes fail with EFBIG as a full disk makes them
fail with ENOSPC): one clear line, exit 1, no traceback, the nodes gone, and
what reached the disk kept where the run's folder is and readable. Before, the
bag's metadata and close failed again after the run's error, with a traceback,
and a batch run left its partial folder under a hidden name."""
from __future__ import annotations

import resource
import subprocess
import sys

import pytest

from rov_bringup.bag import BagReader

LIMIT = 300_000   # bytes a file may reach: a few chunks of the 4 s run's ~2 MB bag


def _limited():
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


@pytest.mark.parametrize("engine", ["graph", "batch"])
def test_a_bag_that_cannot_be_written_fails_the_run_in_one_line_and_keeps_what_it_wrote(
        tmp_path, ros_env, engine):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke",
                        "--duration", "4", "--engine", engine, "--out", str(out)],
                       env=ros_env, preexec_fn=_limited, capture_output=True, text=True,
                       timeout=120)
    text = r.stdout + r.stderr
    assert r.returncode == 1, text
    assert "Traceback" not in text, text
    failed = [ln for ln in text.splitlines() if ln.startswith("[smoke] FAILED")]
    assert len(failed) == 1, text
    assert "File too large" in failed[0] and "the bag could not be finalised" in failed[0]
    assert f"kept in {out / 'bag'}" in failed[0] and ".partial" not in failed[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]   # no hidden partial folder
    reader = BagReader(out / "bag")
    n = sum(1 for _ in reader.messages())
    assert reader.truncated and n > 100, n
    if engine == "graph":   # no node of the run left (their command lines name its folder)
        left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True)
        assert left.stdout.strip() == "", left.stdout


def test_results_that_cannot_be_written_stop_the_sweep_in_one_line(tmp_path, monkeypatch, capsys):
    """results.jsonl on a full disk: 'rov-bringup: error: <file>: cannot write
    the output: No space left on device', exit 1 (was an OSError traceback)."""
    import builtins
    import errno

    import yaml

    from rov_bringup.batch import driver as batch
    from rov_bringup.commands import main as launcher

    real_open = builtins.open

    class Full:
        def __init__(self, fh):
            self.fh = fh

        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

        def flush(self):
            self.fh.flush()

        def close(self):
            self.fh.close()

    def fake_open(path, *a, **kw):
        fh = real_open(path, *a, **kw)
        return Full(fh) if str(path).endswith("results.jsonl") else fh

    monkeypatch.setattr(batch, "open", fake_open, raising=False)
    f = tmp_path / "sw.yaml"
    f.write_text(yaml.safe_dump({"base": "smoke", "runs": 2, "seed": 1, "bags": "none",
                                 "sweep": {"duration": [0.02]},
                                 "draws": {"uncertainty.dM": {"uniform": [-0.1, 0.1]}}}))
    rc = launcher.main(["sweep", str(f), "--out", str(tmp_path / "s"), "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert f"rov-bringup: error: {tmp_path / 's' / 'results.jsonl'}: cannot write the output: " \
           "No space left on device" in err
    assert "Traceback" not in err


@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_a_vehicle_run_whose_bag_cannot_be_written_disarms_and_says_so(procs, tmp_path):
    """rov-bringup vehicle with a MAVROS-like driver, armed, its bag capped at
    60 kB (filled ~3 s after the odometry starts; armed after ~0.5 s): the run stops, the driver's last
    commands are zero (disarmed), exit 1 with the reason in one line, no
    traceback, the bag as written is kept and readable."""
    import json
    from pathlib import Path

    from conftest import BIN
    here = Path(__file__).parent
    log = tmp_path / "driver.jsonl"
    out = tmp_path / "run"
    # its odometry only once the recorder and the controller subscribe: the bag then
    # fills ~3 s after a controller that is up, however long its start took
    drv = procs.start([sys.executable, str(here / "mavros_driver.py"), "--log", str(log),
                       "--run-for", "40", "--wait-for-subscribers", "2"])
    veh = procs.start([str(BIN / "rov-bringup"), "vehicle", "--arm", "--out", str(out)],
                      preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE,
                                                            (60_000, 60_000)))
    text, _ = veh.communicate(timeout=60)
    procs.stop(drv)
    assert veh.returncode == 1, text
    assert "Traceback" not in text, text
    assert "armed: armed at" in text, text
    stopped = [ln for ln in text.splitlines() if "stopped: the recorder failed" in ln]
    assert len(stopped) == 1 and "File too large" in stopped[0], text
    assert "the bag could not be finalised" in stopped[0] and f"kept in {out / 'bag'}" in stopped[0]
    cmds = [e for e in map(json.loads, log.read_text().splitlines()) if e["ev"] == "cmd"]
    assert any(any(e["tau"]) for e in cmds), "no command flowed before the failure"
    assert not any(cmds[-1]["tau"]), cmds[-1]        # disarmed: the last command is zero
    reader = BagReader(out / "bag")
    assert sum(1 for _ in reader.messages()) > 0


def test_a_replay_whose_output_cannot_be_written_says_so_in_one_line(tmp_path, run_bag):
    """rov-bringup replay's own bag capped at 20 kB: one line, exit 1 (was a
    BagError traceback from the writer's close)."""
    out = tmp_path / "rp"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "replay", str(run_bag),
                        "--controller", "ptnftsmc", "--out", str(out)],
                       preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE,
                                                             (20_000, 20_000)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"rov-bringup: error: cannot write '{out / 'bag' / 'bag_0.mcap'}'")
    assert "File too large" in lines[0]
