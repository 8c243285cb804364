"""FTSMC: fixed-time sliding mode control, ref. [43] of the paper, eq. (37):

    s = c e + e_dot,   p > 1, 0 < q < 1, c > 0
    tau = M_T [ -(1/2^p |s|^(2p-1) + 1/2^q |s|^(2q-1)) sign(s) + eta_d_ddot - c e_dot ]
          + C_T eta_dot + D_T eta_dot + g                                      (37)

The printed "1/2p s^(2p-1)" is read as 1/2^p |s|^(2p-1) (as k1/2p2 in eq. 22):
then, with V = s^2/2, V_dot = -(V^p + V^q), the fixed-time law of Lemma 2 with
k1 = k2 = 1. Its convergence estimate as printed is

    T = 2/(p - 1) + 2/(1 - q)                                                  (38)

= 8 s for p = 1.5, q = 0.5 (the paper's figure, hence these defaults). Lemma 2's
own estimate (eq. 14) for V_dot = -(V^p + V^q) is 1/(p-1) + 1/(1-q) = 4 s, and
the least upper bound of the reaching time, int_0^inf dV/(V^p + V^q), is
pi = 3.14 s for these exponents (the paper reports ~3 s). All three are
exposed: ``estimate_eq38``, ``estimate_eq14``, ``reaching_time_bound``. The
time to converge on s = 0 (e_dot = -c e, exponential) comes on top.

Table 5 was lost: the default c is this project's choice (config/controllers.yaml).
"""
from __future__ import annotations

from rov_description.kernels import njit

from .base import COMMON_PARAMS, Controller, Param, kernel_constants, switch_value
from .predefined_time import cv_tight


class FTSMC(Controller):
    name = "ftsmc"
    PARAMS = {
        "c": Param(2.0, "c of the sliding surface s = c e + e_dot, > 0", lo=0.0, lo_open=True),
        "p": Param(1.5, "p of the reaching law (37), p > 1 (1.5 gives the paper's 8 s by eq. 38)",
                   lo=1.0, lo_open=True),
        "q": Param(0.5, "q of the reaching law (37), 0 < q < 1 (0.5 gives the paper's 8 s)",
                   lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        **COMMON_PARAMS,
    }

    def _apply(self):
        p = self.params
        self.c, self.p, self.q = p["c"], p["p"], p["q"]
        self.a1 = 1.0 / 2.0 ** self.p
        self.a2 = 1.0 / 2.0 ** self.q
        self.e1 = 2.0 * self.p - 1.0
        self.e2 = 2.0 * self.q - 1.0

    def estimate_eq38(self) -> float:
        """Eq. (38) as printed: 2/(p-1) + 2/(1-q) (s)."""
        return 2.0 / (self.p - 1.0) + 2.0 / (1.0 - self.q)

    def estimate_eq14(self) -> float:
        """Lemma 2, eq. (14), for V_dot = -(V^p + V^q): 1/(p-1) + 1/(1-q) (s)."""
        return 1.0 / (self.p - 1.0) + 1.0 / (1.0 - self.q)

    def reaching_time_bound(self) -> float:
        """Least upper bound of the reaching time of V_dot = -(V^p + V^q) (s)."""
        return cv_tight(1.0, 1.0, self.p, self.q)

    def convergence_estimate(self) -> float:
        """Eq. (38) as printed (the paper's 8 s for p = 1.5, q = 0.5)."""
        return self.estimate_eq38()

    def _after_configure(self):
        self._kernel = _law_kernel
        self._kv = kernel_constants(KV, {
            "c": self.c, "a1": self.a1, "a2": self.a2, "e1": self.e1, "e2": self.e2,
            "sw": self._sw_code, "phi": self._phi})


#: the law's constants, by name, in the order of its constant vector kv
KV = ("c", "a1", "a2", "e1", "e2", "sw", "phi")
C, A1, A2, E1, E2, SW, PHI = range(len(KV))


@njit
def _law_kernel(e, e_dot, eta_d_ddot, kv, out):
    """Eq. (37) per DOF; kv: the constants KV (FTSMC._after_configure).
    Fills out (5 x 6) with eta_ddot_cmd, s, reaching, cv = 0, phase."""
    c, a1, a2, e1, e2, sw, phi = kv[C], kv[A1], kv[A2], kv[E1], kv[E2], kv[SW], kv[PHI]
    for i in range(6):
        s = c * e[i] + e_dot[i]
        a = abs(s)
        low = a ** e2 if e2 >= 0.0 else max(a, 1e-12) ** e2  # q < 0.5 guard
        r = -(a1 * a ** e1 + a2 * low) * switch_value(s, sw, phi)
        out[0, i] = r + eta_d_ddot[i] - c * e_dot[i]                    # eq. (37)
        out[1, i] = s
        out[2, i] = r
        out[3, i] = 0.0  # no Cv
        out[4, i] = 1.0 if 0.5 * s * s > 1.0 else 0.0
