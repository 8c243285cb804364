"""The node fork server (rov_bringup/graph/forkserver.py): a child is the node process
(its argv, environment, session, command line, exit code), and a kill -9 of
rov-bringup leaves no fork server and no node."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from conftest import wait_for
from rov_bringup.graph.forkserver import ForkServer

HERE = Path(__file__).resolve().parent


def test_a_forked_child_gets_its_argv_env_session_title_and_exit_code(tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    z = ForkServer(env, modules=("forkserver_child",))
    try:
        z.begin(tmp_path / "forkserver.log", warm=None, run=str(tmp_path))
        specs = [{"name": f"child{i}", "module": "forkserver_child", "argv": ["--x", str(code)],
                  "env": {**env, "ROV_TEST_VALUE": f"v{i}"}, "log": str(tmp_path / f"c{i}.log")}
                 for i, code in enumerate((0, 3))]
        nodes = z.fork(specs)
        assert nodes["child0"].wait(30) == 0
        assert nodes["child1"].wait(30) == 3
    finally:
        z.close()
    for i, code in enumerate((0, 3)):
        text = (tmp_path / f"c{i}.log").read_text()
        assert f"argv=['--x', '{code}']" in text and f"env=v{i}" in text, text
        assert f"parent={z.proc.pid}" in text and "sid=True" in text, text
        assert f"-m forkserver_child --x {code}" in text, text   # ps / pgrep -f see the node
    assert z.proc.returncode == 0
    assert "imports" in (tmp_path / "forkserver.log").read_text()


def _describe(pids, out: Path) -> str:
    """What a survivor is and does (its command line, state, parent, kernel wait
    channel) and the tails of the run's node logs: the failure says which one."""
    lines = []
    for q in pids:
        proc = Path(f"/proc/{q}")
        try:
            cmd = (proc / "cmdline").read_text(errors="replace").replace("\0", " ")[:160]
            status = {k: v.strip() for k, _, v in (ln.partition(":") for ln in
                      (proc / "status").read_text().splitlines())}
            wchan = (proc / "wchan").read_text() if (proc / "wchan").exists() else "?"
        except OSError:
            continue
        lines.append(f"pid {q} state {status.get('State')} ppid {status.get('PPid')} "
                     f"threads {status.get('Threads')} wchan {wchan} sigpnd "
                     f"{status.get('ShdPnd')} sigblk {status.get('SigBlk')}: {cmd}")
    for log in sorted(out.glob("**/*.log")):
        tail = log.read_text(errors="replace").splitlines()[-4:]
        lines.append(f"{log.name}: " + " | ".join(tail))
    return "\n".join(lines)


def test_kill_9_of_rov_bringup_run_leaves_no_fork_server_and_no_node(tmp_path):
    out = tmp_path / "run"
    bringup = Path(sys.executable).with_name("rov-bringup")
    p = subprocess.Popen([str(bringup), "run", "smoke", "--duration", "60", "--out", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def ours():
        r = subprocess.run(["pgrep", "-f", f"{out}"], capture_output=True, text=True)
        return [int(x) for x in r.stdout.split() if int(x) != p.pid]

    try:
        # the fork server and the three nodes (each shown with the run's params file)
        assert wait_for(lambda: len(ours()) >= 4, 60.0), ours()
        assert wait_for(lambda: (out / "stats").is_dir() and any(
            "sim_node" in Path(f"/proc/{q}/cmdline").read_text(errors="replace")
            for q in ours() if Path(f"/proc/{q}").exists()), 30.0)
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        assert wait_for(lambda: not ours(), 15.0), f"left running: {_describe(ours(), out)}"
    finally:
        if p.poll() is None:
            p.kill()
        for q in ours():
            try:
                os.kill(q, signal.SIGKILL)
            except ProcessLookupError:
                pass
