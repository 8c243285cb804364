"""PTSMC: predefined-time sliding mode control, ref. [30] of the paper, eq. (39):

    s = c e + e_dot,   p > 1, 0 < q < 1, alpha, beta, c > 0
    tau = M_T [ -(Cv/Tc)(alpha/2^p |s|^(2p-1) + beta/2^q |s|^(2q-1)) sign(s)
                + eta_d_ddot - c e_dot ] + C_T eta_dot + D_T eta_dot + g       (39)

Reading of the printed (39), as for PTNFTSMC's (22) (ptnftsmc.py): "alpha/2p
s^(2p-1)" is alpha/2^p |s|^(2p-1) (so that s times the reaching term is
-(Cv/Tc)(alpha V^p + beta V^q) with V = s^2/2), and |s| is used because s^x is
undefined for s < 0 with a non-integer exponent.

"the expression of Cv is the same as (16)": the same Cv (cv_mode 'paper' or
'tight', per DOF) as PTNFTSMC, with k1, k2, p2, q2 -> alpha, beta, p, q
(predefined_time.py). With V = s^2/2: V_dot = -(Cv/Tc)(alpha V^p + beta V^q).
The predefined time bounds only the reaching of s = 0; on s = 0 the error
decays as exp(-c t), which is why the paper measures ~14 s for Tc = 10 s.

Table 5 was lost: the defaults are this project's choice (config/controllers.yaml).
"""
from __future__ import annotations

from rov_description.kernels import njit

from .base import COMMON_PARAMS, Controller, Param, kernel_constants, switch_value
from .predefined_time import REACH_KV, PredefinedTimeReaching, reaching_value


class PTSMC(Controller):
    name = "ptsmc"
    PARAMS = {
        "Tc": Param(10.0, "predefined time Tc of eq. (39) (s)", lo=0.0, lo_open=True, unit="s"),
        "c": Param(4.0, "c of the sliding surface s = c e + e_dot, > 0", lo=0.0, lo_open=True),
        "alpha": Param(0.4, "alpha of the reaching law (39), > 0", lo=0.0, lo_open=True),
        "beta": Param(0.1, "beta of the reaching law (39), > 0", lo=0.0, lo_open=True),
        "p": Param(1.5, "p of the reaching law (39), p > 1", lo=1.0, lo_open=True),
        "q": Param(0.5, "q of the reaching law (39), 0 < q < 1",
                   lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        "cv_mode": Param("paper", "Cv of eq. (16), as for PTNFTSMC: 'paper' or 'tight'",
                         kind="str", choices=("paper", "tight")),
        **COMMON_PARAMS,
    }

    def _apply(self):
        p = self.params
        self.c = p["c"]
        self.reach = PredefinedTimeReaching(p["alpha"], p["beta"], p["p"], p["q"], p["Tc"],
                                            p["cv_mode"])

    def convergence_estimate(self) -> float:
        """Tc, the predefined bound on the reaching of s = 0 (eq. 39 with Cv of eq. 16)."""
        return self.params["Tc"]

    def _after_configure(self):
        self._kernel = _law_kernel
        self._kv = kernel_constants(KV, {"c": self.c, "sw": self._sw_code, "phi": self._phi,
                                         **self.reach.constants()})


#: the law's constants, by name, in the order of its constant vector kv
KV = ("c", "sw", "phi", *REACH_KV)
C, SW, PHI, A1, A2, E1, E2, TC, TIGHT, CV_T, CV_FAR, CV_NEAR = range(len(KV))


@njit
def _law_kernel(e, e_dot, eta_d_ddot, kv, out):
    """Eq. (39) per DOF with Cv of eq. (16); kv: the constants KV (PTSMC._after_configure).
    Fills out (5 x 6) with eta_ddot_cmd, s, reaching, cv, phase."""
    c, sw, phi = kv[C], kv[SW], kv[PHI]
    a1, a2, e1, e2, Tc, tight = kv[A1], kv[A2], kv[E1], kv[E2], kv[TC], kv[TIGHT]
    cv_t, cv_far, cv_near = kv[CV_T], kv[CV_FAR], kv[CV_NEAR]
    for i in range(6):
        s = c * e[i] + e_dot[i]
        r, cv, far = reaching_value(s, switch_value(s, sw, phi), a1, a2, e1, e2, Tc, tight,
                                    cv_t, cv_far, cv_near)
        out[0, i] = r + eta_d_ddot[i] - c * e_dot[i]                    # eq. (39)
        out[1, i] = s
        out[2, i] = r
        out[3, i] = cv
        out[4, i] = 1.0 if far else 0.0
