"""Loading-test bandwidth of the torque loop: Tl against xd, and the double-ten criterion.

A load simulator is accepted by how faithfully its torque Tl follows the reference xd
over frequency. Commonly the "double ten" criterion: the bandwidth is the highest
frequency up to which the amplitude error stays under 10 % and the phase error under
10 degrees. This module builds the test (static loading, shaft fixed, with a stepped
sine or a chirp reference at a chosen amplitude), turns the recorded xd and Tl into a
frequency response (stepped sine: one tone estimate per step, from
``frequency_response.tone_response``; chirp: ``frequency_response.welch_response``), and
reports amplitude ratio, phase lag, the double-ten, -3 dB and -90 degree frequencies,
as a Markdown table and a Bode plot.

Crossing frequencies are interpolated linearly in log-frequency between the two
samples that bracket them: the amplitude in dB, the phase in degrees. A crossing that
the data do not bracket is None. No sampling hold is divided out: the controller's
hold is part of the loop under test. Units: signal frequencies in Hz (as scenarios.py),
analysis frequencies in rad/s, time in s, xd and Tl in N·m. Pure numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.lab.frequency_response import FrequencyResponse, IdentificationError, tone_response
from ptss_aftc.loading.figures import write_bode_plot
from ptss_aftc.loading.scenarios import Chirp, Scenario, Signal

__all__ = ['AMPLITUDE_TOLERANCE', 'PHASE_TOLERANCE_DEG', 'HALF_POWER_RATIO', 'CHIRP_TAIL',
           'BandwidthError', 'SteppedSine', 'stepped_sine_scenario', 'chirp_scenario',
           'stepped_sine_response', 'BandwidthReport', 'bandwidth_report',
           'FineDoubleTen', 'fine_double_ten', 'write_bandwidth_plot']

AMPLITUDE_TOLERANCE = 0.10   # double ten: |amplitude ratio - 1| < 10 %
PHASE_TOLERANCE_DEG = 10.0   # double ten: |phase| < 10 degrees
HALF_POWER_RATIO = 1.0 / math.sqrt(2.0)  # the -3 dB (-3.01 dB, half power) amplitude ratio
CHIRP_TAIL = 0.5             # s of rest recorded after a chirp, for the loop to settle


class BandwidthError(PtssError, ValueError):
    """Invalid test-signal parameters, or data that cannot give a bandwidth."""


@dataclass(frozen=True)
class SteppedSine(Signal):
    """Sines played one after another: amplitude · sin(2π f_i (t - t_i)) on step i.

    Each step starts at a zero crossing and lasts a whole number of its periods: first
    enough to cover ``settle`` s (rounded up to whole periods) for the loop's transient,
    then ``periods`` periods to analyse; so the signal is continuous (its derivative
    jumps between steps). Zero before t = 0 and after the last step.

    Attributes:
        amplitude: sine amplitude (signal units, N·m for a torque reference), > 0.
        frequencies: step frequencies, Hz, > 0, distinct, in playing order.
        periods: whole periods analysed per step, >= 1.
        settle: minimum settling time before the analysed periods, s, >= 0.
    """

    amplitude: float
    frequencies: tuple[float, ...]
    periods: int = 10
    settle: float = 0.2
    _starts: np.ndarray = field(init=False, repr=False, compare=False)
    _analysis: np.ndarray = field(init=False, repr=False, compare=False)
    _ends: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        f = np.asarray(self.frequencies, dtype=float)
        if not (math.isfinite(self.amplitude) and self.amplitude > 0.0):
            raise BandwidthError(f'amplitude must be a finite number > 0, got {self.amplitude!r}')
        if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0.0):
            raise BandwidthError(
                f'frequencies must be a non-empty list of finite numbers > 0 Hz, got {self.frequencies!r}')
        if np.unique(f).size != f.size:
            raise BandwidthError(f'frequencies must be distinct, got {self.frequencies!r}')
        if not (isinstance(self.periods, (int, np.integer)) and self.periods >= 1):
            raise BandwidthError(f'periods must be an integer >= 1, got {self.periods!r}')
        object.__setattr__(self, 'periods', int(self.periods))
        if not (math.isfinite(self.settle) and self.settle >= 0.0):
            raise BandwidthError(f'settle must be a finite number >= 0 s, got {self.settle!r}')
        object.__setattr__(self, 'frequencies', tuple(float(x) for x in f))
        settle_periods = np.ceil(self.settle * f - 1e-9)
        lengths = (settle_periods + self.periods) / f
        ends = np.cumsum(lengths)
        starts = ends - lengths
        object.__setattr__(self, '_starts', starts)
        object.__setattr__(self, '_analysis', starts + settle_periods / f)
        object.__setattr__(self, '_ends', ends)

    @property
    def duration(self) -> float:
        """Total length of all steps, s."""
        return float(self._ends[-1])

    def segments(self) -> list[tuple[float, float, float]]:
        """Per step: (frequency Hz, analysis start s, end s)."""
        return [(f, float(a), float(e))
                for f, a, e in zip(self.frequencies, self._analysis, self._ends)]

    def _step(self, t):
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self._starts, t, side='right') - 1, 0, len(self.frequencies) - 1)
        inside = (t >= 0.0) & (t < self._ends[-1])
        w = 2.0 * np.pi * np.asarray(self.frequencies)[i]
        return w * (t - self._starts[i]), w, inside

    def value(self, t):
        phase, _, inside = self._step(t)
        return np.where(inside, self.amplitude * np.sin(phase), 0.0)

    def derivative(self, t):
        phase, w, inside = self._step(t)
        return np.where(inside, self.amplitude * w * np.cos(phase), 0.0)


def stepped_sine_scenario(amplitude: float, frequencies: Sequence[float], periods: int = 10,
                          settle: float = 0.2) -> Scenario:
    """Static loading (shaft fixed) with a stepped-sine torque reference.

    Args:
        amplitude: N·m, > 0.
        frequencies: Hz, in playing order.
        periods, settle: see ``SteppedSine``.

    Raises:
        BandwidthError: invalid signal parameters.
    """
    ref = SteppedSine(amplitude, tuple(frequencies), periods, settle)
    f = ref.frequencies
    return Scenario(
        'bandwidth_stepped', f'bandwidth test, shaft fixed, stepped sine {amplitude:g} N·m, '
        f'{len(f)} steps {min(f):g}-{max(f):g} Hz, {periods} periods each',
        duration=ref.duration, period=1.0 / f[-1], reference=ref, fixed_shaft=True)


def chirp_scenario(amplitude: float, f0: float, f1: float, sweep_time: float) -> Scenario:
    """Static loading (shaft fixed) with a linear-chirp torque reference f0 -> f1 Hz over
    sweep_time s, then CHIRP_TAIL s at rest (the Welch estimate takes the record to be
    at rest at both ends).

    Raises:
        BandwidthError: non-positive amplitude, frequencies or sweep time.
    """
    values = (amplitude, f0, f1, sweep_time)
    if not all(math.isfinite(v) and v > 0.0 for v in values):
        raise BandwidthError(
            f'amplitude, f0, f1 and sweep_time must be finite and > 0, got {values!r}')
    return Scenario(
        'bandwidth_chirp', f'bandwidth test, shaft fixed, chirp {amplitude:g} N·m, '
        f'{f0:g} -> {f1:g} Hz in {sweep_time:g} s',
        duration=sweep_time + CHIRP_TAIL, period=1.0 / max(f0, f1),
        reference=Chirp(amplitude, f0, f1, sweep_time), fixed_shaft=True)


def stepped_sine_response(t, xd, tl, signal: SteppedSine, t_start: float = 0.0) -> FrequencyResponse:
    """Frequency response of tl against xd from a stepped-sine record.

    For every step, the ``signal.periods`` analysed periods (one block each) give one
    tone estimate; the coherence over those blocks is reported per step.

    Args:
        t, xd, tl: uniformly sampled time (s), reference and torque (N·m).
        signal: the stepped sine that was played.
        t_start: time (s, on the clock of t) at which the signal's t = 0 was played.

    Raises:
        BandwidthError: the record does not cover a step, or unusable data in a step.
    """
    t = np.asarray(t, dtype=float)
    xd = np.asarray(xd, dtype=float)
    tl = np.asarray(tl, dtype=float)
    if not (t.ndim == 1 and t.shape == xd.shape == tl.shape and t.size >= 2):
        raise BandwidthError(
            f't, xd and tl must be 1-D of one length >= 2, got shapes {t.shape}, {xd.shape}, {tl.shape}')
    dt = float(np.median(np.diff(t)))
    omega, response, coherence = [], [], []
    for f, a, e in signal.segments():
        i0 = int(np.searchsorted(t, t_start + a - 1e-6 * dt))
        i1 = int(np.searchsorted(t, t_start + e - 1e-6 * dt))
        if t[0] > t_start + a + 0.5 * dt or t[-1] < t_start + e - 1.5 * dt:
            raise BandwidthError(
                f'the record ({t[0]:g}-{t[-1]:g} s) does not cover the {f:g} Hz step '
                f'({t_start + a:g}-{t_start + e:g} s)')
        try:
            fr = tone_response(t[i0:i1], xd[i0:i1], tl[i0:i1], [2.0 * np.pi * f])
        except IdentificationError as exc:
            raise BandwidthError(f'{f:g} Hz step: {exc}') from exc
        omega.append(fr.omega[0])
        response.append(fr.response[0])
        coherence.append(fr.coherence[0])
    order = np.argsort(omega)
    return FrequencyResponse(np.asarray(omega)[order], np.asarray(response)[order],
                             np.asarray(coherence)[order])


def _crossing(w: np.ndarray, f: np.ndarray, j: int, level: float) -> float:
    """Frequency where f, linear in log(w) between samples j-1 and j, equals level."""
    frac = (level - f[j - 1]) / (f[j] - f[j - 1])
    return float(w[j - 1] * (w[j] / w[j - 1]) ** frac)


def _first(condition: np.ndarray) -> int | None:
    idx = np.flatnonzero(condition)
    return int(idx[0]) if idx.size else None


def _first_crossing(w: np.ndarray, f: np.ndarray, reached: np.ndarray, level: float) -> float | None:
    """Crossing of ``level`` before the first sample where ``reached`` holds; None if it
    never holds or already holds at the lowest frequency (not bracketed)."""
    j = _first(reached)
    return _crossing(w, f, j, level) if j is not None and j > 0 else None


def _double_ten_ok(ratio: np.ndarray, lag_deg: np.ndarray) -> np.ndarray:
    return (np.abs(ratio - 1.0) < AMPLITUDE_TOLERANCE) & (np.abs(lag_deg) < PHASE_TOLERANCE_DEG)


@dataclass(frozen=True, eq=False)
class BandwidthReport:
    """Amplitude ratio and phase lag of Tl against xd per frequency, and the bandwidths.

    Attributes:
        omega: test frequencies, rad/s, increasing.
        amplitude_ratio: |Tl| / |xd|.
        phase_lag_deg: phase of xd minus phase of Tl, degrees, unwrapped along
            frequency from the lowest (positive: Tl lags).
        coherence: squared coherence of each estimate, [0, 1].
        double_ten: highest frequency (rad/s) up to which |ratio - 1| < 10 % and
            |phase lag| < 10 degrees; None if the criterion holds at every test
            frequency or already fails at the lowest.
        minus_3db: lowest frequency (rad/s) where the ratio falls to 1/sqrt(2)
            (-3.01 dB); None if not bracketed by the data.
        minus_90deg: lowest frequency (rad/s) where the lag reaches 90 degrees; None if
            not bracketed by the data.
    """

    omega: np.ndarray
    amplitude_ratio: np.ndarray
    phase_lag_deg: np.ndarray
    coherence: np.ndarray
    double_ten: float | None
    minus_3db: float | None
    minus_90deg: float | None

    def passes(self) -> np.ndarray:
        """Per frequency: the double-ten criterion holds."""
        return _double_ten_ok(self.amplitude_ratio, self.phase_lag_deg)

    def markdown(self, title: str = 'Torque-loop bandwidth (Tl against xd)') -> str:
        """A Markdown section: the per-frequency table, then the three frequencies."""
        ok = self.passes()
        lines = [f'## {title}', '',
                 '| f (Hz) | ω (rad/s) | amplitude ratio | amplitude (dB) | phase lag (deg) '
                 '| coherence | double ten |',
                 '|---:|---:|---:|---:|---:|---:|:---:|']
        for w, a, p, c, good in zip(self.omega, self.amplitude_ratio, self.phase_lag_deg,
                                    self.coherence, ok):
            lines.append(f'| {w / (2 * np.pi):.4g} | {w:.4g} | {a:.4f} | {20 * np.log10(a):.2f} '
                         f'| {p:.2f} | {c:.4f} | {"pass" if good else "fail"} |')
        top = f'{self.omega[-1]:.4g} rad/s ({self.omega[-1] / (2 * np.pi):.4g} Hz)'

        def freq(value: float | None, missing: str) -> str:
            if value is None:
                return missing
            return f'{value:.4g} rad/s ({value / (2 * np.pi):.4g} Hz)'

        if self.double_ten is None and ok.size and not ok[0]:
            ten_missing = 'below the lowest test frequency (fails there)'
        else:
            ten_missing = f'above the highest test frequency, {top}'
        lines += ['',
                  f'- double-ten bandwidth (|amplitude error| < {100 * AMPLITUDE_TOLERANCE:g} %, '
                  f'|phase| < {PHASE_TOLERANCE_DEG:g}°): {freq(self.double_ten, ten_missing)}',
                  f'- -3 dB frequency: {freq(self.minus_3db, "not within the test frequencies")}',
                  f'- -90° frequency: {freq(self.minus_90deg, "not within the test frequencies")}',
                  '']
        return '\n'.join(lines)


def bandwidth_report(fr: FrequencyResponse) -> BandwidthReport:
    """Amplitude ratio, phase lag and the double-ten, -3 dB and -90 degree frequencies
    from a frequency response of Tl against xd.

    The sampling must be dense enough that the phase moves less than 180 degrees
    between neighbouring frequencies (it is unwrapped).

    Raises:
        BandwidthError: no samples, or a zero response.
    """
    if len(fr) == 0:
        raise BandwidthError('no frequency-response samples')
    if np.any(fr.response == 0.0):
        raise BandwidthError('the torque response is zero at some test frequency')
    w = fr.omega
    ratio = np.abs(fr.response)
    db = 20.0 * np.log10(ratio)
    lag = -np.degrees(np.unwrap(np.angle(fr.response)))

    double_ten = None
    j = _first(~_double_ten_ok(ratio, lag))
    if j is not None and j > 0:
        candidates = []
        if abs(ratio[j] - 1.0) >= AMPLITUDE_TOLERANCE:
            bound = 1.0 + math.copysign(AMPLITUDE_TOLERANCE, ratio[j] - 1.0)
            candidates.append(_crossing(w, db, j, 20.0 * math.log10(bound)))
        if abs(lag[j]) >= PHASE_TOLERANCE_DEG:
            candidates.append(_crossing(w, lag, j, math.copysign(PHASE_TOLERANCE_DEG, lag[j])))
        double_ten = min(candidates)
    minus_3db = _first_crossing(w, db, ratio < HALF_POWER_RATIO, 20.0 * math.log10(HALF_POWER_RATIO))
    minus_90deg = _first_crossing(w, lag, lag >= 90.0, 90.0)
    return BandwidthReport(w, ratio, lag, fr.coherence, double_ten, minus_3db, minus_90deg)


@dataclass(frozen=True, eq=False)
class FineDoubleTen:
    """The double-ten bandwidth measured on a fine grid around its crossing.

    Attributes:
        double_ten: rad/s, interpolated between neighbouring steps of the fine grid (so
            known to within its step), or the coarse figure when the coarse grid does
            not bracket a crossing; None as ``BandwidthReport.double_ten``.
        bracket_hz: (last passing, first failing) step of the fine grid, Hz; None
            without a fine grid.
        coarse, fine: the two reports (fine None without a fine grid).
    """

    double_ten: float | None
    bracket_hz: tuple[float, float] | None
    coarse: BandwidthReport
    fine: BandwidthReport | None


def fine_double_ten(measure, coarse_hz: Sequence[float], step_hz: float = 1.0) -> FineDoubleTen:
    """The double-ten bandwidth to within ``step_hz``: ``measure(coarse_hz)`` finds the
    two steps that bracket the first failure, then ``measure`` on a grid of at most
    ``step_hz`` between them (both ends included) places the crossing.

    Args:
        measure: frequencies (Hz, increasing) -> BandwidthReport of a stepped sine on them.
        coarse_hz: the coarse grid, Hz, increasing.
        step_hz: largest step of the fine grid, Hz, > 0.

    Raises:
        BandwidthError: step_hz not > 0; as ``measure``.
    """
    if not (math.isfinite(step_hz) and step_hz > 0.0):
        raise BandwidthError(f'step_hz must be a finite number > 0 Hz, got {step_hz!r}')
    coarse = measure(tuple(coarse_hz))
    j = _first(~coarse.passes())
    if j is None or j == 0:
        return FineDoubleTen(coarse.double_ten, None, coarse, None)
    lo, hi = coarse.omega[j - 1] / (2 * np.pi), coarse.omega[j] / (2 * np.pi)
    n = max(1, math.ceil((hi - lo) / step_hz - 1e-9))
    fine = measure(tuple(float(f) for f in lo + (hi - lo) * np.arange(n + 1) / n))
    jf = _first(~fine.passes())
    if jf is None or jf == 0:
        return FineDoubleTen(coarse.double_ten, None, coarse, fine)
    f = fine.omega / (2 * np.pi)
    return FineDoubleTen(fine.double_ten, (float(f[jf - 1]), float(f[jf])), coarse, fine)


def write_bandwidth_plot(path: str, report: BandwidthReport,
                         title: str = 'Torque-loop bandwidth (Tl against xd)') -> None:
    """Bode plot of the report's data with its crossing frequencies marked, to PNG
    (``ptss_aftc.loading.figures.write_bode_plot``).

    Raises:
        FigureError: the report holds no samples.
        OSError: the file cannot be written.
    """
    fr = FrequencyResponse(report.omega,
                           report.amplitude_ratio * np.exp(-1j * np.radians(report.phase_lag_deg)),
                           report.coherence)
    marks = {label: value for label, value in (('double ten', report.double_ten),
                                               ('-3 dB', report.minus_3db),
                                               ('-90°', report.minus_90deg))
             if value is not None}
    write_bode_plot(path, fr, title=title, marks=marks, measured_label='Tl / xd')
