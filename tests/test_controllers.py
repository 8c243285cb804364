"""Controller plugins: discovery, gains and their validation, the laws against the
printed equations, Cv of eq. (16), singular points, the |tau| bound."""
import math
import warnings

import numpy as np
import pytest
import yaml

from rov_description import load_vehicle, model as M
from rov_description.model import VehicleModel
from rov_control.controllers import (ControllerConfigError, Measurement, Reference,
                                     UnknownControllerError, available_controllers,
                                     default_params, load_controller)
from rov_control.controllers import predefined_time as pt
from rov_control.controllers.base import COMMON_PARAMS, Param
from law_oracles import oracle

NAMES = ["ftsmc", "nftsmc", "ptnftsmc", "ptsmc"]
VEH = load_vehicle()
MODEL = VehicleModel(VEH)


def make(name, **gains):
    return load_controller(name)(MODEL, {**default_params(name), **gains})


def random_state(rng, scale=1.0):
    eta = rng.normal(size=6) * scale
    eta[4] = rng.uniform(-1.4, 1.4)
    eta_dot = rng.normal(size=6) * scale
    nu = M.J_inv(eta) @ eta_dot
    ref = Reference(rng.normal(size=6) * scale, rng.normal(size=6), rng.normal(size=6))
    return Measurement(eta, nu, eta_dot), ref


# ---- discovery and defaults ------------------------------------------------------
def test_the_four_controllers_are_found_by_entry_point_name():
    assert set(NAMES) <= set(available_controllers())
    for name in NAMES:
        cls = load_controller(name)
        assert cls.name == name
        assert set(COMMON_PARAMS) <= set(cls.PARAMS)


def test_unknown_controller_error_lists_the_available_ones():
    with pytest.raises(UnknownControllerError, match="'pid'.*ftsmc, nftsmc, ptnftsmc, ptsmc"):
        load_controller("pid")


def test_default_params_file_is_a_ros_params_file_matching_the_classes():
    from importlib import resources
    text = (resources.files("rov_control") / "config" / "controllers.yaml").read_text()
    data = yaml.safe_load(text)
    assert set(NAMES) <= set(data)
    for name in NAMES:
        gains = data[name]["ros__parameters"]
        assert gains == default_params(name)
        cls = load_controller(name)
        for k, v in gains.items():
            spec = cls.PARAMS[k]  # every key is a gain of the controller
            if spec.kind == "float":
                assert isinstance(v, float), f"{name}.{k} must be written as a float ({v!r})"
            # the class defaults are the file's (one source of truth is checked here)
            assert spec.default == v, f"{name}.{k}: class default {spec.default!r} != file {v!r}"
        cls(MODEL, gains)  # valid


def test_ptnftsmc_defaults_are_the_papers_gains():
    p = make("ptnftsmc").params
    assert {k: p[k] for k in ("alpha", "beta", "p1", "q1", "k1", "k2", "p2", "q2", "Tc")} == {
        "alpha": 76.0, "beta": 11.5, "p1": 3.0, "q1": 0.5, "k1": 0.4, "k2": 0.1,
        "p2": 1.5, "q2": 0.5, "Tc": 10.0}
    assert p["cv_mode"] == "paper" and p["switching"] == "sign"
    assert p["output_saturation"] is False


def test_ftsmc_estimate_of_eq38_is_the_papers_8_s():
    c = make("ftsmc")
    assert c.estimate_eq38() == pytest.approx(8.0)
    assert c.convergence_estimate() == pytest.approx(8.0)
    assert make("ptnftsmc", Tc=7.0).convergence_estimate() == 7.0
    assert make("ptsmc").convergence_estimate() == 10.0
    assert make("nftsmc").convergence_estimate() is None
    assert c.estimate_eq14() == pytest.approx(4.0)
    assert c.reaching_time_bound() == pytest.approx(math.pi, rel=1e-12)


# ---- validation --------------------------------------------------------------------
BAD = [
    ("ptnftsmc", "Tc", 0.0, "0 < value"), ("ptnftsmc", "Tc", -1.0, "0 < value"),
    ("ptnftsmc", "alpha", 0.0, "0 < value"), ("ptnftsmc", "beta", -2.0, "0 < value"),
    ("ptnftsmc", "p1", 1.0, "1 < value"), ("ptnftsmc", "q1", 1.0, "value < 1"),
    ("ptnftsmc", "q1", 0.0, "0 < value < 1"), ("ptnftsmc", "k1", 0.0, "0 < value"),
    ("ptnftsmc", "k2", -0.1, "0 < value"), ("ptnftsmc", "p2", 1.0, "1 < value"),
    ("ptnftsmc", "p2", 0.7, "1 < value"), ("ptnftsmc", "q2", 1.5, "0 < value < 1"),
    ("ptnftsmc", "cv_mode", "loose", "one of: paper, tight"),
    ("ptnftsmc", "Tc", float("nan"), "finite"), ("ptnftsmc", "Tc", float("inf"), "finite"),
    ("ptnftsmc", "Tc", "10", "a finite float"), ("ptnftsmc", "Tc", True, "a finite float"),
    ("nftsmc", "p", 0.5, "1 < value"), ("nftsmc", "q", 1.2, "value < 1"),
    ("nftsmc", "k1", 0.0, "0 < value"), ("nftsmc", "k2", 0.0, "0 < value"),
    ("ftsmc", "c", 0.0, "0 < value"), ("ftsmc", "p", 1.0, "1 < value"),
    ("ftsmc", "q", 0.0, "0 < value < 1"),
    ("ptsmc", "Tc", 0.0, "0 < value"), ("ptsmc", "alpha", 0.0, "0 < value"),
    ("ptsmc", "q", 1.0, "value < 1"), ("ptsmc", "cv_mode", "x", "one of"),
    ("ptsmc", "tau_bound", 0.0, "0 < value"), ("ftsmc", "switching", "sgn", "sign, sat, tanh"),
    ("nftsmc", "boundary_layer", 0.0, "0 < value"),
    ("ptnftsmc", "output_saturation", 1, "true or false"),
]


@pytest.mark.parametrize("name,gain,value,rule", BAD)
def test_out_of_range_gain_is_an_error_naming_gain_value_and_rule(name, gain, value, rule):
    with pytest.raises(ControllerConfigError) as ei:
        make(name, **{gain: value})
    msg = str(ei.value)
    assert f"'{gain}'" in msg and repr(value) in msg and rule in msg
    # the same through configure on a working controller, which keeps its gains
    c = make(name)
    before = dict(c.params)
    with pytest.raises(ControllerConfigError):
        c.configure({gain: value})
    assert c.params == before


def test_configure_is_atomic_and_merges():
    c = make("ptnftsmc")
    with pytest.raises(ControllerConfigError, match="'p1'"):
        c.configure({"Tc": 5.0, "p1": 0.5})  # one bad gain: nothing changes
    assert c.params["Tc"] == 10.0
    c.configure({"Tc": 5})  # int accepted for a float gain, stored as float
    assert c.params["Tc"] == 5.0 and isinstance(c.params["Tc"], float)
    assert c.params["alpha"] == 76.0  # others kept
    with pytest.raises(ControllerConfigError, match="'gamma' is unknown"):
        c.configure({"gamma": 1.0})


def test_param_rule_text():
    assert Param(1.0, "", lo=0.0, hi=1.0, lo_open=True).rule() == "a finite float, 0 < value <= 1"
    assert Param("a", "", kind="str", choices=("a", "b")).rule() == "one of: a, b"


# ---- the laws against the printed equations ---------------------------------------
def textbook_tau(meas, cmd):
    """Eq. (4) with the textbook matrices of eqs. (5)-(7): M_T cmd + C_T eta_dot + D_T eta_dot + g."""
    eta, eta_dot = meas.eta, meas.eta_dot
    return (M.M_T(VEH.M, eta) @ cmd + M.C_T(VEH.M, eta, eta_dot) @ eta_dot
            + M.D_T(VEH.D_lin, VEH.D_quad, eta, eta_dot) @ eta_dot
            + M.g_eta(VEH.W, VEH.B, VEH.r_g, VEH.r_b, eta))


def sgnpow(x, a):
    return np.sign(x) * np.abs(x) ** a


def expected_cmd(name, c, e, ed, dd):
    p = c.params
    sw = np.sign
    if name in ("ptnftsmc", "ptsmc"):
        if name == "ptnftsmc":
            k1, k2, p2, q2 = p["k1"], p["k2"], p["p2"], p["q2"]
        else:
            k1, k2, p2, q2 = p["alpha"], p["beta"], p["p"], p["q"]
        if name == "ptnftsmc":
            s = e + sgnpow(e, p["p1"]) / p["alpha"] + sgnpow(ed, p["q1"]) / p["beta"]  # (20)
        else:
            s = p["c"] * e + ed
        V = s * s / 2
        if p["cv_mode"] == "paper":  # eq. (16) as printed, magnitudes
            cv_far = abs(1 / k1 ** (1 / p2) * 2 ** (p2 - 1) / (1 - p2) * k1 ** ((1 - p2) / p2))
            cv_near = 1 / k2 ** (1 / q2) / (1 - q2) * k2 ** ((1 - q2) / q2)
            cv = np.where(V > 1, cv_far, cv_near)
        else:
            cv = pt.cv_tight(k1, k2, p2, q2)
        reach = -(cv / p["Tc"]) * (k1 / 2 ** p2 * np.abs(s) ** (2 * p2 - 1)
                                  + k2 / 2 ** q2 * np.abs(s) ** (2 * q2 - 1)) * sw(s)
        if name == "ptnftsmc":  # (22)
            return (p["beta"] / p["q1"] * np.abs(ed) ** (1 - p["q1"])
                    * (reach - ed - p["p1"] / p["alpha"] * np.abs(e) ** (p["p1"] - 1) * ed) + dd)
        return reach + dd - p["c"] * ed  # (39)
    if name == "nftsmc":  # Section IV-C
        s = e + sgnpow(e, p["p"]) / p["alpha"] + sgnpow(ed, p["q"]) / p["beta"]
        return (p["beta"] / p["q"] * np.abs(ed) ** (1 - p["q"])
                * (-p["k1"] * s - p["k2"] * sw(s) - ed - p["p"] / p["alpha"] * np.abs(e) ** (p["p"] - 1) * ed)
                + dd)
    s = p["c"] * e + ed  # FTSMC (37)
    return (-(np.abs(s) ** (2 * p["p"] - 1) / 2 ** p["p"] + np.abs(s) ** (2 * p["q"] - 1) / 2 ** p["q"])
            * sw(s) + dd - p["c"] * ed)


@pytest.mark.parametrize("name,gains", [
    ("ptnftsmc", {}), ("ptnftsmc", {"cv_mode": "tight", "Tc": 3.0}),
    ("ptnftsmc", {"alpha": 5.0, "beta": 2.0, "p1": 1.7, "q1": 0.7, "k1": 2.0, "k2": 0.3,
                  "p2": 2.5, "q2": 0.6}),
    ("nftsmc", {}), ("ftsmc", {}), ("ftsmc", {"p": 2.0, "q": 0.75, "c": 0.7}),
    ("ptsmc", {}), ("ptsmc", {"cv_mode": "tight"}),
])
def test_tau_is_the_printed_law_through_the_textbook_model(name, gains):
    c = make(name, **gains)
    rng = np.random.default_rng(7)
    for _ in range(25):
        meas, ref = random_state(rng, scale=rng.choice([0.3, 1.0, 3.0]))
        out = c.compute(meas, ref)
        e = meas.eta - ref.eta_d
        ed = meas.eta_dot - ref.eta_d_dot
        cmd = expected_cmd(name, c, e, ed, ref.eta_d_ddot)
        expected = textbook_tau(meas, cmd)
        np.testing.assert_allclose(out.tau_raw, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
        np.testing.assert_array_equal(out.tau, out.tau_raw)  # bound far away
        np.testing.assert_allclose(out.e, e)
        np.testing.assert_allclose(out.e_dot, ed)
        assert not out.saturated


@pytest.mark.parametrize("gains", [
    {}, {"cv_mode": "tight"}, {"switching": "sat"}, {"switching": "tanh", "boundary_layer": 0.3},
    {"q2": 0.3}, {"p1": 1.2, "q1": 0.2},
])
def test_ptnftsmc_float_path_equals_the_array_path(gains):
    _check_fast_equals_array_path(make("ptnftsmc", **gains))


@pytest.mark.parametrize("name,gains", [
    ("nftsmc", {}), ("nftsmc", {"switching": "sat"}), ("nftsmc", {"p": 1.2, "q": 0.2}),
    ("ftsmc", {}), ("ftsmc", {"switching": "tanh", "boundary_layer": 0.3}), ("ftsmc", {"q": 0.3}),
    ("ptsmc", {}), ("ptsmc", {"cv_mode": "tight"}), ("ptsmc", {"switching": "sat", "q": 0.3}),
])
def test_every_compiled_law_equals_its_array_path(name, gains):
    """Each controller's compiled law (the one that ships) against its numpy form,
    the printed equation written with arrays (tests/law_oracles.py)."""
    _check_fast_equals_array_path(make(name, **gains))


def _check_fast_equals_array_path(c):
    assert c._kernel is not None
    slow_law = oracle(c)
    rng = np.random.default_rng(11)
    for _ in range(200):
        e = rng.normal(size=6) * rng.choice([1e-3, 0.3, 2.0, 20.0])
        ed = rng.normal(size=6) * rng.choice([1e-4, 0.3, 2.0, 20.0])
        e[rng.integers(6)] = 0.0
        ed[rng.integers(6)] = 0.0
        dd = rng.normal(size=6)
        fast = c._law_rows(e, ed, dd)
        slow = slow_law(e, ed, dd)
        for a, b in zip(fast, slow):
            # numpy's tanh is not libm's (they differ by an ulp): an absolute
            # slack of a few ulps of the largest entry for sums that cancel
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15 * max(1.0, np.abs(b).max()))


def test_ptnftsmc_output_reports_cv_phase_and_reaching_per_dof():
    c = make("ptnftsmc")
    cv1, cv2 = pt.cv_paper(0.4, 0.1, 1.5, 0.5)
    meas = Measurement(np.array([3.0, 0.1, 0, 0, 0, 0]), np.zeros(6), np.array([0.5, 0.2, 0, 0, 0, 0]))
    out = c.compute(meas, Reference(np.zeros(6), np.zeros(6), np.zeros(6)))
    V = out.s ** 2 / 2
    assert V[0] > 1 and V[1] < 1
    np.testing.assert_array_equal(out.phase[:2], [1.0, 0.0])
    assert out.cv[0] == pytest.approx(cv1) and out.cv[1] == pytest.approx(cv2)
    # s * reaching = -(Cv/Tc)(k1 V^p2 + k2 V^q2): the reaching law (25) per DOF
    np.testing.assert_allclose(out.s * out.reaching,
                               -(out.cv / 10.0) * (0.4 * V ** 1.5 + 0.1 * V ** 0.5), rtol=1e-12)
    c.configure({"cv_mode": "tight"})
    out = c.compute(meas, Reference(np.zeros(6), np.zeros(6), np.zeros(6)))
    np.testing.assert_allclose(out.cv, 5 * math.pi)


# ---- Cv of eq. (16) ----------------------------------------------------------------
def numeric_F_inf(k1, k2, p2, q2):
    """int_0^inf dV/(k1 V^p2 + k2 V^q2) by the trapezoidal rule in log V over the whole
    line (exponentially accurate for this smooth, exponentially decaying integrand)."""
    u = np.linspace(-400.0, 400.0, 400001)
    with np.errstate(over="ignore"):  # 1/inf = 0 far out
        f = 1.0 / (k1 * np.exp((p2 - 1) * u) + k2 * np.exp((q2 - 1) * u))
    return float(np.trapezoid(f, u))


@pytest.mark.parametrize("k1,k2,p2,q2", [
    (0.4, 0.1, 1.5, 0.5), (1.0, 1.0, 1.5, 0.5), (2.0, 0.05, 3.0, 0.2), (0.3, 4.0, 1.1, 0.9),
    (1.0, 1.0, 2.0, 0.75),
])
def test_tight_cv_closed_form_equals_the_integral(k1, k2, p2, q2):
    closed = pt.cv_tight(k1, k2, p2, q2)
    assert closed == pytest.approx(numeric_F_inf(k1, k2, p2, q2), rel=1e-9)
    assert pt.F(math.inf, k1, k2, p2, q2) == closed
    # F(V0) from the module's quadrature tends to the closed form; for large V0 the
    # rest is int_V0^inf dV/(k1 V^p2 (1 + k2/k1 V^(q2-p2))), two terms of its series
    for V0 in (1e30, 1e40):
        tail = (V0 ** (1 - p2) / (k1 * (p2 - 1))
                - k2 / k1 ** 2 * V0 ** (1 + q2 - 2 * p2) / (2 * p2 - q2 - 1))
        assert pt.F(V0, k1, k2, p2, q2) + tail == pytest.approx(closed, rel=1e-9)


def test_tight_cv_of_the_papers_gains_is_5_pi():
    assert pt.cv_tight(0.4, 0.1, 1.5, 0.5) == pytest.approx(5 * math.pi, rel=1e-14)


def test_paper_cv_of_the_papers_gains_and_simplified_forms():
    cv1, cv2 = pt.cv_paper(0.4, 0.1, 1.5, 0.5)
    assert cv1 == pytest.approx(2 ** 0.5 / (0.4 * 0.5), rel=1e-14)  # 7.071
    assert cv2 == pytest.approx(20.0, rel=1e-14)
    rng = np.random.default_rng(3)
    for _ in range(20):
        k1, k2 = rng.uniform(0.05, 5, 2)
        p2, q2 = rng.uniform(1.05, 4), rng.uniform(0.05, 0.95)
        a, b = pt.cv_paper(k1, k2, p2, q2)
        assert a == pytest.approx(2 ** (p2 - 1) / (k1 * (p2 - 1)), rel=1e-12)
        assert b == pytest.approx(1 / (k2 * (1 - q2)), rel=1e-12)


def test_F_at_finite_V0_matches_the_closed_form_for_p2_1_5_q2_0_5():
    # V = w^2: int_0^V0 dV/(k1 V^1.5 + k2 V^0.5) = 2/sqrt(k1 k2) atan(sqrt(V0 k1/k2))
    k1, k2 = 0.4, 0.1
    for V0 in (1e-6, 0.3, 1.0, 21.5, 268.0, 1e5):
        exact = 2 / math.sqrt(k1 * k2) * math.atan(math.sqrt(V0 * k1 / k2))
        assert pt.F(V0, k1, k2, 1.5, 0.5) == pytest.approx(exact, rel=1e-12)


def test_reaching_time_of_the_ode_matches_F():
    """Integrate V_dot = -(Cv/Tc)(k1 V^p2 + k2 V^q2) (RK4 in s) and compare the
    hitting time of V = 0 with Tc F(V0)/Cv, both Cv modes."""
    k1, k2, p2, q2, Tc = 0.4, 0.1, 1.5, 0.5, 10.0
    cv_t = pt.cv_tight(k1, k2, p2, q2)
    cv1, cv2 = pt.cv_paper(k1, k2, p2, q2)
    for V0 in (0.5, 50.0, 5000.0):
        for mode in ("tight", "paper"):
            def sdot(s):
                V = s * s / 2
                cv = cv_t if mode == "tight" else (cv1 if V > 1 else cv2)
                return -(cv / Tc) * (k1 / 2 ** p2 * abs(s) ** (2 * p2 - 1)
                                     + k2 / 2 ** q2 * abs(s) ** (2 * q2 - 1))
            s, t, h = math.sqrt(2 * V0), 0.0, 1e-4
            while s > 0:
                k_1 = sdot(s)
                k_2 = sdot(max(s + h / 2 * k_1, 0))
                k_3 = sdot(max(s + h / 2 * k_2, 0))
                k_4 = sdot(max(s + h * k_3, 0))
                s += h / 6 * (k_1 + 2 * k_2 + 2 * k_3 + k_4)
                t += h
            expected = (pt.reaching_time(V0, Tc, cv_t, k1, k2, p2, q2) if mode == "tight"
                        else pt.reaching_time_paper(V0, Tc, k1, k2, p2, q2))
            assert t == pytest.approx(expected, abs=2e-3)
            if mode == "tight":
                assert t < Tc
    # the literal law is bounded by F(1)/Cv2 + (F(inf)-F(1))/Cv1 in units of Tc, > 1
    assert 1.0 < pt.paper_bound(k1, k2, p2, q2) < 1 + 2 ** (1 - p2)


# ---- singular points, bound, saturation, bad input ----------------------------------
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("gains", [{}, {"switching": "sat"}, {"switching": "tanh"}])
def test_singular_points_give_finite_output_without_warnings(name, gains):
    c = make(name, **gains)
    zero = np.zeros(6)
    cases = []
    for theta in (math.pi / 2, -math.pi / 2, 3 * math.pi / 2):
        eta = np.array([1.0, 2.0, 3.0, 0.4, theta, -0.2])
        cases.append(Measurement(eta, np.ones(6), np.array([0.1, 0.0, 0.3, 1.0, 0.5, 2.0])))
    cases.append(Measurement(zero, zero, zero))                       # e = 0, e_dot = 0, s = 0
    cases.append(Measurement(np.array([1.0, 0, 0, 0, 0, 0]), zero, zero))  # e_dot = 0, e != 0
    cases.append(Measurement(zero, zero, np.array([0.2, 0, 0, 0, 0, 0])))  # e = 0, e_dot != 0
    ref = Reference(zero, zero, zero)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for meas in cases:
            out = c.compute(meas, ref)
            for f in ("tau", "tau_raw", "s", "reaching", "cv", "phase"):
                assert np.isfinite(getattr(out, f)).all(), (f, meas)
    if name in ("ptnftsmc", "nftsmc"):
        # e_dot = 0: the nonsingular factor |e_dot|^(1-q1) vanishes, the command is eta_d_ddot
        out = c.compute(cases[-2], ref)
        np.testing.assert_allclose(out.tau, textbook_tau(cases[-2], zero), atol=1e-12)


def test_small_q2_singular_exponent_is_guarded():
    c = make("ptnftsmc", q2=0.3)  # |s|^(2 q2 - 1) = |s|^-0.4
    zero = np.zeros(6)
    for e0 in (0.0, 1e-300, 5e-324):
        meas = Measurement(np.array([e0, 0, 0, 0, 0, 0]), zero, np.array([0.1, 0, 0, 0, 0, 0]))
        out = c.compute(meas, Reference(zero, zero, zero))
        assert np.isfinite(out.tau).all() and np.isfinite(out.reaching).all()


@pytest.mark.parametrize("name", NAMES)
def test_huge_errors_give_the_bound_not_nan(name):
    """Errors far beyond anything physical whose law stays finite: the |tau| bound acts."""
    c = make(name)
    zero = np.zeros(6)
    meas = Measurement(np.array([1e20, -1e15, 0, 0, 0, 0]), zero,
                       np.array([1e20, 0, 0, 0, 0, 0]))
    out = c.compute(meas, Reference(zero, zero, zero))
    assert np.isfinite(out.tau).all() and np.isfinite(out.tau_raw[:2]).all()
    assert out.saturated
    assert np.abs(out.tau).max() <= c.params["tau_bound"]
    assert c.n_bounded == 1


@pytest.mark.parametrize("name", NAMES)
def test_a_law_that_overflows_raises_law_non_finite_and_commands_nothing(name):
    """|e| ~ 1e200: |e|^p overflows. The compiled law gives inf/NaN, the interpreted
    one (NUMBA_DISABLE_JIT=1) would raise OverflowError: both are LawNonFinite,
    for the caller to hold its last safe command (rov_control.core)."""
    from rov_control.controllers.base import LawNonFinite

    c = make(name)
    zero = np.zeros(6)
    meas = Measurement(np.array([1e200, -1e150, 0, 0, 0, 0]), zero,
                       np.array([1e200, 0, 0, 0, 0, 0]))
    with pytest.raises(LawNonFinite, match="overflowed"):
        c.compute(meas, Reference(zero, zero, zero))
    assert c.n_steps == 0


def test_tau_bound_acts_per_axis_and_is_reported():
    c = make("ptnftsmc", tau_bound=50.0)
    meas = Measurement(np.array([5.0, 0, 0, 0, 0, 0]), np.zeros(6), np.array([0.3, 0, 0, 0, 0, 0]))
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    out = c.compute(meas, ref)
    assert abs(out.tau_raw[0]) > 50.0 and out.tau[0] == math.copysign(50.0, out.tau_raw[0])
    np.testing.assert_array_equal(out.tau[1:], np.clip(out.tau_raw[1:], -50, 50))
    assert out.saturated and c.n_bounded == 1 and c.n_steps == 1
    c.reset()
    assert c.n_bounded == 0 and c.n_steps == 0
    small = c.compute(Measurement(np.zeros(6), np.zeros(6), np.zeros(6)), ref)
    assert not small.saturated  # only g, about 1 N


def test_output_saturation_clips_to_the_thruster_tau_max():
    c = make("ftsmc", output_saturation=True)
    meas = Measurement(np.array([5.0, -5.0, 5.0, 1.0, -1.0, 1.0]), np.zeros(6), np.zeros(6))
    out = c.compute(meas, Reference(np.zeros(6), np.zeros(6), np.zeros(6)))
    np.testing.assert_array_equal(out.tau, np.clip(out.tau_raw, -VEH.tau_max, VEH.tau_max))
    assert out.saturated and (np.abs(out.tau_raw) > VEH.tau_max).any()


def test_switching_functions_remove_the_discontinuity_at_s_0():
    zero = np.zeros(6)
    ref = Reference(zero, zero, zero)
    for sw in ("sign", "sat", "tanh"):
        c = make("ftsmc", switching=sw, boundary_layer=0.1)
        r = [c.compute(Measurement(np.array([x, 0, 0, 0, 0, 0]), zero, zero), ref).reaching[0]
             for x in (-1e-6, 1e-6)]
        jump = abs(r[1] - r[0])
        if sw == "sign":
            assert jump == pytest.approx(2 / 2 ** 0.5, rel=1e-3)  # 2 * 1/2^q with q = 0.5
        else:
            assert jump < 1e-4


@pytest.mark.parametrize("field,index", [("eta", 0), ("eta_dot", 2), ("nu", 4)])
def test_non_finite_measurement_is_an_error_naming_the_field(field, index):
    c = make("ptnftsmc")
    vals = {"eta": np.zeros(6), "nu": np.zeros(6), "eta_dot": np.zeros(6)}
    vals[field][index] = float("nan")
    with pytest.raises(ValueError, match=f"measurement.{field}"):
        c.compute(Measurement(**vals), Reference(np.zeros(6), np.zeros(6), np.zeros(6)))
    with pytest.raises(ValueError, match="reference.eta_d_ddot: must have 6"):
        c.compute(Measurement(np.zeros(6), np.zeros(6), np.zeros(6)),
                  Reference(np.zeros(6), np.zeros(6), np.zeros(5)))
