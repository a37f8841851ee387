"""Loading-test report from a bag: eM, eF, RMS, extra torque removed, response at the
test frequency, a Markdown summary and PNG plots like the paper's Figs. 4-9; the
overlay of several controllers' errors on one axis (:func:`write_error_overlay`, Figs.
4, 5, 7, 9) and the membership functions (:func:`write_membership_functions`, Fig. 3).

The compute part (:func:`analyze_bag`, :func:`tone_response`) returns numbers; the
writers (:func:`write_plots`, :func:`markdown_summary`, :func:`write_report`) turn an
analysis into files; :func:`main` is the ``bag_report`` command. No rclpy.

Alignment: the samples are those of ``els/joint_states`` (Tl = effort[0]) at their
header stamps (the sample time; receive times if the stamps are missing). The torque
reference, the voltage and ``aftc/internal`` are held (zero-order) at each sample:
the last value received at or before the sample's receive time, which is what the
controller had when it used that sample. Samples before the first reference are
dropped.
"""
from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import sys
from typing import Any

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.loading.bagio import BagData, BagError, TopicSeries, read_bag
from ptss_aftc.loading.metrics import MetricsError, TrackingMetrics, extra_torque_removed, tracking_metrics
from ptss_aftc.cli import OneLineParser

REQUIRED_TOPICS = ('els/joint_states', 'load/torque_reference')
ADAPTIVE_LABELS = {'lambda1_hat': r'$\hat{\lambda}_1$', 'lambda2_hat': r'$\hat{\lambda}_2$'}
"""aftc/internal labels plotted as the adaptive estimates, with their axis labels."""
_MIN_REFERENCE_AMPLITUDE = 1e-6  # N·m; below it xd has no tone to compare Tl with


class ReportError(PtssError, ValueError):
    """A bag or an option that no report can be made from; the message is one line."""


@dataclass(frozen=True)
class ToneResponse:
    """Tl against xd at one frequency, by projection over whole periods.

    Amplitudes in N·m; ``phase_lag_deg`` = phase(xd) − phase(Tl) in degrees, in
    (−180, 180], positive when Tl lags. Ratio and lag are ``None`` when xd has no
    component at the frequency (e.g. the extra-torque test, xd = 0).
    """

    frequency: float
    periods: int
    t_start: float
    t_end: float
    reference_amplitude: float
    measured_amplitude: float
    error_amplitude: float
    amplitude_ratio: float | None
    phase_lag_deg: float | None


@dataclass(frozen=True)
class Trip:
    """A trip of the controller, from the bag's /diagnostics: ``t`` in s on the
    analysis' time axis (may lie outside the analysed samples), the cause and detail.
    The time is the status' stamp less its tripped ticks since the previous status
    (÷ rate_hz): the tick of the trip, not the 2 Hz status that reported it."""

    t: float
    cause: str
    detail: str


@dataclass(frozen=True)
class BagAnalysis:
    """Everything a report shows about one bag.

    Arrays are on the samples of ``els/joint_states``: ``t`` in s from the first kept
    sample, ``xd``, ``torque`` (Tl), ``error`` (e1 = Tl − xd) in N·m, ``voltage`` in V
    (``None`` without ``els/motor_voltage``), ``internals`` the held ``aftc/internal``
    channels by label (empty without it). ``period`` (s) and ``frequency`` (Hz) say
    where they came from in ``period_source`` / ``frequency_source``.
    """

    path: Path
    metadata: Mapping[str, Any]
    period: float
    period_source: str
    frequency: float | None
    frequency_source: str
    time_base: str
    t: np.ndarray
    xd: np.ndarray
    torque: np.ndarray
    error: np.ndarray
    voltage: np.ndarray | None
    internals: Mapping[str, np.ndarray]
    metrics: TrackingMetrics
    response: ToneResponse | None
    open_loop: BagAnalysis | None = None
    extra_torque_removed: float | None = None
    warnings: tuple[str, ...] = field(default=())
    trips: tuple[Trip, ...] = field(default=())
    """The controller's trips (:class:`Trip`) from /diagnostics, in time order."""

    @property
    def scenario_name(self) -> str:
        scenario = self.metadata.get('scenario') or {}
        return str(scenario.get('name', 'unknown'))


# --- compute --------------------------------------------------------------------

def _fit_tone(t: np.ndarray, x: np.ndarray, w: float) -> tuple[float, float]:
    """Amplitude and phase (rad) of x ≈ A sin(w t + φ) + c, least squares."""
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (b, a, _), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(math.hypot(a, b)), float(math.atan2(a, b))


def tone_response(t, xd, torque, frequency: float) -> ToneResponse:
    """Amplitude ratio and phase lag of Tl against xd at ``frequency`` (Hz).

    Uses the largest whole number of periods that ends at the last sample, leaving
    out the first period (start-up) when the record holds two or more. The projection
    onto sin/cos (and a constant) is a least-squares fit, which equals the Fourier
    coefficient for uniform samples and stays exact for jittered stamps.

    Raises:
        ReportError: non-positive frequency, mismatched arrays, or a record shorter
            than one period.
    """
    t, xd, torque = (np.asarray(a, dtype=float) for a in (t, xd, torque))
    if not (math.isfinite(frequency) and frequency > 0.0):
        raise ReportError(f'frequency must be a finite number > 0 Hz, got {frequency!r}')
    if t.ndim != 1 or t.shape != xd.shape or t.shape != torque.shape or t.size < 4:
        raise ReportError('t, xd and torque must be 1-D of equal length >= 4')
    whole = math.floor((t[-1] - t[0]) * frequency + 1e-9)
    if whole < 1:
        raise ReportError(f'record spans {t[-1] - t[0]:.4g} s, shorter than one period '
                          f'of {frequency:g} Hz')
    periods = whole - 1 if whole >= 2 else 1
    t_start = t[-1] - periods / frequency
    sel = t >= t_start - 1e-9
    w = 2.0 * math.pi * frequency
    ts = t[sel]
    a_ref, ph_ref = _fit_tone(ts, xd[sel], w)
    a_tl, ph_tl = _fit_tone(ts, torque[sel], w)
    a_err, _ = _fit_tone(ts, torque[sel] - xd[sel], w)
    if a_ref < _MIN_REFERENCE_AMPLITUDE:
        ratio = lag = None
    else:
        ratio = a_tl / a_ref
        lag = -math.degrees(math.remainder(ph_tl - ph_ref, 2.0 * math.pi))
        lag = 180.0 if lag == -180.0 else lag
    return ToneResponse(frequency, periods, float(ts[0]), float(ts[-1]), a_ref, a_tl, a_err,
                        ratio, lag)


def _hold(source: TopicSeries, at_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (of source's messages) held at times at_ns (receive-time clock); NaN before."""
    idx = np.searchsorted(source.receive_ns, at_ns, side='right') - 1
    return np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)


def controller_trips(diag: TopicSeries, t0_ns: int, rate_hz: float, *,
                     stamps: bool = True) -> list[Trip]:
    """The onsets of the controller's trips in a /diagnostics series (bagio's
    'trip_cause', 'trips', 'tripped_ticks' fields): a status that is tripped while
    the one before was not, or whose trip count went up. Times in s from ``t0_ns`` on
    the header stamps (``stamps``) or the receive times."""
    fields = diag.fields
    if 'trip_cause' not in fields:
        return []
    at_ns = diag.stamp_ns if stamps and diag.stamp_ns is not None else diag.receive_ns
    order = np.argsort(at_ns, kind='stable')
    out: list[Trip] = []
    prev_cause, prev_trips, prev_ticks = None, math.nan, math.nan
    for i in order:
        cause = str(fields['trip_cause'][i])
        if not cause:  # not the controller's status
            continue
        trips, ticks = float(fields['trips'][i]), float(fields['tripped_ticks'][i])
        onset = cause != 'none' and (prev_cause == 'none' or trips > prev_trips)
        if prev_cause is None and cause != 'none':
            onset = True  # tripped already in the first status recorded
        if onset:
            since = ticks - prev_ticks if math.isfinite(ticks - prev_ticks) else 0.0
            t_ns = int(at_ns[i]) - since / rate_hz * 1e9
            out.append(Trip((t_ns - t0_ns) * 1e-9, cause, str(fields['trip_detail'][i])))
        prev_cause, prev_trips, prev_ticks = cause, trips, ticks
    return out


def _defaults(bag: BagData, period: float | None, frequency: float | None
              ) -> tuple[float, str, float | None, str]:
    scenario = bag.scenario or {}
    if period is not None:
        p, p_src = float(period), 'command line'
    elif scenario.get('period') is not None:
        p, p_src = float(scenario['period']), f'scenario {scenario.get("name", "?")}'
    else:
        raise ReportError(f'{bag.path}: the bag stores no scenario period; pass --period')
    if not (math.isfinite(p) and p > 0.0):
        raise ReportError(f'period must be a finite number > 0 s, got {p!r}')
    if frequency is not None:
        return p, p_src, float(frequency), 'command line'
    if scenario.get('frequency') is not None:
        return p, p_src, float(scenario['frequency']), f'scenario {scenario.get("name", "?")}'
    if bag.scenario:
        return p, p_src, None, 'scenario is not a single tone'
    return p, p_src, 1.0 / p, '1 / period'


def analyze_bag(path: str | os.PathLike[str], *, period: float | None = None,
                frequency: float | None = None,
                open_loop: str | os.PathLike[str] | None = None) -> BagAnalysis:
    """Analyse one loading-test bag (and optionally its open-loop reference run).

    A bag that stores its ``test_window`` (loading_test does) is analysed over the
    test proper: samples stamped from its start to its end, so the last two periods of
    eF end where the scenario ends. ``period`` (s, the t_p of eF) and ``frequency``
    (Hz) default to the bag's stored scenario; without one, ``period`` is required and the frequency is 1/period. The
    open-loop bag is analysed with the same period and frequency; the extra torque
    removed is 100·(1 − eF/eF_open_loop) %.

    Raises:
        BagError: the bag cannot be read or lacks els/joint_states or
            load/torque_reference.
        ReportError: no period, no torque in the samples, or too short for a tone.
        MetricsError: a record shorter than two periods.
    """
    bag = read_bag(path, required=REQUIRED_TOPICS)
    p, p_src, f, f_src = _defaults(bag, period, frequency)
    warnings = list(bag.warnings)
    js = bag.topic('els/joint_states')
    ref = bag.topic('load/torque_reference')
    stamps = js.stamp_ns
    if stamps is not None and np.ptp(stamps) > 0 and np.all(np.diff(stamps) >= 0):
        sample_ns, time_base = stamps, 'header stamps'
    else:
        sample_ns, time_base = js.receive_ns, 'receive times'
        warnings.append('els/joint_states header stamps are missing or not increasing; '
                        'using receive times')
    torque = js.fields['effort']
    xd = _hold(ref, js.receive_ns, ref.fields['data'])
    finite = np.isfinite(xd) & np.isfinite(torque)
    in_test = np.ones_like(finite)
    window = bag.metadata.get('test_window')
    if window is not None and time_base == 'header stamps':
        # The test proper (loading_test stores it): from its first set-point to the end
        # of its scenario, not the ramp-down and pause recorded after it.
        in_test = (sample_ns >= int(window['start_ns'])) & (sample_ns <= int(window['end_ns']))
    elif window is not None:
        warnings.append('the stored test window is on header stamps, which are unusable: '
                        'metrics over the whole recording')
    keep = finite & in_test
    if not np.any(np.isfinite(torque)):
        raise ReportError(f'{bag.path}: els/joint_states carries no effort (torque Tl)')
    if not np.all(finite[in_test]):
        warnings.append(f'{int(np.sum(in_test & ~finite))} of {int(np.sum(in_test))} samples '
                        'dropped (no torque reference yet, or no effort)')
    recv = js.receive_ns[keep]
    t = (sample_ns[keep] - sample_ns[keep][0]) * 1e-9
    xd, torque = xd[keep], torque[keep]
    error = torque - xd
    voltage = None
    if 'els/motor_voltage' in bag.series:
        u = bag.series['els/motor_voltage']
        voltage = _hold(u, recv, u.fields['data'])
    internals: dict[str, np.ndarray] = {}
    if 'aftc/internal' in bag.series:
        ai = bag.series['aftc/internal']
        internals = {k: _hold(ai, recv, v) for k, v in ai.fields.items()}
    metrics = tracking_metrics(t, error, p)
    response = tone_response(t, xd, torque, f) if f is not None else None
    ol = removed = None
    if open_loop is not None:
        ol = analyze_bag(open_loop, period=p, frequency=f)
        removed = extra_torque_removed(ol.metrics.eF, metrics.eF)
    trips: list[Trip] = []
    if '/diagnostics' in bag.series:
        params = bag.metadata.get('controller_parameters') or {}
        try:
            rate = float(params.get('rate_hz', 2000.0))
        except (TypeError, ValueError):
            rate = 2000.0
        on_stamps = time_base == 'header stamps'
        t0 = int(sample_ns[keep][0]) if on_stamps else int(recv[0])
        trips = controller_trips(bag.series['/diagnostics'], t0, rate if rate > 0 else 2000.0,
                                 stamps=on_stamps)
    return BagAnalysis(Path(path), dict(bag.metadata), p, p_src, f, f_src, time_base, t, xd,
                       torque, error, voltage, internals, metrics, response, ol, removed,
                       tuple(warnings), tuple(trips))


# --- files ----------------------------------------------------------------------

def _final_window(a: BagAnalysis) -> np.ndarray:
    return a.t >= a.t[-1] - 2.0 * a.period - 1e-9


def require_matplotlib() -> None:
    """Raises ReportError, saying how to install it, when matplotlib cannot be imported."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except ImportError as exc:
        raise ReportError(f'the plots need matplotlib, which cannot be imported ({exc}): '
                          'install it (sudo apt install python3-matplotlib, or rosdep '
                          'install --from-paths src --ignore-src, or pip install '
                          'matplotlib)') from None


def _figure(rows: int):
    # Imported here: matplotlib is slow to import and only the plots need it. An Agg
    # canvas on a bare Figure leaves pyplot's global backend alone.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 2.6 * rows), layout='constrained')
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]


def _save(fig, out_dir: Path, name: str) -> Path:
    path = out_dir / name
    fig.savefig(path, dpi=100)
    return path


TRIP_COLOR = 'black'


def mark_trips(ax, trips: Sequence[Trip], t_lo: float, t_hi: float) -> int:
    """A dashed vertical line at each trip in [t_lo, t_hi] on ``ax``, labelled with its
    cause (``trip: <cause>``, legend label and text at the top). Returns how many."""
    n = 0
    for trip in trips:
        if not (t_lo - 1e-9 <= trip.t <= t_hi + 1e-9):
            continue
        ax.axvline(trip.t, color=TRIP_COLOR, ls='--', lw=1.0, label=f'trip: {trip.cause}')
        ax.text(trip.t, 0.98, f' trip: {trip.cause} ', transform=ax.get_xaxis_transform(),
                rotation=90, ha='right', va='top', fontsize='small', color=TRIP_COLOR)
        n += 1
    return n


def plot_figures(analysis: BagAnalysis) -> dict[str, Any]:
    """The report's figures by file name: torque.png (xd and Tl, whole run and last two
    periods), error.png (e1, with the open-loop e1 when given), voltage.png (u) and
    adaptive.png (λ̂1, λ̂2) when the bag has them. Every time axis marks the
    controller's trips that fall in its span (:func:`mark_trips`)."""
    a = analysis
    title = f'{a.path.name} ({a.scenario_name})'
    fin = _final_window(a)
    figures: dict[str, Any] = {}
    span = (float(a.t[0]), float(a.t[-1]))
    zoom_span = (float(a.t[fin][0]), float(a.t[-1]))

    fig, (full, zoom) = _figure(2)
    for ax, sel, what in ((full, slice(None), 'whole run'), (zoom, fin, 'last two periods')):
        ax.plot(a.t[sel], a.xd[sel], label='reference xd', color='tab:blue')
        ax.plot(a.t[sel], a.torque[sel], label='measured Tl', color='tab:red', lw=0.8)
        ax.set(xlabel='t (s)', ylabel='torque (N·m)', title=f'{title}: torque, {what}')
        ax.grid(True, alpha=0.3)
        mark_trips(ax, a.trips, *(span if sel is not fin else zoom_span))
    full.legend(loc='upper right', ncols=2, fontsize='small', framealpha=0.85)
    figures['torque.png'] = fig

    fig, (full, zoom) = _figure(2)
    for ax, sel, what in ((full, slice(None), 'whole run'), (zoom, fin, 'last two periods')):
        if a.open_loop is not None:
            ol = a.open_loop
            ol_sel = slice(None) if sel is not fin else _final_window(ol)
            ax.plot(ol.t[ol_sel], ol.error[ol_sel], color='0.6', lw=0.8,
                    label=f'open loop ({ol.path.name})')
        ax.plot(a.t[sel], a.error[sel], color='tab:red', lw=0.8, label='e1 = Tl − xd')
        ax.set(xlabel='t (s)', ylabel='error (N·m)', title=f'{title}: tracking error, {what}')
        ax.grid(True, alpha=0.3)
        mark_trips(ax, a.trips, *(span if sel is not fin else zoom_span))
    full.legend(loc='upper right', ncols=2, fontsize='small', framealpha=0.85)
    figures['error.png'] = fig

    if a.voltage is not None:
        fig, (ax,) = _figure(1)
        ax.plot(a.t, a.voltage, color='tab:green', lw=0.8)
        ax.set(xlabel='t (s)', ylabel='u (V)', title=f'{title}: motor voltage')
        ax.grid(True, alpha=0.3)
        mark_trips(ax, a.trips, *span)
        figures['voltage.png'] = fig

    labels = [x for x in ADAPTIVE_LABELS if x in a.internals]
    if labels:
        fig, axes = _figure(len(labels))
        for ax, label in zip(axes, labels):
            ax.plot(a.t, a.internals[label], color='tab:purple')
            ax.set(xlabel='t (s)', ylabel=ADAPTIVE_LABELS[label],
                   title=f'{title}: adaptive estimate {ADAPTIVE_LABELS[label]} ({label})')
            ax.grid(True, alpha=0.3)
            mark_trips(ax, a.trips, *span)
        figures['adaptive.png'] = fig
    return figures


def write_plots(analysis: BagAnalysis, out_dir: str | os.PathLike[str]) -> list[Path]:
    """:func:`plot_figures` as PNG files in an existing directory; returns the files
    written."""
    out = Path(out_dir)
    return [_save(fig, out, name) for name, fig in plot_figures(analysis).items()]


@dataclass(frozen=True)
class ErrorTrace:
    """One controller's torque error for an overlay: ``label`` (legend), ``t`` (s),
    ``error`` e1 = Tl − xd (N·m), optional matplotlib ``color`` and ``style``."""

    label: str
    t: np.ndarray
    error: np.ndarray
    color: str | None = None
    style: str = '-'

    @classmethod
    def from_analysis(cls, label: str, analysis: BagAnalysis, color: str | None = None
                      ) -> ErrorTrace:
        """The error of an analysed bag (:func:`analyze_bag`)."""
        return cls(label, analysis.t, analysis.error, color)


def error_overlay(traces: Sequence[ErrorTrace], title: str):
    """A figure like the paper's Figs. 4, 5, 7 and 9: the torque errors of several
    controllers over time on one axis, drawn in the given order (the first behind),
    one line per trace, with a legend.

    Raises:
        ReportError: no traces, or a trace whose t and error differ in shape.
    """
    if not traces:
        raise ReportError(f'{title}: no traces to overlay')
    fig, (ax,) = _figure(1)
    fig.set_size_inches(8.0, 3.6)
    for tr in traces:
        t, e = np.asarray(tr.t, dtype=float), np.asarray(tr.error, dtype=float)
        if t.ndim != 1 or t.shape != e.shape:
            raise ReportError(f'{title}: trace {tr.label!r} has t {t.shape} and error {e.shape}')
        ax.plot(t, e, tr.style, color=tr.color, lw=0.8, label=tr.label)
    ax.set(xlabel='t (s)', ylabel='e1 = Tl − xd (N·m)', title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right', fontsize='small', framealpha=0.85)
    return fig


def write_error_overlay(traces: Sequence[ErrorTrace], path: str | os.PathLike[str],
                        title: str) -> Path:
    """:func:`error_overlay` saved as a PNG at ``path`` (its directory must exist).

    Raises:
        ReportError: as error_overlay.
    """
    path = Path(path)
    error_overlay(traces, title).savefig(path, dpi=100)
    return path


def membership_figure():
    """The paper's Fig. 3: the seven Gaussian membership functions NB … PB of
    ``ptss_aftc.control.fuzzy`` (Eq. 12) over the universe [−3, 3]."""
    from ptss_aftc.control import fuzzy

    z = np.linspace(-fuzzy.UNIVERSE, fuzzy.UNIVERSE, 601)
    mu = np.array([fuzzy.memberships(float(v)) for v in z])
    fig, (ax,) = _figure(1)
    fig.set_size_inches(8.0, 3.2)
    for k, (label, b) in enumerate(zip(fuzzy.LABELS, fuzzy.CENTERS)):
        ax.plot(z, mu[:, k], lw=1.2, label=label)
        ax.annotate(label, (b, 1.0), textcoords='offset points', xytext=(0, 4),
                    ha='center', fontsize='small')
    ax.set(xlabel='z (scaled input, universe [−3, 3])', ylabel='membership μk(z)',
           ylim=(0.0, 1.12),
           title=f'Membership functions, Eq. (12): μk(z) = exp(−(z − bk)²/(2h²)), '
           f'bk = {fuzzy.CENTERS[0]:g} … {fuzzy.CENTERS[-1]:g}, h = {fuzzy.H:.4f}')
    ax.grid(True, alpha=0.3)
    return fig


def write_membership_functions(path: str | os.PathLike[str]) -> Path:
    """:func:`membership_figure` saved as a PNG at ``path`` (its directory must exist)."""
    path = Path(path)
    membership_figure().savefig(path, dpi=100)
    return path


def _num(x: float | None, fmt: str = '.3f') -> str:
    return '—' if x is None else format(x, fmt)


def markdown_summary(analysis: BagAnalysis, plots: Sequence[str | os.PathLike[str]] = ()) -> str:
    """The Markdown report of an analysis; ``plots`` are linked by file name."""
    a, m = analysis, analysis.metrics
    scenario = a.metadata.get('scenario') or {}
    lines = [
        f'# Loading test report: {a.path.name}', '',
        *([f'**INVALID: {"; ".join(invalid_reasons(a))}.** The numbers below were recorded '
           'while the controller was not in control; do not use them.', '']
          if invalid_reasons(a) else []),
        '| item | value |', '|---|---|',
        f'| bag | `{a.path}` |',
        f'| scenario | {scenario.get("name", "not stored")}'
        + (f' — {scenario["description"]}' if scenario.get('description') else '') + ' |',
        f'| package version | {a.metadata.get("package_version", "not stored")} |',
        f'| samples | {m.samples} over {a.t[-1]:.3f} s (time base: {a.time_base}) |',
        f'| period t_p | {a.period:g} s ({a.period_source}) |',
        f'| test frequency | {_num(a.frequency, "g")} Hz ({a.frequency_source}) |',
    ]
    params = a.metadata.get('controller_parameters')
    if params:
        lines += ['', '## Controller parameters', '', '| parameter | value |', '|---|---|']
        lines += [f'| {k} | {v} |' for k, v in params.items()]
    lines += ['', '## Tracking error e1 = Tl − xd (N·m)', '',
              '| eM | eF (last two periods) | RMS | RMS (last two periods) |',
              '|---|---|---|---|',
              f'| {m.eM:.3f} | {m.eF:.3f} | {m.rms:.3f} | {m.rms_final:.3f} |']
    if a.open_loop is not None:
        ol = a.open_loop.metrics
        lines += ['', f'Open-loop reference `{a.open_loop.path}`: eM = {ol.eM:.3f} N·m, '
                  f'eF = {ol.eF:.3f} N·m. Extra torque removed (eF basis): '
                  f'**{a.extra_torque_removed:.1f} %**.']
    r = a.response
    if r is not None:
        lines += ['', f'## Response at {r.frequency:g} Hz', '',
                  f'Projection onto sin/cos over the last {r.periods} whole period(s), '
                  f't = {r.t_start:.3f} … {r.t_end:.3f} s.', '',
                  '| xd amplitude (N·m) | Tl amplitude (N·m) | Tl/xd | phase lag of Tl (deg) '
                  '| e1 amplitude (N·m) |', '|---|---|---|---|---|',
                  f'| {r.reference_amplitude:.3f} | {r.measured_amplitude:.3f} | '
                  f'{_num(r.amplitude_ratio, ".4f")} | {_num(r.phase_lag_deg, ".2f")} | '
                  f'{r.error_amplitude:.3f} |']
    if a.trips:
        lines += ['', '## Controller trips (from /diagnostics; dashed lines on the plots)', '',
                  '| t (s) | cause | detail |', '|---|---|---|']
        lines += [f'| {tr.t:.4f} | {tr.cause} | {tr.detail} |' for tr in a.trips]
    if plots:
        lines += ['', '## Plots', '']
        lines += [f'![{Path(p).stem}]({Path(p).name})' for p in plots]
    if a.warnings:
        lines += ['', '## Warnings', ''] + [f'- {w}' for w in a.warnings]
    return '\n'.join(lines) + '\n'


def write_report(analysis: BagAnalysis, out_dir: str | os.PathLike[str], *,
                 force: bool = False) -> Path:
    """Write report.md and the plots into ``out_dir``; returns the Markdown file.

    Raises:
        ReportError: ``out_dir`` exists and ``force`` is false, or it cannot be created.
    """
    out = Path(out_dir)
    if out.exists() and not force:
        raise ReportError(f'{out} exists already; use --force to overwrite')
    require_matplotlib()  # before the directory: a failed report leaves nothing behind
    try:
        out.mkdir(parents=True, exist_ok=force)
    except OSError as exc:
        raise ReportError(f'cannot create {out}: {exc.strerror or exc}') from None
    plots = write_plots(analysis, out)
    md = out / 'report.md'
    md.write_text(markdown_summary(analysis, plots), encoding='utf8')
    return md


# --- command line ---------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='bag_report', description='Report of a loading-test bag: eM, eF, RMS, '
                'extra torque removed, response at the test frequency, Markdown and PNG plots.')
    p.add_argument('bag', help='the rosbag2 bag (directory, or .mcap/.db3 file)')
    p.add_argument('--open-loop', metavar='BAG', help='open-loop run of the same test, for '
                   'the percentage of extra torque removed')
    p.add_argument('--out', metavar='DIR', help='output directory (default: BAG_report)')
    p.add_argument('--period', type=float, metavar='S', help='period t_p of the test signal '
                   '(s) for eF; default: from the bag\'s scenario')
    p.add_argument('--frequency', type=float, metavar='HZ', help='test frequency (Hz) for '
                   'the response; default: from the bag\'s scenario, else 1/period')
    p.add_argument('--force', action='store_true', help='write into an existing output '
                   'directory')
    p.add_argument('--allow-invalid', action='store_true', help='report a bag that '
                   'loading_test marked INVALID (the controller tripped or was inactive '
                   'during the test); the report then says so')
    return p


def invalid_reasons(analysis: BagAnalysis) -> list[str]:
    """Why loading_test marked the bag INVALID (its metadata ``validity``); empty if it
    did not (or the bag was recorded by something else)."""
    validity = analysis.metadata.get('validity') or {}
    if validity.get('valid', True):
        return []
    return [str(r) for r in validity.get('reasons', [])] or ['marked invalid']


def main(argv: Sequence[str] | None = None) -> int:
    """The ``bag_report`` command; returns the exit status (0 ok, 1 bad input, 2 usage)."""
    args = _parser().parse_args(argv)
    out = Path(args.out) if args.out else Path(f'{str(args.bag).rstrip("/")}_report')
    try:
        if out.exists() and not args.force:  # before the analysis, to fail fast
            raise ReportError(f'{out} exists already; use --force to overwrite')
        analysis = analyze_bag(args.bag, period=args.period, frequency=args.frequency,
                               open_loop=args.open_loop)
        invalid = invalid_reasons(analysis)
        if invalid and not args.allow_invalid:
            raise ReportError(f'{args.bag} is marked INVALID by loading_test: '
                              f'{"; ".join(invalid)}; no numbers without --allow-invalid')
        md = write_report(analysis, out, force=args.force)
    except (BagError, ReportError, MetricsError, OSError) as exc:
        print(f'bag_report: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    for w in analysis.warnings:
        print(f'bag_report: warning: {w}', file=sys.stderr)
    if invalid:
        print(f'bag_report: warning: INVALID bag, reported on request: {"; ".join(invalid)}',
              file=sys.stderr)
    print(md)
    return 0


if __name__ == '__main__':
    sys.exit(main())
