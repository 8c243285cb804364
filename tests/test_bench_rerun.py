"""benchmarks/bench_robust_loop.py's run-length rule: a run whose Tc plus the
staying window does not fit its duration is run again from the same experiment
for ceil(Tc + STAY_S + RERUN_MARGIN_S) and judged on that run, with the same
plan; a run that fits is judged as it ran."""
import importlib.util
import math
from pathlib import Path

import pytest

from rov_bringup.analysis.montecarlo import STAY_S, success
from rov_bringup.batch.driver import run_batch
from rov_bringup.experiment.spec import load_experiment, with_overrides

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_robust_loop.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_robust_loop", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _judged(r):
    return {"ok": r.ok, "metrics": r.metrics}


def test_a_run_planned_beyond_its_duration_is_rerun_longer_and_judged_on_its_plan(
        bench, tmp_path):
    base = with_overrides(load_experiment("realistic"), {"controller": "robust_ptnftsmc"})
    # realistic plans Tc = 20 s: 25 s cannot hold the 10 s staying window after it,
    # 35 s can
    runs = [("short", with_overrides(base, {"duration": 25.0})),
            ("fits", with_overrides(base, {"duration": 35.0}))]
    res = run_batch(runs, tmp_path / "first", jobs=1, bags="none", stream=open("/dev/null", "w"))
    res = sorted(res, key=lambda r: r.label != "short")
    tc = bench._tc_planned(res[0])
    assert tc is not None and tc + STAY_S > 25.0 and tc + STAY_S <= 35.0
    # as first run, the short one fails on its length alone: it entered the ball by
    # its Tc but had no 10 s left to show it stays
    pose = res[0].metrics["convergence_s"]["pose_ball"]
    assert pose is not None and pose <= tc and not success(_judged(res[0]))

    judged, first = bench.rerun_long(runs, res, tmp_path / "longer", jobs=1)
    want = float(math.ceil(tc + STAY_S + bench.RERUN_MARGIN_S))
    assert set(first) == {"short"}
    r0, d0, d1 = first["short"]
    assert r0 is res[0] and d0 == 25.0 and d1 == want
    long = judged[0]
    assert long.label == "short" and long.metrics["duration_s"] == pytest.approx(want)
    assert bench._tc_planned(long) == tc          # the same plan, not a new one
    assert success(_judged(long))                 # judged on its own promise: it holds it
    assert long.metrics["convergence_s"]["pose_ball"] == pytest.approx(pose, abs=1e-9)
    assert judged[1] is res[1]                    # the run that fits: as it ran
    assert bench.fitting_duration(res[1], 35.0) is None


def test_first_draw_gives_a_later_block_of_the_same_draws(bench):
    """``--first-draw K`` (runs_of's ``first``): the draws K .. K + n - 1 of the same
    master seed, so a block nobody measured on is the same draw whichever block
    asks for it, and differs from draw 0's."""
    conds = [("c", {}, {})]
    late, late_meta = bench.runs_of(2, ["ptnftsmc"], conds, first=200)
    long, long_meta = bench.runs_of(202, ["ptnftsmc"], conds)
    assert [lab for lab, _e in late] == ["c/ptnftsmc/draw=0200", "c/ptnftsmc/draw=0201"]
    assert [m["seed"] for m in late_meta] == [m["seed"] for m in long_meta[200:]]
    assert late[0][1]["initial_state"] == long[200][1]["initial_state"]
    assert late[0][1]["initial_state"] != long[0][1]["initial_state"]


def test_draws_and_set_change_one_field_on_the_same_draws(bench):
    """``--draws`` (runs_of's ``only``) gives those draws as the block gives them, and
    ``--set`` (``sets``) replaces one field in every run, leaving the rest of each
    draw as drawn; a path the schema does not have is refused, naming it."""
    from rov_bringup.experiment.spec import ExperimentError
    base, _start = bench._base()
    conds = [c for c in bench.conditions_for({"corners"}, [10.0], [0.15], base)
             if c[0] == "corners_10Hz_150ms"]
    block, _m = bench.runs_of(13, ["robust_ptnftsmc"], conds)
    only, meta = bench.runs_of(1, ["robust_ptnftsmc"], conds, only=[12, 3])
    assert [m["draw"] for m in meta] == [3, 12]
    assert only[1] == block[12] and only[0] == block[3]
    got, _m = bench.runs_of(1, ["robust_ptnftsmc"], conds, only=[12],
                            sets={"uncertainty.dM": 0.0, "sensing.latency": 0.05})
    e, e0 = got[0][1], block[12][1]
    assert e0["uncertainty"]["dM"] in (-0.3, 0.3) and e["uncertainty"]["dM"] == 0.0
    assert e["uncertainty"]["dD"] == e0["uncertainty"]["dD"]
    assert e["initial_state"] == e0["initial_state"]
    assert e["sensing"]["latency"] == 0.05 and e["sensing"]["rate_hz"] == 10.0
    assert e["disturbance"] == e0["disturbance"]
    with pytest.raises(ExperimentError, match="uncertainty.*dX"):
        bench.runs_of(1, ["robust_ptnftsmc"], conds, only=[12], sets={"uncertainty.dX": 0.0})
