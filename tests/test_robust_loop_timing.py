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
