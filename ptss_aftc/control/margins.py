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

from ptss_aftc.errors import PtssError
from ptss_aftc.control.lti import zoh

__all__ = ['DESIGN_FREQUENCIES', 'K1_GRID', 'K2_GRID', 'MarginError', 'LoopMargins',
           'GainBounds', 'MarginMaps', 'margin_maps', 'loop_margins', 'design_bounds']

# Frequencies (rad/s) where the bounds are chosen to reject disturbances: the extra-
# torque experiment (4 Hz) and the high-frequency static loading (6 Hz).
DESIGN_FREQUENCIES: tuple[float, ...] = (2 * math.pi * 4.0, 2 * math.pi * 6.0)
K1_GRID: tuple[float, ...] = tuple(round(0.01 * i, 2) for i in range(1, 61))    # rad/s per N·m
K2_GRID: tuple[float, ...] = tuple(round(0.025 * i, 3) for i in range(1, 61))   # V per rad/s


class MarginError(PtssError, ValueError):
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
    ad, bd = zoh(a, b, T)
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


@dataclass(frozen=True)
class MarginMaps:
    """Margins of the frozen loop at every (K1s[i], K2s[j]): arrays of shape (n1, n2)."""

    K1s: tuple[float, ...]
    K2s: tuple[float, ...]
    gain_margin_db: np.ndarray
    phase_margin_deg: np.ndarray
    spectral_radius: np.ndarray
    late_radius: np.ndarray        # the spectral radius with one sample more delay
    disturbance_gain: np.ndarray

    def at(self, i: int, j: int) -> LoopMargins:
        return LoopMargins(self.K1s[i], self.K2s[j], float(self.gain_margin_db[i, j]),
                           float(self.phase_margin_deg[i, j]),
                           float(self.spectral_radius[i, j]), float(self.disturbance_gain[i, j]))


def margin_maps(K1s: tuple[float, ...], K2s: tuple[float, ...], loop_delay: int, rate_hz: float,
                Km: float, Ks: float, Jm: float, Bm: float, points: int = 3000) -> MarginMaps:
    """The margins of the frozen AFTC loop (see the module docstring) at every grid point,
    vectorized: the loop's phase does not depend on K2 (a positive factor), so each K1
    row needs one frequency response."""
    return _margin_maps(tuple(map(float, K1s)), tuple(map(float, K2s)), int(loop_delay),
                        float(rate_hz), float(Km), float(Ks), float(Jm), float(Bm), int(points))


def _char_roots_radius(loop_delay: int, rate_hz: float, Km: float, Ks: float, Jm: float,
                       Bm: float, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    T, num, comp_den, _, _, _ = _parts(loop_delay, rate_hz, Km, Ks, Jm, Bm, 16)
    k1 = K1[:, None]
    k2 = K2[None, :]
    # C_fb·num = (K2/T)·((K1·Ks·T + 1)·z - 1)·(n0·z + n1) = c2·z² + c1·z + c0
    n0, n1 = float(num[0]), float(num[1])
    a = (k1 * Ks * T + 1.0) * k2 / T
    b = -k2 / T
    c2, c1, c0 = a * n0, a * n1 + b * n0, b * n1
    deg = comp_den.size - 1
    coeffs = np.broadcast_to(comp_den, k1.shape[:1] + k2.shape[1:] + (deg + 1,)).copy()
    coeffs[..., -3] += c2
    coeffs[..., -2] += c1
    coeffs[..., -1] += c0
    monic = coeffs[..., 1:] / coeffs[..., :1]
    comp = np.zeros(monic.shape[:-1] + (deg, deg))
    comp[..., 0, :] = -monic
    if deg > 1:
        idx = np.arange(deg - 1)
        comp[..., idx + 1, idx] = 1.0
    return np.max(np.abs(np.linalg.eigvals(comp)), axis=-1)


@lru_cache(maxsize=64)
def _margin_maps(K1s: tuple[float, ...], K2s: tuple[float, ...], loop_delay: int,
                 rate_hz: float, Km: float, Ks: float, Jm: float, Bm: float,
                 points: int) -> MarginMaps:
    T, num, comp_den, z, g, zo = _parts(loop_delay, rate_hz, Km, Ks, Jm, Bm, points)
    K1 = np.asarray(K1s)
    K2 = np.asarray(K2s)
    gm = np.full((K1.size, K2.size), math.inf)
    pm = np.full((K1.size, K2.size), math.inf)
    a_part, b_part = Ks * z * g, (z - 1.0) / T * g       # L = K2·(K1·a_part + b_part)
    for i, k1 in enumerate(K1):
        h = k1 * a_part + b_part
        mag, ph = np.abs(h), np.abs(np.degrees(np.angle(h)))
        cross = (np.sign(h.imag[:-1]) != np.sign(h.imag[1:])) & (h.real[:-1] < 0.0)
        if cross.any():
            gm[i] = -20.0 * np.log10(K2 * mag[:-1][cross].max())  # 1/(K2·|h|) at the worst
        above = K2[:, None] * mag[None, :] > 1.0
        unity = above[:, :-1] != above[:, 1:]
        pm[i] = np.where(unity, 180.0 - ph[None, :-1], math.inf).min(axis=1)
    radius = _char_roots_radius(loop_delay, rate_hz, Km, Ks, Jm, Bm, K1, K2)
    late = _char_roots_radius(loop_delay + 1, rate_hz, Km, Ks, Jm, Bm, K1, K2)
    # |Tl/u_d| = |Ks z^(d+1) num / char| at the design frequencies.
    n0, n1 = float(num[0]), float(num[1])
    zz = zo[None, None, :]
    cfb = (K2[None, :, None] * ((K1[:, None, None] * Ks * T + 1.0) * zz - 1.0) / T)
    char = np.polyval(comp_den, zz) + cfb * (n0 * zz + n1)
    dist = np.abs(Ks * zz ** (loop_delay + 1) * (n0 * zz + n1) / char).max(axis=-1)
    return MarginMaps(K1s, K2s, gm, pm, radius, late, dist)


def loop_margins(K1: float, K2: float, loop_delay: int, rate_hz: float, Km: float, Ks: float,
                 Jm: float, Bm: float, points: int = 3000) -> LoopMargins:
    """The margins of the frozen AFTC loop at one (K1, K2) (see the module docstring)."""
    return margin_maps((K1,), (K2,), loop_delay, rate_hz, Km, Ks, Jm, Bm, points).at(0, 0)


_parts = lru_cache(maxsize=64)(_loop_parts)


@lru_cache(maxsize=256)
def design_bounds(loop_delay: int, rate_hz: float, Km: float, Ks: float, Jm: float, Bm: float,
                  k1: float, k2: float, gain_margin_db: float = 10.0,
                  phase_margin_deg: float = 30.0) -> GainBounds:
    """The loop-gain box for a delay: (K1_max, K2_max) on the grids K1_GRID × K2_GRID
    that minimize the disturbance gain at the upper corner, among boxes whose four
    corners all meet the margins and are stable at loop_delay + 1. k1, k2 above the
    bounds are lowered to them. Cached: the same arguments return the same object.

    Parameters
    ----------
    loop_delay : int
        Samples (>= 0) between a sample and the voltage computed from it.
    rate_hz : float
        Control rate (Hz, > 0).
    Km, Ks, Jm, Bm : float
        The identified plant (Table 1): torque constant (N·m/V, > 0), shaft stiffness
        (N·m/rad, > 0), motor inertia (kg·m², > 0), viscous damping (N·m·s/rad).
    k1, k2 : float
        The fixed gains, the box's lower corner: k1 in rad/(s·N·m), k2 in V/(rad/s).
    gain_margin_db : float, optional
        Gain margin (dB) every corner of the box must have.
    phase_margin_deg : float, optional
        Phase margin (degrees) every corner of the box must have.

    Returns
    -------
    GainBounds
        ``K1_max`` (rad/(s·N·m)) and ``K2_max`` (V/(rad/s)), the lower corner ``k1``,
        ``k2`` (lowered to the bounds if above), the margins of the worst corner
        (``worst``), and the ``loop_delay`` and ``rate_hz`` it was designed for.

    Raises
    ------
    MarginError
        A bad loop_delay, rate or plant value, or not even the smallest gains on the
        grid meet the margins.
    """
    if isinstance(loop_delay, bool) or not isinstance(loop_delay, int) or loop_delay < 0:
        raise MarginError(f'loop_delay must be a whole number of samples >= 0, got {loop_delay!r}')
    for name, v in (('rate_hz', rate_hz), ('Km', Km), ('Ks', Ks), ('Jm', Jm)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise MarginError(f'{name} must be a finite number > 0, got {v!r}')
    model = (loop_delay, rate_hz, Km, Ks, Jm, Bm)
    k1, k2 = float(k1), float(k2)
    grid = margin_maps(K1_GRID, K2_GRID, *model)          # cached per delay, rate, model
    row = margin_maps((k1,), K2_GRID, *model)             # (k1, K2): one frequency response
    col = margin_maps(K1_GRID, (k2,), *model)             # (K1, k2)
    point = margin_maps((k1,), (k2,), *model)

    def meets(m: MarginMaps) -> np.ndarray:
        with np.errstate(invalid='ignore'):
            return ((m.spectral_radius < 1.0) & (m.late_radius < 1.0)
                    & (m.gain_margin_db >= gain_margin_db)
                    & (m.phase_margin_deg >= phase_margin_deg))

    top, r, c, pt = meets(grid), meets(row)[0], meets(col)[:, 0], bool(meets(point)[0, 0])
    lower1 = (np.asarray(K1_GRID) > k1)[:, None]           # the box's k1 is below K1
    lower2 = (np.asarray(K2_GRID) > k2)[None, :]
    r2, c2 = r[None, :], c[:, None]
    low_low = np.where(lower1 & lower2, pt, np.where(lower1, r2, np.where(lower2, c2, top)))
    box_ok = top & low_low & np.where(lower1, r2, top) & np.where(lower2, c2, top)
    if not box_ok.any():
        raise MarginError(
            f'no loop gains K1 <= {K1_GRID[-1]}, K2 <= {K2_GRID[-1]} give {gain_margin_db:g} dB '
            f'and {phase_margin_deg:g}° with {loop_delay} samples of delay at {rate_hz:g} Hz')
    cost = np.where(box_ok, grid.disturbance_gain, math.inf)
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    K1, K2 = K1_GRID[i], K2_GRID[j]
    lo1, lo2 = min(k1, K1), min(k2, K2)
    corners = [grid.at(i, j), loop_margins(lo1, lo2, *model), loop_margins(lo1, K2, *model),
               loop_margins(K1, lo2, *model)]
    worst = min(corners, key=lambda m: (m.gain_margin_db, m.phase_margin_deg))
    return GainBounds(K1, K2, lo1, lo2, worst, loop_delay, float(rate_hz))
