"""Sampled-data stability margins of the AFTC cascade, and the loop-gain bounds they give.

The AFTC's feedback is two nested proportional loops around the identified plant
(Table 1): the torque loop μ = -K1·e1 (+ feed-forward) and the velocity loop
u = -K2·(x2 - μ) (+ model compensation), K1 = k1 + λ̂1ψ1, K2 = k2 + λ̂2ψ2. Frozen at
one (K1, K2), the loop at a sample rate of 1/T with ``loop_delay`` = d samples between
a sample and its voltage is linear, and this module analyses it exactly:

* the plant u → θm is Eq. (15)-(16) with the actuator held (θa = 0; the actuator
  velocity is an input of the loop, not part of it), discretized for the DA card's
  zero-order hold;
* the controller reads Tl = Ks_hat·θm and x2 = (θm[k] - θm[k-1])/T (the encoder
  difference, as the rig gives it) and its voltage is applied d samples later;
* the model compensation u2 = x1/Km_hat (Eq. 44) is part of the compensated plant
  (delayed like everything else); the feedback that the margins are taken on is
  u_fb = -K2·(x2 + K1·x1), broken at its output:

      L(z) = z^-d · C_fb(z) · P(z) / (1 - z^-d · C_comp(z) · P(z)),
      C_fb = K2·(K1·Ks + (1 - z^-1)/T),  C_comp = Ks/Km.

Gain margin: the smallest 1/|L| where L crosses the negative real axis; phase
margin: the smallest 180° - |∠L| where |L| = 1; the closed loop's poles decide
stability (a Nyquist plot of a loop whose compensated plant holds a double
integrator needs the pole count, not just the curve).

:func:`design_bounds` picks the bounds (K1_max, K2_max) that reject a torque
disturbance at the motor best at the paper's test frequencies (4 Hz extra torque,
6 Hz static loading), among those for which every corner of the box [k1, K1_max] ×
[k2, K2_max] has the stated margins at ``loop_delay`` and stays stable with one sample
more: whatever λ̂1, λ̂2 do inside the box, the frozen loop keeps its margins, and a
latency one sample worse than designed for does not destabilize it. Plain numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import math

import numpy as np

from .lti import expm

# Frequencies (rad/s) where the bounds are chosen to reject disturbances: the extra-
# torque experiment (4 Hz) and the high-frequency static loading (6 Hz).
DESIGN_FREQUENCIES: tuple[float, ...] = (2 * math.pi * 4.0, 2 * math.pi * 6.0)
K1_GRID: tuple[float, ...] = tuple(round(0.01 * i, 2) for i in range(1, 61))    # rad/s per N·m
K2_GRID: tuple[float, ...] = tuple(round(0.025 * i, 3) for i in range(1, 61))   # V per rad/s


class MarginError(ValueError):
    """No loop gains meet the margins for this rate, delay and model."""


@dataclass(frozen=True)
class LoopMargins:
    """Margins of the frozen loop at (K1, K2): gain margin (dB), phase margin (deg),
    closed-loop spectral radius, and |Tl/u_d| (N·m per V of a voltage-equivalent
    disturbance at the motor) at the design frequencies, the largest of them."""

    K1: float
    K2: float
    gain_margin_db: float
    phase_margin_deg: float
    spectral_radius: float
    disturbance_gain: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def meets(self, gain_margin_db: float, phase_margin_deg: float) -> bool:
        return (self.stable and self.gain_margin_db >= gain_margin_db
                and self.phase_margin_deg >= phase_margin_deg)


@dataclass(frozen=True)
class GainBounds:
    """The box the loop gains stay in, and the margins of its worst corner."""

    K1_max: float
    K2_max: float
    k1: float
    k2: float
    worst: LoopMargins
    loop_delay: int
    rate_hz: float


def _plant(Km: float, Ks: float, Jm: float, Bm: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """u → θm of Eq. (15)-(16) with θa = 0, exact for a held u: (num, den) in z."""
    a = np.array([[0.0, 1.0], [-Ks / Jm, -Bm / Jm]])
    b = np.array([0.0, Km / Jm])
    m = np.zeros((3, 3))
    m[:2, :2] = a * T
    m[:2, 2] = b * T
    e = expm(m)
    ad, bd = e[:2, :2], e[:2, 2]
    den = np.poly(ad)
    num = np.array([bd[0], ad[0, 1] * bd[1] - ad[1, 1] * bd[0]])  # C adj(zI - Ad) Bd
    return num, den


def _loop_parts(loop_delay: int, rate_hz: float, Km: float, Ks: float, Jm: float, Bm: float,
                points: int):
    """What every (K1, K2) shares: the plant, the compensated plant's denominator, and
    G = P / (1 - z^-d C_comp P) on the frequency grid."""
    T = 1.0 / rate_hz
    num, den = _plant(Km, Ks, Jm, Bm, T)
    zd = np.zeros(loop_delay + 2)
    zd[0] = 1.0                                              # z^(d+1)
    c_comp = np.array([Ks / Km, 0.0])                        # Ks/Km, times z^-1
    comp_den = np.polysub(np.polymul(zd, den), np.polymul(c_comp, num))
    w = np.linspace(1e-2, math.pi / T, points)
    z = np.exp(1j * w * T)
    g = np.polyval(num, z) / np.polyval(comp_den, z)  # z^-(d+1)·P/(1 - z^-d·C_comp·P)
    zo = np.exp(1j * np.asarray(DESIGN_FREQUENCIES) * T)
    return T, num, comp_den, z, g, zo


def _margins_from(L: np.ndarray) -> tuple[float, float]:
    """(gain margin in dB, phase margin in deg) of a sampled loop response."""
    mag = np.abs(L)
    cross = np.flatnonzero((np.sign(L.imag[:-1]) != np.sign(L.imag[1:])) & (L.real[:-1] < 0.0))
    gm = float(np.min(1.0 / mag[cross])) if cross.size else math.inf
    unity = np.flatnonzero(np.sign(mag[:-1] - 1.0) != np.sign(mag[1:] - 1.0))
    pm = float(np.min(180.0 - np.abs(np.degrees(np.angle(L[unity]))))) if unity.size else math.inf
    return (20.0 * math.log10(gm) if math.isfinite(gm) else math.inf), pm


@lru_cache(maxsize=65536)
def loop_margins(K1: float, K2: float, loop_delay: int, rate_hz: float, Km: float, Ks: float,
                 Jm: float, Bm: float, points: int = 3000) -> LoopMargins:
    """The margins of the frozen AFTC loop (see the module docstring)."""
    T, num, comp_den, z, g, zo = _parts(loop_delay, rate_hz, Km, Ks, Jm, Bm, points)
    c_fb = np.array([K2 * K1 * Ks * T + K2, -K2]) / T       # C_fb, times z^-1
    char = np.polyadd(comp_den, np.polymul(c_fb, num))
    radius = float(np.max(np.abs(np.roots(char))))
    gm, pm = _margins_from(K2 * (K1 * Ks * z + (z - 1.0) / T) * g)  # C_fb·z^-d·P/(1 - ...)
    dist = np.abs(Ks * zo ** (loop_delay + 1) * np.polyval(num, zo) / np.polyval(char, zo))
    return LoopMargins(K1, K2, gm, pm, radius, float(dist.max()))


_parts = lru_cache(maxsize=64)(_loop_parts)


@lru_cache(maxsize=256)
def design_bounds(loop_delay: int, rate_hz: float, Km: float, Ks: float, Jm: float, Bm: float,
                  k1: float, k2: float, gain_margin_db: float = 10.0,
                  phase_margin_deg: float = 30.0) -> GainBounds:
    """The loop-gain box for a delay: (K1_max, K2_max) on the grids K1_GRID × K2_GRID
    that minimize the disturbance gain at the upper corner, among boxes whose four
    corners all meet the margins and are stable at loop_delay + 1. k1, k2 above the bounds are lowered to them.

    Raises:
        MarginError: not even the smallest gains on the grid meet the margins.
    """
    if isinstance(loop_delay, bool) or not isinstance(loop_delay, int) or loop_delay < 0:
        raise MarginError(f'loop_delay must be a whole number of samples >= 0, got {loop_delay!r}')
    for name, v in (('rate_hz', rate_hz), ('Km', Km), ('Ks', Ks), ('Jm', Jm)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise MarginError(f'{name} must be a finite number > 0, got {v!r}')
    args = (loop_delay, float(rate_hz), float(Km), float(Ks), float(Jm), float(Bm))

    late = (loop_delay + 1,) + args[1:]

    def ok(a: float, b: float) -> LoopMargins | None:
        m = loop_margins(a, b, *args)
        if not (m.meets(gain_margin_db, phase_margin_deg) and loop_margins(a, b, *late).stable):
            return None
        return m

    best: tuple[float, LoopMargins, float, float, float, float] | None = None
    for K1 in K1_GRID:
        for K2 in K2_GRID:
            top = ok(K1, K2)
            if top is None:
                continue
            lo1, lo2 = min(k1, K1), min(k2, K2)
            corners = [top, ok(lo1, lo2), ok(lo1, K2), ok(K1, lo2)]
            if any(c is None for c in corners):
                continue
            worst = min(corners, key=lambda c: (c.gain_margin_db, c.phase_margin_deg))
            if best is None or top.disturbance_gain < best[0]:
                best = (top.disturbance_gain, worst, K1, K2, lo1, lo2)
    if best is None:
        raise MarginError(
            f'no loop gains K1 <= {K1_GRID[-1]}, K2 <= {K2_GRID[-1]} give {gain_margin_db:g} dB '
            f'and {phase_margin_deg:g}° with {loop_delay} samples of delay at {rate_hz:g} Hz')
    _, worst, K1, K2, lo1, lo2 = best
    return GainBounds(K1, K2, lo1, lo2, worst, loop_delay, float(rate_hz))
