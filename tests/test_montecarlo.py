"""Monte Carlo sweeps: metrics where the run is, bag policy, draws and seeds,
one run of a sweep re-run alone."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rov_bringup.batch.driver import run_batch
from rov_bringup.batch.results import read_results
from rov_bringup.batch.run import _run_one
from rov_bringup.experiment.sweep import expand_sweep
from rov_bringup.commands import main as launcher
from rov_bringup.experiment import draws as montecarlo
from rov_bringup.analysis.load import load_run
from rov_bringup.analysis.metrics import Settings, run_metrics
from rov_bringup.experiment.spec import ExperimentError, load_experiment, with_overrides
from rov_bringup.experiment.record import resolved_gains

SWEEP = """
name: mc
base: smoke
sweep: {controller: [ptnftsmc, nftsmc]}
runs: 3
seed: 5
draws:
  uncertainty.dM: {uniform: [-0.2, 0.2]}
  initial_state[0]: {normal: [11.0, 0.5]}
  disturbance.amplitude: {uniform: [0.0, 2.0]}
  gains.k1: {loguniform: [0.5, 2.0]}
  seed: {integers: [1, 1000]}
bags: first 1
"""


def _sweep_file(tmp_path, text=SWEEP, duration=0.3):
    p = tmp_path / "mc.yaml"
    p.write_text(text.replace("base: smoke", f"base: {{controller: ptnftsmc, tc: 1.0, duration: "
                                             f"{duration}, initial_state: [11.0, 6.0, 1.0, 0.2, "
                                             f"0.1, -0.1]}}"))
    return p


def test_metrics_from_memory_equal_the_metrics_of_the_runs_bag(tmp_path):
    """_run_one's metrics (from the numbers kept in memory) are rov-analyze's
    metrics of the bag the same run wrote, equal to the last bit, on a disturbed,
    uncertain run with a held command (an input the controller rejects)."""
    exp = with_overrides(load_experiment("smoke"), {
        "duration": 0.6, "uncertainty": {"dM": 0.1, "dD": -0.2},
        "disturbance": {"amplitude": [2.0] * 6, "frequency_hz": [0.7] * 6,
                        "current_ned": [0.1, 0.0, 0.0]}})
    res = _run_one("m", exp, resolved_gains(exp), tmp_path / "r", "")
    assert res.ok and res.metrics is not None and res.info["steps"] == 601
    from_bag = run_metrics(load_run(res.bag_dir), Settings())
    assert json.dumps(from_bag, sort_keys=True) == json.dumps(res.metrics, sort_keys=True)
    assert from_bag["samples"] == 601 and from_bag["peak_tau"]["X"]["value"] > 0


def test_metrics_from_memory_equal_the_bags_with_thrusters_and_sensing(tmp_path):
    """The realistic experiment (thrusters, 50 Hz noisy odometry with latency): the
    actuator metrics too (applied wrench and thruster forces kept in memory)."""
    exp = with_overrides(load_experiment("realistic"), {"duration": 1.0})
    res = _run_one("t", exp, resolved_gains(exp), tmp_path / "r", "")
    assert res.ok, res.message
    from_bag = run_metrics(load_run(res.bag_dir), Settings())
    assert "actuators" in res.metrics and res.metrics["samples"] == 51
    assert json.dumps(from_bag, sort_keys=True) == json.dumps(res.metrics, sort_keys=True)
    # the errors are measured on the ground truth, in memory as from the bag
    run = load_run(res.bag_dir)
    assert run.e_source["x"].startswith("ground truth")
    # and a box actuator (applied wrench, no thrusters)
    exp = with_overrides(load_experiment("smoke"), {"duration": 0.3, "actuators": {"kind": "box"}})
    res = _run_one("b", exp, resolved_gains(exp), tmp_path / "b", "")
    assert res.ok and res.metrics["actuators"]["kind"] == "box"
    assert json.dumps(run_metrics(load_run(res.bag_dir), Settings()), sort_keys=True) == \
        json.dumps(res.metrics, sort_keys=True)


def test_a_held_command_reaches_memory_as_the_bag_has_it(tmp_path, monkeypatch):
    """A step whose state is None (held command): wrench recorded, state not,
    in memory as in the bag."""
    from rov_control.core import ControllerCore

    real = ControllerCore.step
    calls = {"n": 0}

    def step(self, *a, **k):
        out = real(self, *a, **k)
        calls["n"] += 1
        if calls["n"] == 50:
            out = out._replace(state=None)   # what a held command answers
        return out
    monkeypatch.setattr(ControllerCore, "step", step)
    exp = with_overrides(load_experiment("smoke"), {"duration": 0.2})
    res = _run_one("h", exp, resolved_gains(exp), tmp_path / "r", "")
    run = load_run(res.bag_dir)
    assert run.t_state.size == run.t.size - 1 and run.t_tau.size == run.t.size
    assert json.dumps(run_metrics(run, Settings()), sort_keys=True) == \
        json.dumps(res.metrics, sort_keys=True)


def test_sweep_with_draws_records_seeds_and_bags_by_policy(tmp_path):
    p = _sweep_file(tmp_path)
    out = tmp_path / "out"
    assert launcher.main(["sweep", str(p), "--out", str(out), "--jobs", "1"]) == 0
    rows = read_results(out)
    assert [r["run_id"] for r in rows] == list(range(6))      # every run exactly once
    assert [r["draw"] for r in rows] == [0, 1, 2, 0, 1, 2]
    assert [r["controller"] for r in rows] == ["ptnftsmc"] * 3 + ["nftsmc"] * 3
    # bags: first 1 -> one bag folder, the rest metrics only
    assert [r["bag"] is not None for r in rows] == [True] + [False] * 5
    assert sorted(x.name for x in out.iterdir()) == ["controller=ptnftsmc_draw=0", "results.csv",
                                                    "results.jsonl", "sweep.json"]
    # common random numbers: each draw index gives both controllers the same values
    for i in range(3):
        assert rows[i]["draws"] == rows[3 + i]["draws"] and rows[i]["seed"] == rows[3 + i]["seed"]
    assert len({r["seed"] for r in rows}) == 3
    # a run's values are drawn again from its recorded seed alone
    base = json.loads((out / "sweep.json").read_text())["base"]
    draws = montecarlo.parse_draws({
        "uncertainty.dM": {"uniform": [-0.2, 0.2]}, "initial_state[0]": {"normal": [11.0, 0.5]},
        "disturbance.amplitude": {"uniform": [0.0, 2.0]}, "gains.k1": {"loguniform": [0.5, 2.0]},
        "seed": {"integers": [1, 1000]}}, "t")
    for r in rows:
        assert montecarlo.draw_values(draws, r["seed"], base) == r["draws"]
        v = r["draws"]
        assert -0.2 <= v["uncertainty.dM"] < 0.2 and 0.5 <= v["gains.k1"] <= 2.0
        assert len(v["disturbance.amplitude"]) == 6 and 1 <= v["seed"] <= 1000
        assert r["ok"] and r["metrics"]["samples"] == 301
    # the drawn values are what the run ran with (its bag's record)
    rec = load_run(rows[0]["bag"]).record
    assert json.loads(rec["gains_json"])["k1"] == rows[0]["draws"]["gains.k1"]
    csv = (out / "results.csv").read_text().splitlines()
    assert len(csv) == 7 and csv[0].startswith("run_id,label,controller,ok,seed")


def test_one_run_of_a_sweep_re_run_alone_is_bit_identical(tmp_path, capsys):
    """With the sweep's own metric settings (a wider band), recorded and used again."""
    p = _sweep_file(tmp_path, SWEEP.replace("bags: first 1", "bags: none\nmetrics: {band_pos: 0.3}"))
    out = tmp_path / "out"
    assert launcher.main(["sweep", str(p), "--out", str(out), "--jobs", "1"]) == 0
    rows = read_results(out)
    capsys.readouterr()
    assert launcher.main(["run", "--from-sweep", str(out), "4", "--out", str(tmp_path / "r4")]) == 0
    text = capsys.readouterr().out
    assert "bit-identical" in text and "metrics equal" in text
    again = json.loads((tmp_path / "r4" / "result.json").read_text())
    assert again["digest"] == rows[4]["digest"] and again["seed"] == rows[4]["seed"]
    assert json.dumps(again["metrics"], sort_keys=True) == json.dumps(rows[4]["metrics"],
                                                                      sort_keys=True)
    # and the bag of the re-run gives the same metrics again, with the sweep's band
    wide = Settings(band_pos=0.3)
    assert json.dumps(run_metrics(load_run(tmp_path / "r4" / "bag"), wide),
                      sort_keys=True) == json.dumps(rows[4]["metrics"], sort_keys=True)
    assert run_metrics(load_run(tmp_path / "r4" / "bag"), Settings()) != rows[4]["metrics"]
    assert json.loads((out / "sweep.json").read_text())["metrics_settings"]["band_pos"] == 0.3
    # by label too; a digest that differs is reported, exit 1
    lines = (out / "results.jsonl").read_text().splitlines()
    r1 = json.loads(lines[1])
    r1["digest"] = "0" * 32
    lines[1] = json.dumps(r1)
    (out / "results.jsonl").write_text("\n".join(lines) + "\n")
    assert launcher.main(["run", "--from-sweep", str(out), r1["label"],
                          "--out", str(tmp_path / "r1")]) == 1
    assert "DIFFERENT" in capsys.readouterr().out
    assert launcher.main(["run", "--from-sweep", str(out), "99"]) == 2


def test_bags_failed_writes_the_bag_of_a_failed_run_only(tmp_path, monkeypatch):
    exp_ok = with_overrides(load_experiment("smoke"), {"duration": 0.2})
    exp_bad = with_overrides(exp_ok, {"tc": 1e-300, "duration": 0.2})   # the plant diverges
    res = run_batch([("s/ok", exp_ok), ("s/bad", exp_bad)], tmp_path / "o", jobs=1,
                          bags="failed")
    assert [r.ok for r in res] == [True, False], [r.message for r in res]
    assert res[0].bag_dir is None and res[1].bag_dir is not None
    assert (res[1].bag_dir / "metadata.yaml").is_file()
    assert res[1].info["bag_rerun_digest"] == res[1].info["digest"]   # the same run again


@pytest.mark.parametrize("spec, msg", [
    ({"uncertainty.dM": {"uniform": [1, 0]}}, "draws.uncertainty.dM.uniform: needs a < b"),
    ({"tc": {"loguniform": [0, 1]}}, "draws.tc.loguniform: needs 0 < a < b"),
    ({"tc": {"gauss": [0, 1]}}, "draws.tc: one of"),
    ({"nope": {"uniform": [0, 1]}}, "draws.nope: no experiment field 'nope'"),
    ({"initial_state[6]": {"uniform": [0, 1]}}, "draws.initial_state[6]: index 6 out of range"),
    ({"tc": {"normal": [1, -1]}}, "sigma must be >= 0"),
    ({"sensing.nope": {"uniform": [0, 1]}}, "draws.sensing.nope: 'sensing' has no field 'nope'"),
    # finite but absurd: numpy refused these with a traceback
    ({"sensing.seed": {"integers": [0, 1e300]}}, "draws.sensing.seed.integers: a and b must lie in"),
    ({"tc": {"uniform": [-1e308, 1e308]}}, "draws.tc.uniform: b - a must be a finite number"),
    ({"tc": {"choice": []}}, "draws.tc.choice: must be a non-empty list, got []"),
])
def test_bad_draws_are_named(tmp_path, spec, msg):
    import yaml
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump({"base": "smoke", "runs": 2, "draws": spec}))
    with pytest.raises(ExperimentError) as e:
        expand_sweep(p)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_runs_beyond_the_maximum_are_refused_before_drawing(tmp_path, monkeypatch):
    """runs: 10^9 drew a billion runs (hours, gigabytes) before the count was
    checked; now it is refused before the first draw, naming the field and the
    maximum."""
    import yaml
    drawn = []

    def draw_values(*a):
        drawn.append(a)
        raise AssertionError("a run was drawn before runs was checked")
    monkeypatch.setattr(montecarlo, "draw_values", draw_values)
    p = tmp_path / "big.yaml"
    p.write_text(yaml.safe_dump({"base": "smoke", "runs": 10 ** 9,
                                 "draws": {"uncertainty.dM": {"uniform": [-0.2, 0.2]}}}))
    with pytest.raises(ExperimentError) as e:
        expand_sweep(p)
    assert "runs: 1,000,000,000 exceed the maximum of 100,000 runs" in str(e.value)
    assert "--max-runs" in str(e.value) and drawn == []
    p.write_text(yaml.safe_dump({"base": "smoke", "runs": 3,
                                 "draws": {"uncertainty.dM": {"uniform": [-0.2, 0.2]}}}))
    with pytest.raises(ExperimentError, match="runs: 3 exceed the maximum of 2 runs"):
        expand_sweep(p, max_runs=2)
    assert drawn == []


def test_bag_policy_and_seeds():
    assert [montecarlo.bag_policy("first 2")(i) for i in range(3)] == \
        [(True, False), (True, False), (False, False)]
    assert montecarlo.bag_policy({"first": 0})(0) == (False, False)
    with pytest.raises(ExperimentError, match="bags: must be all, none, failed"):
        montecarlo.bag_policy("some")
    with pytest.raises(ExperimentError, match="metrics: 'band' is not a setting"):
        montecarlo.metric_settings({"metrics": {"band": 1}}, "f")
    with pytest.raises(ExperimentError, match="metrics: band_pos must be a finite number > 0"):
        montecarlo.metric_settings({"metrics": {"band_pos": -1}}, "f")
    # run i's seed is the i-th child of SeedSequence(master).spawn, independent of N
    kids = np.random.SeedSequence(7).spawn(4)
    for i, k in enumerate(kids):
        assert montecarlo.run_seed(7, i) == int(k.generate_state(1, np.uint64)[0] >> np.uint64(1))


def test_monte_carlo_report_from_the_results_alone(tmp_path):
    """rov-analyze --montecarlo: success rates, distributions, the worst runs with
    their seeds, the claims table and the figures, from results.jsonl (no bag)."""
    from rov_bringup.analysis import cli
    from rov_bringup.analysis import montecarlo as mca

    p = _sweep_file(tmp_path, SWEEP.replace("bags: first 1", "bags: none"), duration=1.0)
    out = tmp_path / "out"
    assert launcher.main(["sweep", str(p), "--out", str(out), "--jobs", "1"]) == 0
    rows = read_results(out)
    assert cli.main(["--montecarlo", str(out), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "montecarlo.md").read_text()
    js = json.loads((tmp_path / "rep" / "montecarlo.json").read_text())
    for ctrl in ("ptnftsmc", "nftsmc"):
        rs = [r for r in rows if r["controller"] == ctrl]
        # converged into the ball (||e_xyz||, geodesic attitude) and stayed there to
        # the end, for at least STAY_S
        succ = sum(r["ok"] and r["metrics"]["convergence_s"]["pose_ball"] is not None
                   and r["metrics"]["duration_s"] - r["metrics"]["convergence_s"]["pose_ball"]
                   >= mca.STAY_S for r in rs)
        assert js["summary"][ctrl]["success"] == succ and js["summary"][ctrl]["runs"] == 3
        q = js["summary"][ctrl]["quantities"]["steady_error"]
        vals = sorted(r["metrics"]["last_third"]["rms"]["position_norm"] for r in rs)
        assert q["median"] == vals[1] and q["max"] == vals[2]
    # the worst steady error is listed with its seed and the command that re-runs it
    w = max(rows, key=lambda r: r["metrics"]["last_third"]["rms"]["position_norm"])
    assert js["worst"]["steady_error"][0]["run_id"] == w["run_id"]
    assert f"| {w['run_id']} | {w['label']} |" in md and str(w["seed"]) in md
    assert f"rov-bringup run --from-sweep {out} {w['run_id']}" in md
    # claims in rov-analyze's form; runs of 1 s cannot judge the steady state
    ids = [c["id"] for c in js["claims"]]
    assert ids == ["MC1", "MC2", "MC3"] and "| MC2 |" in md
    assert js["claims"][1]["verdict"] == "not comparable"
    assert all(k in c for c in js["claims"] for k in ("claim", "criterion", "verdict",
                                                      "measured", "why"))
    for f in ("montecarlo_ecdf.png", "montecarlo_hist.png"):
        assert (tmp_path / "rep" / f).stat().st_size > 10_000
    assert mca.t_conv_rel({"metrics": {"convergence_s": {"pose_ball": None}}, "tc": 1.0}) == float("inf")
    assert mca.t_conv_rel({"metrics": {"convergence_s": {"pose_ball": 2.0}}, "tc": None}) is None
    assert mca.peak_thrust({"metrics": {"actuators": {"thrusters": {"t1": {"peak_N": 3.0}, "t2": {"peak_N": 5.0}}}}}) == 5.0
    assert cli.main(["--montecarlo", str(tmp_path), "--out", str(tmp_path / "r2")]) == 2


def test_success_and_the_tc_a_run_is_judged_against():
    """Success = ended ok, converged into the ball (pose_ball: ||e_xyz|| and the
    geodesic attitude error) and stayed there for STAY_S before the end (however
    long the run); T_conv/Tc uses the planned Tc where the run has
    it (the metrics' tc_planned from the state row, else the sweep's
    tc_planned), else the configured one."""
    from rov_bringup.analysis import montecarlo as mca

    def row(c, d, ok=True, **kw):
        return {"ok": ok, "metrics": {"convergence_s": {"pose_ball": c}, "duration_s": d}, **kw}
    assert mca.success(row(40.0, 60.0)) and mca.success(row(135.0, 150.0))
    # the per-axis box converged but not the ball: not a success
    box_only = {"ok": True, "metrics": {"convergence_s": {"all": 20.0, "pose_ball": None},
                                        "duration_s": 60.0}}
    assert not mca.success(box_only) and mca.t_conv_s(box_only) == float("inf")
    assert not mca.success(row(55.0, 60.0))            # in the band for 5 s only
    assert not mca.success(row(None, 60.0)) and not mca.success(row(5.0, 60.0, ok=False))
    r = row(18.0, 90.0, tc=0.1, tc_planned=20.0)
    assert mca.tc_of(r) == (20.0, "planned") and mca.t_conv_rel(r) == pytest.approx(0.9)
    r["metrics"]["tc_planned"] = {"value": 22.5}
    assert mca.tc_of(r) == (22.5, "planned")
    assert mca.tc_of(row(1.0, 60.0, tc=2.5)) == (2.5, "configured")
    assert mca.tc_of(row(1.0, 60.0, tc=None)) == (None, None)


def test_groups_split_a_controller_run_at_several_sweep_points():
    """A controller at several sweep points (robust at 1 x and 2 x tc_min) is
    reported per point; one at a single point under its name."""
    from rov_bringup.analysis import montecarlo as mca

    rows = [{"controller": "robust_ptnftsmc", "label": f"s/controller=robust_ptnftsmc,tc=0.1,"
             f"tc_margin={m},draw={i}"} for m in (1, 2) for i in range(2)]
    rows += [{"controller": "ptnftsmc", "label": f"s/controller=ptnftsmc,tc=2.5,draw={i}"}
             for i in range(2)]
    g = mca.by_controller(rows)
    assert list(g) == ["ptnftsmc", "robust_ptnftsmc [tc=0.1,tc_margin=1]",
                       "robust_ptnftsmc [tc=0.1,tc_margin=2]"]
    assert all(len(v) == 2 for v in g.values())


def test_damaged_sweep_records_are_named_not_tracebacks(tmp_path, capsys):
    """What a killed sweep, a disk error or an edit can leave: a last line cut
    short is left out (the sweep was writing it), any other line that is not a
    result names its line, a sweep.json that is not JSON names the file; each
    one line from rov-bringup and rov-analyze (were JSONDecodeError tracebacks)."""
    from rov_bringup.analysis import cli as analyze
    from rov_bringup.analysis.montecarlo import ResultsError, read_results

    good = [{"run_id": i, "label": f"mc/draw={i}", "controller": "ptnftsmc", "ok": True}
            for i in range(3)]
    d = tmp_path / "sweep"
    d.mkdir()
    lines = "".join(json.dumps(r) + "\n" for r in good)
    (d / "results.jsonl").write_text(lines + '{"run_id": 3, "lab')      # killed mid-line
    assert [r["run_id"] for r in read_results(d)] == [0, 1, 2]
    (d / "results.jsonl").write_text(lines.replace("\n", "\n[1, 2]\n", 1))
    with pytest.raises(ResultsError, match=r"results.jsonl:2: not a run's result"):
        read_results(d)
    (d / "results.jsonl").write_text('{"run_id": 0, "la\n' + lines)
    with pytest.raises(ResultsError, match=r"results.jsonl:1: not a JSON line"):
        read_results(d)
    assert analyze.main(["--montecarlo", str(d), "--out", str(tmp_path / "rep"),
                         "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rov-analyze: error: ") and "results.jsonl:1: not a JSON line" in err
    (d / "sweep.json").write_text("garbage{")
    assert launcher.main(["run", "--from-sweep", str(d), "1", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "sweep.json: not the record a sweep writes" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_metrics_of_absurd_numbers_are_quiet_and_recordable(tmp_path):
    """A bag whose numbers are finite but absurd (a driver sending 1e300 m, a
    diverged run): the metrics are inf or None, numpy's overflow warnings stay
    off stderr, and the result still goes into results.jsonl (no NaN)."""
    import warnings

    exp = with_overrides(load_experiment("smoke"), {"duration": 0.3})
    res = _run_one("m", exp, resolved_gains(exp), tmp_path / "r", "")
    run = load_run(res.bag_dir)
    run.e[:] = run.e * 1e300
    run.tau[:] = run.tau * 1e300
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = run_metrics(run, Settings())
    assert [w for w in caught if issubclass(w.category, RuntimeWarning)] == []
    json.dumps(m, allow_nan=False)          # what engine.run_task's result line needs
