"""One compiled step: rov_bringup.step.compiled runs a batch run's whole step
loop compiled, and its numbers are those of the Python loop to the last bit."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rov_bringup.step import loop as batch
from rov_bringup.batch.driver import run_batch
from rov_bringup.batch.run import _run_one
from rov_bringup.step.memory import MemoryRows
from rov_bringup.step.rows import Trace
from rov_bringup.step.loop import simulate
from rov_bringup.experiment.spec import (ExperimentError, load_experiment, load_suite,
                                         shipped_experiments, with_overrides)
from rov_bringup.experiment.record import resolved_gains

LAWS = ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc")
#: the paper's four and robust_ptnftsmc (its law and state in the compiled step too)
ALL_LAWS = LAWS + ("robust_ptnftsmc",)


def _rows(exp):
    return int(np.ceil(exp["duration"] / exp["control_period"] - 1e-9)) + 1


def _both(exp, gains=None):
    """(python, compiled): each (result or exception text, MemoryRows, progress calls)."""
    out = []
    for step in ("python", "compiled"):
        m, calls = MemoryRows(_rows(exp)), []
        try:
            res = simulate(exp, gains, memory=m, step=step, progress=calls.append)
        except RuntimeError as exc:
            res = f"raised: {exc}"
        assert m.step == step
        out.append((res, m, calls))
    return out


def _assert_same(exp, gains=None):
    (r_py, m_py, p_py), (r_c, m_c, p_c) = _both(exp, gains)
    assert r_c == r_py
    assert m_c.n == m_py.n and m_c.n > 0
    assert m_c.digest() == m_py.digest()
    assert p_c == p_py
    return r_py, m_py, m_c


def _short(exp):
    """A run of a few control periods past the sensing latency and a second or so."""
    d = 2.0 if exp["control_period"] >= 0.01 else 0.6
    return with_overrides(exp, {"duration": d})


def _suite_runs():
    out = []
    for suite in ("A", "B", "C", "R"):
        _, runs = load_suite(suite)
        out += [(f"{suite}:{label}", exp) for label, exp in runs]
    return out


@pytest.mark.parametrize("name", sorted(shipped_experiments()))
@pytest.mark.parametrize("law", ALL_LAWS)
def test_compiled_loop_equals_the_python_loop_for_every_shipped_experiment(name, law):
    """Every shipped experiment with each of the four paper laws and
    robust_ptnftsmc: the same recorded numbers (stamps, odometry, reference,
    wrench, state row with robust's plan and observer columns, truth, applied
    wrench and thruster forces), exit and progress calls."""
    exp = _short(with_overrides(load_experiment(name), {"controller": law}))
    r, m_py, m_c = _assert_same(exp)
    assert r[0] == "duration reached"
    assert m_c.has_state[:m_c.n].all()
    if exp.get("sensing", {}).get("enabled"):
        assert m_c.X is not None and np.array_equal(m_c.X[:m_c.n], m_py.X[:m_py.n])


@pytest.mark.parametrize("label, exp", _suite_runs(), ids=[lab for lab, _ in _suite_runs()])
def test_compiled_loop_equals_the_python_loop_for_every_suite_run(label, exp):
    """The runs of suites A, B, C and R (suite R's robust_ptnftsmc runs too)."""
    exp = with_overrides(exp, {"duration": 1.0 if exp["control_period"] >= 0.01 else 0.3})
    _assert_same(exp)


@pytest.mark.parametrize("rate, latency, timing", [(10.0, 0.15, "grid"), (20.0, 0.08, "grid"),
                                                   (50.0, 0.02, "grid"), (10.0, 0.15, "arrival")])
def test_robust_on_the_delayed_loop_is_the_same_in_both_loops(rate, latency, timing):
    """robust_ptnftsmc on realistic with slow, late odometry (its predictor over
    the commands sent, the observer at the sample's time, the plan), on either
    sensing timing: both loops record the same numbers for 3 s, and the compiled
    loop ran."""
    base = load_experiment("realistic")
    exp = with_overrides(base, {"controller": "robust_ptnftsmc", "duration": 3.0,
                                "control_period": 1.0 / rate,
                                "sensing": dict(base["sensing"], rate_hz=rate,
                                                latency=latency, timing=timing)})
    _r, m_py, m_c = _assert_same(exp)
    assert m_py.step == "python" and m_c.step == "compiled"
    assert "plan.tc" in m_c.state_names and m_c.has_state[:m_c.n].all()


VARIANTS = {
    "box": {"actuators": {"kind": "box"}},
    "thrusters_no_lag": {"actuators": {"kind": "thrusters", "time_constant": 0.0}},
    "thrusters_no_dead_band": {"actuators": {"kind": "thrusters", "dead_band": False},
                               "control_period": 0.01},
    "thrusters_and_perfect_sensing": {
        "actuators": {"kind": "thrusters"},
        "sensing": {"enabled": True, "rate_hz": 100.0, "latency": 0.0,
                    "position_std": [0.0] * 3, "attitude_std": [0.0] * 3,
                    "linear_velocity_std": [0.0] * 3, "angular_velocity_std": [0.0] * 3},
        "control_period": 0.01},
    "sensing_bias_only_latency": {
        "sensing": {"enabled": True, "rate_hz": 100.0, "latency": 0.035, "seed": 3,
                    "position_std": [0.0] * 3, "attitude_std": [0.0] * 3,
                    "linear_velocity_std": [0.0] * 3, "angular_velocity_std": [0.0] * 3,
                    "position_bias": [0.1, -0.1, 0.02], "attitude_bias": [0.01, 0.0, -0.02]},
        "control_period": 0.01},
    "sensing_noise_ideal_actuators": {
        "sensing": {"enabled": True, "rate_hz": 50.0, "latency": 0.06, "seed": 9},
        "control_period": 0.02},
    "saturate": {"saturate": True},
    "saturate_and_sensing": {"saturate": True, "control_period": 0.01,
                             "sensing": {"enabled": True, "rate_hz": 100.0, "latency": 0.01}},
    "disturbance_current_uncertainty": {
        "uncertainty": {"dM": 0.1, "dC": -0.1, "dD": 0.3, "dg": 0.05},
        "disturbance": {"constant": [1.0, 0.0, -2.0, 0.0, 0.1, 0.0],
                        "amplitude": [2.0] * 6, "frequency_hz": [0.7] * 6,
                        "phase": [0.1] * 6, "current_ned": [0.1, -0.2, 0.05]}},
    "setpoint": {"trajectory": "setpoint", "trajectory_params": {"x": 1.0, "yaw": 0.5}},
    "helix_late_start": {"trajectory": "helix",
                         "trajectory_params": {"start_time": 0.25, "angular_rate": -0.2}},
    "helix_vertical": {"trajectory": "helix", "trajectory_params": {"angular_rate": 0.0}},
    "spiral_slowed": {"trajectory": "spiral36_slowed", "trajectory_params": {"time_scale": 0.5}},
    "tanh_tight_bounded": {"gains": {"switching": "tanh", "boundary_layer": 0.05,
                                     "output_saturation": True}},
    "sat_switching_small_bound": {"gains": {"switching": "sat", "tau_bound": 50.0}},
    "coarse_control": {"control_period": 0.005},
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("law", ALL_LAWS)
def test_compiled_loop_equals_the_python_loop_for_every_option(variant, law):
    ov = dict(VARIANTS[variant])
    gains = dict(ov.pop("gains", {}))
    if law in ("ptnftsmc", "ptsmc") and variant == "tanh_tight_bounded":
        gains["cv_mode"] = "tight"
    exp = with_overrides(load_experiment("smoke"), {"controller": law, "duration": 0.4,
                                                   "gains": gains, **ov})
    _assert_same(exp)


def test_a_diverging_plant_ends_both_loops_with_the_same_message():
    exp = with_overrides(load_experiment("smoke"), {
        "duration": 0.2, "tc": 1e-300})   # a law asking ~1e7 N at once: the plant diverges
    (msg, t_end), m_py, m_c = _assert_same(exp)
    assert msg.startswith("error: plant state diverged at t = "), msg
    assert m_c.n < _rows(exp)


def test_a_law_that_overflows_holds_the_last_safe_command_in_both_loops():
    """A set-point at 1e300 m: the law overflows at every step (LawNonFinite), the
    zero wrench is held, no state row is recorded, and the run ends flagged as failed
    (it ran to its duration, every step held); the same in both loops."""
    exp = with_overrides(load_experiment("smoke"), {
        "duration": 0.1, "trajectory": "setpoint", "trajectory_params": {"x": 1e300}})
    (msg, _), m_py, m_c = _assert_same(exp)
    assert msg == ("error: the controller's law was non-finite at 101 step(s) "
                   "(each held the last safe command)"), msg
    assert not m_c.has_state[:m_c.n].any() and m_c.has_tau[:m_c.n].all()
    assert np.all(m_c.V[:m_c.n, 31:37] == 0.0)


def test_a_refused_command_raises_the_same_error_in_both_loops(monkeypatch):
    """A held command that is not finite (a last safe command made NaN) is refused
    by the simulator's command policy: the same RuntimeError and rows."""
    real = batch.make_cores

    def make_cores(exp, gains=None):
        sim, core, traj = real(exp, gains)
        core.last_safe_tau = np.full(6, np.nan)
        return sim, core, traj
    monkeypatch.setattr(batch, "make_cores", make_cores)
    exp = with_overrides(load_experiment("smoke"), {
        "duration": 0.1, "trajectory": "setpoint", "trajectory_params": {"x": 1e300}})
    r, m_py, m_c = _assert_same(exp)
    assert r.startswith("raised: simulator rejected the controller's command at t = 0.000000000 s"
                        " (non_finite"), r
    assert m_c.n == 1


def test_the_step_choice_and_the_fallbacks_are_named(monkeypatch, tmp_path):
    exp = with_overrides(load_experiment("smoke"), {"duration": 0.05})
    with pytest.raises(ExperimentError, match="step: must be one of auto, compiled, python"):
        simulate(exp, step="fast")
    monkeypatch.setenv(batch.STEP_ENV, "python")
    m = MemoryRows(_rows(exp))
    simulate(exp, memory=m)
    assert m.step == "python" and m.step_fallback is None
    monkeypatch.setenv(batch.STEP_ENV, "nope")
    with pytest.raises(ExperimentError, match="ROV_BATCH_STEP: must be one of"):
        simulate(exp)
    monkeypatch.delenv(batch.STEP_ENV)
    m = MemoryRows(_rows(exp))
    assert simulate(exp, memory=m) == ("duration reached", 0.05) and m.step == "compiled"
    # a bag or a trace: the Python loop
    from rov_bringup.bag.writer import BagWriter
    w = BagWriter(tmp_path / "bag")
    m = MemoryRows(_rows(exp))
    simulate(exp, writer=w, memory=m)
    w.close()
    assert m.step == "python" and m.step_fallback == "a bag is written"
    m = MemoryRows(_rows(exp))
    simulate(exp, trace=Trace(), memory=m)
    assert m.step_fallback == "a Trace is kept"


def test_sweep_step_flag_picks_the_loop_and_both_give_the_same_numbers(tmp_path, capsys):
    """rov-bringup sweep --step python|compiled: results.jsonl says which loop ran each
    run, the digests and metrics agree; a value outside the three is refused by name."""
    import json

    from rov_bringup.commands import main as launcher
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: smoke\nruns: 2\nseed: 3\nbags: none\n"
                     "draws: {uncertainty.dM: {uniform: [-0.1, 0.1]}}\n")
    got = {}
    for step in ("python", "compiled"):
        out = tmp_path / step
        assert launcher.main(["sweep", str(sweep), "--out", str(out), "--jobs", "1",
                              "--step", step]) == 0
        rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
        assert [r["step"] for r in rows] == [step, step]
        got[step] = {r["run_id"]: (r["digest"], json.dumps(r["metrics"], sort_keys=True))
                     for r in rows}
    assert got["python"] == got["compiled"]
    with pytest.raises(SystemExit) as e:
        launcher.main(["sweep", str(sweep), "--out", str(tmp_path / "x"), "--step", "fast"])
    assert e.value.code == 2 and "--step: invalid choice: 'fast'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_quaternion_norm_is_one_kernel_the_same_compiled_and_interpreted():
    """|q|^2 has one form (kernels.quat_norm2), used by the controller's unit check
    and the sensor's renormalisation in the node and in the compiled loop: compiled
    it gives the bits of the same sum run by CPython (NUMBA_DISABLE_JIT=1)."""
    from rov_description.jit import py_func
    from rov_description.kernels import quat_norm2
    rng = np.random.default_rng(7)
    Q = rng.standard_normal((5000, 4))
    Q /= np.linalg.norm(Q, axis=1)[:, None]
    Q[2500:] *= 1.0 + 1e-15 * rng.standard_normal((2500, 1))
    plain = py_func(quat_norm2)
    assert [quat_norm2(q, 0) for q in Q] == [plain(q.tolist(), 0) for q in Q]


def test_a_run_without_a_bag_takes_the_compiled_loop_with_the_bags_metrics(tmp_path):
    """_run_one without a bag (the Monte Carlo case): the compiled loop, the same
    digest and metrics as the run with a bag (the Python loop)."""
    exp = with_overrides(load_experiment("realistic"), {"duration": 1.0,
                                                        "controller": "ptsmc"})
    g = resolved_gains(exp)
    with_bag = _run_one("b", exp, g, tmp_path / "b", "")
    no_bag = _run_one("n", exp, g, tmp_path / "n", "", bag=False)
    assert with_bag.info["step"] == "python" and no_bag.info["step"] == "compiled"
    assert no_bag.info["digest"] == with_bag.info["digest"]
    assert json.dumps(no_bag.metrics, sort_keys=True) == json.dumps(with_bag.metrics,
                                                                     sort_keys=True)
    res = run_batch([("s/a", exp), ("s/b", with_overrides(exp, {"controller":
                                                                      "robust_ptnftsmc"}))],
                          tmp_path / "sweep", jobs=1, bags="none")
    assert [r.info["step"] for r in res] == ["compiled", "compiled"]
    assert res[0].info["digest"] == with_bag.info["digest"]
    res2 = run_batch([("s/a", exp), ("s/b", with_overrides(exp, {"controller":
                                                                       "robust_ptnftsmc"}))],
                     tmp_path / "sweep2", jobs=1, bags="none", step="python")
    assert [r.info["step"] for r in res2] == ["python", "python"]
    assert res2[0].info["digest"] == with_bag.info["digest"]
    assert res2[1].info["digest"] == res[1].info["digest"]


def test_without_compilation_the_python_loop_runs_and_says_why():
    """NUMBA_DISABLE_JIT=1 (every kernel as plain Python): no compiled loop."""
    import os
    import subprocess
    import sys
    code = ("from rov_bringup.step.loop import simulate\nfrom rov_bringup.step.memory import MemoryRows\n"
            "from rov_bringup.experiment.spec import load_experiment, with_overrides\n"
            "m = MemoryRows(11)\n"
            "r = simulate(with_overrides(load_experiment('smoke'), {'duration': 0.01}), memory=m)\n"
            "print(r[0], m.step, m.step_fallback)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "duration reached python NUMBA_DISABLE_JIT=1 (nothing is compiled)"
