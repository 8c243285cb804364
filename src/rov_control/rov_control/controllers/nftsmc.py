"""NFTSMC: nonsingular fast terminal sliding mode control, ref. [42] of the paper,
with the control law printed in Section IV-C of Yu et al. (2022):

    s = e + 1/alpha |e|^p sign(e) + 1/beta |e_dot|^q sign(e_dot),   p > 1, 0 < q < 1
    tau = M_T [ beta/q |e_dot|^(1-q) ( -k1 s - k2 sign(s) - e_dot - p/alpha |e|^(p-1) e_dot )
                + eta_d_ddot ] + C_T eta_dot + D_T eta_dot + g

With plant = model and e_dot != 0 this gives s_dot = -k1 s - k2 sign(s): finite-
time reaching in (1/k1) ln(1 + k1 |s0| / k2), which grows with the initial
state (the point of the comparison). The same surface and nonsingular factor
as PTNFTSMC, so the same notes apply (ptnftsmc.py): |x|^a sign(x) for
non-integer powers, the factor |e_dot|^(1-q) vanishing at e_dot = 0.

Table 5 (the gains the paper used) was lost; the defaults are this project's
choice for the BlueROV2 Heavy, recorded with the procedure in
config/controllers.yaml and docs/controllers.md.
"""
from __future__ import annotations

import math

from rov_description.kernels import njit

from .base import COMMON_PARAMS, Controller, Param, kernel_constants, switch_value


class NFTSMC(Controller):
    name = "nftsmc"
    PARAMS = {
        "alpha": Param(76.0, "alpha of the sliding surface", lo=0.0, lo_open=True),
        "beta": Param(11.5, "beta of the sliding surface", lo=0.0, lo_open=True),
        "p": Param(3.0, "p of the sliding surface, p > 1", lo=1.0, lo_open=True),
        "q": Param(0.5, "q of the sliding surface, 0 < q < 1",
                   lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        "k1": Param(1.0, "k1 of the reaching law s_dot = -k1 s - k2 sign(s), > 0",
                    lo=0.0, lo_open=True),
        "k2": Param(0.5, "k2 of the reaching law s_dot = -k1 s - k2 sign(s), > 0",
                    lo=0.0, lo_open=True),
        **COMMON_PARAMS,
    }

    def _apply(self):
        p = self.params
        self.alpha, self.beta, self.p, self.q = p["alpha"], p["beta"], p["p"], p["q"]
        self.k1, self.k2 = p["k1"], p["k2"]
        self._c_edot = self.beta / self.q
        self._c_e = self.p / self.alpha

    def _after_configure(self):
        self._kernel = _law_kernel
        self._kv = kernel_constants(KV, {
            "p": self.p, "q": self.q, "alpha": self.alpha, "beta": self.beta, "k1": self.k1,
            "k2": self.k2, "c_e": self._c_e, "c_edot": self._c_edot, "sw": self._sw_code,
            "phi": self._phi})


#: the law's constants, by name, in the order of its constant vector kv
KV = ("p", "q", "alpha", "beta", "k1", "k2", "c_e", "c_edot", "sw", "phi")
P, Q, ALPHA, BETA, K1, K2, C_E, C_EDOT, SW, PHI = range(len(KV))


@njit
def _law_kernel(e, e_dot, eta_d_ddot, kv, out):
    """The NFTSMC law of Section IV-C per DOF (module docstring); kv: the constants KV (NFTSMC._after_configure).
    Fills out (5 x 6) with eta_ddot_cmd, s, reaching, cv = 0, phase."""
    p, q, alpha, beta, k1, k2 = kv[P], kv[Q], kv[ALPHA], kv[BETA], kv[K1], kv[K2]
    c_e, c_edot, sw, phi = kv[C_E], kv[C_EDOT], kv[SW], kv[PHI]
    for i in range(6):
        ei, edi = e[i], e_dot[i]
        ae, aed = abs(ei), abs(edi)
        s = ei + math.copysign(ae ** p, ei) / alpha + math.copysign(aed ** q, edi) / beta
        r = -k1 * s - k2 * switch_value(s, sw, phi)
        bracket = r - edi - c_e * ae ** (p - 1.0) * edi
        out[0, i] = c_edot * aed ** (1.0 - q) * bracket + eta_d_ddot[i]
        out[1, i] = s
        out[2, i] = r
        out[3, i] = 0.0  # no Cv
        out[4, i] = 1.0 if 0.5 * s * s > 1.0 else 0.0
