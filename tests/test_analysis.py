"""rov-analyze on bags written through the project's recorder (BagWriter,
rclpy serialisation): known answers, frames, bad bags in a batch, figures and
the report."""
from __future__ import annotations

import json
import math
import shutil
import struct

import numpy as np
import pytest

from rov_description import frames

from rov_bringup.analysis import synth
from rov_bringup.analysis.cli import main as cli_main
from rov_bringup.analysis.load import SkipBag, find_bags, load_many, load_run
from rov_bringup.analysis.metrics import DOFS, Settings, run_metrics
from rov_bringup.analysis.report import analyse

DT = 0.001


def _decay_run(duration=8.0, dt=DT):
    """Exponential decays with a different known time constant per DOF."""
    t = np.arange(0.0, duration, dt)
    T = np.array([0.5, 0.8, 1.0, 0.6, 0.7, 0.4])
    e0 = np.array([3.0, -2.0, 1.5, 0.8, -0.6, 0.5])
    eta_d = synth.spiral36(t)
    e = e0[None, :] * np.exp(-t[:, None] / T[None, :])
    return t, T, e0, eta_d, e


def test_exponential_decay_known_settling_time_and_iae(tmp_path):
    t, T, e0, eta_d, e = _decay_run()
    tau = np.zeros((t.size, 6))
    synth.write_run_bag(tmp_path / "decay", t, eta_d + e, eta_d, tau, None,
                        synth.run_record("decay", tc=2.0))
    run = load_run(tmp_path / "decay")
    assert run.t.size == t.size and run.label == "decay" and run.tc == 2.0
    m = run_metrics(run, Settings())
    for i, d in enumerate(DOFS):
        expected = T[i] * math.log(abs(e0[i]) / 0.05)       # |e| = band
        assert expected - 1e-9 <= m["convergence_s"][d] <= expected + DT + 1e-9, d
        assert m["iae"][d] == pytest.approx(abs(e0[i]) * T[i] * (1 - math.exp(-t[-1] / T[i])),
                                            rel=1e-4)
        assert m["convergence_over_tc"][d] == pytest.approx(m["convergence_s"][d] / 2.0)
    slowest = max(T[i] * math.log(abs(e0[i]) / 0.05) for i in range(6))
    assert m["convergence_s"]["all"] == pytest.approx(slowest, abs=2 * DT)
    # the geodesic attitude error, computed sample by sample with rov_description
    geo = np.array([frames.quat_angle_between(frames.euler_to_quat(*(eta_d[k, 3:] + e[k, 3:])),
                                              frames.euler_to_quat(*eta_d[k, 3:]))
                    for k in range(t.size)])
    last_out = np.flatnonzero(geo > 0.05)[-1]
    assert m["convergence_s"]["attitude"] == pytest.approx(t[last_out + 1], abs=1e-9)
    # a wider band, an earlier convergence
    m2 = run_metrics(run, Settings(band_pos=0.5, band_att=0.5))
    assert m2["convergence_s"]["x"] == pytest.approx(T[0] * math.log(3.0 / 0.5), abs=2 * DT)


def test_square_wave_chattering_after_convergence(tmp_path):
    t = np.arange(0.0, 6.0, DT)
    eta_d = synth.spiral36(t)
    e = np.zeros((t.size, 6))
    e[:, 0] = np.where(t < 1.0, 1.0 - t, 0.0)               # x converges at 0.95 s
    A, f0 = 3.0, 50.0
    tau = np.zeros((t.size, 6))
    tau[:, 0] = 40.0 + A * np.sign(np.sin(2 * np.pi * f0 * t + 0.1))
    tau[:, 1] = 10.0 * np.sin(2 * np.pi * 0.2 * t)           # smooth: no chattering
    synth.write_run_bag(tmp_path / "sq", t, eta_d + e, eta_d, tau, None, synth.run_record("sq"))
    m = run_metrics(load_run(tmp_path / "sq"), Settings())
    ch = m["chattering"]
    assert ch["from_s"] == pytest.approx(0.951, abs=2 * DT)
    assert ch["tv_per_s"]["X"] == pytest.approx(4 * A * f0, rel=0.01)
    assert ch["hf_share"]["X"] > 0.999
    assert ch["hf_rms"]["X"] == pytest.approx(A, rel=0.02)
    assert ch["hf_share"]["Y"] < 1e-6
    assert ch["tv_per_s"]["Y"] == pytest.approx(4 * 10.0 * 0.2, rel=0.05)   # 4 A f of a sine
    assert ch["tv_per_s"]["Z"] == 0.0


def test_constant_force_known_energy_and_peak(tmp_path):
    n = 3000
    t = np.arange(n) * DT
    eta_d = synth.spiral36(t)
    tau = np.zeros((n, 6))
    tau[:, 2] = -25.0
    tau[:, 4] = 4.0
    tau[1234, 4] = 9.0
    synth.write_run_bag(tmp_path / "const", t, eta_d, eta_d, tau, None, synth.run_record("const"))
    m = run_metrics(load_run(tmp_path / "const"), Settings())
    # zero-order hold: each command held one period
    assert m["control_energy"]["force"] == pytest.approx(25.0**2 * n * DT, rel=1e-9)
    assert m["control_energy"]["moment"] == pytest.approx((4.0**2 * (n - 1) + 81.0) * DT, rel=1e-9)
    assert m["peak_tau"]["M"]["value"] == 9.0
    assert m["peak_tau"]["M"]["t"] == pytest.approx(1.234)
    assert m["peak_tau"]["Z"]["value"] == 25.0


def test_controller_state_error_is_used_for_the_angles(tmp_path):
    """The controller's unwrapped error (e.roll = -10 rad at t = 0) is taken
    over odometry, which only knows the angle modulo 2 pi."""
    t = np.arange(0.0, 2.0, 0.01)
    eta_d = synth.spiral36(t)
    e = np.zeros((t.size, 6))
    e[:, 3] = -10.0 * np.exp(-t / 0.2)
    eta = eta_d + e
    state = {"e.roll": e[:, 3], "e.x": e[:, 0], "saturated": (t < 0.5).astype(float),
             "rejected": np.where(t > 1.0, 3.0, 0.0)}
    synth.write_run_bag(tmp_path / "with", t, eta, eta_d, np.zeros((t.size, 6)), state,
                        synth.run_record("with"))
    synth.write_run_bag(tmp_path / "without", t, eta, eta_d, np.zeros((t.size, 6)), None,
                        synth.run_record("without"))
    a = load_run(tmp_path / "with")
    b = load_run(tmp_path / "without")
    assert a.e[0, 3] == pytest.approx(-10.0)
    assert "controller state" in a.e_source["roll"]
    # odometry alone: the 2 pi branch nearest the reference
    assert b.e[0, 3] == pytest.approx(-10.0 + 4 * math.pi, abs=1e-6)
    assert "odometry" in b.e_source["roll"]
    assert any("controller/state" in w for w in b.warnings)
    late = a.t > 1.0
    assert np.allclose(a.e[late, 3], b.e[late, 3], atol=1e-6)
    ma = run_metrics(a, Settings())
    assert ma["saturation"]["time_s"] == pytest.approx(0.5, abs=0.011)
    assert ma["rejected_by_controller"] == 3
    assert ma["initial_error"]["roll"] == pytest.approx(-10.0)


def test_enu_flu_bag_gives_the_same_errors_and_wrench(tmp_path):
    t = np.arange(0.0, 3.0, 0.01)
    eta_d = synth.spiral36(t)
    rng = np.random.default_rng(0)
    e = 0.3 * np.sin(t[:, None] + np.arange(6)[None, :])
    tau = rng.normal(size=(t.size, 6))
    synth.write_run_bag(tmp_path / "ned", t, eta_d + e, eta_d, tau, None, synth.run_record("ned"))
    synth.write_run_bag(tmp_path / "enu", t, eta_d + e, eta_d, tau, None, synth.run_record("enu"),
                        world="enu", body="flu")
    a, b = load_run(tmp_path / "ned"), load_run(tmp_path / "enu")
    assert np.allclose(a.e, e, atol=1e-9)
    assert np.allclose(b.e, e, atol=1e-9)
    assert np.allclose(b.tau, tau, atol=1e-12)
    assert np.allclose(np.abs(np.sum(a.q * b.q, axis=1)), 1.0, atol=1e-12)
    assert any("ENU converted" in w for w in b.warnings)


def _truncate(bag, keep_fraction):
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep_fraction)])
    (bag / "metadata.yaml").unlink()


def test_bad_bags_are_skipped_with_a_clear_reason_and_the_rest_analysed(tmp_path):
    root = tmp_path / "suite"
    t = np.arange(0.0, 4.0, DT)
    eta_d = synth.spiral36(t)
    eta = eta_d + 0.1
    tau = np.ones((t.size, 6))
    synth.write_run_bag(root / "good1" / "bag", t, eta, eta_d, tau, None, synth.run_record("S/good1", "S"))
    synth.write_run_bag(root / "deep" / "er" / "good2", t, eta, eta_d, tau, None,
                        synth.run_record("S/good2", "S"))
    synth.write_run_bag(root / "noref", t, eta, eta_d, tau, None, synth.run_record("S/noref", "S"),
                        topics=["/clock", "/rov/odom", "/rov/cmd_wrench"])
    synth.write_run_bag(root / "other_robot", t[:50], eta[:50], eta_d[:50], None, None, None,
                        topics=["/clock", "/other/odom"])
    synth.write_run_bag(root / "cut", t, eta, eta_d, tau, None, synth.run_record("S/cut", "S"))
    _truncate(root / "cut", 0.5)                  # recorder killed half-way
    synth.write_run_bag(root / "cut_early", t, eta, eta_d, tau, None, synth.run_record("S/cut_early", "S"))
    _truncate(root / "cut_early", 0.002)          # killed before the first chunk
    (root / "not_a_bag").mkdir()
    (root / "not_a_bag" / "notes.txt").write_text("hello")

    assert len(find_bags(root)) == 6
    batch = load_many([root, tmp_path / "missing_path"])
    labels = sorted(r.label for r in batch.runs)
    assert labels == ["S/cut", "S/good1", "S/good2"]
    cut = next(r for r in batch.runs if r.label == "S/cut")
    assert cut.truncated and 0 < cut.t.size < t.size
    assert any("truncated" in w for w in cut.warnings)
    why = {p.split("/")[-1]: r for p, r in batch.skipped}
    assert "/rov/reference (trajectory_msgs/msg/JointTrajectory)" in why["noref"]
    assert "missing topic" in why["noref"]
    assert "not a bag of this toolkit" in why["other_robot"]
    assert "/other/odom" in why["other_robot"] and "/rov/odom" in why["other_robot"]
    assert why["cut_early"].startswith("truncated bag (")
    assert "no such file" in why["missing_path"]

    out = tmp_path / "out"
    rc = cli_main([str(root), str(tmp_path / "missing_path"), "--out", str(out), "--no-figures"])
    assert rc == 0
    rep = (out / "report.md").read_text()
    for p, reason in batch.skipped:
        assert p in rep
    assert "missing topic(s) /rov/reference" in rep
    doc = json.loads((out / "metrics.json").read_text())
    assert len(doc["runs"]) == 3 and len(doc["skipped"]) == 4


def test_cli_exits_nonzero_when_nothing_can_be_analysed(tmp_path, capsys):
    t = np.arange(0.0, 0.5, 0.01)
    synth.write_run_bag(tmp_path / "b" / "other", t, synth.spiral36(t), synth.spiral36(t), None, None,
                        None, topics=["/other/odom"])
    rc = cli_main([str(tmp_path / "b"), "--out", str(tmp_path / "o")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "nothing could be analysed" in err and "/rov/odom" in err
    assert (tmp_path / "o" / "report.md").exists()
    with pytest.raises(SystemExit) as ex:
        cli_main([str(tmp_path / "b"), "--band", "-1"])
    assert ex.value.code == 2
    assert "--band must be a finite number > 0" in capsys.readouterr().err


def test_wrong_type_on_a_contract_topic_is_named(tmp_path):
    from rov_bringup.bag import BagWriter
    from rclpy.serialization import serialize_message
    from geometry_msgs.msg import PoseStamped
    with BagWriter(str(tmp_path / "w")) as w:
        w.add_topic("/rov/odom", "geometry_msgs/msg/PoseStamped")
        w.add_topic("/rov/reference", "trajectory_msgs/msg/JointTrajectory")
        w.write("/rov/odom", serialize_message(PoseStamped()), 1, 1)
    with pytest.raises(SkipBag, match="/rov/odom has type geometry_msgs/msg/PoseStamped, "
                                      "expected nav_msgs/msg/Odometry"):
        load_run(tmp_path / "w")


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.mark.slow
def test_figures_and_report_for_a_multi_run_set(tmp_path):
    synth.paper_like_runs(tmp_path / "runs", duration=6.0, dt=0.01)
    out = tmp_path / "analysis"
    a = analyse([tmp_path / "runs"], out)
    assert len(a.runs) == 10 and not a.skipped
    names = {p.name for _, p in a.figures}
    for want in ("fig3_errors_initial_states_A.png", "fig4_errors_tc_B.png", "fig5_path3d_tc_B.png",
                 "fig6_path3d_controllers_C.png", "fig7_errors_controllers_C.png",
                 "fig8_wrench_controllers_C.png", "convergence_vs_tc.png"):
        assert want in names
    for _, p in a.figures:
        w, h = _png_size(p)
        assert 600 <= w <= 2000 and 500 <= h <= 2000, (p.name, w, h)
        assert p.stat().st_size > 20_000, p.name
    rep = (out / "report.md").read_text()
    for r in a.runs:
        assert f"`{r.label}`" in rep
        assert f"### {r.label}" in rep
    for c in a.claims:
        assert c["verdict"] in ("reproduced", "not reproduced", "not comparable")
        assert c["id"] in rep
    # the invented shapes: PTNFTSMC converges at ~0.93 Tc from every initial state
    by = {c["id"]: c for c in a.claims}
    assert by["C1a"]["verdict"] == "reproduced"
    assert by["C1b"]["verdict"] == "reproduced"
    assert by["C4c"]["verdict"] == "not comparable"   # 6 s runs: no steady state
    assert "too short" in by["C4c"]["why"]
    assert by["C4d"]["verdict"] == "not comparable"   # one NFTSMC initial state only
    for fig in names:
        assert f"]({fig})" in rep
    rows = (out / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("label,suite,controller,tc,metric,value,unit")
    assert sum(1 for r in rows if r.startswith("C/nftsmc,")) > 50
    conv = [r for r in rows if r.startswith("B/tc=5,") and ",convergence_s.x," in r]
    assert len(conv) == 1 and conv[0].split(",")[6] == "s"
    # a run copied elsewhere with the same label keeps its own name in the report
    shutil.copytree(tmp_path / "runs" / "C" / "ftsmc", tmp_path / "runs2" / "copy")
    b = analyse([tmp_path / "runs" / "C", tmp_path / "runs2"], tmp_path / "analysis2", figures=False)
    labels = [r.label for r in b.runs]
    assert len(set(labels)) == len(labels) == 5


def test_an_mcap_file_and_a_bag_without_run_record(tmp_path):
    """A bag from elsewhere: no rov_run record (label from the folder), odd
    values in a record (NaN gain) still give valid JSON; a .mcap file path
    is accepted as well as its folder."""
    t = np.arange(0.0, 1.0, 0.01)
    eta_d = synth.spiral36(t)
    synth.write_run_bag(tmp_path / "vehicle_2024" / "bag", t, eta_d, eta_d, np.ones((t.size, 6)), None,
                        None)
    rec = synth.run_record("odd")
    rec["gains_json"] = '{"k1": NaN}'
    synth.write_run_bag(tmp_path / "odd", t, eta_d, eta_d, np.ones((t.size, 6)), None, rec)
    mcap = next((tmp_path / "odd").glob("*.mcap"))
    a = analyse([tmp_path / "vehicle_2024", mcap], tmp_path / "out", figures=False)
    assert sorted(r.label for r in a.runs) == ["odd", "vehicle_2024"]
    anon = next(r for r in a.runs if r.label == "vehicle_2024")
    assert any("no 'rov_run' metadata record" in w for w in anon.warnings)
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    odd = next(r for r in doc["runs"] if r["label"] == "odd")
    assert odd["gains"] == {"k1": None}
