"""Sweeps on Dask: a local cluster on the loopback address gives the
local engine's results bit for bit; a worker killed mid-sweep loses no run and
reports none twice."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter

import pytest

from rov_bringup.batch.driver import run_batch
from rov_bringup.experiment.spec import load_experiment, with_overrides

pytest.importorskip("distributed")


def _runs(n, duration):
    base = with_overrides(load_experiment("smoke"), {"duration": duration})
    ctrls = ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc")
    return [(f"e/{i}", with_overrides(base, {
        "controller": ctrls[i % 4], "uncertainty": {"dM": 0.05 * i},
        "disturbance": {"amplitude": [0.5 * i] * 6, "frequency_hz": [0.3] * 6}}))
        for i in range(n)]


def _key(results):
    """run id -> (label, ok, digest, metrics as JSON): what must agree bit for bit."""
    return {r.info["run_id"]: (r.label, r.ok, r.info["digest"],
                               json.dumps(r.metrics, sort_keys=True)) for r in results}


def test_local_dask_cluster_equals_the_local_engine(tmp_path):
    from distributed import LocalCluster

    runs = _runs(4, 0.3)
    local = run_batch(runs, tmp_path / "local", jobs=1, bags="none")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask = run_batch(runs, tmp_path / "dask", scheduler=cluster.scheduler_address,
                         bags="none")
    assert _key(dask) == _key(local) and len(local) == 4
    assert all(r.ok and r.metrics["samples"] == 301 for r in dask)
    lines = (tmp_path / "dask" / "results.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["run_id"] for x in lines) == [0, 1, 2, 3]


def _scheduler_story(address):
    """key -> how often the scheduler sent it to a worker."""
    from distributed import Client

    with Client(address, timeout=10) as c:
        log = c.run_on_scheduler(lambda dask_scheduler: [
            (t[0], t[2]) for t in dask_scheduler.transition_log])
    return Counter(k for k, finish in log if finish == "processing" and "rov-run-" in str(k))


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_no_run_and_counts_none_twice(tmp_path):
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        t0 = time.monotonic()
        while not sched_file.is_file() and time.monotonic() - t0 < 30:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):   # no nanny: a killed worker stays dead
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                 "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        runs = [(rid, with_overrides(exp, {"duration": 0.5 if i < 2 else 3.0}))  # as below
                for i, (rid, exp) in enumerate(_runs(6, 0.5))]
        out = tmp_path / "dask"
        killed = {}

        def kill_first_worker():
            p = out / "results.jsonl"
            while time.monotonic() - t0 < 120:
                if p.is_file() and p.read_text().strip():
                    pid = json.loads(p.read_text().splitlines()[0])["pid"]
                    os.kill(pid, signal.SIGKILL)   # it has taken its next run by now
                    killed["pid"] = pid
                    return
                time.sleep(0.02)
        th = threading.Thread(target=kill_first_worker, daemon=True)
        th.start()
        res = run_batch(runs, out, scheduler=address, bags="all")
        th.join(5)
        story = _scheduler_story(address)
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    assert killed, "no result came in to kill a worker after"
    ids = [json.loads(x)["run_id"] for x in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(ids) == list(range(6))                       # every run, exactly once
    assert all(r.ok for r in res), [r.message for r in res]
    assert max(story.values()) >= 2, story                    # a run of the killed worker re-ran
    after = [r for r in res if r.info["pid"] != killed["pid"]]
    assert after and len({r.info["pid"] for r in res}) == 2
    # one complete bag folder per run, none left of the attempt cut short
    assert sorted(d.name for d in out.iterdir() if d.is_dir()) == [str(i) for i in range(6)]
    assert all((out / str(i) / "bag" / "metadata.yaml").is_file() for i in range(6))
    # and the numbers are the local engine's
    local = run_batch(runs, tmp_path / "local", jobs=1, bags="none")
    assert _key(res) == _key(local)


@pytest.mark.slow
def test_a_local_worker_killed_mid_sweep_is_replaced_and_its_runs_rerun(tmp_path):
    """The local engine: a worker process killed mid-sweep breaks the pool; the runs
    not reported are run again on a new pool, every run reported once, same numbers.
    Runs 2-5 are 3 s long, so the kill (at the first result) lands while they run
    however loaded the machine is (with all six at 0.5 s, a loaded machine once
    saw the sweep finish before the kill, and no new pool)."""
    runs = [(rid, with_overrides(exp, {"duration": 0.5 if i < 2 else 3.0}))
            for i, (rid, exp) in enumerate(_runs(6, 0.5))]
    out = tmp_path / "local"
    killed = {}
    t0 = time.monotonic()

    def kill_first_worker():
        p = out / "results.jsonl"
        while time.monotonic() - t0 < 120:
            text = p.read_text() if p.is_file() else ""
            if "\n" in text:   # a whole first line (the writer may be mid-line)
                pid = json.loads(text.split("\n", 1)[0])["pid"]
                os.kill(pid, signal.SIGKILL)
                killed["pid"] = pid
                return
            time.sleep(0.02)
    th = threading.Thread(target=kill_first_worker, daemon=True)
    th.start()
    import io
    err = io.StringIO()
    res = run_batch(runs, out, jobs=2, bags="all", stream=err)
    th.join(5)
    assert killed
    ids = [json.loads(x)["run_id"] for x in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(ids) == list(range(6)) and all(r.ok for r in res), [r.message for r in res]
    assert len({r.info["pid"] for r in res}) >= 3          # a new pool's workers took over
    assert sorted(d.name for d in out.iterdir() if d.is_dir()) == [str(i) for i in range(6)]
    assert _key(res) == _key(run_batch(runs, tmp_path / "one", jobs=1, bags="none"))


def test_a_scheduler_that_does_not_answer_is_one_line_and_makes_no_folder(tmp_path, monkeypatch):
    import socket

    from rov_bringup.batch.engine import check_scheduler
    from rov_bringup.experiment.spec import ExperimentError

    with socket.socket() as s:   # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ExperimentError) as e:
        check_scheduler(f"tcp://127.0.0.1:{port}", timeout_s=1.0)
    assert f"--scheduler tcp://127.0.0.1:{port}: no Dask scheduler answered" in str(e.value)
    assert "\n" not in str(e.value)
    from rov_bringup.commands import main as launcher
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: smoke\nruns: 2\ndraws: {tc: {uniform: [1, 2]}}\n")
    import rov_bringup.batch.engine as eng
    monkeypatch.setattr(eng, "check_scheduler",
                        lambda a, real=eng.check_scheduler: real(a, timeout_s=1.0))
    assert launcher.main(["sweep", str(sweep), "--out", str(tmp_path / "o"),
                          "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    assert not (tmp_path / "o").exists()


def _children(pid: int) -> list[int]:
    r = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(x) for x in r.stdout.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_a_kill_9_of_the_sweep_leaves_no_worker_running(tmp_path):
    """kill -9 of rov-bringup sweep mid-run: its local workers get SIGTERM with
    it (PR_SET_PDEATHSIG, as the nodes) and exit; they waited for work forever."""
    import yaml
    f = tmp_path / "k.yaml"
    f.write_text(yaml.safe_dump({"base": "smoke", "runs": 6, "seed": 1, "bags": "none",
                                 "sweep": {"duration": [20.0]},
                                 "draws": {"uncertainty.dM": {"uniform": [-0.1, 0.1]}}}))
    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "sweep", str(f),
                          "--jobs", "2", "--out", str(tmp_path / "k")],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            workers = [c for c in _children(p.pid) if "spawn_main" in
                       open(f"/proc/{c}/cmdline").read().replace("\0", " ")]
            if len(workers) == 2:
                break
            time.sleep(0.2)
        assert len(workers) == 2, "the two workers did not start"
        time.sleep(1.0)      # their initializer has run (the workers are computing)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        left = [w for w in workers if _alive(w)]
        assert not left, f"workers {left} outlived the sweep"
    finally:   # the old code's orphans, so that a failure leaves none behind
        if p.poll() is None:
            p.kill()
        for w in workers:
            try:
                os.kill(w, signal.SIGKILL)
            except OSError:
                pass
