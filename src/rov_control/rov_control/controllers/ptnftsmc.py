"""PTNFTSMC: predefined-time nonsingular fast terminal sliding mode control.

Yu et al., IEEE Access 10 (2022) 107864, eqs. (17)-(22) with Cv of eq. (16).

    e = eta - eta_d,  e_dot = eta_dot - eta_d_dot                       (17), (18)
    s = e + 1/alpha |e|^p1 sgn(e) + 1/beta |e_dot|^q1 sgn(e_dot)         (20)
    tau = M_T { beta/q1 |e_dot|^(1-q1) [ -(Cv/Tc)(k1/2^p2 |s|^(2p2-1)
                + k2/2^q2 |s|^(2q2-1)) sgn(s) - e_dot - p1/alpha |e|^(p1-1) e_dot ]
                + eta_d_ddot } + C_T eta_dot + D_T eta_dot + g               (22)

With the nominal model equal to the plant, substituting (22) into (21) gives
s_dot = -(Cv/Tc)(k1/2^p2 |s|^(2p2-1) + k2/2^q2 |s|^(2q2-1)) sgn(s), hence
V_dot_i = s_i s_dot_i = -(Cv/Tc)(k1 V_i^p2 + k2 V_i^q2) with V_i = s_i^2/2
(eqs. 23-25), for every DOF where e_dot_i != 0.

Decisions on the printed text (each one also where it acts below):

* "k1/2p2", "k2/2q2" in (22) are k1/2^p2, k2/2^q2: this is what makes the
  law equal to eq. (25) with V = s^2/2.
* "s^(2p2-1) sgn(s)" is written |s|^(2p2-1) sgn(s): for non-integer
  exponents s^x is undefined for s < 0, and |s|^x sgn(s) is the odd
  extension the proof's V_dot = s s_dot needs. (This is also why the remark
  after eq. 22 asks for an odd q2: with |.| that restriction is not needed.)
* Exponent ranges: p1 > 1, 0 < q1 < 1 (text after eq. 20); p2 > 1 > q2 > 0
  as in the proof (eqs. 29-34) and the simulation, not Theorem 1's swapped
  statement. The remark after (22) narrows the small exponent to >= 0.5 to
  avoid |s|^(2q2-1) with a negative exponent; we accept 0 < q2 < 1 as the
  theorem and guard that case numerically (predefined_time.py).
* Nonsingular: |e_dot|^(1-q1) has the positive exponent 1-q1, so (22) never
  divides by |e_dot|. It vanishes at e_dot = 0, where the law commands
  eta_ddot = eta_d_ddot: there s_dot = 0 for an instant and the reaching law
  does not hold; e_dot = 0 is left at once (e_ddot = c |e_dot|^(1-q1) is not
  Lipschitz at 0, and any perturbation escapes in a few control periods).
  The reaching-law identity is claimed only where e_dot != 0.
* Cv: per DOF (V_i = s_i^2/2), magnitudes of eq. (16) in 'paper' mode, or
  the tight Cv (Tc = least upper bound of the reaching time), see
  predefined_time.py.
* Remark 4: sgn(s) of the reaching term may be replaced by sat or tanh over a
  boundary layer (gain ``switching``, default 'sign' as printed). The sgn(e),
  sgn(e_dot) of the surface (20) stay: |x|^a sgn(x) is continuous for a > 0.
* Convergence of e after s = 0: on s = 0, e_dot = -(beta (|e| + |e|^p1/alpha))^(1/q1)
  sgn(e); with q1 < 1 the exponent 1/q1 > 1, so near e = 0 this is
  asymptotic (e ~ 1/(beta^2 t) for q1 = 0.5), not finite-time. The measured
  convergence to a band (e.g. 0.05 m) is nevertheless quick; see
  docs/controllers.md.
"""
from __future__ import annotations

import math


from rov_description.kernels import njit

from .base import COMMON_PARAMS, Controller, Param, kernel_constants, switch_value
from .predefined_time import REACH_KV, PredefinedTimeReaching, reaching_value


class PTNFTSMC(Controller):
    name = "ptnftsmc"
    PARAMS = {
        "Tc": Param(10.0, "predefined time Tc of eq. (22) (s)", lo=0.0, lo_open=True, unit="s"),
        "alpha": Param(76.0, "alpha of the sliding surface (20)", lo=0.0, lo_open=True),
        "beta": Param(11.5, "beta of the sliding surface (20)", lo=0.0, lo_open=True),
        "p1": Param(3.0, "p1 of the sliding surface (20), p1 > 1", lo=1.0, lo_open=True),
        "q1": Param(0.5, "q1 of the sliding surface (20), 0 < q1 < 1",
                    lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        "k1": Param(0.4, "k1 of the reaching law (15)/(22), > 0", lo=0.0, lo_open=True),
        "k2": Param(0.1, "k2 of the reaching law (15)/(22), > 0", lo=0.0, lo_open=True),
        "p2": Param(1.5, "p2 of the reaching law, p2 > 1 (the proof's far-phase exponent)",
                    lo=1.0, lo_open=True),
        "q2": Param(0.5, "q2 of the reaching law, 0 < q2 < 1 (the proof's near-phase exponent)",
                    lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        "cv_mode": Param("paper", "Cv of eq. (16): 'paper' = printed magnitudes, switching per "
                         "DOF at V_i = 1; 'tight' = int_0^inf dV/(k1 V^p2 + k2 V^q2), which makes "
                         "Tc the least upper bound of the reaching time", kind="str",
                         choices=("paper", "tight")),
        **COMMON_PARAMS,
    }

    def _apply(self):
        p = self.params
        self.alpha, self.beta = p["alpha"], p["beta"]
        self.p1, self.q1 = p["p1"], p["q1"]
        self.reach = PredefinedTimeReaching(p["k1"], p["k2"], p["p2"], p["q2"], p["Tc"],
                                            p["cv_mode"])
        self._c_edot = self.beta / self.q1          # beta/q1 of (22)
        self._c_e = self.p1 / self.alpha            # p1/alpha of (21), (22)

    def convergence_estimate(self) -> float:
        """Tc: the predefined time the paper claims (with cv_mode 'paper' the printed
        law only guarantees predefined_time.paper_bound(...) * Tc, see there)."""
        return self.params["Tc"]

    def _after_configure(self):
        self._kernel = _law_kernel
        self._kv = kernel_constants(KV, {
            "p1": self.p1, "q1": self.q1, "alpha": self.alpha, "beta": self.beta,
            "c_e": self._c_e, "c_edot": self._c_edot, "sw": self._sw_code, "phi": self._phi,
            **self.reach.constants()})


#: the law's constants, by name, in the order of its constant vector kv
KV = ("p1", "q1", "alpha", "beta", "c_e", "c_edot", "sw", "phi", *REACH_KV)
(P1, Q1, ALPHA, BETA, C_E, C_EDOT, SW, PHI,
 A1, A2, E1, E2, TC, TIGHT, CV_T, CV_FAR, CV_NEAR) = range(len(KV))


@njit
def _law_kernel(e, e_dot, eta_d_ddot, kv, out):
    """Eqs. (20), (16) and (22) per DOF; kv: the constants KV (PTNFTSMC._after_configure).
    Fills out (5 x 6) with eta_ddot_cmd, s, reaching, cv, phase."""
    p1, q1, alpha, beta, c_e, c_edot = kv[P1], kv[Q1], kv[ALPHA], kv[BETA], kv[C_E], kv[C_EDOT]
    sw, phi = kv[SW], kv[PHI]
    a1, a2, e1, e2, Tc, tight = kv[A1], kv[A2], kv[E1], kv[E2], kv[TC], kv[TIGHT]
    cv_t, cv_far, cv_near = kv[CV_T], kv[CV_FAR], kv[CV_NEAR]
    for i in range(6):
        ei, edi = e[i], e_dot[i]
        ae, aed = abs(ei), abs(edi)
        # eq. (20); copysign(|x|^a, x) = |x|^a sgn(x) as |x|^a = 0 at x = 0
        s = ei + math.copysign(ae ** p1, ei) / alpha + math.copysign(aed ** q1, edi) / beta
        # reaching term of (22), Cv of (16)
        r, cv, far = reaching_value(s, switch_value(s, sw, phi), a1, a2, e1, e2, Tc, tight,
                                    cv_t, cv_far, cv_near)
        bracket = r - edi - c_e * ae ** (p1 - 1.0) * edi
        out[0, i] = c_edot * aed ** (1.0 - q1) * bracket + eta_d_ddot[i]  # eq. (22)
        out[1, i] = s
        out[2, i] = r
        out[3, i] = cv
        out[4, i] = 1.0 if far else 0.0
