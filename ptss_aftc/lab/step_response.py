"""Step test of the torque loop: a smoothed square-wave torque reference on the fixed
shaft, and the rise time, overshoot and settling time of Tl at each of its edges.

The reference (``SmoothedSquare``) alternates between +amplitude and -amplitude; each
edge is a raised cosine of ``edge`` s (a square wave a loading motor can follow, with
no step in xd). The metrics of one edge (``step_metrics``), from the torque samples
between its start and the next edge's, with Δ = the change of the reference:

* rise time: from Tl crossing 10 % to crossing 90 % of Δ (first crossings, linear
  between samples);
* overshoot: the largest excursion of Tl beyond the final value, in % of |Δ| (0 if
  none);
* settling time: from the edge's start until Tl stays within ``band`` (2 %) of |Δ|
  around the final value to the end of the segment; None if it never does.

Units: s, N·m, %. Pure numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.loading.scenarios import Scenario, Signal

__all__ = ['SETTLING_BAND', 'StepError', 'SmoothedSquare', 'step_scenario', 'StepMetrics',
           'step_metrics', 'edge_metrics', 'worst']

SETTLING_BAND = 0.02  # settled: within 2 % of the step of the final value


class StepError(PtssError, ValueError):
    """Invalid step-signal parameters, or a record that does not cover a step."""


@dataclass(frozen=True)
class SmoothedSquare(Signal):
    """±amplitude square wave of ``period`` s, edges raised cosines of ``edge`` s.

    From 0 at t = 0 the first edge rises to +amplitude; then an edge every half period,
    alternately to -amplitude and +amplitude, ``edges`` in all; the last level holds.
    """

    amplitude: float
    period: float
    edge: float
    edges: int

    def __post_init__(self):
        values = (self.amplitude, self.period, self.edge)
        if not all(math.isfinite(v) and v > 0.0 for v in values):
            raise StepError(f'amplitude, period and edge must be finite and > 0, got {values!r}')
        if self.edge >= 0.5 * self.period:
            raise StepError(f'edge ({self.edge:g} s) must be shorter than half the period '
                            f'({0.5 * self.period:g} s)')
        if not (isinstance(self.edges, int) and self.edges >= 1):
            raise StepError(f'edges must be an integer >= 1, got {self.edges!r}')

    def edge_times(self) -> np.ndarray:
        """Start of each edge, s."""
        return 0.5 * self.period * np.arange(self.edges)

    def levels(self) -> np.ndarray:
        """The level after each edge, N·m (before the first: 0)."""
        return self.amplitude * np.where(np.arange(self.edges) % 2 == 0, 1.0, -1.0)

    def _parts(self, t):
        t = np.asarray(t, dtype=float)
        k = np.clip(np.floor(t / (0.5 * self.period)).astype(int), 0, self.edges - 1)
        after = self.levels()[k]
        before = np.where(k == 0, 0.0, -after)
        s = np.clip((t - 0.5 * self.period * k) / self.edge, 0.0, 1.0)
        return t, before, after, s

    def value(self, t):
        t, before, after, s = self._parts(t)
        return np.where(t < 0.0, 0.0, before + (after - before) * 0.5 * (1.0 - np.cos(np.pi * s)))

    def derivative(self, t):
        t, before, after, s = self._parts(t)
        inside = (t >= 0.0) & (s > 0.0) & (s < 1.0)
        return np.where(inside, (after - before) * 0.5 * np.pi / self.edge * np.sin(np.pi * s),
                        0.0)


def step_scenario(amplitude: float = 40.0, period: float = 0.5, edge: float = 0.02,
                  edges: int = 5) -> Scenario:
    """Static loading (shaft fixed) with a ``SmoothedSquare`` torque reference, lasting
    until the end of the last edge's half period.

    Raises:
        StepError: invalid signal parameters.
    """
    ref = SmoothedSquare(amplitude, period, edge, edges)
    return Scenario('step_square', f'step test, shaft fixed, ±{amplitude:g} N·m square wave, '
                    f'period {period:g} s, raised-cosine edges of {edge * 1e3:g} ms, {edges} edges',
                    duration=0.5 * period * edges, period=period, reference=ref, fixed_shaft=True)


@dataclass(frozen=True)
class StepMetrics:
    """One edge: rise time (s, None if Tl never reaches 90 %), overshoot (% of |Δ|) and
    settling time (s from the edge's start, None if never settled)."""

    rise: float | None
    overshoot: float
    settling: float | None


def _first_crossing(t: np.ndarray, x: np.ndarray, level: float) -> float | None:
    """First time x (rising) reaches level, linear between samples; None if never."""
    idx = np.flatnonzero(x >= level)
    if idx.size == 0:
        return None
    j = int(idx[0])
    if j == 0:
        return float(t[0])
    return float(t[j - 1] + (t[j] - t[j - 1]) * (level - x[j - 1]) / (x[j] - x[j - 1]))


def step_metrics(t, y, y0: float, yf: float, band: float = SETTLING_BAND) -> StepMetrics:
    """Rise time, overshoot and settling time of y over one step from y0 to yf.

    Args:
        t: sample times, s, increasing; t[0] is the step's start.
        y: the response on t (N·m), up to just before the next step.
        y0, yf: the value before and after the step; yf != y0.
        band: settling band, a share of |yf - y0|, > 0.

    Raises:
        StepError: y0 == yf, band not > 0, or fewer than two samples.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 2:
        raise StepError(f't and y must be 1-D of one length >= 2, got {t.shape}, {y.shape}')
    if yf == y0 or not (math.isfinite(band) and band > 0.0):
        raise StepError(f'need yf != y0 and band > 0, got y0 {y0!r}, yf {yf!r}, band {band!r}')
    delta = yf - y0
    x = (y - y0) / delta                        # 0 before, 1 after, rising
    t10, t90 = _first_crossing(t, x, 0.1), _first_crossing(t, x, 0.9)
    rise = None if t10 is None or t90 is None else t90 - t10
    overshoot = 100.0 * max(0.0, float(np.max(x)) - 1.0)
    outside = np.flatnonzero(np.abs(x - 1.0) > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == t.size - 1:
        settling = None
    else:
        j = int(outside[-1])
        e0, e1 = abs(x[j] - 1.0), abs(x[j + 1] - 1.0)
        settling = float(t[j] + (t[j + 1] - t[j]) * (e0 - band) / (e0 - e1) - t[0])
    return StepMetrics(rise, overshoot, settling)


def edge_metrics(t, tl, signal: SmoothedSquare) -> list[StepMetrics]:
    """``step_metrics`` of Tl at each edge of ``signal`` (t in s from the signal's t = 0).

    Raises:
        StepError: the record does not cover every edge's half period.
    """
    t = np.asarray(t, dtype=float)
    tl = np.asarray(tl, dtype=float)
    starts = signal.edge_times()
    half = 0.5 * signal.period
    dt = float(np.median(np.diff(t)))
    if t[-1] < starts[-1] + half - 1.5 * dt:
        raise StepError(f'the record ends at {t[-1]:g} s, before the last edge\'s half period '
                        f'({starts[-1] + half:g} s)')
    levels = signal.levels()
    out = []
    for k, start in enumerate(starts):
        inside = (t >= start - 1e-9 * half) & (t < start + half - 1e-9 * half)
        y0 = 0.0 if k == 0 else float(levels[k - 1])
        out.append(step_metrics(t[inside], tl[inside], y0, float(levels[k])))
    return out


def worst(metrics: list[StepMetrics]) -> StepMetrics:
    """The worst of each metric over ``metrics`` (None wins for rise and settling)."""
    def most(values):
        return None if any(v is None for v in values) else max(values)
    return StepMetrics(most([m.rise for m in metrics]), max(m.overshoot for m in metrics),
                       most([m.settling for m in metrics]))
