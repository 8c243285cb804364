"""The tests' fork server (tests/forkserver.py, conftest.Procs): a node a test
starts is forked from the warm server whenever its environment would make no
difference at import, and exec'd when it would. A regression here costs no
assertion anywhere else, only ~0.85 s of CPU per node: this is what sees it."""
from __future__ import annotations

import os
import subprocess

import pytest

from conftest import BIN, ForkedProcess, node_forks

pytestmark = pytest.mark.skipif(os.environ.get("ROV_TEST_FORK", "1") == "0",
                                reason="ROV_TEST_FORK=0 execs every process")


@pytest.mark.parametrize("round_", [1, 2])
def test_a_node_of_any_test_is_forked(procs, ros_env, tmp_path, round_):
    """Twice, so that one of the two runs in a later test than the one the
    server started in (pytest's PYTEST_CURRENT_TEST differs then: it once sent
    every node after the first test to exec) and the node really runs."""
    p = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "lockstep:=false"],
                    log=tmp_path / "out.log")
    server = node_forks().env
    assert isinstance(p, ForkedProcess), sorted(
        k for k in (set(ros_env) | set(server)) - set(node_forks().RUNTIME_ENV)
        if ros_env.get(k) != server.get(k))   # what made it exec
    assert procs.wait_output(p, "[trajectory_node]: "), procs.output(p)
    rc, out = procs.stop(p)
    assert rc == 0, out


def test_an_environment_read_at_import_execs(procs, ros_env, tmp_path):
    """NUMBA_DISABLE_JIT is read when numba is imported: a node given it is
    exec'd, as the server's imports could not have seen it."""
    env = {**ros_env, "NUMBA_DISABLE_JIT": "1"}
    p = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "lockstep:=false"],
                    env=env, log=tmp_path / "out.log")
    assert isinstance(p, subprocess.Popen)
    assert procs.wait_output(p, "[trajectory_node]: "), procs.output(p)
    rc, out = procs.stop(p)
    assert rc == 0, out
