"""The T200 thrust curve of a vehicle file (``thrusters.curve``): thrust <-> PWM,
limits against supply voltage, electrical power. Numpy only (no compiled
code), so loading a vehicle file needs no numba; the allocation and the
envelope are in ``rov_description.thrusters``, whose docstring says which
figures are Blue Robotics' published data and which the model's.
"""
from __future__ import annotations

import math

import numpy as np


class ThrustCurve:
    """Thrust of one thruster vs pulse width and supply voltage (model; the
    vehicle file's ``thrusters.curve`` says which figures are cited).

        thrust(pwm, V) = F_fwd(V) ((pwm - stop) / (pwm_max - stop))^e   pwm >= stop + db
                       = -F_rev(V) ((stop - pwm) / (stop - pwm_min))^e  pwm <= stop - db
                       = 0                                              otherwise (dead band)

    with the pulse clipped to [pwm_min, pwm_max]; F_fwd, F_rev interpolated in
    log V - log F through the cited full-command thrusts. The dead band in force:
    a command -F_rev (db/span)^e < f < F_fwd (db/span)^e maps to a pulse inside
    the dead band and gives 0 N (``dead_band_forces``).
    """

    def __init__(self, spec):
        self.spec = spec
        self.lnV = np.log(np.asarray(spec.voltages, dtype=float))
        self.span_fwd = spec.pwm_max - spec.pwm_stop
        self.span_rev = spec.pwm_stop - spec.pwm_min

    def _check_voltage(self, V) -> float:
        lo, hi = self.spec.voltage_range
        try:
            V = float(V)
        except (TypeError, ValueError):
            raise ValueError(f"voltage: must be a number in [{lo}, {hi}] V, got {V!r}") from None
        if not lo <= V <= hi:
            raise ValueError(f"voltage: must be in [{lo}, {hi}] V (the thrust curve's range), got {V}")
        return V

    def _interp(self, cited, V) -> float:
        """log V - log F interpolation through the cited (V, F) points; a cited
        voltage gives the cited figure itself."""
        V = self._check_voltage(V)
        volts = self.spec.voltages
        if V in volts:
            return float(cited[volts.index(V)])
        lnY = np.log(np.asarray(cited, dtype=float))
        x = math.log(V)
        xs = self.lnV
        j = int(np.clip(np.searchsorted(xs, x) - 1, 0, len(xs) - 2))
        t = (x - xs[j]) / (xs[j + 1] - xs[j])
        return float(math.exp(lnY[j] + t * (lnY[j + 1] - lnY[j])))

    def max_forward(self, V) -> float:
        """Full-command forward thrust F_fwd(V), N (> 0)."""
        return self._interp(self.spec.max_forward, V)

    def max_reverse(self, V) -> float:
        """Full-command reverse thrust magnitude F_rev(V), N (> 0)."""
        return self._interp(self.spec.max_reverse, V)

    def f_max(self, V) -> float:
        return self.max_forward(V)

    def f_min(self, V) -> float:
        """The most negative thrust, -F_rev(V) (N)."""
        return -self.max_reverse(V)

    def dead_band_forces(self, V) -> tuple[float, float]:
        """(forward, reverse) magnitudes below which a command falls in the
        pulse dead band and gives 0 N: F (db / span)^e."""
        s = self.spec
        return (self.max_forward(V) * (s.dead_band / self.span_fwd) ** s.exponent,
                self.max_reverse(V) * (s.dead_band / self.span_rev) ** s.exponent)

    def thrust(self, pwm, V):
        """Thrust (N) for pulse width(s) ``pwm`` (us) at ``V`` volts (array in, array out)."""
        s = self.spec
        F, R = self.max_forward(V), self.max_reverse(V)
        p = np.clip(np.asarray(pwm, dtype=float), s.pwm_min, s.pwm_max)
        if not np.all(np.isfinite(p)):
            raise ValueError(f"pwm: every entry must be finite, got {pwm!r}")
        off = p - s.pwm_stop
        fwd = F * (np.maximum(off, 0.0) / self.span_fwd) ** s.exponent
        rev = -R * (np.maximum(-off, 0.0) / self.span_rev) ** s.exponent
        out = np.where(off >= s.dead_band, fwd, np.where(off <= -s.dead_band, rev, 0.0))
        return out if out.ndim else float(out)

    def pwm(self, thrust, V):
        """Pulse width (us) that commands ``thrust`` (N) at ``V`` volts: the
        inverse of ``thrust`` outside the dead band; 0 N -> pwm_stop; a force
        in the dead band maps to its pulse inside the band (the ESC gives 0 N);
        forces beyond the limits map to pwm_min / pwm_max (saturated)."""
        s = self.spec
        F, R = self.max_forward(V), self.max_reverse(V)
        f = np.asarray(thrust, dtype=float)
        if not np.all(np.isfinite(f)):
            raise ValueError(f"thrust: every entry must be finite, got {thrust!r}")
        e = 1.0 / s.exponent
        up = s.pwm_stop + self.span_fwd * np.minimum(np.maximum(f, 0.0) / F, 1.0) ** e
        dn = s.pwm_stop - self.span_rev * np.minimum(np.maximum(-f, 0.0) / R, 1.0) ** e
        out = np.where(f > 0, up, np.where(f < 0, dn, s.pwm_stop))
        return out if out.ndim else float(out)

    def power(self, thrust, V=None):
        """Electrical power (W) for ``thrust`` (N): P = c |f|^k (model, see the
        vehicle file: k = 1.5 from momentum theory, c an assumption; the same at
        every voltage). ``V`` is checked for range only."""
        if V is not None:
            self._check_voltage(V)
        s = self.spec
        f = np.abs(np.asarray(thrust, dtype=float))
        out = s.power_coefficient * f ** s.power_exponent
        return out if out.ndim else float(out)


# ---- compiled allocation --------------------------------------------------------
