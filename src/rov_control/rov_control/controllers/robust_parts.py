"""robust_ptnftsmc's parts outside the step, in numpy: the error profile on
arrays (``_profile_eval``, the compiled ``robust_kernel.profile`` broadcast)
and each axis' reach of the thrust envelope (``_axis_reach``, linear programs
at configuration). The step itself is robust_kernel.robust_step."""
from __future__ import annotations

import numpy as np

from .robust_kernel import profile

_profile_v = np.vectorize(profile, otypes=[float, float, float])


def _profile_eval(A, V, T, Tv, t, w=0.0):
    """The error profile xi*(t) and its two derivatives (everything broadcasts; A =
    xi(0), V = xi_dot(0), per coordinate; Tv <= T):

        velocity part, u = min(t/Tv, 1):  x_v = V Tv (u - u^3 + u^4/2),
            x_v_dot = V (1 - 3u^2 + 2u^3) (monotone from V to 0, no overshoot),
            displacement D = V Tv / 2 at u = 1;
        position part, s = min(t/T, 1):   x_p = -D + (A + D) (1 - S(s)),
            S = (1 - w) (10 s^3 - 15 s^4 + 6 s^5) + w (4 s^3 - 3 s^4)
            (w = 0: the quintic, zero rate and acceleration at both ends; w > 0
            blends in the quartic 4 s^3 - 3 s^4, zero rate at both ends and zero
            acceleration at the start, whose end is a second-order zero, less
            flat: |x_p| enters a band later, closer to T; ``profile_end_blend``,
            docs).

    xi* = x_v + x_p: xi*(0) = A, xi*_dot(0) = V, xi*_ddot(0) = 0, and xi* = 0 with
    zero rate for t >= T (and zero acceleration; with w > 0 the acceleration
    steps from -12 w (A + D)/T^2 to 0 at T). The law evaluates the same
    function compiled, per coordinate (robust_kernel.profile)."""
    return _profile_v(A, V, T, Tv, t, w)


_REACH: dict = {}


def _axis_reach(thr) -> np.ndarray:
    """Each axis' symmetric reach alone, min(-lo, hi) of ThrusterModel.axis_limits
    (12 linear programs; kept per thruster geometry and limits)."""
    key = (thr.B.tobytes(), thr.f_min.tobytes(), thr.f_max.tobytes())
    if key not in _REACH:
        lim = thr.axis_limits()
        _REACH[key] = np.minimum(-lim[:, 0], lim[:, 1])
    return _REACH[key]
