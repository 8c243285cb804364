"""rov_sim.sensing: odometry rate, latency, seeded noise and bias."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rov_description.frames import euler_to_quat, quat_mul
from rov_sim.sensing import OdometrySensor, SensingConfig, SensingConfigError

MS = 1_000_000


def state(k):
    """A moving true state at plant step k (1 ms)."""
    t = k * 1e-3
    x = np.zeros(13)
    x[0:3] = [t, 2 * t, 0.5 * t]
    x[3:7] = euler_to_quat(0.1, -0.2, 0.3 + t)
    x[7:13] = [1.0, 0.1, -0.2, 0.01, 0.02, 1.0]
    return x


def run(sensor, steps, seed=0):
    sensor.reset(seed)
    out = []
    for k in range(steps):
        r = sensor.sample(k * MS, state(k))
        if r is not None:
            out.append((k * MS, r[0], r[1].copy()))
    return out


def test_rate_and_latency_exact():
    s = OdometrySensor(SensingConfig.perfect(rate_hz=50.0, latency=0.02), plant_dt=0.001)
    assert (s.period_steps, s.latency_steps) == (20, 20)
    out = run(s, 1001)
    avail = [a for a, _, _ in out]
    stamps = [st for _, st, _ in out]
    assert stamps == [k * 20 * MS for k in range(len(out))]   # taken every 20 ms from t0
    assert avail == [st + 20 * MS for st in stamps]             # available 20 ms later
    assert len(out) == 50  # 0..980 ms taken and delivered in 1 s (1000 ms: taken, due at 1020)
    for _, st, m in out:   # perfect: the true state at the stamp
        np.testing.assert_array_equal(m, state(st // MS))
    # no latency: in the same call
    s0 = OdometrySensor(SensingConfig.perfect(rate_hz=100.0), plant_dt=0.001)
    out0 = run(s0, 100)
    assert [(a, st) for a, st, _ in out0] == [(k * 10 * MS, k * 10 * MS) for k in range(10)]
    # latency not a multiple of the period (e.g. 25 ms at 50 Hz) is fine
    s2 = OdometrySensor(SensingConfig.perfect(rate_hz=50.0, latency=0.025), plant_dt=0.001)
    out2 = run(s2, 200)
    assert [a - st for a, st, _ in out2] == [25 * MS] * len(out2)


def test_arrival_timing_samples_so_each_sample_arrives_at_a_control_instant():
    """timing 'arrival' (10 Hz, 150 ms): taken at 50 + 100 k ms, so each one is
    available at a control instant (a multiple of the 100 ms period), 150 ms old;
    'grid' takes them at 100 k ms, so the newest at a control instant is 200 ms
    old (sample_age). A latency of whole periods gives the same stream both
    ways; an unknown timing is refused naming the field and what it allows."""
    import dataclasses
    grid = SensingConfig.perfect(rate_hz=10.0, latency=0.15)
    arrival = dataclasses.replace(grid, timing="arrival")
    out = run(OdometrySensor(arrival, plant_dt=0.001), 1001)
    assert [st for _, st, _ in out] == [(50 + 100 * k) * MS for k in range(len(out))]
    assert all(a % (100 * MS) == 0 and a - st == 150 * MS for a, st, _ in out)
    assert len(out) == 9   # 50..850 ms taken, due at 200..1000 ms
    out_g = run(OdometrySensor(grid, plant_dt=0.001), 1001)
    assert [st for _, st, _ in out_g] == [100 * k * MS for k in range(len(out_g))]
    assert (grid.sample_age(0.1), arrival.sample_age(0.1)) == (pytest.approx(0.2), 0.15)
    whole = SensingConfig.perfect(rate_hz=50.0, latency=0.04)
    a = run(OdometrySensor(whole, plant_dt=0.001), 200)
    b = run(OdometrySensor(dataclasses.replace(whole, timing="arrival"), plant_dt=0.001), 200)
    assert [(x, y) for x, y, _ in a] == [(x, y) for x, y, _ in b]
    assert whole.sample_age(0.02) == pytest.approx(0.04)
    with pytest.raises(SensingConfigError, match=r"sensing\.timing: must be one of grid, arrival"):
        SensingConfig(timing="late")


def test_called_only_at_control_instants():
    # the core may call only every 20 ms: each measurement still comes out once,
    # at the first call at or after it is due
    s = OdometrySensor(SensingConfig.perfect(rate_hz=50.0, latency=0.005), plant_dt=0.001)
    s.reset(0)
    got = [s.sample(k * 20 * MS, state(20 * k)) for k in range(10)]
    assert got[0] is None
    assert [g[0] for g in got[1:]] == [k * 20 * MS for k in range(9)]
    assert s.dropped == 0


def test_rate_and_latency_must_fit_the_plant_step():
    with pytest.raises(SensingConfigError, match=r"sensing.rate_hz: .*33.33 steps.*rates that fit: .*50.*25"):
        OdometrySensor(SensingConfig(rate_hz=30.0), plant_dt=0.001)
    with pytest.raises(SensingConfigError, match="sensing.latency: .*2.5 steps"):
        OdometrySensor(SensingConfig(latency=0.0025), plant_dt=0.001)
    with pytest.raises(SensingConfigError, match="faster than the plant"):
        OdometrySensor(SensingConfig(rate_hz=1000.0), plant_dt=0.002)
    for kw, field in (({"rate_hz": 0.0}, "sensing.rate_hz"), ({"latency": -0.01}, "sensing.latency"),
                      ({"position_std": (0.1, -0.1, 0.0)}, "sensing.position_std"),
                      ({"attitude_bias": (0.0, float("nan"), 0.0)}, "sensing.attitude_bias")):
        with pytest.raises(SensingConfigError, match=field):
            SensingConfig(**kw)
    with pytest.raises(SensingConfigError, match="sensing.lag: unknown field"):
        SensingConfig.from_dict({"lag": 1})
    c = SensingConfig.from_dict({"rate_hz": 25, "latency": 0.04})
    assert SensingConfig.from_dict(c.to_dict()) == c
    with pytest.raises(SensingConfigError, match="seed"):
        OdometrySensor().reset(-1)


def test_reproducible_for_a_seed():
    s = OdometrySensor(SensingConfig(), plant_dt=0.001)
    a, b, c = run(s, 2000, seed=7), run(s, 2000, seed=7), run(s, 2000, seed=8)
    assert len(a) == len(b) == len(c) > 0
    for (_, _, ma), (_, _, mb), (_, _, mc) in zip(a, b, c):
        assert ma.tobytes() == mb.tobytes()   # bit for bit
        assert ma.tobytes() != mc.tobytes()


def test_noise_statistics_and_bias():
    cfg = SensingConfig(rate_hz=100.0, latency=0.0, position_std=(0.1, 0.2, 0.002),
                        attitude_std=(0.01, 0.02, 0.03), linear_velocity_std=(0.01, 0.02, 0.03),
                        angular_velocity_std=(0.004, 0.005, 0.006),
                        position_bias=(0.5, 0.0, -0.1), attitude_bias=(0.0, 0.0, 0.05),
                        linear_velocity_bias=(0.0, 0.1, 0.0), angular_velocity_bias=(0.001, 0.0, 0.0))
    s = OdometrySensor(cfg, plant_dt=0.01)
    s.reset(123)
    N = 20000
    x = state(0)
    q = x[3:7]
    err = np.empty((N, 12))
    for k in range(N):
        _, m = s.sample(k * 10 * MS, x)
        err[k, 0:3] = m[0:3] - x[0:3]
        err[k, 6:12] = m[7:13] - x[7:13]
        # the small rotation: q^-1 (x) q_m as a rotation vector (body axes)
        qi = np.array([q[0], -q[1], -q[2], -q[3]])
        d = quat_mul(qi, m[3:7])
        d = d if d[0] >= 0 else -d
        ang = 2 * math.atan2(np.linalg.norm(d[1:]), d[0])
        err[k, 3:6] = d[1:] / np.linalg.norm(d[1:]) * ang
        assert abs(np.linalg.norm(m[3:7]) - 1) < 1e-12
    std = np.array(cfg.position_std + cfg.attitude_std + cfg.linear_velocity_std + cfg.angular_velocity_std)
    bias = np.array(cfg.position_bias + cfg.attitude_bias + cfg.linear_velocity_bias
                    + cfg.angular_velocity_bias)
    # mean within 5 standard errors, std within 5 % (N = 20000: the std's relative
    # standard error is 1/sqrt(2N) = 0.5 %)
    assert np.all(np.abs(err.mean(axis=0) - bias) < 5 * std / math.sqrt(N))
    np.testing.assert_allclose(err.std(axis=0), std, rtol=0.05)
    # independent components
    c = np.corrcoef(err.T)
    assert np.max(np.abs(c - np.eye(12))) < 0.05


def test_defaults_are_the_documented_bluerov2_figures():
    c = SensingConfig()
    assert (c.rate_hz, c.latency) == (50.0, 0.02)
    assert c.position_std == (0.1, 0.1, 0.002)
    assert c.attitude_std == pytest.approx((math.radians(0.5), math.radians(0.5), math.radians(1)))
    p = SensingConfig.perfect()
    s = OdometrySensor(p, plant_dt=0.001)
    s.reset(0)
    x = state(3)
    assert s.measure(x).tobytes() == x.tobytes()
