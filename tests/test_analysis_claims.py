"""The paper's claims: verdicts on runs with known shapes (built from arrays,
no bags), including the 'not comparable' rules."""
from __future__ import annotations

import numpy as np

from rov_bringup.analysis import synth
from rov_bringup.analysis.claims import evaluate, ftsmc_estimate
from rov_bringup.analysis.load import Run
from rov_bringup.analysis.metrics import Settings, run_metrics

X0 = [20.0, 10.0, -10.0, -10.0, 10.0, 10.0]
DT = 0.01


def make_run(label, controller, tc, t_conv, duration=60.0, x0=X0, suite=None, gains=None, **kw):
    t = np.arange(0.0, duration, DT)
    e0 = np.array(x0) - synth.spiral36(np.zeros(1))[0]
    e0[3:] = x0[3:]
    eta, eta_d, tau, state = synth.synthetic_run(t, e0, t_conv, **kw)
    from rov_bringup.analysis.metrics import euler_to_quat_v
    return Run(path=f"/x/{label}", label=label, suite=suite or label.split("/")[0],
               controller=controller, tc=tc, initial_state=list(x0), trajectory="spiral36",
               engine="test", record={}, gains=gains or {}, node_stats={},
               t=t, eta=eta, eta_d=eta_d, e=eta - eta_d, q=euler_to_quat_v(eta[:, 3:]),
               nu=np.zeros((t.size, 6)), t_tau=t, tau=tau, t_state=t, state=state)


def verdicts(runs):
    s = Settings()
    M = {id(r): run_metrics(r, s) for r in runs}
    return {c["id"]: c for c in evaluate(runs, M, s)}


def suite_c(duration=60.0, ptsmc_conv=14.0, ftsmc_conv=40.0, nf_noise=0.1):
    return [
        make_run("C/ptnftsmc", "ptnftsmc", 10.0, 10.0, duration, chatter=0.5, noise=1e-3),
        make_run("C/nftsmc", "nftsmc", None, 6.0, duration, chatter=8.0, noise=nf_noise,
                 bump=(55.0, 0.5, 1.0)),
        make_run("C/ftsmc", "ftsmc", None, ftsmc_conv, duration, chatter=1.0, noise=1e-3,
                 gains={"p": 1.5, "q": 0.5}),
        make_run("C/ptsmc", "ptsmc", 10.0, ptsmc_conv, duration, chatter=1.0, noise=1e-3),
    ]


def test_eq38_estimate():
    assert ftsmc_estimate({"p": 1.5, "q": 0.5}) == 8.0
    assert ftsmc_estimate({"p": 1.0, "q": 0.5}) is None
    assert ftsmc_estimate({}) is None


def test_suite_c_shapes_the_paper_describes_are_reproduced():
    v = verdicts(suite_c())
    assert v["C2"]["verdict"] == "reproduced", v["C2"]
    assert v["C3c"]["verdict"] == "reproduced", v["C3c"]
    # the invented FTSMC shape decays slowly: it is not within 0.5 m after ~3 s
    assert v["C3a"]["verdict"] == "not reproduced"
    assert v["C4a"]["verdict"] == "reproduced", v["C4a"]     # noise 0.1 vs 1e-3
    assert v["C4b"]["verdict"] == "reproduced", v["C4b"]     # bump at 55 s
    assert v["C4c"]["verdict"] == "reproduced", v["C4c"]     # largest square wave
    assert v["C5"]["verdict"] == "reproduced", v["C5"]       # 0.5 N of 250 Hz
    assert v["C4d"]["verdict"] == "not comparable"
    assert v["C1a"]["verdict"] == "not comparable" and v["C1b"]["verdict"] == "not comparable"


def test_measurements_against_the_claims_are_not_reproduced():
    v = verdicts(suite_c(ptsmc_conv=25.0, ftsmc_conv=12.0, nf_noise=2e-3))
    assert v["C2"]["verdict"] == "not reproduced"
    assert "slower than Tc as the paper says" in v["C2"]["why"]
    assert v["C3c"]["verdict"] == "not reproduced"
    assert v["C4a"]["verdict"] == "not reproduced"           # only ~2x worse
    assert "not about 100" in v["C4a"]["why"]


def test_short_runs_make_claims_not_comparable():
    v = verdicts(suite_c(duration=3.0))
    for cid in ("C2", "C3c", "C4a", "C4b", "C4c"):
        assert v[cid]["verdict"] == "not comparable", v[cid]
        assert "too short" in v[cid]["why"]


def test_ptnftsmc_initial_states_and_sweep():
    runs = [make_run(f"A/x{i}", "ptnftsmc", 10.0, 9.5, 30.0, x0=x0)
            for i, x0 in enumerate([X0, [-2, 15, 8, 5, -5, -8], [18, -6, 12, 8, 8, -10]])]
    runs += [make_run(f"B/tc={tc:g}", "ptnftsmc", tc, 0.95 * tc, 40.0) for tc in (1.0, 5.0, 10.0, 30.0)]
    v = verdicts(runs)
    assert v["C1a"]["verdict"] == "reproduced", v["C1a"]
    assert v["C1b"]["verdict"] == "reproduced", v["C1b"]
    # e0 (1 - t/T)^2 enters the band b at T (1 - sqrt(b/e0)); the slowest DOF has e0 = 10
    slope = 0.95 * (1 - (0.05 / 10.0) ** 0.5)
    assert f"Slope {slope:.3g}." in v["C1b"]["measured"]
    # one initial state converging at 1.5 Tc breaks the claim, and is named
    runs[1] = make_run("A/x1", "ptnftsmc", 10.0, 15.0, 30.0, x0=[-2, 15, 8, 5, -5, -8])
    runs[-1] = make_run("B/tc=30", "ptnftsmc", 30.0, 10.0, 40.0)    # does not follow Tc
    v = verdicts(runs)
    assert v["C1a"]["verdict"] == "not reproduced" and "A/x1" in v["C1a"]["why"]
    assert v["C1b"]["verdict"] == "not reproduced" and "Tc = 30 s" in v["C1b"]["why"]
    # too short for Tc = 30 s
    runs[-1] = make_run("B/tc=30", "ptnftsmc", 30.0, 28.0, 20.0)
    assert verdicts(runs)["C1b"]["verdict"] == "not comparable"


def test_judge_short_runs_decide_only_what_is_final():
    from rov_bringup.analysis.claims import judge
    assert judge(14.0, 60.0, 11.2, 16.8) == "in"
    assert judge(5.0, 60.0, 11.2, 16.8) == "out"       # too fast
    assert judge(None, 60.0, 11.2, 16.8) == "out"      # never
    assert judge(5.0, 6.0, 11.2, 16.8) == "open"       # might still leave the band
    assert judge(None, 6.0, 11.2, 16.8) == "open"      # might converge later
    assert judge(14.0, 16.9, 11.2, 16.8) == "open"     # not 1 s past the range
    assert judge(17.5, 17.6, 11.2, 16.8) == "out"      # already later than the range
    assert judge(None, 17.0, 11.2, 16.8) == "out"      # not converged by 17 s: final
