"""rov_description.thrusters: B, the T200 curve, allocation policy, envelope."""
from __future__ import annotations

import itertools
import math
from importlib import resources

import numpy as np
import pytest
import yaml

from rov_description import VehicleError, load_vehicle
from rov_description.thrusters import Allocator, ThrusterModel
from rov_description.vehicle import vehicle_from_dict


@pytest.fixture(scope="module")
def tm():
    return ThrusterModel(load_vehicle())


def shipped_dict():
    path = resources.files("rov_description") / "vehicles" / "bluerov2_heavy.yaml"
    return yaml.safe_load(path.read_text())


def random_wrenches(tm, n, seed, scale):
    """Wrenches inside (scale < 1) or mostly beyond (scale > 1) the inscribed box."""
    rng = np.random.default_rng(seed)
    box = tm.inscribed_box()
    return rng.uniform(-1, 1, (n, 6)) * box * scale


# ---- B and the vehicle file

def test_B_column_by_hand(tm):
    # T1 at r = (0.156, 0.111, 0.085) m pushing along d = (1, -1, 0)/sqrt 2:
    # r x d = (ry dz - rz dy, rz dx - rx dz, rx dy - ry dx)
    s = 1 / math.sqrt(2)
    rx, ry, rz = 0.156, 0.111, 0.085
    dx, dy, dz = s, -s, 0.0
    col = [dx, dy, dz, ry * dz - rz * dy, rz * dx - rx * dz, rx * dy - ry * dx]
    np.testing.assert_allclose(tm.B[:, 0], col, rtol=0, atol=1e-12)
    # T5: vertical at (0.12, 0.218, 0) pushing up (-z in FRD): K = -0.218, M = 0.12
    np.testing.assert_allclose(tm.B[:, 4], [0, 0, -1, -0.218, 0.12, 0], atol=1e-12)
    assert tm.B.shape == (6, 8) and np.linalg.matrix_rank(tm.B) == 6


def test_vehicle_file_names_voltage_limits(tm):
    v = load_vehicle()
    assert v.thrusters.names == tuple(f"t{i}" for i in range(1, 9)) == tm.names
    assert v.thrusters.voltage == 16.0 and tm.voltage == 16.0
    assert tm.f_max.tolist() == [50.0] * 8 and tm.f_min.tolist() == [-40.0] * 8
    assert "T200 Public Performance Data" in v.thrusters.curve.source


def test_vehicle_file_curve_rules():
    d = shipped_dict()
    d["thrusters"]["max_forward"] = 45.0
    with pytest.raises(VehicleError, match=r"thrusters.max_forward.*disagrees with the curve at 16.0 V"):
        vehicle_from_dict(d)
    d = shipped_dict()
    d["thrusters"]["voltage"] = 24.0
    with pytest.raises(VehicleError, match=r"thrusters.voltage.*\[10.0, 20.0\]"):
        vehicle_from_dict(d)
    d = shipped_dict()
    d["thrusters"]["curve"]["cited"]["voltage"] = [16.0, 12.0]
    with pytest.raises(VehicleError, match="cited.voltage.*ascending"):
        vehicle_from_dict(d)
    d = shipped_dict()
    d["thrusters"]["names"] = ["a"] * 8
    with pytest.raises(VehicleError, match="thrusters.names.*distinct"):
        vehicle_from_dict(d)
    d = shipped_dict()
    d["thrusters"]["curve"]["dead_band"] = 500.0
    with pytest.raises(VehicleError, match="curve.dead_band"):
        vehicle_from_dict(d)
    d = shipped_dict()
    del d["thrusters"]["curve"], d["thrusters"]["voltage"], d["thrusters"]["names"]
    v = vehicle_from_dict(d)  # the old form still loads: default names, no curve
    assert v.thrusters.names[0] == "t1" and v.thrusters.curve is None
    m = ThrusterModel(v)
    assert m.f_max[0] == 50.0 and m.f_min[0] == -40.0
    with pytest.raises(ValueError, match="no thrust curve"):
        m.pwm([1.0] * 8)


# ---- the T200 curve

def test_curve_cited_points_and_voltage_model(tm):
    c = tm.curve
    assert (c.max_forward(16.0), c.max_reverse(16.0)) == (50.0, 40.0)
    assert (c.max_forward(12.0), c.max_reverse(12.0)) == (35.0, 29.0)
    # power law through the two cited points
    a = math.log(50 / 35) / math.log(16 / 12)
    assert c.max_forward(14.0) == pytest.approx(35 * (14 / 12) ** a, rel=1e-12)
    assert c.max_forward(20.0) == pytest.approx(50 * (20 / 16) ** a, rel=1e-12)
    assert 35 < c.max_forward(14.0) < 50 and c.max_reverse(10.0) < 29
    for V in (9.9, 20.1, float("nan")):
        with pytest.raises(ValueError, match=r"voltage: must be in \[10.0, 20.0\] V"):
            c.max_forward(V)
    m12 = ThrusterModel(load_vehicle(), voltage=12.0)
    assert m12.f_max[0] == 35.0 and m12.f_min[0] == -29.0


def test_curve_shape_dead_band_and_ends(tm):
    c, V = tm.curve, 16.0
    assert c.thrust(1900.0, V) == 50.0 and c.thrust(1100.0, V) == -40.0
    assert c.thrust(1500.0, V) == 0.0
    np.testing.assert_array_equal(c.thrust([1476.0, 1490.0, 1524.0], V), 0.0)  # dead band
    assert c.thrust(1525.0, V) == pytest.approx(50 * (25 / 400) ** 2)
    assert c.thrust(1700.0, V) == pytest.approx(50 * 0.25)  # quadratic: half pulse, quarter thrust
    assert c.thrust(2500.0, V) == 50.0 and c.thrust(500.0, V) == -40.0  # clipped pulse
    fwd, rev = c.dead_band_forces(V)
    assert fwd == pytest.approx(50 / 256) and rev == pytest.approx(40 / 256)


def test_pwm_round_trip(tm):
    c, V = tm.curve, 16.0
    fwd, rev = c.dead_band_forces(V)
    f = np.concatenate([np.linspace(-40, -rev * 1.000001, 500), np.linspace(fwd * 1.000001, 50, 500)])
    np.testing.assert_allclose(c.thrust(c.pwm(f, V), V), f, rtol=1e-12, atol=1e-12)
    p = np.concatenate([np.linspace(1100, 1475, 300), np.linspace(1525, 1900, 300)])
    np.testing.assert_allclose(c.pwm(c.thrust(p, V), V), p, rtol=0, atol=1e-9)
    # inside the dead band: the pulse is inside it and the thrust is 0
    small = np.array([0.5 * fwd, -0.5 * rev])
    pw = c.pwm(small, V)
    assert np.all(np.abs(pw - 1500) < 25) and np.all(c.thrust(pw, V) == 0)
    assert c.pwm(0.0, V) == 1500.0
    assert c.pwm(80.0, V) == 1900.0 and c.pwm(-80.0, V) == 1100.0
    with pytest.raises(ValueError, match="thrust: every entry must be finite"):
        c.pwm([float("nan")], V)


def test_power_model(tm):
    c = tm.curve
    assert c.power(0.0) == 0.0
    assert c.power(50.0) == pytest.approx(1.1 * 50 ** 1.5)
    assert c.power(-40.0) == pytest.approx(1.1 * 40 ** 1.5)
    assert c.power(20.0) / c.power(10.0) == pytest.approx(2 ** 1.5)


# ---- allocation

@pytest.mark.slow
def test_alloc_exact_when_feasible_and_inside_limits(tm):
    taus = random_wrenches(tm, 400, 1, 0.999)
    for tau in taus:
        f = tm.alloc(tau)
        assert np.all(f >= tm.f_min) and np.all(f <= tm.f_max)
        assert np.max(np.abs(tm.B @ f - tau)) < 1e-9
    # beyond the box but still feasible (checked by the LP): exact too
    rng = np.random.default_rng(2)
    n = 0
    for _ in range(200):
        tau = rng.uniform(-1, 1, 6) * np.abs(tm.axis_limits()[:, 1]) * 0.6
        if tm.max_scale(tau) > 1.0 + 1e-6:
            n += 1
            assert np.max(np.abs(tm.B @ tm.alloc(tau) - tau)) < 1e-9
    assert n > 20


def test_alloc_inside_limits_always(tm):
    for tau in random_wrenches(tm, 400, 3, 4.0):
        f = tm.alloc(tau)
        assert np.all(f >= tm.f_min) and np.all(f <= tm.f_max)
    with pytest.raises(ValueError, match="tau: must be 6 finite numbers"):
        tm.alloc([1, 2, 3, 4, 5, float("nan")])


def test_alloc_is_min_norm_when_feasible(tm):
    # well inside: the min ||f|| solution B^+ tau (within limits) is the answer
    tau = np.array([10.0, -5.0, 8.0, 0.5, -0.3, 1.0])
    f = tm.alloc(tau)
    np.testing.assert_allclose(f, np.linalg.pinv(tm.B) @ tau, rtol=0, atol=1e-4)


def test_infeasible_priority_heave_kept_when_surge_saturates(tm):
    lim = tm.axis_limits()
    # surge at twice its reach with 54 N of heave (at 90 N the front vertical
    # thrusters, which also hold the pitch moment of the saturated horizontal
    # ones, 10.8 N m, run out too: then heave and pitch share the shortfall)
    tau = np.array([2.0 * lim[0, 1], 0.0, 0.3 * lim[2, 1], 0.0, 0.0, 0.0])
    f = tm.alloc(tau)
    got = tm.B @ f
    assert got[2] == pytest.approx(tau[2], abs=1e-4)             # heave kept
    assert np.max(np.abs(got[3:5])) < 1e-3                        # level
    assert got[0] == pytest.approx(lim[0, 1], rel=1e-3)           # surge: as much as there is
    # and the priority is the weights': with them equal, heave is no longer kept exactly
    flat = Allocator(tm.B, tm.f_min, tm.f_max, weights=(1, 1, 1, 1, 1, 1))
    tau2 = np.array([0.0, 0.0, 1.5 * lim[2, 1], 0.8 * lim[3, 1], 0.0, 0.0])
    g_w, g_flat = tm.B @ tm.alloc(tau2), tm.B @ flat.alloc(tau2)
    err_w = np.abs(g_w - tau2)
    err_flat = np.abs(g_flat - tau2)
    assert err_w[3] < err_flat[3]  # roll (weight 50 vs 10 for heave) is favoured


def test_compiled_equals_library_oracle(tm):
    taus = np.vstack([random_wrenches(tm, 150, 4, 0.99), random_wrenches(tm, 150, 5, 3.0)])
    for tau in taus:
        f, g = tm.alloc(tau), tm.alloc_reference(tau)
        assert np.all(g >= tm.f_min) and np.all(g <= tm.f_max)
        np.testing.assert_allclose(tm.B @ f, tm.B @ g, rtol=0, atol=1e-6)
        np.testing.assert_allclose(f, g, rtol=0, atol=1e-5)


def test_allocator_rejects_bad_setup(tm):
    with pytest.raises(ValueError, match="weights"):
        Allocator(tm.B, tm.f_min, tm.f_max, weights=(1, 1, 1, 1, 1, 0))
    with pytest.raises(ValueError, match="lower, upper"):
        Allocator(tm.B, -tm.f_min, tm.f_max)
    with pytest.raises(ValueError, match="regularisation"):
        Allocator(tm.B, tm.f_min, tm.f_max, regularisation=0.0)


# ---- envelope

def test_axis_limits_and_box_overstatement(tm):
    v = load_vehicle()
    lim = tm.axis_limits()
    ratio = lim[:, 1] / v.tau_max
    # the measurement: roll alone 0.88 of its box, pitch 0.75
    assert ratio[3] == pytest.approx(0.88, abs=0.005)
    assert ratio[4] == pytest.approx(0.75, abs=0.005)
    # surge and sway together 0.56
    assert tm.max_scale(np.r_[v.tau_max[:2], 0, 0, 0, 0]) == pytest.approx(0.5625, abs=1e-6)
    # surge alone: the four horizontal thrusters at 45 deg, two forward two reverse
    assert lim[0, 1] == pytest.approx(2 * math.sqrt(0.5) * (50 + 40), rel=1e-9)


def test_feasible_rows_equals_feasible_row_by_row(tm):
    # inside, beyond and on the boundary of the envelope (scaled to max_scale and a hair
    # either side), where the compiled rows' loop must agree with the one-call form
    taus = np.vstack([random_wrenches(tm, 200, 5, 0.9), random_wrenches(tm, 200, 6, 1.6)])
    edge = []
    for d in random_wrenches(tm, 20, 7, 1.0):
        s = tm.max_scale(d)
        edge += [d * s * (1 - 1e-3), d * s * (1 + 1e-3)]
    taus = np.vstack([taus, edge])
    want = np.array([tm.feasible(x) for x in taus])
    assert 0 < want.sum() < want.size
    assert np.array_equal(tm.feasible_rows(taus), want)
    assert tm.feasible_rows(np.zeros((0, 6))).shape == (0,)
    with pytest.raises(ValueError, match="taus"):
        tm.feasible_rows(np.full((2, 6), np.nan))


def test_inscribed_box_vertices_feasible_tau_max_box_not(tm):
    box = tm.inscribed_box()
    assert np.all(box > 0)
    for sg in itertools.product((-1.0, 1.0), repeat=6):
        vert = np.array(sg) * box
        assert tm.max_scale(vert) >= 1.0
        assert tm.feasible(vert)
    # a little larger is not feasible at some vertex
    assert not all(tm.feasible(np.array(sg) * box * 1.01, exact=True)
                   for sg in itertools.product((-1.0, 1.0), repeat=6))
    tmax = load_vehicle().tau_max
    for sg in itertools.product((-1.0, 1.0), repeat=6):
        assert not tm.feasible(np.array(sg) * tmax)
        assert not tm.feasible(np.array(sg) * tmax, exact=True)


def test_feasible_agrees_with_lp(tm):
    rng = np.random.default_rng(7)
    lim = np.abs(tm.axis_limits()[:, 1])
    agree = 0
    for _ in range(200):
        tau = rng.uniform(-1, 1, 6) * lim * 0.5
        s = tm.max_scale(tau)
        if abs(s - 1) < 1e-3:
            continue  # too close to the boundary to call
        assert tm.feasible(tau) == (s > 1)
        agree += 1
    assert agree > 150


@pytest.mark.parametrize("n", [16, 20])
def test_alloc_past_the_frame_scratch_equals_the_oracle(n):
    # 16 thrusters: the temporaries in the frame (kernels.scratch); 20: beyond its room,
    # the heap path of _bvls and _polish (allocation._bvls_heap, _polish_heap). Both
    # give the oracle's allocation, inside the limits
    rng = np.random.default_rng(n)
    al = Allocator(rng.normal(size=(6, n)), -rng.uniform(20.0, 40.0, n), rng.uniform(20.0, 40.0, n))
    for tau in rng.normal(scale=60.0, size=(40, 6)):
        f, g = al.alloc(tau), al.alloc_reference(tau)
        assert np.all(f >= al.lower) and np.all(f <= al.upper)
        np.testing.assert_allclose(f, g, rtol=0, atol=1e-5)
