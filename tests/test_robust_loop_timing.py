"""robust_ptnftsmc in real time takes its loop from the odometry's stamps: the
period and the latency are measured (median of the last samples), not gains set
by hand; the law's sample time is then the odometry's stamp."""
from __future__ import annotations

import numpy as np
import pytest

from rov_control.controllers import default_params, load_controller
from rov_control.controllers import robust_kernel as rk
from rov_control.controllers.base import Reference
from rov_control.core import ControllerCore
from rov_control.realtime import LoopTiming, RealtimeController
from rov_description import load_vehicle
from rov_description.cdr import Encoder
from rov_description.contract import DOFS, STATE_NAMES, state_names, ROBUST_STATE_EXTRA
from rov_description.model import VehicleModel

MODEL = VehicleModel(load_vehicle())
MS = 1_000_000
T0 = 1_000_000_000_000


def test_loop_timing_is_the_median_and_ignores_a_late_burst():
    lt = LoopTiming(n=21, min_samples=5)
    rng = np.random.default_rng(4)
    assert lt.latency_s is None and lt.period_s is None
    stamp = T0
    for k in range(40):
        stamp += 100 * MS + int(rng.integers(-2, 3)) * MS       # 10 Hz, +-2 ms of jitter
        late = 400 * MS if k in (30, 31, 32) else 0             # a burst held up 0.4 s
        lt.add(stamp, stamp + 150 * MS + int(rng.integers(-5, 6)) * MS + late)
    assert lt.latency_s == pytest.approx(0.150, abs=0.005)
    assert lt.period_s == pytest.approx(0.100, abs=0.002)
    lt2 = LoopTiming(min_samples=5)
    for k in range(4):
        lt2.add(T0 + k * 20 * MS, T0 + k * 20 * MS + 3 * MS)
    assert lt2.latency_s is None             # too few samples: the gains still hold


@pytest.mark.parametrize("rate, latency", [(10.0, 0.15), (25.0, 0.08)])
def test_a_delayed_odometry_stream_sets_the_robust_loop_from_its_stamps(rate, latency):
    """Odometry at ``rate`` arriving ``latency`` after its stamp (the gains say 50 Hz
    and 20 ms): once armed, the law runs with the measured period and latency, its
    sample time is the stamp (to the ns rounding), the reference is taken at the
    stamp + latency, and the commands are finite. A paper law keeps the stamp."""
    ctrl = load_controller("robust_ptnftsmc")(MODEL, default_params("robust_ptnftsmc"))
    assert ctrl.loop == (0.02, 0.02)
    core = ControllerCore(ctrl, extra_state=True)
    rt = RealtimeController(core, 0.5, 0.05)
    enc = Encoder("odom_ned", "base_link_frd", DOFS, state_names(ROBUST_STATE_EXTRA))
    period_ns, age_ns = int(round(1e9 / rate)), int(round(latency * 1e9))
    ref = Reference(np.array([1.0, 0.5, 0.5, 0.0, 0.0, 0.3]), np.zeros(6), np.zeros(6))
    stamp = T0
    answers = []
    for k in range(30):
        stamp += period_ns
        now = stamp + age_ns
        rt.on_reference(enc.reference(now, ref), now)
        if k == 8:
            assert rt.arm(now)[0]
            rt.on_reference(enc.reference(now, ref), now)   # arming clears the older ones
        ans = rt.on_odometry(enc.odometry(stamp, [0.2, 0.0, 0.1], [1.0, 0, 0, 0], [0.0] * 6),
                             now)
        assert np.isfinite(ans.tau_out).all() and ans.stamp_ns == stamp
        if rt.armed:
            answers.append(ans)
            h, age = ctrl.loop
            assert h == pytest.approx(1.0 / rate, abs=1e-9)
            assert age == pytest.approx(latency, abs=1e-9)
            # the law's sample time (its clock minus the age) is the stamp
            t_m = ctrl.law_state[rk.S_TM_LAST]
            t0_law = answers[0].stamp_ns * 1e-9 + latency
            assert t_m == pytest.approx(stamp * 1e-9 - t0_law, abs=1e-6)
    assert all(a.state is not None for a in answers)
    row = dict(zip(state_names(ROBUST_STATE_EXTRA), answers[-1].state))
    assert row["plan.t"] == pytest.approx((len(answers) - 1) / rate, abs=1e-6)
    # a paper law is stepped at the stamp itself
    pc = ControllerCore(load_controller("ptnftsmc")(MODEL, default_params("ptnftsmc")))
    assert RealtimeController(pc, 0.5, 0.05)._law_time(stamp) == stamp
    assert STATE_NAMES == state_names(())


def _stream(rt, enc, ref, stamp, period_ns, age_ns, n):
    """n odometry samples period_ns apart, each arriving age_ns after its stamp, with
    a fresh reference; -> (the answers, the last stamp)."""
    out = []
    for _ in range(n):
        stamp += period_ns
        now = stamp + age_ns
        rt.on_reference(enc.reference(now, ref), now)
        out.append(rt.on_odometry(enc.odometry(stamp, [0.6, -0.3, 0.4], [1.0, 0, 0, 0],
                                               [0.0] * 6), now))
    return out, stamp


@pytest.mark.parametrize("slow_period_ms, slow_age_ms, words", [
    (200, 150, "loop_max_period"),     # 5 Hz: the law pins the thrusters (0 % measured)
    (100, 450, "loop_max_age"),        # 10 Hz, 450 ms old
])
def test_a_loop_slower_or_older_than_the_envelope_stops_the_thrusters_until_it_is_back(
        slow_period_ms, slow_age_ms, words):
    """robust_ptnftsmc is run on odometry no slower than loop_max_period and no older
    than loop_max_age (the medians LoopTiming measures). A link that degrades beyond
    them (the law measured at 0-84 % success there, the thrusters at a limit) gets
    the zero wrench, counted as loop_envelope and naming the gain, until the loop
    is back; arming is refused while it is outside."""
    ctrl = load_controller("robust_ptnftsmc")(MODEL, default_params("robust_ptnftsmc"))
    assert (ctrl.params["loop_max_period"], ctrl.params["loop_max_age"]) == (0.125, 0.3)
    core = ControllerCore(ctrl, extra_state=True)
    rt = RealtimeController(core, 0.8, 0.05)
    enc = Encoder("odom_ned", "base_link_frd", DOFS, state_names(ROBUST_STATE_EXTRA))
    ref = Reference(np.array([1.0, 0.5, 0.5, 0.0, 0.0, 0.3]), np.zeros(6), np.zeros(6))
    good_p, good_a = 100 * MS, 150 * MS
    _, stamp = _stream(rt, enc, ref, T0, good_p, good_a, 10)
    assert rt.arm(stamp + good_a)[0]
    inside, stamp = _stream(rt, enc, ref, stamp, good_p, good_a, 10)
    assert all(a.reason is None and a.state is not None and np.abs(a.tau_out).max() > 0.1 for a in inside)
    # one dropped sample (a 0.2 s gap) and one 0.5 s late: the law runs on
    drop, stamp = _stream(rt, enc, ref, stamp, 2 * good_p, good_a, 1)
    late, stamp = _stream(rt, enc, ref, stamp, good_p, 500 * MS, 1)
    more, stamp = _stream(rt, enc, ref, stamp, good_p, good_a, 5)
    assert all(a.reason is None and a.state is not None for a in drop + late + more)
    slow, stamp = _stream(rt, enc, ref, stamp, slow_period_ms * MS, slow_age_ms * MS, 25)
    # the median of the last 5 moves on the 3rd slow sample, then every answer is zero
    first = next(i for i, a in enumerate(slow) if a.reason == "loop_envelope")
    assert first == 2
    assert all(a.reason is None for a in slow[:first])
    for a in slow[first:]:
        assert a.reason == "loop_envelope" and words in a.detail
        assert np.array_equal(a.tau_out, np.zeros(6)) and a.state is None
    assert core.rejected["loop_envelope"] == len(slow) - first
    # disarmed meanwhile, it cannot be armed again on that loop, and says why
    rt.disarm(stamp + slow_age_ms * MS)
    ok, msg = rt.arm(stamp + slow_age_ms * MS)
    assert not ok and words in msg
    back, stamp = _stream(rt, enc, ref, stamp, good_p, good_a, 25)
    assert back[-1].reason is None
    assert rt.arm(stamp + good_a)[0]
    after, _ = _stream(rt, enc, ref, stamp, good_p, good_a, 5)
    assert all(a.reason is None and a.state is not None and np.abs(a.tau_out).max() > 0.1 for a in after)


def test_a_paper_law_has_no_loop_envelope():
    """The paper's laws are stepped whatever the loop (they have no envelope gains)."""
    pc = ControllerCore(load_controller("ptnftsmc")(MODEL, default_params("ptnftsmc")))
    rt = RealtimeController(pc, 0.5, 0.05)
    for k in range(30):
        rt.timing.add(T0 + k * 300 * MS, T0 + k * 300 * MS + 500 * MS)
    assert rt.loop_outside() is None
