"""``rov-bringup vehicle`` as a process on the real-vehicle path: a kill -9 or two
Ctrl-C leave no node and a finalised bag, a MAVROS-like driver (tests/mavros_driver.py)
is tracked through it and through the README's own ``ros2 run`` lines with no relay,
shim or parameter the README does not name, bad options are one line, the live view
goes with the run. The nodes' own failure paths are tests/test_vehicle_path.py."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from std_srvs.srv import SetBool

from conftest import call_service, wait_for
from test_nodes import BIN, driver  # noqa: F401 (fixture)
from rov_control.reference import make_trajectory
from rov_description import frames

HERE = Path(__file__).resolve().parent


# ---- 10. kill -9 of rov-bringup ---------------------------------------------------------------
def _node_pids(out_dir):
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            args = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if str(out_dir) in args and "rov_control" in args:
            pids.append(int(d.name))
    return pids


@pytest.mark.slow
def test_kill_9_of_rov_bringup_leaves_no_nodes_and_the_bag_is_finalised(procs, tmp_path):
    out = tmp_path / "runs" / "v1"
    p = procs.start([str(BIN / "rov-bringup"), "vehicle", "--out", str(out)])
    assert wait_for(lambda: len(_node_pids(out)) == 2, 20.0), p
    time.sleep(2.0)   # running (a kill during start-up: test_executors.py)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=10)
    assert wait_for(lambda: not _node_pids(out), 10.0), "nodes outlived rov-bringup"
    assert not (out / "bag" / "metadata.yaml").exists()
    # the next start next to it finalises it
    q = procs.start([str(BIN / "rov-bringup"), "vehicle", "--out", str(tmp_path / "runs" / "v2"),
                     "--duration", "1"])
    text, _ = q.communicate(timeout=60)
    assert q.returncode == 0, text
    assert "finalised the bag of an interrupted run" in text, text
    assert (out / "bag" / "metadata.yaml").is_file()


def test_two_sigints_finalise_the_vehicle_bag_and_exit_130(procs, tmp_path):
    """Two Ctrl-C 0.15 s apart: the second lands in the stop (disarm, nodes, bag) and
    must not abort it; the run exits 130 with its bag finalised and no node left."""
    out = tmp_path / "v"
    p = procs.start([str(BIN / "rov-bringup"), "vehicle", "--out", str(out)])
    assert wait_for(lambda: len(_node_pids(out)) == 2, 20.0), p
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    time.sleep(0.15)
    p.send_signal(signal.SIGINT)
    text, _ = p.communicate(timeout=60)
    assert p.returncode == 130, text
    assert "terminate called" not in text and "Traceback" not in text, text
    assert (out / "bag" / "metadata.yaml").is_file(), text
    assert wait_for(lambda: not _node_pids(out), 10.0), "nodes outlived rov-bringup"


# ---- the driver test -------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_mavros_like_driver_is_tracked_through_rov_bringup_vehicle(procs, tmp_path):
    """README's command with a MAVROS-like driver: commands within 5 s of arming,
    finite, inside the envelope, tracking error bounded, zero within the timeout
    after the driver goes silent; the bag holds every topic."""
    from rov_bringup.bag.reader import BagReader

    log = tmp_path / "driver.jsonl"
    out = tmp_path / "run"
    # silent 5 s after the first command, however long the start took (a loaded CI
    # machine's graph had not armed before a driver silent 8 s after its own start)
    drv = procs.start([sys.executable, str(HERE / "mavros_driver.py"), "--log", str(log),
                       "--silent-after-command", "5", "--run-for", "60"])
    veh = procs.start([str(BIN / "rov-bringup"), "vehicle", "--arm", "--out", str(out),
                       "--silence", "1.5"])
    text, _ = veh.communicate(timeout=90)
    procs.stop(drv)
    assert veh.returncode == 0, text
    assert "armed: armed at" in text and "driver went silent" in text, text
    armed_at = float(text.split("armed: armed at ")[1].split(" s")[0])
    ev = [json.loads(line) for line in log.read_text().splitlines()]
    cmds = [e for e in ev if e["ev"] == "cmd"]
    silent = next(e["t"] for e in ev if e["ev"] == "silent")
    nonzero = [e for e in cmds if any(e["tau"])]
    assert nonzero, "no command flowed"
    first = nonzero[0]["t"] - armed_at
    print(f"first non-zero command {first:.3f} s after arming")
    assert first < 5.0
    assert all(e["t"] >= armed_at for e in nonzero), "a non-zero command before arming"
    assert {e["frame"] for e in cmds} == {"base_link"}
    taus = np.array([e["tau"] for e in cmds])
    assert np.all(np.isfinite(taus))
    tau_frd = np.array([frames.wrench_to_frd(t, "flu") for t in taus])
    _assert_inside_the_thrust_envelope(tau_frd)
    after = [e for e in cmds if e["t"] > silent]
    zero_t = next(e["t"] for e in after if not any(e["tau"]))
    print(f"zero {zero_t - silent:.3f} s after the driver went silent (timeout 0.5 s)")
    assert zero_t - silent < 0.5 + 0.5
    assert not any(any(e["tau"]) for e in after if e["t"] > zero_t)
    with BagReader(out / "bag") as r:
        counts = {n: t.count for n, t in r.topics.items()}
        assert all(counts[t] > 0 for t in ("/rov/odom", "/rov/reference", "/rov/cmd_wrench",
                                           "/rov/controller/state", "/rov/armed")), counts
    # tracking: position error of the controller state in the last 4 s before silence
    errs = _state_errors(out / "bag")
    print(f"tracking: max |e_pos| over the last 4 s armed {errs:.3f} m")
    assert errs < 1.0


def _state_errors(bag):
    """The largest ||e_xyz|| of the controller state (its recorded 'e.x', 'e.y',
    'e.z') over the last 4 s of the bag, read by the analysis' loader."""
    from rov_bringup.analysis.load import load_run
    run = load_run(bag)
    e = np.linalg.norm([run.state[f"e.{d}"] for d in "xyz"], axis=0)
    return float(e[run.t_state > run.t_state[-1] - 4.0].max())


def _readme_real_vehicle_commands():
    """The README's real-vehicle `ros2 run` lines (after 'Beside the driver')."""
    text = (HERE.parent / "README.md").read_text()
    part = text[text.index("Beside the"):]
    lines = [ln.strip() for ln in part.splitlines() if ln.strip().startswith("ros2 run")][:2]
    assert len(lines) == 2 and all("lockstep:=false" in ln for ln in lines), lines
    return [ln.split()[3:] for ln in lines]   # [exe, --ros-args, ...]


@pytest.mark.slow
@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_readme_ros2_run_commands_track_a_mavros_like_driver(procs, tmp_path, driver):
    """The README's commands verbatim (console scripts for `ros2 run <pkg>`, a
    SetBool client for `ros2 service call`) beside the MAVROS-like driver."""
    log = tmp_path / "driver.jsonl"
    # the fixture is only the arm service's client here: its idle /rov/odom publisher
    # beside the MAVROS-like driver's would be a second one, which the controller refuses
    driver.node.destroy_publisher(driver.pub_odom)
    nodes = [procs.start([str(BIN / cmd[0]), *cmd[1:]], fork=False)  # the scripts themselves
             for cmd in _readme_real_vehicle_commands()]
    drv = procs.start([sys.executable, str(HERE / "mavros_driver.py"), "--log", str(log),
                       "--run-for", "60", "--silent-after-command", "4",
                       "--initial-eta", "10.3", "5.2", "0.2", "0.0", "0.0", "1.4"])
    c = driver.node.create_client(SetBool, "/controller_node/arm")
    assert c.wait_for_service(timeout_sec=20.0)
    r = None
    for _ in range(100):
        r = call_service(c, SetBool.Request(data=True), 10.0)
        if r.success:
            break
        time.sleep(0.1)
    assert r.success, r.message
    t_arm = time.time()
    drv.wait(timeout=70)
    ev = [json.loads(line) for line in log.read_text().splitlines()]
    cmds = [e for e in ev if e["ev"] == "cmd"]
    silent = next(e["t"] for e in ev if e["ev"] == "silent")
    nonzero = [e for e in cmds if any(e["tau"])]
    assert nonzero and nonzero[0]["t"] - t_arm < 5.0
    tau = np.array([frames.wrench_to_frd(np.array(e["tau"]), "flu") for e in cmds])
    assert np.all(np.isfinite(tau))
    _assert_inside_the_thrust_envelope(tau)
    # tracking: the true position against the helix at the driver's last armed second
    odo = [e for e in ev if e["ev"] == "odom" and silent - 1.0 < e["t"] <= silent]
    helix = make_trajectory("helix")
    err = max(np.linalg.norm(np.array(e["eta"][:3]) - helix.sample(e["t"] - t_arm).eta_d[:3])
              for e in odo)
    print(f"README commands: |e_pos| over the last armed second {err:.3f} m")
    assert err < 1.0
    zero = next(e["t"] for e in cmds if e["t"] > silent and not any(e["tau"]))
    assert zero - silent < 1.0
    for p in nodes:
        rc, out = procs.stop(p)
        assert rc == 0, out


@pytest.mark.parametrize("args, words", [
    (["--duration", "-1"], ["--duration", ">= 0"]),
    (["--duration", "nan"], ["--duration = nan", "finite"]),   # ran without a limit
    (["--silence", "0"], ["--silence", "> 0"]),
    (["--silence", "nan"], ["--silence = nan", "> 0"]),
    (["no_such_experiment"], ["no_such_experiment"]),
])
def test_vehicle_command_refuses_bad_input_in_one_line(args, words, tmp_path):
    r = subprocess.run([str(BIN / "rov-bringup"), "vehicle", *args, "--out",
                        str(tmp_path / "x")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("rov-bringup: error:"), r.stderr
    for w in words:
        assert w in line, line
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_vehicle_command_with_a_live_view(procs, tmp_path):
    """--foxglove: the bridge serves the driver's graph while the run lasts, and goes with it."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = procs.start([str(BIN / "rov-bringup"), "vehicle", "--duration", "1.5", "--out",
                     str(tmp_path / "v"), "--foxglove", str(port)])
    out, _ = p.communicate(timeout=90)
    assert p.returncode == 0, out
    assert "foxglove bridge listening on" in out and "[vehicle] stopped: duration 1.5 s" in out, out
    with socket.socket() as s:   # the bridge is gone with the run
        assert s.connect_ex(("127.0.0.1", port)) != 0


def _assert_inside_the_thrust_envelope(taus):
    """Every command is a wrench the eight thrusters can give: some forces within
    their limits realise it (the allocation reproduces it, to 1 mN: a command on
    the envelope's boundary is re-allocated with a residual of ~1e-5 N)."""
    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    model = ThrusterModel(load_vehicle("bluerov2_heavy"))
    for tau in taus:
        f = model.alloc(tau)
        assert np.all(f >= model.f_min - 1e-9) and np.all(f <= model.f_max + 1e-9)
        np.testing.assert_allclose(model.B @ f, tau, rtol=0, atol=1e-3)
