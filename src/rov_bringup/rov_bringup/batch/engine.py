"""Where a sweep's runs execute: local worker processes (default) or a Dask
distributed cluster (``--scheduler ADDRESS``).

A run is a task (``batch.run.Task``, plain data: its id, label, resolved
experiment, gains, folder and bag choice); a worker turns it into a result
dict with the ``work`` function the caller gives (``batch.run.run_task``:
the run, its metrics where the run is, the digest of its numbers). Both
executors hand every result to ``on_result`` in the order they finish; the
caller (``batch.driver.run_batch``) keeps the first
result of each run id and counts any further one (``Collector``), so a run
is reported exactly once whatever the executor retried.

Worker loss: Dask re-runs the tasks of a worker that died (the scheduler's
``distributed.scheduler.allowed-failures``, 3 by default, after which the
task is reported failed with ``KilledWorker``); each task has a fixed key
(``rov-run-<sweep token>-<run id>``), so a run is one task however often it
is attempted, and ``_run_one`` writes a bag into a hidden folder renamed
when complete, so a re-run leaves one complete folder. tests/test_engine.py
kills a worker process mid-sweep and counts. The local executor
(``concurrent.futures.ProcessPoolExecutor``, spawn): a worker process that
dies breaks the pool (and ends the other workers); the runs not reported by
then are run again on a new pool, twice at most, then reported failed.

Why Dask and not Ray: the issue asks for an existing engine that reaches
SLURM/PBS (dask-jobqueue starts Dask workers as batch jobs); Dask's
distributed scheduler needs no service of its own beyond ``dask scheduler``,
installs from pip with a pinned version and runs on the loopback address for
the tests.
"""
from __future__ import annotations

import contextlib
import os
import time


class _Counter:
    """multiprocessing.Value's interface for the steps counter of a run in this process."""
    value = 0

    def get_lock(self):
        return contextlib.nullcontext()


class Collector:
    """Results by run id: the first of each kept, later ones counted in
    ``duplicates`` (and compared: ``mismatched`` counts those whose digest
    differs, which a deterministic run never gives)."""

    def __init__(self, n_expected: int):
        self.n_expected = n_expected
        self.results: dict = {}
        self.duplicates = 0
        self.mismatched = 0

    def add(self, res: dict) -> bool:
        """-> True if this is the run's first result."""
        rid = res["run_id"]
        if rid in self.results:
            self.duplicates += 1
            if self.results[rid].get("digest") != res.get("digest"):
                self.mismatched += 1
            return False
        self.results[rid] = res
        return True


_COUNTER = _WORK = None


def _init_worker(counter, parent_pid=None, work=None):
    """A local worker's start: the steps counter, and SIGTERM when the process
    that started it dies (rov_description.ros_params.watch_parent, as the
    nodes): a kill -9 of rov-bringup left its workers waiting for work forever."""
    global _COUNTER, _WORK
    _COUNTER, _WORK = counter, work
    if parent_pid is not None:
        from rov_description.ros_params import watch_parent
        watch_parent(parent_pid)


def _local_worker(task):
    return _WORK(task, counter=_COUNTER)


def _failed(task, message: str) -> dict:
    return {"run_id": task.run_id, "label": task.label, **task.meta,
            "controller": task.exp["controller"], "ok": False, "message": message,
            "sim_s": 0.0, "wall_s": 0.0, "run_dir": None, "bag": None, "metrics": None}


def run_local(work, tasks, jobs: int, on_result, on_tick=None, retries: int = 2) -> None:
    """``work(task, counter=, tick=)`` -> result for each task, on ``jobs`` spawned
    worker processes (``work`` a module-level function, so a worker can import
    it) (in this process if
    jobs == 1). ``on_tick(steps_done)`` about every 0.2 s. A worker process
    that dies (killed, out of memory) breaks the pool: the runs not reported
    by then are run again on a new pool, at most ``retries`` times, then
    reported failed."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    if jobs <= 1:
        counter = _Counter()
        tick = None if on_tick is None else (lambda: on_tick(counter.value))
        for t in tasks:
            on_result(work(t, counter=counter, tick=tick))
            if on_tick is not None:
                on_tick(counter.value)
        return
    ctx = mp.get_context("spawn")  # rclpy and forked DDS state do not mix
    counter = ctx.Value("q", 0)
    todo = list(tasks)
    for attempt in range(retries + 1):
        lost = []
        with ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx,
                                 initializer=_init_worker,
                                 initargs=(counter, os.getpid(), work)) as pool:
            futs = {pool.submit(_local_worker, t): t for t in todo}
            pending = set(futs)
            while pending:
                done = {f for f in pending if f.done()}
                for f in done:
                    try:
                        on_result(f.result())
                    except BrokenProcessPool:
                        lost.append(futs[f])
                pending -= done
                if on_tick is not None:
                    on_tick(counter.value)
                if pending:
                    time.sleep(0.2)
        if not lost:
            return
        todo = sorted(lost, key=lambda t: t.run_id)
        if attempt < retries:
            import sys
            print(f"a worker process was lost: running its {len(todo)} unreported run(s) "
                  f"again (attempt {attempt + 2} of {retries + 1})", file=sys.stderr, flush=True)
    for t in todo:
        on_result(_failed(t, f"error: worker process lost {retries + 1} times"))


def sweep_token(tasks) -> str:
    """A short digest of the sweep's tasks: the Dask keys of two different
    sweeps never collide on one scheduler."""
    import hashlib
    import json

    h = hashlib.blake2b(digest_size=6)
    for t in tasks:
        h.update(json.dumps([t.run_id, t.label, t.exp, t.run_dir], sort_keys=True,
                            default=str).encode())
    h.update(str(time.time_ns()).encode())   # and two submissions of the same sweep
    return h.hexdigest()


def check_scheduler(address: str, timeout_s: float = 10.0) -> dict:
    """Connect to the Dask scheduler at ``address`` once: -> {"workers": n,
    "threads": n}; ExperimentError (one line) when none answers in time."""
    import re

    from rov_bringup.experiment.spec import ExperimentError

    # the form first: a malformed address ('bogus', '', 'tcp://[::1', http://...) left
    # a half-made Client whose close raised a TimeoutError traceback 21 s later
    m = re.fullmatch(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-]*):(\d{1,5})",
                     address or "")
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise ExperimentError(f"--scheduler {address!r}: must be tcp://HOST:PORT (or "
                              f"tls://HOST:PORT; an IPv6 host in brackets, a port in "
                              f"[1, 65535]): the address of a running 'dask scheduler'")
    from distributed import Client

    try:
        _probe(address, timeout_s)
        with Client(address, timeout=timeout_s, set_as_default=False) as c:
            info = c.scheduler_info()
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExperimentError(f"--scheduler {address}: no Dask scheduler answered within "
                              f"{timeout_s:g} s ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else ''}); start one "
                              "with 'dask scheduler' and give its tcp://HOST:PORT") from None
    ws = info.get("workers", {})
    return {"workers": len(ws), "threads": sum(int(w.get("nthreads", 1)) for w in ws.values())}


def _probe(address: str, timeout_s: float) -> None:
    """Connect to ``address`` and wait for the scheduler's handshake, all of it within
    ``timeout_s``; TimeoutError otherwise. distributed's ``Client`` (2026.8.0) bounds
    the TCP connect by its ``timeout`` but then reads the peer's handshake with no
    bound (``distributed.comm.core.connect``): a socket that accepts and never
    answers held the sweep for ever. tests/test_hostile_round3.py
    ``test_a_scheduler_that_accepts_and_never_answers_is_one_line_after_its_timeout``."""
    import asyncio

    from distributed.comm import connect

    async def handshake():
        comm = await connect(address, timeout=timeout_s)
        await comm.close()

    async def bounded():
        task = asyncio.ensure_future(handshake())
        try:
            await asyncio.wait_for(task, timeout_s)
        except asyncio.TimeoutError:
            raise TimeoutError(f"no handshake from {address} within {timeout_s:g} s") from None

    asyncio.run(bounded())


def run_dask(work, tasks, address, on_result, timeout_s: float = 30.0) -> None:
    """``work(task)`` -> result for each task on the Dask cluster whose scheduler is at ``address``
    (``tcp://HOST:PORT``), one task per run; results as they finish."""
    from distributed import Client, as_completed

    client = Client(address, timeout=timeout_s, set_as_default=False)
    try:
        token = sweep_token(tasks)
        futs = {}
        for t in tasks:
            f = client.submit(work, t, key=f"rov-run-{token}-{t.run_id}", pure=False)
            futs[f.key] = (f, t)
        for f in as_completed([f for f, _ in futs.values()], loop=client.loop):
            t = futs[f.key][1]
            try:
                on_result(f.result())
            except Exception as exc:  # noqa: BLE001 - KilledWorker and the like: report it
                on_result(_failed(t, f"error: {type(exc).__name__}: {exc}"))
            f.release()
    finally:
        client.close()

