"""`rov-bringup vehicle --driver ardusub --connect URL --controller robust_ptnftsmc --arm`
flies the vehicle_helix against the ArduSub double (run as its standalone script), the
tracking measured on the double's truth; and a kill -9 of every project process leaves all
motors at 1500 within a bound, through ArduSub's own failsafe."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import wait_for
from test_ardusub_link import free_udp_port

HERE = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent


def armed_stamp(bag) -> float:
    """The controller's arm stamp (the reference's t = 0) from /rov/armed."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Header

    from rov_bringup.bag.reader import BagReader
    with BagReader(bag) as r:
        for _t, _l, _p, data in r.messages(["/rov/armed"]):
            m = deserialize_message(data, Header)
            if m.frame_id == "armed":
                return m.stamp.sec + m.stamp.nanosec * 1e-9
    raise AssertionError("no armed message in the bag")


def last_command_stamp(bag) -> float:
    """The stamp of the last non-zero /rov/cmd_wrench: the controller's disarm (its zero
    wrench) comes a moment before the vehicle's, and the vehicle drifts in between."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message

    from rov_bringup.bag.reader import BagReader
    last = float("inf")
    with BagReader(bag) as r:
        for _t, _l, _p, data in r.messages(["/rov/cmd_wrench"]):
            m = deserialize_message(data, WrenchStamped)
            f, q = m.wrench.force, m.wrench.torque
            if any((f.x, f.y, f.z, q.x, q.y, q.z)):
                last = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    return last


def plan_tc(bag) -> float | None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from rov_bringup.bag.reader import BagReader
    with BagReader(bag) as r:
        for _t, _l, _p, data in r.messages(["/rov/controller/state"]):
            m = deserialize_message(data, JointState)
            if "plan.tc" in m.name:
                v = m.position[m.name.index("plan.tc")]
                if np.isfinite(v) and v > 0:
                    return float(v)
    return None


def truth_errors(truth_file, bag, tc_default=5.0):
    """(t - t_arm, |p - p_d|) on the double's truth while the vehicle is armed and the
    controller commands (up to its last non-zero wrench), p_d the vehicle_helix at
    t - t_arm; and the Tc (plan.tc when the controller planned one)."""
    from rov_bringup.experiment.spec import load_experiment
    from rov_control.reference import make_trajectory

    exp = load_experiment("vehicle_helix")
    traj = make_trajectory(exp["trajectory"], exp["trajectory_params"])
    t_arm = armed_stamp(bag)
    t_end = last_command_stamp(bag)
    tc = plan_tc(bag) or tc_default
    out = []
    for line in Path(truth_file).read_text().splitlines():
        r = json.loads(line)
        t = r["t"] - t_arm
        if t > 0 and r["armed"] and r["t"] <= t_end:
            out.append((t, float(np.linalg.norm(np.array(r["pos"])
                                                 - np.asarray(traj.sample(t).eta_d)[:3]))))
    return np.array(out), tc


def truth_rms_after_tc(truth_file, bag, tc_default=5.0):
    """RMS of |p - p_d| on the double's truth after the arm + Tc, over truth_errors' window."""
    e, tc = truth_errors(truth_file, bag, tc_default)
    after = e[e[:, 0] > tc, 1] if len(e) else np.array([])
    return (float(np.sqrt(np.mean(after ** 2))) if len(after) else float("nan")), len(after), tc


@pytest.mark.slow
@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_vehicle_helix_flown_through_the_ardusub_double_with_robust_ptnftsmc(procs, tmp_path):
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    dbl = procs.start([sys.executable, str(HERE / "ardusub_double.py"), "--connect",
                       f"udpout:127.0.0.1:{port}", "--truth", str(truth), "--initial-eta",
                       "2.0", "0.0", "1.0", "0.0", "0.0", "1.5707963267948966"],
                      log=tmp_path / "double.log", fork=False)
    out = tmp_path / "run"
    veh = procs.start([str(BIN / "rov-bringup"), "vehicle", "--driver", "ardusub", "--connect",
                       f"udpin:127.0.0.1:{port}", "--controller", "robust_ptnftsmc", "--arm",
                       "--duration", "40", "--out", str(out)], log=tmp_path / "vehicle.log",
                      fork=False)
    assert wait_for(lambda: veh.poll() is not None, 110.0)
    text = procs.output(veh)
    assert veh.returncode == 0, text
    assert "vehicle armed: armed in MANUAL" in text and "armed: armed at" in text, text
    assert "vehicle disarmed" in text, text
    procs.stop(dbl)
    from rov_bringup.bag.reader import BagReader
    with BagReader(out / "bag") as r:
        counts = {n: t.count for n, t in r.topics.items()}
    assert counts.get("/diagnostics", 0) > 10 and counts["/rov/odom"] > 500, counts
    rms, n, tc = truth_rms_after_tc(truth, out / "bag")
    print(f"vehicle_helix through the double, robust_ptnftsmc: RMS {rms * 100:.1f} cm on the "
          f"truth after Tc = {tc:.1f} s ({n} samples)")
    # the target: <= 3 cm RMS on the truth after Tc. Measured (benchmarks/bench_ardusub.py,
    # docs/ardusub.md) 0.04-0.09 cm in most runs at load 8-13 on this shared 2-core
    # machine, and 11 cm in one, an attitude oscillation after the controller was starved
    # of CPU (docs/ardusub.md): the reruns cover that
    errs, _ = truth_errors(truth, out / "bag")
    last = errs[errs[:, 0] > errs[-1, 0] - 8.0, 1]
    print(f"  last 8 s commanded: RMS {np.sqrt(np.mean(last ** 2)) * 100:.1f} cm")
    assert n > 500 and len(last) > 400 and rms <= 0.03, rms
    end = json.loads(truth.read_text().splitlines()[-1])
    assert end["pwm"] == [1500] * 8 and not end["armed"]        # stopped and disarmed at the end


def armed_commands(bag) -> np.ndarray:
    """The non-zero /rov/cmd_wrench wrenches stamped at or after the controller's arm."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message

    from rov_bringup.bag.reader import BagReader
    t_arm = armed_stamp(bag)
    out = []
    with BagReader(bag) as r:
        for _t, _l, _p, data in r.messages(["/rov/cmd_wrench"]):
            m = deserialize_message(data, WrenchStamped)
            f, q = m.wrench.force, m.wrench.torque
            tau = [f.x, f.y, f.z, q.x, q.y, q.z]
            if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 >= t_arm and any(tau):
                out.append(tau)
    return np.array(out)


@pytest.mark.slow
@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_vehicle_command_bounds_the_controller_by_the_mixers_range(procs, tmp_path):
    """A large error at the start (2 m and 90 deg off the helix's start): the vehicle
    command gives robust_ptnftsmc the pilot method's reachable box as its output bound
    (rov_bringup.graph.hardware.driver_output_bound), so every wrench it commands stays
    inside that box and ArduSub's mixer realises it within 5 % of each axis' reach
    (PilotInverse.realised, the mixer the double runs: test_ardusub_mixer.py). Bounded
    by the thrust envelope instead, the start-up wrenches of such an error came back
    38-47 % off.

    The plan is made one the box cannot hold (the experiment's current_bound of
    1 m/s: tc_min is inf, so the law runs at the experiment's Tc of 5 s), so that
    the start-up presses against the bound; a plan the box can hold stretches Tc
    and stays well inside it (0.16 of the box at most on this start)."""
    import yaml

    import rov_bringup
    from rov_ardusub import mixer
    from rov_description.thrusters import ThrusterModel
    from rov_description.vehicle import load_vehicle

    exp = yaml.safe_load((Path(rov_bringup.__file__).parent / "experiments"
                          / "vehicle_helix.yaml").read_text())
    exp.update(controller="robust_ptnftsmc", gains={"current_bound": 1.0})
    exp_file = tmp_path / "vehicle_helix_unholdable.yaml"
    exp_file.write_text(yaml.safe_dump(exp))
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    dbl = procs.start([sys.executable, str(HERE / "ardusub_double.py"), "--connect",
                       f"udpout:127.0.0.1:{port}", "--truth", str(truth), "--initial-eta",
                       "0.0", "0.0", "1.0", "0.0", "0.0", "0.0"],
                      log=tmp_path / "double.log", fork=False)
    out = tmp_path / "run"
    veh = procs.start([str(BIN / "rov-bringup"), "vehicle", str(exp_file), "--driver", "ardusub",
                       "--connect", f"udpin:127.0.0.1:{port}", "--controller", "robust_ptnftsmc",
                       "--arm", "--duration", "20", "--silence", "5", "--out", str(out)],
                      log=tmp_path / "vehicle.log", fork=False)
    assert wait_for(lambda: veh.poll() is not None, 100.0)
    text = procs.output(veh)
    assert veh.returncode == 0 and "armed: armed at" in text, text
    procs.stop(dbl)
    gains = yaml.safe_load((out / "params.yaml").read_text())[
        "controller_node"]["ros__parameters"]["robust_ptnftsmc"]
    assert gains["current_bound"] == 1.0, gains
    box = mixer.output_bound("bluerov2_heavy")
    assert gains["envelope"] == "box" and np.allclose(gains["tau_limit"], box), gains
    taus = armed_commands(out / "bag")
    assert len(taus) > 200, len(taus)
    assert np.all(np.abs(taus) <= box + 1e-6), np.abs(taus).max(axis=0)
    assert np.any(np.abs(taus) >= 0.99 * box), "the start-up never reached the bound"
    inv = mixer.PilotInverse(ThrusterModel(load_vehicle("bluerov2_heavy"),
                                           voltage=mixer.DRIVER_VOLTAGE))
    errs = np.array([inv.realised_error(t) for t in taus])
    print(f"large start-up error through the double: {len(taus)} commands, realised vs "
          f"commanded median {np.median(errs) * 100:.2f} %, max {errs.max() * 100:.2f} % "
          f"of the axis reach")
    assert errs.max() <= 0.05, errs.max()


def test_vehicle_output_bound_left_to_the_experiment_and_the_paper_laws():
    """driver_output_bound: an experiment that sets envelope/tau_limit keeps its own, a
    paper law (no box bound) and a run without our driver are left as they are."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.graph.hardware import driver_output_bound

    exp = with_overrides(load_experiment("vehicle_helix"), {"controller": "robust_ptnftsmc"})
    g = resolved_gains(exp)
    assert driver_output_bound(exp, g, "mavros")["envelope"] == "box"
    assert driver_output_bound(exp, g, None) == g
    own = {**exp, "gains": {**exp["gains"], "envelope": "thrusters"}}
    assert driver_output_bound(own, resolved_gains(own), "ardusub")["envelope"] == "thrusters"
    paper = load_experiment("vehicle_helix")
    assert driver_output_bound(paper, resolved_gains(paper), "ardusub") == resolved_gains(paper)


def test_on_a_vehicle_the_plan_keeps_its_shipped_current_not_the_simulators():
    """vehicle_plan_gains: on a vehicle the plan's current and external wrench are the
    controller's defaults (the experiment's disturbance is the simulator's water, a
    still-water experiment would plan for none), unless the experiment sets them."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.graph.hardware import vehicle_plan_gains
    from rov_control.controllers import default_params

    d = default_params("robust_ptnftsmc")
    exp = with_overrides(load_experiment("vehicle_helix"), {
        "controller": "robust_ptnftsmc", "disturbance": {"current_ned": [0.0, 0.0, 0.0]}})
    g = resolved_gains(exp)
    assert g["current_bound"] == 0.0   # what the run alone would give
    v = vehicle_plan_gains(exp, g)
    assert v["current_bound"] == d["current_bound"] == 0.2
    assert v["plan_wrench_bound"] == d["plan_wrench_bound"]
    assert v["water_current"] == d["water_current"]
    waves = with_overrides(exp, {"disturbance": {"amplitude": [5.0, 0, 0, 0, 0, 0],
                                                 "frequency_hz": [0.125] * 6}})
    assert resolved_gains(waves)["wave_frequency"][0] == 0.125   # the simulator's waves
    assert vehicle_plan_gains(waves, resolved_gains(waves))["wave_frequency"] == \
        d["wave_frequency"]
    own = {**exp, "gains": {**exp["gains"], "current_bound": 0.4}}
    assert vehicle_plan_gains(own, resolved_gains(own))["current_bound"] == 0.4
    paper = load_experiment("vehicle_helix")
    assert vehicle_plan_gains(paper, resolved_gains(paper)) == resolved_gains(paper)


@pytest.mark.slow
@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_kill9_of_every_project_process_all_motors_1500_within_bound(procs, tmp_path):
    """rov-bringup, the two nodes and the driver killed at once with SIGKILL while the
    thrusters run: nothing of the project is left to stop them; ArduSub's pilot-input
    failsafe (3 s) disarms the vehicle and every motor is at 1500 within 3.5 s."""
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    dbl = procs.start([sys.executable, str(HERE / "ardusub_double.py"), "--connect",
                       f"udpout:127.0.0.1:{port}", "--truth", str(truth), "--initial-eta",
                       "0.0", "0.0", "1.0", "0.0", "0.0", "0.0"],
                      log=tmp_path / "double.log", fork=False)
    out = tmp_path / "run"
    veh = procs.start([str(BIN / "rov-bringup"), "vehicle", "--driver", "ardusub", "--connect",
                       f"udpin:127.0.0.1:{port}", "--controller", "robust_ptnftsmc", "--arm",
                       "--out", str(out)], log=tmp_path / "vehicle.log", fork=False)
    assert procs.wait_output(veh, "armed: armed at", 60.0), procs.output(veh)

    def running():
        rows = truth.read_text().splitlines()
        return rows and any(p != 1500 for p in json.loads(rows[-1])["pwm"])
    assert wait_for(running, 10.0)
    kids = subprocess.run(["pgrep", "-P", str(veh.pid)], capture_output=True, text=True).stdout
    pids = [int(x) for x in kids.split()] + [veh.pid]
    assert len(pids) >= 4, pids                  # rov-bringup, trajectory, controller, driver
    # frozen first, then killed: no handler of any of them runs (killed in turn, the
    # driver could get its parent-death SIGTERM first and stop the thrusters itself)
    t_kill = time.time()
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    for pid in pids:
        os.kill(pid, signal.SIGKILL)

    def stopped_at():
        for line in truth.read_text().splitlines():
            r = json.loads(line)
            if r["t"] > t_kill and all(p == 1500 for p in r["pwm"]):
                return r["t"]
        return None
    assert wait_for(lambda: stopped_at() is not None, 6.0)
    dt = stopped_at() - t_kill
    print(f"kill -9 of every project process -> all motors 1500 after {dt:.2f} s")
    assert dt < 3.5
    procs.stop(dbl)


@pytest.mark.slow
def test_vehicle_armed_only_once_the_controller_answers(procs, ros_env, tmp_path, monkeypatch):
    """A controller that takes 5 s more to start than the driver (a loaded machine:
    its imports and compiled kernels) does not fail the flight: the vehicle is armed
    once the controller answers the odometry and the references flow, not at the
    driver's first odometry (then no command came within the driver's 3 s of arming,
    and the driver failed safe: the run ended with exit 1)."""
    import io

    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.graph import hardware, processes

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)

    def slow_controller(name, module, params_file, env, log_dir):
        p = processes.start_node(name, module, params_file, env, log_dir)
        if name == "controller_node":
            os.kill(p.pid, signal.SIGSTOP)          # started, then held for 5 s
            threading.Timer(5.0, os.kill, (p.pid, signal.SIGCONT)).start()
        return p
    monkeypatch.setattr(hardware, "start_node", slow_controller)
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    dbl = procs.start([sys.executable, str(HERE / "ardusub_double.py"), "--connect",
                       f"udpout:127.0.0.1:{port}", "--truth", str(truth), "--initial-eta",
                       "2.0", "0.0", "1.0", "0.0", "0.0", "1.5707963267948966"],
                      log=tmp_path / "double.log", fork=False)
    exp = with_overrides(load_experiment("vehicle_helix"), {"controller": "robust_ptnftsmc"})
    out = io.StringIO()
    code = hardware.run_vehicle(exp, tmp_path / "run", arm=True, duration=25.0, silence=5.0,
                                stream=out, driver="ardusub", connect=f"udpin:127.0.0.1:{port}")
    text = out.getvalue()
    assert code == 0, text
    assert "waiting for the controller to answer the odometry" in text, text
    assert "vehicle armed: armed in MANUAL" in text and "armed: armed at" in text, text
    procs.stop(dbl)
    rows = [json.loads(line) for line in truth.read_text().splitlines()]
    assert any(r["armed"] and any(p != 1500 for p in r["pwm"]) for r in rows)   # it flew


@pytest.mark.parametrize("args, text", [
    (["--driver", "ardusub", "--connect", "bogus"], "--connect = 'bogus': must be udpin:HOST:PORT"),
    (["--driver", "ardusub", "--connect", "udpin:0.0.0.0:99999"], "the port must be in [1, 65535]"),
    (["--connect", "udpin:0.0.0.0:14550"], "--connect: only with --driver ardusub"),
])
def test_vehicle_driver_options_refused_in_one_line(tmp_path, args, text):
    r = subprocess.run([str(BIN / "rov-bringup"), "vehicle", *args, "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and text in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


@pytest.mark.slow
@pytest.mark.flaky(reruns=2)  # real time under load: tests/conftest.py, LOAD_SENSITIVE
def test_a_link_slowed_below_the_laws_loop_stops_the_thrusters_while_armed(procs, tmp_path):
    """The tether's link slows while robust_ptnftsmc drives: the odometry comes every
    0.25 s (4 Hz), slower than loop_max_period (0.125 s; at 5 Hz the law was measured
    pinning the thrusters at their limits, docs/controllers.md "Where the loop stops").
    The controller answers the zero wrench (counted loop_envelope, logged naming the
    gain) and every motor is at 1500 while the vehicle is still armed."""
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    dbl = procs.start([sys.executable, str(HERE / "ardusub_double.py"), "--connect",
                       f"udpout:127.0.0.1:{port}", "--truth", str(truth), "--initial-eta",
                       "0.0", "0.0", "1.0", "0.0", "0.0", "0.0", "--degrade-after-arm", "6",
                       "--degrade-interval", "0.25"], log=tmp_path / "double.log", fork=False)
    out = tmp_path / "run"
    veh = procs.start([str(BIN / "rov-bringup"), "vehicle", "--driver", "ardusub", "--connect",
                       f"udpin:127.0.0.1:{port}", "--controller", "robust_ptnftsmc", "--arm",
                       "--duration", "30", "--out", str(out)], log=tmp_path / "vehicle.log",
                      fork=False)
    assert procs.wait_output(veh, "armed: armed at", 60.0), procs.output(veh)
    assert procs.wait_output(dbl, "link degraded", 30.0), procs.output(dbl)
    t_slow = float(procs.output(dbl).split("link degraded")[1].split(" at ")[1].split()[0])
    rows = [json.loads(x) for x in truth.read_text().splitlines()]
    assert any(r["armed"] and any(p != 1500 for p in r["pwm"]) for r in rows
               if r["t"] < t_slow), "the thrusters never ran before the link slowed"

    def stopped_at():
        for line in truth.read_text().splitlines():
            r = json.loads(line)
            if r["t"] > t_slow and r["armed"] and all(p == 1500 for p in r["pwm"]):
                return r["t"]
        return None
    # the median of the last 5 periods moves after 3 slow samples (0.75 s at 4 Hz)
    assert wait_for(lambda: stopped_at() is not None, 15.0), procs.output(veh)
    dt = stopped_at() - t_slow
    assert wait_for(lambda: veh.poll() is not None, 60.0)
    print(f"odometry slowed to 4 Hz -> all motors 1500, armed, after {dt:.2f} s")
    assert dt < 4.0
    log = (out / "logs" / "controller_node.log").read_text()
    assert "rejected input (loop_envelope)" in log and "loop_max_period" in log, log[-2000:]
    stats = json.loads((out / "stats" / "controller_node.json").read_text())
    assert stats["rejected"]["loop_envelope"] > 20, stats
    # stopped from then on while armed: no motor moves again on the slow loop
    later = [json.loads(x) for x in truth.read_text().splitlines()]
    t_stop = stopped_at()
    assert all(all(p == 1500 for p in r["pwm"]) for r in later if r["t"] > t_stop + 0.5)
    procs.stop(dbl)
