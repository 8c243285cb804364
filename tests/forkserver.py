"""A fork server for the test suite's node processes, so that starting one costs a fork.

Started once per test process by ``conftest.NodeForks`` (``python
tests/forkserver.py``), it imports the four node modules and loads the
kernels of the shipped default experiment (``rov_bringup.graph.forkserver``'s own
warm-up), then forks a node process per request. A fresh node process costs
~0.85 s of CPU before it does anything (imports of rclpy, numpy, numba and the
project, measured with ``/usr/bin/time`` on a controller_node that exits on a
bad parameter); the suite starts ~80 of them on 2 cores. A fork costs ~10 ms.

Each child is made by ``rov_bringup.graph.forkserver._child``, the code that makes the
nodes of every ``rov-bringup run`` through the graph: its own session, stdout
and stderr to its log file, the request's environment, ``sys.argv`` as the
console script sets it, then the node module's ``main()``; it calls
``rclpy.init`` itself, so it has its own context and DDS participant. Nothing
of ROS is initialised here before a fork, and this process is single-threaded
when it forks (checked). The tests that are about the console scripts
themselves (they start, and stop on SIGINT; the README's ``ros2 run`` lines;
the colcon build) still exec them (``Procs.start(..., fork=False)``).

Protocol, one line each: the test process writes a JSON request ``{"id",
"module", "argv", "env", "log"}`` to stdin; this process answers ``ready``
once (after its imports), ``pid ID PID`` per fork, and ``exit PID CODE`` (as
``Popen.returncode``: -N for a signal) when a child ends. EOF on stdin: exit
(the children get SIGTERM from ``watch_parent``, as a run's nodes do when the
fork server goes).
"""
from __future__ import annotations

import json
import os
import select
import sys
import threading

#: console script name -> node module (src/*/setup.py)
NODE_SCRIPTS = {
    "controller_node": "rov_control.controller_node",
    "trajectory_node": "rov_control.trajectory_node",
    "allocator_node": "rov_control.allocator_node",
    "sim_node": "rov_sim.sim_node",
}


def serve() -> int:
    from rov_bringup.graph import forkserver as graph_forkserver
    from rov_description.ros_params import watch_parent

    watch_parent()  # ROV_PARENT_PID: the test process
    import importlib

    for m in NODE_SCRIPTS.values():
        importlib.import_module(m)
    graph_forkserver._try_warm(None)
    out = sys.stdout
    print("ready", file=out, flush=True)
    fd = sys.stdin.fileno()
    buf = b""
    children: dict[int, str] = {}
    while True:
        ready, _, _ = select.select([fd], [], [], 0.02)
        if ready:
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return 0
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                if not line.strip():
                    continue
                spec = json.loads(line)
                if threading.active_count() != 1:  # pragma: no cover - a module started one
                    print(f"error {spec['id']} {threading.active_count()} threads: fork unsafe",
                          file=out, flush=True)
                    continue
                sys.stdout.flush()
                sys.stderr.flush()
                pid = os.fork()
                if pid == 0:
                    graph_forkserver._child(spec)
                children[pid] = spec["id"]
                print(f"pid {spec['id']} {pid}", file=out, flush=True)
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            if children.pop(pid, None) is not None:
                print(f"exit {pid} {os.waitstatus_to_exitcode(status)}", file=out, flush=True)


if __name__ == "__main__":
    sys.exit(serve())
