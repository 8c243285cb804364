"""The four paper laws in numpy, as printed: the oracle each compiled kernel
(the one form that ships, in rov_control/controllers/) is held to
(tests/test_controllers.py), and the numpy baseline of benchmarks/bench_controllers.py.

Each takes the configured controller (its gains and derived constants) and
returns the rows the kernel fills: (eta_ddot_cmd, s, reaching, cv, phase).
"""
from __future__ import annotations

import numpy as np


def reaching_term(reach, s, sw):
    """PredefinedTimeReaching's reaching term -(Cv/Tc)(a1 |s|^e1 + a2 |s|^e2) sw(s)
    with Cv of eq. (16) per DOF -> (reaching, cv, phase)."""
    a = np.abs(s)
    V = 0.5 * s * s
    phase = (V > 1.0).astype(float)
    if reach.cv_mode == "tight":
        cv = np.full_like(V, reach.cv_tight)
    else:
        cv = np.where(V > 1.0, reach.cv_far, reach.cv_near)   # eq. (16)
    low = a ** reach.e2 if reach.e2 >= 0.0 else np.maximum(a, 1e-12) ** reach.e2
    reaching = -(cv / reach.Tc) * (reach.a1 * a ** reach.e1 + reach.a2 * low) * sw
    return reaching, cv, phase


def ptnftsmc(c, e, e_dot, eta_d_ddot):
    """Eqs. (20), (16), (22)."""
    ae, aed = np.abs(e), np.abs(e_dot)
    s = e + ae ** c.p1 * np.sign(e) / c.alpha + aed ** c.q1 * np.sign(e_dot) / c.beta  # (20)
    reaching, cv, phase = reaching_term(c.reach, s, c.switch(s))
    bracket = reaching - e_dot - c._c_e * ae ** (c.p1 - 1.0) * e_dot
    eta_ddot_cmd = c._c_edot * aed ** (1.0 - c.q1) * bracket + eta_d_ddot        # (22)
    return eta_ddot_cmd, s, reaching, cv, phase


def nftsmc(c, e, e_dot, eta_d_ddot):
    """The NFTSMC law of Section IV-C."""
    ae, aed = np.abs(e), np.abs(e_dot)
    s = e + ae ** c.p * np.sign(e) / c.alpha + aed ** c.q * np.sign(e_dot) / c.beta
    reaching = -c.k1 * s - c.k2 * c.switch(s)
    bracket = reaching - e_dot - c._c_e * ae ** (c.p - 1.0) * e_dot
    eta_ddot_cmd = c._c_edot * aed ** (1.0 - c.q) * bracket + eta_d_ddot
    phase = (0.5 * s * s > 1.0).astype(float)
    return eta_ddot_cmd, s, reaching, np.zeros(6), phase


def ftsmc(c, e, e_dot, eta_d_ddot):
    """Eq. (37)."""
    s = c.c * e + e_dot
    a = np.abs(s)
    low = a ** c.e2 if c.e2 >= 0.0 else np.maximum(a, 1e-12) ** c.e2  # q < 0.5 guard
    reaching = -(c.a1 * a ** c.e1 + c.a2 * low) * c.switch(s)
    eta_ddot_cmd = reaching + eta_d_ddot - c.c * e_dot                  # (37)
    phase = (0.5 * s * s > 1.0).astype(float)
    return eta_ddot_cmd, s, reaching, np.zeros(6), phase


def ptsmc(c, e, e_dot, eta_d_ddot):
    """Eq. (39) with Cv of eq. (16)."""
    s = c.c * e + e_dot
    reaching, cv, phase = reaching_term(c.reach, s, c.switch(s))
    eta_ddot_cmd = reaching + eta_d_ddot - c.c * e_dot                  # (39)
    return eta_ddot_cmd, s, reaching, cv, phase


ORACLES = {"ptnftsmc": ptnftsmc, "nftsmc": nftsmc, "ftsmc": ftsmc, "ptsmc": ptsmc}


def oracle(controller):
    """The numpy law of ``controller`` as a function (e, e_dot, eta_d_ddot) -> rows."""
    f = ORACLES[controller.name]
    return lambda e, e_dot, eta_d_ddot: f(controller, e, e_dot, eta_d_ddot)
