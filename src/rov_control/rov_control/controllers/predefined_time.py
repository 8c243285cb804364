"""Cv of eq. (16) and the reaching time of the predefined-time reaching law.

The reaching law shared by PTNFTSMC (eq. 22) and PTSMC (eq. 39) is, per DOF
with V = s^2/2 (eq. 23, read per degree of freedom, see below),

    V_dot = -(Cv/Tc) (k1 V^p2 + k2 V^q2),        p2 > 1 > q2 > 0        (15)/(25)

(for PTSMC: k1, k2, p2, q2 -> alpha, beta, p, q). Its reaching time from V0 is

    T(V0) = (Tc/Cv) * F(V0),   F(V0) = int_0^V0 dV / (k1 V^p2 + k2 V^q2)      (27)

and F(inf) is finite because p2 > 1 (tail) and q2 < 1 (origin).

Decisions on the printed text (see the shared reading notes):

* Exponents. Theorem 1 states 0 < p2 < 1, q2 > 1; the proof (eqs. 29-34)
  and the simulation (p2 = 1.5, q2 = 0.5) use p2 > 1 > q2 > 0. We follow the
  proof and the simulation.
  Remark 3 (far: k2 V^q2 dominates, near: k1 V^p2) uses the theorem's
  naming; with p2 > 1 > q2 it is k1 V^p2 far from and k2 V^q2 near the
  equilibrium, as in the proof.
* Sign in eq. (16). For V > 1 the printed Cv contains 1/(1 - p2) < 0 when
  p2 > 1; its magnitude is meant (a negative Cv would make the law unstable).
* Per DOF. Eq. (16) does not say whether V is the whole vector's or each
  DOF's; the control law (22) is element-wise, so V_i = s_i^2/2 and Cv_i are
  per DOF.
* One Tc. Eq. (28) splits Tc = Tc1 + Tc2 between the two phases, but eqs.
  (16) and (22) use a single Tc. Run literally ("paper" mode) each phase is
  bounded by Tc on its own: the far phase by Tc / 2^(p2-1) (eq. 31 with the
  printed factor 2^(p2-1)) and the near phase by Tc (eq. 34), so the
  printed law guarantees only T <= (1 + 2^(1-p2)) Tc. The "tight" mode below
  restores the claim T <= Tc with Tc the least upper bound.
* V = 1 exactly is not covered by eq. (16) (it has 0 < V < 1 and V > 1); we
  use the near-phase value there (and at V = 0, where the reaching term
  vanishes anyway).

cv_mode 'paper' (eq. 16, magnitudes; the printed products simplify):

    near, V <= 1:  Cv2 = 1/k2^(1/q2) * 1/(1-q2) * k2^((1-q2)/q2) = 1 / (k2 (1 - q2))
    far,  V > 1:   Cv1 = |1/k1^(1/p2) * 2^(p2-1)/(1-p2) * k1^((1-p2)/p2)|
                       = 2^(p2-1) / (k1 (p2 - 1))

cv_mode 'tight': Cv = F(inf), so that T(V0) = Tc F(V0)/F(inf) < Tc for every
V0 and -> Tc as V0 -> inf: Tc is the least upper bound of the reaching time.
Closed form (substitution V = c w, c = (k2/k1)^(1/a), a = p2 - q2):

    k1 V^p2 + k2 V^q2 = k2 c^q2 w^q2 (1 + w^a),
    F(inf) = c^(1-q2)/k2 * int_0^inf w^(-q2) / (1 + w^a) dw
           = c^(1-q2)/k2 * (1/a) B(m/a, 1 - m/a),   m = 1 - q2 (0 < m < a as p2 > 1)
           = c^(1-q2)/k2 * pi / (a sin(pi m / a))        (Euler's reflection formula)

For the paper's k1 = 0.4, k2 = 0.1, p2 = 1.5, q2 = 0.5: a = 1, c = 1/4,
F(inf) = 5 pi = 15.708; the 'paper' values are Cv1 = 7.071, Cv2 = 20.
"""
from __future__ import annotations

import math

import numpy as np
from rov_description.kernels import njit


def _check(k1, k2, p2, q2):
    if not (k1 > 0 and k2 > 0):
        raise ValueError(f"k1 = {k1}, k2 = {k2}: both must be > 0")
    if not (p2 > 1.0 > q2 > 0.0):
        raise ValueError(f"p2 = {p2}, q2 = {q2}: must satisfy p2 > 1 > q2 > 0")


def cv_paper(k1: float, k2: float, p2: float, q2: float) -> tuple[float, float]:
    """Eq. (16) as printed (magnitudes): (Cv1 for V > 1, Cv2 for 0 < V <= 1)."""
    _check(k1, k2, p2, q2)
    # far from the equilibrium, V > 1 (the printed 1/(1 - p2) < 0: magnitude taken)
    cv1 = abs(1.0 / k1 ** (1.0 / p2) * 2.0 ** (p2 - 1.0) / (1.0 - p2)
              * k1 ** ((1.0 - p2) / p2))
    # near the equilibrium, 0 < V < 1
    cv2 = 1.0 / k2 ** (1.0 / q2) * 1.0 / (1.0 - q2) * k2 ** ((1.0 - q2) / q2)
    return cv1, cv2


def cv_tight(k1: float, k2: float, p2: float, q2: float) -> float:
    """Cv = int_0^inf dV/(k1 V^p2 + k2 V^q2) in closed form (module docstring):
    with this Cv, Tc is the least upper bound of the reaching time (eq. 27)."""
    _check(k1, k2, p2, q2)
    a = p2 - q2
    m = 1.0 - q2
    c = (k2 / k1) ** (1.0 / a)
    return c ** m / k2 * math.pi / (a * math.sin(math.pi * m / a))


# Composite Gauss-Legendre nodes on [0, 1] for the integral in log(V).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def F(V0: float, k1: float, k2: float, p2: float, q2: float) -> float:
    """F(V0) = int_0^V0 dV / (k1 V^p2 + k2 V^q2) (eq. 27 without Tc/Cv).

    Numerically: V = exp(u), the integrand exp(u)/(k1 e^(p2 u) + k2 e^(q2 u))
    is smooth in u; composite Gauss-Legendre (24 nodes per panel of width
    <= 1.5) from 40/(1-q2) below min(ln V0, u_c) to ln V0, where u_c is the
    crossover of the two terms, plus the analytic tail below (where the k2
    term dominates by a factor e^40). Relative error ~1e-13 (tests compare
    with closed forms).
    """
    _check(k1, k2, p2, q2)
    if V0 <= 0.0:
        return 0.0
    if math.isinf(V0):
        return cv_tight(k1, k2, p2, q2)
    hi = math.log(V0)
    u_c = math.log(k2 / k1) / (p2 - q2)
    lo = min(hi, u_c) - 40.0 / (1.0 - q2)
    n_panels = max(16, math.ceil((hi - lo) / 1.5))
    edges = np.linspace(lo, hi, n_panels + 1)
    h = edges[1] - edges[0]
    u = (edges[:-1, None] + h * _GL_X[None, :]).ravel()
    w = np.tile(_GL_W * h, n_panels)
    with np.errstate(over="ignore"):  # exp overflow far out: 1/inf = 0 is right
        f = 1.0 / (k1 * np.exp((p2 - 1.0) * u) + k2 * np.exp((q2 - 1.0) * u))
    Vlo = math.exp(lo)
    tail = Vlo ** (1.0 - q2) / (k2 * (1.0 - q2))  # int_0^Vlo dV/(k2 V^q2), k1 term negligible
    return float(f @ w) + tail


def reaching_time(V0: float, Tc: float, Cv: float, k1: float, k2: float, p2: float,
                  q2: float) -> float:
    """Reaching time of V_dot = -(Cv/Tc)(k1 V^p2 + k2 V^q2) from V0, constant Cv (eq. 27)."""
    return Tc / Cv * F(V0, k1, k2, p2, q2)


def reaching_time_paper(V0: float, Tc: float, k1: float, k2: float, p2: float,
                        q2: float) -> float:
    """Reaching time with the switching Cv of eq. (16) ('paper' mode): Cv1 while
    V > 1, Cv2 below (eq. 28 with Tc1 = Tc2 = Tc, as eq. 22 is written)."""
    cv1, cv2 = cv_paper(k1, k2, p2, q2)
    if V0 <= 1.0:
        return Tc / cv2 * F(V0, k1, k2, p2, q2)
    F1 = F(1.0, k1, k2, p2, q2)
    return Tc / cv1 * (F(V0, k1, k2, p2, q2) - F1) + Tc / cv2 * F1


def paper_bound(k1: float, k2: float, p2: float, q2: float) -> float:
    """sup over V0 of the 'paper' reaching time, in units of Tc:
    F(1)/Cv2 + (F(inf) - F(1))/Cv1 (< 1 + 2^(1-p2), the per-phase bounds)."""
    cv1, cv2 = cv_paper(k1, k2, p2, q2)
    F1 = F(1.0, k1, k2, p2, q2)
    return F1 / cv2 + (cv_tight(k1, k2, p2, q2) - F1) / cv1


class PredefinedTimeReaching:
    """Per-DOF reaching term -(Cv/Tc)(k1/2^p2 |s|^(2p2-1) + k2/2^q2 |s|^(2q2-1)) sw(s).

    With V = s^2/2: k1 V^p2 = k1/2^p2 |s|^(2p2) (the printed 'k1/2p2' of eq. 22
    read as k1/2^p2), so s * reaching = -(Cv/Tc)(k1 V^p2 + k2 V^q2) with
    sw = sgn: the reaching law of eqs. (15)/(25) holds with equality.
    """

    def __init__(self, k1, k2, p2, q2, Tc, cv_mode):
        self.k1, self.k2, self.p2, self.q2, self.Tc = k1, k2, p2, q2, Tc
        self.cv_mode = cv_mode
        self.a1 = k1 / 2.0 ** p2
        self.a2 = k2 / 2.0 ** q2
        self.e1 = 2.0 * p2 - 1.0   # > 1
        self.e2 = 2.0 * q2 - 1.0   # in (-1, 1); < 0 only if q2 < 0.5, see reaching_value
        self.cv_far, self.cv_near = cv_paper(k1, k2, p2, q2)
        self.cv_tight = cv_tight(k1, k2, p2, q2)

    def constants(self) -> dict:
        """The constants ``reaching_value`` takes, by name (REACH_KV)."""
        return {"a1": self.a1, "a2": self.a2, "e1": self.e1, "e2": self.e2, "Tc": self.Tc,
                "tight": 1.0 if self.cv_mode == "tight" else 0.0, "cv_tight": self.cv_tight,
                "cv_far": self.cv_far, "cv_near": self.cv_near}


#: the slots of PredefinedTimeReaching.constants() in a law's constant vector, in the
#: order of reaching_value's arguments
REACH_KV = ("a1", "a2", "e1", "e2", "Tc", "tight", "cv_tight", "cv_far", "cv_near")


@njit
def reaching_value(s, g, a1, a2, e1, e2, Tc, tight, cv_tight, cv_far, cv_near):
    """(reaching, cv, far) of one DOF: the reaching term of eqs. (15)/(22) (PTSMC:
    eq. 39) with Cv of eq. (16), for sliding variable s and switching value
    g = sw(s); the constants as ``PredefinedTimeReaching.constants()``.
    0^0 = 1 at s = 0 is fine (multiplied by sw(0) = 0). When 2 q2 - 1 < 0
    (q2 < 0.5), |s|^(2q2-1) is unbounded at s = 0 (the singularity the remark
    after eq. 22 avoids by narrowing the exponent to >= 0.5): |s| is floored
    at 1e-12 to keep it finite."""
    a = abs(s)
    far = 0.5 * s * s > 1.0                                       # V_i > 1
    cv = cv_tight if tight != 0.0 else (cv_far if far else cv_near)  # eq. (16)
    low = a ** e2 if e2 >= 0.0 else max(a, 1e-12) ** e2
    return -(cv / Tc) * (a1 * a ** e1 + a2 * low) * g, cv, far
