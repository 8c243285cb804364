"""rov_sim.actuators: ideal, box and thruster models."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rov_description import load_vehicle
from rov_description.thrusters import ThrusterModel
from rov_sim.actuators import ActuatorConfig, ActuatorConfigError, Actuators

VEH = load_vehicle()
TAU = np.array([20.0, -10.0, 30.0, 2.0, -1.5, 0.8])


def thr(**kw):
    return Actuators(VEH, ActuatorConfig(kind="thrusters", **kw))


def test_ideal_passes_through_and_box_clips():
    a = Actuators(VEH)  # default: ideal
    big = np.array([1e4, -1e4, 50.0, 1e3, -1e3, 0.0])
    tau, f = a.step(big, 0.001)
    np.testing.assert_array_equal(tau, big)
    assert f is None and a.n == 0
    b = Actuators(VEH, ActuatorConfig(kind="box"))
    tau, f = b.step(big, 0.001)
    np.testing.assert_array_equal(tau, np.clip(big, -VEH.tau_max, VEH.tau_max))
    assert f is None


def test_thrusters_without_lag_realise_B_f_exactly():
    a = thr(time_constant=0.0)
    tau, f = a.step(TAU, 0.001)
    np.testing.assert_allclose(tau, TAU, rtol=0, atol=1e-9)  # feasible: exact
    np.testing.assert_allclose(tau, a.model.B @ f, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(f, a.f)
    assert a.names == VEH.thrusters.names


def test_thrusters_infeasible_inside_limits():
    a = thr(time_constant=0.0)
    m = a.model
    rng = np.random.default_rng(0)
    for _ in range(200):
        tau_c = rng.normal(size=6) * VEH.tau_max * 2
        tau, f = a.step(tau_c, 0.001)
        assert np.all(f >= m.f_min) and np.all(f <= m.f_max)
        np.testing.assert_allclose(tau, m.B @ f, rtol=0, atol=1e-12)
    assert a.saturated.any()


def test_first_order_lag_matches_exponential():
    T, dt = 0.1, 0.001
    a = thr(time_constant=T)
    a.command(TAU)
    f_target = a.f_cmd.copy()
    for k in range(1, 301):
        tau, fbar = a.advance(dt)
        t = k * dt
        np.testing.assert_allclose(a.f, f_target * (1 - math.exp(-t / T)), rtol=1e-12, atol=1e-13)
        # the mean over the interval: the exact integral of the exponential
        mean = f_target * (1 - T / dt * (math.exp(-(t - dt) / T) - math.exp(-t / T)))
        np.testing.assert_allclose(fbar, mean, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tau, a.model.B @ fbar, rtol=0, atol=1e-12)
    # exact in the step: one 0.3 s interval lands where 300 steps did
    b = thr(time_constant=T)
    b.step(TAU, 0.3)
    np.testing.assert_allclose(b.f, a.f, rtol=1e-12)
    # reset: back to rest
    a.reset()
    assert not a.f.any() and not a.f_cmd.any()


def test_dead_band_zeroes_small_commands():
    m = ThrusterModel(VEH)
    fwd, rev = m.dead_band_forces()
    # a pure surge small enough that every horizontal thruster is below the band
    tau_small = np.array([0.5 * fwd, 0, 0, 0, 0, 0])
    a = thr(time_constant=0.0)
    tau, f = a.step(tau_small, 0.001)
    assert not f.any() and not tau.any()
    # the same through the curve: the pulse lies inside the band
    fc = m.alloc(tau_small)
    assert np.all(np.abs(m.pwm(fc) - 1500) < 25) and not m.thrust(m.pwm(fc)).any()
    # dead_band off: realised exactly
    b = thr(time_constant=0.0, dead_band=False)
    tau, f = b.step(tau_small, 0.001)
    np.testing.assert_allclose(tau, tau_small, atol=1e-12)
    # above the band: passes
    tau, f = a.step(np.array([10.0, 0, 0, 0, 0, 0]), 0.001)
    np.testing.assert_allclose(tau[0], 10.0, atol=1e-9)


def test_voltage_changes_limits():
    a12, a16 = thr(voltage=12.0, time_constant=0.0), thr(time_constant=0.0)
    big = np.array([500.0, 0, 0, 0, 0, 0])
    t12, _ = a12.step(big, 0.001)
    t16, _ = a16.step(big, 0.001)
    assert t12[0] == pytest.approx(2 * math.sqrt(0.5) * (35 + 29), rel=1e-6)
    assert t16[0] == pytest.approx(2 * math.sqrt(0.5) * (50 + 40), rel=1e-6)


def test_bad_config_and_input_named():
    for kw, field in (({"kind": "magic"}, "actuators.kind"),
                      ({"kind": "thrusters", "time_constant": -0.1}, "actuators.time_constant"),
                      ({"kind": "thrusters", "time_constant": float("nan")}, "actuators.time_constant"),
                      ({"kind": "thrusters", "voltage": "16"}, "actuators.voltage"),
                      ({"kind": "thrusters", "dead_band": 1}, "actuators.dead_band"),
                      ({"kind": "thrusters", "weights": (1, 1, 1)}, "actuators.weights"),
                      ({"kind": "thrusters", "regularisation": 0}, "actuators.regularisation")):
        with pytest.raises(ActuatorConfigError, match=field):
            ActuatorConfig(**kw)
    with pytest.raises(ActuatorConfigError, match=r"actuators.voltage: .*\[10.0, 20.0\]"):
        thr(voltage=30.0)
    with pytest.raises(ActuatorConfigError, match="actuators.bogus: unknown field"):
        ActuatorConfig.from_dict({"kind": "box", "bogus": 1})
    assert ActuatorConfig.from_dict("box").kind == "box"
    c = ActuatorConfig.from_dict({"kind": "thrusters", "voltage": 14.0})
    assert ActuatorConfig.from_dict(c.to_dict()) == c
    for kind in ("ideal", "box", "thrusters"):
        a = Actuators(VEH, ActuatorConfig(kind=kind, time_constant=0.0))
        a.command(TAU)
        with pytest.raises(ValueError, match="tau_cmd: every entry must be finite"):
            a.command([0, 0, float("inf"), 0, 0, 0])
        tau, f = a.advance(0.001)  # the refused command never reached the thrusters
        np.testing.assert_allclose(tau, TAU, atol=1e-9)
    a = thr()
    with pytest.raises(ValueError, match="dt: must be"):
        a.advance(0.0)


def test_advance_steps_equals_single_steps():
    a, b = thr(time_constant=0.05), thr(time_constant=0.05)
    for tau_c in (TAU, -2 * TAU, 0.1 * TAU):
        a.command(tau_c)
        b.command(tau_c)
        taus, fmean = a.advance_steps(0.001, 20)
        singles = []
        fsum = np.zeros(8)
        for _ in range(20):
            t, fb = b.advance(0.001)
            singles.append(t.copy())
            fsum += fb
        np.testing.assert_array_equal(taus, np.array(singles))
        np.testing.assert_array_equal(a.f, b.f)
        np.testing.assert_allclose(fmean, fsum / 20, rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(a.model.B @ fmean, taus.mean(axis=0), rtol=0, atol=1e-12)
    for kind in ("ideal", "box"):
        c = Actuators(VEH, ActuatorConfig(kind=kind))
        c.command(TAU * 10)
        taus, fm = c.advance_steps(0.001, 5)
        assert fm is None and taus.shape == (5, 6)
        np.testing.assert_array_equal(taus, np.tile(c.advance(0.001)[0], (5, 1)))



# the same run in this process (compiled) and in one with NUMBA_DISABLE_JIT=1
_RUN = """
import numpy as np
from rov_description import load_vehicle
from rov_sim.actuators import ActuatorConfig, Actuators

def run():
    veh = load_vehicle()
    a = Actuators(veh, ActuatorConfig(kind="thrusters", time_constant=0.05))
    rng = np.random.default_rng(11)
    out = []
    for k in range(60):  # alternately feasible and saturating commands
        a.command(rng.normal(size=6) * veh.tau_max * (0.2 if k % 2 else 2.0))
        taus, fm = a.advance_steps(0.001, 5)
        out.append(taus.ravel().tolist() + fm.tolist() + a.f_cmd.tolist())
    return out
"""


def test_compiled_equals_the_interpreted_source_bit_for_bit():
    import json
    import os
    import subprocess
    import sys

    script = (_RUN + "from rov_description import thrusters\n"
              "assert not hasattr(thrusters.bvls, 'signatures'), 'NUMBA_DISABLE_JIT=1 did not take'\n"
              "import json; print(json.dumps(run()))\n")
    proc = subprocess.run([sys.executable, "-c", script], env=dict(os.environ, NUMBA_DISABLE_JIT="1"),
                          capture_output=True, text=True, timeout=200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    interpreted = np.array(json.loads(proc.stdout.strip().splitlines()[-1]))
    ns = {}
    exec(_RUN, ns)
    compiled = np.array(ns["run"]())
    from rov_description import thrusters
    assert hasattr(thrusters.bvls, "signatures")
    assert np.abs(compiled).max() > 1.0
    np.testing.assert_array_equal(compiled, interpreted)
