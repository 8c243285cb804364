"""rov-analyze on runs with thrusters: the actuator figures from a
short batch-engine bag, checked against counts made here from the bag's own
messages (rclpy's deserialisation, not the analysis' decoder) and the model."""
from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rov_bringup.analysis import synth
from rov_bringup.analysis.actuators import SAT_TOL_N, saturation
from rov_bringup.analysis.load import load_run
from rov_bringup.analysis.metrics import Settings, run_metrics
from rov_bringup.analysis.report import analyse

VOLTAGE = 14.0        # between the cited 12 and 16 V points: limits from the curve, not 50/40 N
PERIOD = 0.02


def _batch_run(run_dir, **over):
    from rov_bringup.batch.run import _run_one
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import load_experiment, with_overrides

    base = {"duration": 2.0, "control_period": PERIOD, "trajectory": "helix",
            "initial_state": [6.0, 5.5, 0.5, 0, 0, 1.8],
            "actuators": {"kind": "thrusters", "voltage": VOLTAGE},
            "sensing": {"enabled": True, "rate_hz": 50.0, "latency": 0.02}}
    base.update(over)
    exp = with_overrides(load_experiment("paper_base"), base)
    res = _run_one(run_dir.name, exp, resolved_gains(exp), run_dir, "T")
    assert res.ok, res.message
    return res.bag_dir


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return _batch_run(tmp_path_factory.mktemp("thr") / "helix")


@pytest.fixture(scope="module")
def run(bag):
    return load_run(bag)


@pytest.fixture(scope="module")
def metrics(run):
    return run_metrics(run, Settings())


@pytest.fixture(scope="module")
def model():
    from rov_description import load_vehicle
    from rov_description.thrusters import ThrusterModel

    return ThrusterModel(load_vehicle("bluerov2_heavy"), voltage=VOLTAGE)


def _messages(bag, topic, msg_type):
    from rclpy.serialization import deserialize_message

    from rov_bringup.bag import BagReader

    r = BagReader(str(bag))
    try:
        return [deserialize_message(d, msg_type) for t, _, _, d in r.messages(topics=[topic])]
    finally:
        r.close()


def test_run_with_thrusters_has_the_actuator_figures(run, metrics, model):
    act = run.actuation
    assert act is not None and act.kind == "thrusters" and act.has_thrusters
    assert act.names == tuple(model.names)
    assert act.config["voltage"] == VOLTAGE
    n_steps = round(2.0 / PERIOD)
    assert act.t_thr.size == n_steps and act.t_applied.size == n_steps
    a = metrics["actuators"]
    assert a["kind"] == "thrusters" and a["voltage_V"] == VOLTAGE and a["notes"] == []
    # the limits of the run's voltage (interpolated on the curve), not the 16 V ones
    assert a["f_max_N"] == pytest.approx(model.curve.f_max(VOLTAGE)) and a["f_max_N"] < 50.0
    assert a["f_min_N"] == pytest.approx(model.curve.f_min(VOLTAGE)) and a["f_min_N"] > -40.0
    for name in act.names:
        th = a["thrusters"][name]
        assert th["peak_N"] <= max(a["f_max_N"], -a["f_min_N"]) + 1e-9
        assert 0.0 <= th["rms_N"] <= th["peak_N"]
        assert 0.0 <= th["saturated_share"] <= 1.0
        assert th["at_max_share"] + th["at_min_share"] == pytest.approx(th["saturated_share"])
    ref = a["reference"]
    assert ref["samples"] == run.t_ref.size and ref["basis"].startswith("analytic")
    assert 0.0 <= ref["beyond_envelope_share"] <= 1.0


def test_saturation_time_equals_a_count_made_from_the_messages(bag, metrics, model):
    """Per thruster: the number of /rov/thrusters messages whose allocated force
    (position[]) is at f_min or f_max of 14 V, times the control period."""
    from sensor_msgs.msg import JointState

    msgs = _messages(bag, "/rov/thrusters", JointState)
    assert len(msgs) == round(2.0 / PERIOD)
    hi, lo = model.curve.f_max(VOLTAGE), model.curve.f_min(VOLTAGE)
    a = metrics["actuators"]
    total_sat = 0
    for j, name in enumerate(msgs[0].name):
        count = sum(1 for m in msgs if abs(m.position[j] - hi) <= SAT_TOL_N
                    or abs(m.position[j] - lo) <= SAT_TOL_N)
        total_sat += count
        assert a["thrusters"][name]["saturated_s"] == pytest.approx(count * PERIOD, abs=1e-9), name
        assert a["thrusters"][name]["saturated_share"] == pytest.approx(count / len(msgs),
                                                                        abs=1e-9), name
    assert total_sat > 0, "the run is meant to saturate (initial error of 0.5-1.8 m/rad)"


def test_saturation_count_does_not_depend_on_the_tolerance(run, model):
    """The allocation puts a saturated thruster exactly on its limit: 1e-9 N
    and 1e-2 N count the same samples."""
    act = run.actuation
    a = saturation(act.t_thr, act.f_alloc, model.f_min, model.f_max, tol=1e-9)
    b = saturation(act.t_thr, act.f_alloc, model.f_min, model.f_max, tol=1e-2)
    assert a["any"].sum() > 0
    np.testing.assert_array_equal(a["any"], b["any"])


def test_B_effort_equals_the_applied_wrench(bag, run, metrics, model):
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    thr = _messages(bag, "/rov/thrusters", JointState)
    app = _messages(bag, "/rov/applied_wrench", WrenchStamped)
    assert len(thr) == len(app)
    for mt, ma in zip(thr, app):
        assert mt.header.stamp == ma.header.stamp
        w = ma.wrench
        tau = np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
        np.testing.assert_allclose(model.B @ np.array(mt.effort), tau, rtol=0, atol=1e-9)
    assert metrics["actuators"]["b_effort_residual"] <= 1e-9
    act = run.actuation
    np.testing.assert_allclose(act.f_real @ model.B.T, act.tau_applied, rtol=0, atol=1e-9)


def test_wrench_gap_is_applied_minus_commanded(run, metrics):
    act = run.actuation
    k = np.searchsorted(run.t_tau, act.t_applied)
    gap = act.tau_applied - run.tau[k]
    g = metrics["actuators"]["wrench_gap"]
    assert g["samples"] == act.t_applied.size
    for i, ax in enumerate("XYZKMN"):
        assert g["rms"][ax] == pytest.approx(math.sqrt(np.mean(gap[:, i] ** 2)), rel=1e-12)
    assert g["rms"]["Y"] > 1.0      # the controller asks for more than the thrusters give


def test_power_is_the_curves_model(run, metrics, model):
    """Zero thrust: zero power (the model has no idle draw); otherwise the sum
    over thrusters of 1.1 |f|^1.5 per period, averaged over the run."""
    assert model.power(0.0) == 0.0
    assert np.all(model.power(np.zeros(8)) == 0.0)
    act = run.actuation
    p_total = (1.1 * np.abs(act.f_real) ** 1.5).sum(axis=1)
    pw = metrics["actuators"]["power"]
    assert pw["mean_W"] == pytest.approx(p_total.mean(), rel=1e-12)
    assert pw["peak_W"] == pytest.approx(p_total.max(), rel=1e-12)
    assert pw["energy_J"] == pytest.approx(p_total.sum() * PERIOD, rel=1e-12)
    still = dataclasses.replace(run, actuation=dataclasses.replace(
        act, f_real=np.zeros_like(act.f_real), f_alloc=np.zeros_like(act.f_alloc)))
    a0 = run_metrics(still, Settings())["actuators"]
    assert a0["power"]["mean_W"] == 0.0 and a0["power"]["peak_W"] == 0.0
    assert a0["any_saturated_s"] == 0.0
    assert all(v["mean_power_W"] == 0.0 for v in a0["thrusters"].values())


def _with_reference(run, t, eta, deta, ddeta):
    return dataclasses.replace(run, t_ref=t, ref_eta_d=eta, ref_eta_d_dot=deta,
                               ref_eta_d_ddot=ddeta)


def _straight_line(u, duration=4.0, dt=0.05):
    """Surge at u m/s, level, heading 0.4 rad: needs X = 13.7 u + 141 u^2 and
    nothing else but the restoring force (tests/test_model.py, by hand)."""
    t = np.arange(0.0, duration, dt)
    eta = np.zeros((t.size, 6))
    eta[:, 0], eta[:, 1], eta[:, 5] = u * math.cos(0.4) * t, u * math.sin(0.4) * t, 0.4
    deta = np.zeros_like(eta)
    deta[:, 0], deta[:, 1] = u * math.cos(0.4), u * math.sin(0.4)
    return t, eta, deta, np.zeros_like(eta)


def test_reference_feasibility_share_of_a_feasible_and_an_infeasible_reference(run, model):
    """A straight line at 0.5 m/s needs 40.1 N of surge (feasible: 0 %); at
    1.2 m/s 219 N, beyond the thrusters' surge reach at 14 V (100 %); with
    the reference's finite differences the same (no accelerations recorded)."""
    reach = -model.max_scale([-1, 0, 0, 0, 0, 0]), model.max_scale([1, 0, 0, 0, 0, 0])
    assert 13.7 * 0.5 + 141 * 0.25 < reach[1] < 13.7 * 1.2 + 141 * 1.44
    for u, share in ((0.5, 0.0), (1.2, 1.0)):
        t, eta, deta, dd = _straight_line(u)
        for r in (_with_reference(run, t, eta, deta, dd),
                  _with_reference(run, t, eta, deta, np.full_like(dd, np.nan))):
            ref = run_metrics(r, Settings())["actuators"]["reference"]
            assert ref["beyond_envelope_share"] == share, (u, ref["basis"])
            assert ref["peak"]["X"] == pytest.approx(13.7 * u + 141 * u * u, rel=1e-9)


def test_reference_feasibility_of_eq36_matches_the_linear_program(run, model):
    """Eq. (36) over the paper's 60 s (every 0.1 s): the share of time beyond
    the envelope equals the share by the exact linear program (max_scale < 1)
    at 14 V; and at 16 V it is the issue's 22 % (21.75 % at 0.01 s,
    benchmarks/bench_reference_feasibility.py)."""
    from rov_description.model import reference_wrench
    from rov_control.reference import make_trajectory

    tr = make_trajectory("spiral36")
    t = np.arange(0.0, 60.0, 0.1)
    S = [tr.sample(x) for x in t]
    eta, deta, dd = (np.array([getattr(s, k) for s in S]) for k in ("eta_d", "eta_d_dot",
                                                                      "eta_d_ddot"))
    ref = run_metrics(_with_reference(run, t, eta, deta, dd), Settings())["actuators"]["reference"]
    tau = reference_wrench(_veh(), eta, deta, dd)
    lp = np.array([model.max_scale(x) < 1.0 - 1e-9 for x in tau])
    assert ref["beyond_envelope_share"] == pytest.approx(lp.mean(), abs=1e-12)
    run16 = dataclasses.replace(run, actuation=dataclasses.replace(
        run.actuation, config={**run.actuation.config, "voltage": 16.0}))
    r16 = run_metrics(_with_reference(run16, t, eta, deta, dd), Settings())["actuators"]
    assert r16["f_max_N"] == 50.0 and r16["f_min_N"] == -40.0
    assert r16["reference"]["beyond_envelope_share"] == pytest.approx(0.2175, abs=0.01)
    # the 148 N sway and 156 N heave (147.9 / 156.2 on the bench's 0.01 s grid;
    # this 0.1 s grid can only miss a little of a peak)
    assert 147.0 < r16["reference"]["peak"]["Y"] <= 147.95
    assert 155.7 < r16["reference"]["peak"]["Z"] <= 156.25
    # weaker thrusters at 14 V: beyond more often
    assert ref["beyond_envelope_share"] > r16["reference"]["beyond_envelope_share"] + 0.1


def test_voltage_0_in_the_record_means_the_vehicle_files(run):
    """actuators.voltage 0 (the schema's default) = the vehicle file's 16 V."""
    r0 = dataclasses.replace(run, actuation=dataclasses.replace(
        run.actuation, config={**run.actuation.config, "voltage": 0.0}))
    a = run_metrics(r0, Settings())["actuators"]
    assert a["voltage_V"] == 16.0 and a["f_max_N"] == 50.0 and a["f_min_N"] == -40.0
    assert a["notes"] == []


def _veh():
    from rov_description import load_vehicle

    return load_vehicle("bluerov2_heavy")


def test_report_has_an_actuators_section_and_units(bag, tmp_path):
    a = analyse([bag], tmp_path / "out", figures=False)
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Actuators" in md and "reference beyond the envelope" in md
    assert "| t1 |" in md and "**actuators.power**" in md
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    act = doc["runs"][0]["metrics"]["actuators"]
    assert act["thrusters"]["t1"]["saturated_s"] == a.metrics[id(a.runs[0])]["actuators"][
        "thrusters"]["t1"]["saturated_s"]
    rows = (tmp_path / "out" / "metrics.csv").read_text().splitlines()
    unit = {r.split(",")[4]: r.split(",")[6] for r in rows[1:]}
    assert unit["actuators.thrusters.t1.saturated_s"] == "s"
    assert unit["actuators.thrusters.t1.saturated_share"] == "1"
    assert unit["actuators.power.mean_W"] == "W"
    assert unit["actuators.wrench_gap.rms.K"] == "N m"
    assert unit["actuators.reference.beyond_envelope_share"] == "1"


def test_runs_without_actuators_are_unchanged_and_need_no_numba(tmp_path):
    """A bag without the actuator topics: no 'actuators' key, no Actuators
    section, and neither numba nor the thruster model is imported."""
    t = np.arange(0.0, 1.0, 0.01)
    eta_d = synth.spiral36(t)
    synth.write_run_bag(tmp_path / "ideal", t, eta_d + 0.01, eta_d, np.zeros((t.size, 6)),
                        None, synth.run_record("ideal"))
    code = (
        "import sys\n"
        "from rov_bringup.analysis.report import analyse\n"
        f"a = analyse([{str(tmp_path / 'ideal')!r}], {str(tmp_path / 'out')!r}, figures=False)\n"
        "m = a.metrics[id(a.runs[0])]\n"
        "assert a.runs[0].actuation is None and 'actuators' not in m, m.keys()\n"
        f"md = open({str(tmp_path / 'out' / 'report.md')!r}).read()\n"
        "assert '## Actuators' not in md and 'actuators.' not in md\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] == 'numba'\n"
        "             or k == 'rov_description.thrusters')\n"
        "print(bad[:3]); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_box_run_gets_the_wrench_gap_only(tmp_path):
    """actuators.kind box records /rov/applied_wrench but no thrusters: the
    gap is there (applied = clip of the command), the thruster figures not."""
    bag = _batch_run(tmp_path / "box", duration=0.3, actuators={"kind": "box"})
    run = load_run(bag)
    assert run.actuation is not None and not run.actuation.has_thrusters
    a = run_metrics(run, Settings())["actuators"]
    assert a["kind"] == "box" and "thrusters" not in a and a["wrench_gap"]["samples"] > 0
    assert a["voltage_V"] is None and a["time_constant_s"] is None
    from rov_description import load_vehicle

    tmax = load_vehicle("bluerov2_heavy").tau_max
    act = run.actuation
    np.testing.assert_allclose(act.tau_applied, np.clip(act.tau_cmd, -tmax, tmax), atol=1e-12)


def test_errors_of_a_run_with_sensing_are_measured_on_the_ground_truth(tmp_path):
    """The odometry of a run with a sensing model carries noise and latency; the
    simulator records its exact state beside it (/rov/ground_truth), and the
    errors are measured on that: equal to truth - reference at every stamp, and
    different from odometry - reference by the noise."""
    import subprocess
    import sys

    from rov_bringup.analysis.load import load_run
    from rov_bringup.bag.reader import BagReader, deserialize

    out = tmp_path / "r"
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "realistic",
                        "--duration", "1.0", "--engine", "batch", "--out", str(out)],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    run = load_run(out / "bag")
    assert run.e_source["x"] == "ground truth - reference"
    b = BagReader(out / "bag")

    def pos(topic):
        return np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                         for m in (deserialize(b.topics[topic].type, d)
                                   for _, _, _, d in b.messages([topic]))])

    ref = np.array([deserialize(b.topics["/rov/reference"].type, d).points[0].positions[:3]
                    for _, _, _, d in b.messages(["/rov/reference"])])[:51]
    truth, odom = pos("/rov/ground_truth"), pos("/rov/odom")
    np.testing.assert_allclose(run.e[:, :3], truth - ref, atol=1e-12)
    assert np.std((odom - truth)[:, 0]) > 0.005   # the sensor's 2 cm noise is not in the errors
