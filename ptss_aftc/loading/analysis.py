"""Analysis of a loading-test bag: eM, eF, RMS, extra torque removed, the response at
the test frequency, the controller's trips.

Numbers only (:mod:`ptss_aftc.loading.figures` draws them, :mod:`ptss_aftc.loading.report`
writes them); no rclpy. :func:`tone_response` rests on :func:`sine_phasors`, the
package's one least-squares sine fit (actuator identification uses it too).

Alignment: the samples are those of ``els/joint_states`` (Tl = effort[0]) at their
header stamps (the sample time; receive times if the stamps are missing). The torque
reference, the voltage and ``aftc/internal`` are held (zero-order) at each sample:
the last value received at or before the sample's receive time, which is what the
controller had when it used that sample. Samples before the first reference are
dropped. From the controller's ``aftc/loop_record`` blocks instead (a real-time test
the nodes played), each sample the controller used, with the xd and voltage of the
tick that first used it.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.interface import (AFTC_INTERNAL, AFTC_LOOP_RECORD, ELS_JOINT_STATES,
                                 MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.loading.bag_messages import DIAGNOSTICS_TOPIC
from ptss_aftc.loading.bag_messages import BagError
from ptss_aftc.loading.bag_reader import BagData, TopicSeries, read_bag
from ptss_aftc.loading.loop_record import LoopRecord, LoopRecordError, unpack_blocks
from ptss_aftc.loading.metrics import TrackingMetrics, extra_torque_removed, tracking_metrics

__all__ = ['REQUIRED_TOPICS', 'ReportError', 'ToneResponse', 'Trip', 'BagAnalysis',
           'sine_phasors', 'tone_response', 'hold', 'controller_trips', 'analyze_bag',
           'invalid_reasons', 'loop_record_of', 'SIGNALS']

REQUIRED_TOPICS = (ELS_JOINT_STATES, TORQUE_REFERENCE)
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
    signals: str = ELS_JOINT_STATES
    """The topic the samples came from: els/joint_states or aftc/loop_record."""

    @property
    def scenario_name(self) -> str:
        scenario = self.metadata.get('scenario') or {}
        return str(scenario.get('name', 'unknown'))


# --- compute --------------------------------------------------------------------

def sine_phasors(t, x, omega) -> np.ndarray:
    """Least-squares fit of an offset and a sine at each frequency: the phasors X with
    x ≈ c + Σ_i Re(X_i e^{j ω_i t}).

    The one sine fit of the package (loading-test tones here, actuator identification
    in ``ptss_aftc.lab.frequency_response``). Equal to the DFT bins when ``t`` spans a
    whole number of periods of uniform samples, and exact for jittered stamps too.

    Args:
        t: sample times, s, 1-D.
        x: the samples, 1-D, or 2-D with one column per signal fitted on the same t.
        omega: frequencies, rad/s.

    Returns:
        Complex phasors in units of x: shape (len(omega),) for 1-D x, else
        (len(omega), x.shape[1]).
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    arg = np.outer(t, w)
    basis = np.hstack([np.cos(arg), np.sin(arg), np.ones((arg.shape[0], 1))])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    # a cos + b sin = Re((a - j b) e^{j w t}): the phasor is a - j b.
    return coef[:w.size] - 1j * coef[w.size:2 * w.size]


def tone_response(t, xd, torque, frequency: float) -> ToneResponse:
    """Amplitude ratio and phase lag of Tl against xd at ``frequency`` (Hz).

    Uses the largest whole number of periods that ends at the last sample, leaving
    out the first period (start-up) when the record holds two or more. The projection
    onto sin/cos (and a constant) is a least-squares fit, which equals the Fourier
    coefficient for uniform samples and stays exact for jittered stamps
    (:func:`sine_phasors`).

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
    ts = t[sel]
    ref, tl, err = sine_phasors(ts, np.column_stack([xd[sel], torque[sel], torque[sel] - xd[sel]]),
                                2.0 * math.pi * frequency)[0]
    a_ref, a_tl, a_err = float(abs(ref)), float(abs(tl)), float(abs(err))
    if a_ref < _MIN_REFERENCE_AMPLITUDE:
        ratio = lag = None
    else:
        ratio = a_tl / a_ref
        lag = -math.degrees(math.remainder(float(np.angle(tl) - np.angle(ref)), 2.0 * math.pi))
        lag = 180.0 if lag == -180.0 else lag
    return ToneResponse(frequency, periods, float(ts[0]), float(ts[-1]), a_ref, a_tl, a_err,
                        ratio, lag)


def hold(source: TopicSeries, at_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (of source's messages) held at times at_ns (receive-time clock); NaN before."""
    idx = np.searchsorted(source.receive_ns, at_ns, side='right') - 1
    return np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)


def controller_trips(diag: TopicSeries, t0_ns: int, rate_hz: float, *,
                     stamps: bool = True) -> list[Trip]:
    """The onsets of the controller's trips in a /diagnostics series (bag_reader's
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
                open_loop: str | os.PathLike[str] | None = None,
                signals: str = 'auto') -> BagAnalysis:
    """Analyse one loading-test bag (and optionally its open-loop reference run).

    A bag that stores its ``test_window`` (loading_test does) is analysed over the
    test proper: samples stamped from its start to its end, so the last two periods of
    eF end where the scenario ends. ``period`` (s, the t_p of eF) and ``frequency``
    (Hz) default to the bag's stored scenario; without one, ``period`` is required and the frequency is 1/period. The
    open-loop bag is analysed with the same period and frequency; the extra torque
    removed is 100·(1 − eF/eF_open_loop) %.

    ``signals``: where the samples come from. 'topics': els/joint_states, with
    load/torque_reference and els/motor_voltage held at each sample; 'loop_record':
    the controller's record of its ticks (aftc/loop_record), each sample the
    controller used at its stamp with the xd and voltage of the tick that first used
    it; 'auto' (default): the record when the bag says it holds the loop's signals
    (``signals`` metadata, a real-time test the nodes played) or has no
    els/joint_states, else the topics.

    Raises:
        BagError: the bag cannot be read or lacks els/joint_states or
            load/torque_reference (and aftc/loop_record), or ``signals`` is
            'loop_record' without one.
        ReportError: no period, no torque in the samples, no sample with a torque
            reference (inside the test window), or too short for a tone.
        MetricsError: a record shorter than two periods.
    """
    bag = read_bag(path)
    blocks = _use_blocks(bag, signals)
    if not blocks:
        missing = [n for n in REQUIRED_TOPICS if n not in bag.series]
        if missing:
            raise BagError(f'{bag.path}: missing topic(s) {", ".join(missing)} and no '
                           f'{AFTC_LOOP_RECORD} (has: {", ".join(sorted(bag.series))})')
    p, p_src, f, f_src = _defaults(bag, period, frequency)
    warnings = list(bag.warnings)
    if blocks:
        sample_ns, torque, xd, u_held, recv = _block_signals(bag)
        time_base = 'header stamps'
    else:
        js = bag.topic(ELS_JOINT_STATES)
        ref = bag.topic(TORQUE_REFERENCE)
        stamps = js.stamp_ns
        if stamps is not None and np.ptp(stamps) > 0 and np.all(np.diff(stamps) >= 0):
            sample_ns, time_base = stamps, 'header stamps'
        else:
            sample_ns, time_base = js.receive_ns, 'receive times'
            warnings.append('els/joint_states header stamps are missing or not increasing; '
                            'using receive times')
        torque = js.fields['effort']
        xd = hold(ref, js.receive_ns, ref.fields['data'])
        recv, u_held = js.receive_ns, None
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
    if not np.any(keep):
        where = ('inside the stored test window' if window is not None
                 and time_base == 'header stamps' else 'in the bag')
        raise ReportError(f'{bag.path}: no els/joint_states sample with a torque reference '
                          f'{where} ({int(np.sum(in_test))} samples there, '
                          f'{sample_ns.size} in all)')
    recv = recv[keep]
    t = (sample_ns[keep] - sample_ns[keep][0]) * 1e-9
    xd, torque = xd[keep], torque[keep]
    error = torque - xd
    voltage = None if u_held is None else u_held[keep]
    if not blocks and MOTOR_VOLTAGE in bag.series:
        u = bag.series[MOTOR_VOLTAGE]
        voltage = hold(u, recv, u.fields['data'])
    internals: dict[str, np.ndarray] = {}
    if not blocks and AFTC_INTERNAL in bag.series:
        ai = bag.series[AFTC_INTERNAL]
        internals = {k: hold(ai, recv, v) for k, v in ai.fields.items()}
    metrics = tracking_metrics(t, error, p)
    response = tone_response(t, xd, torque, f) if f is not None else None
    ol = removed = None
    if open_loop is not None:
        ol = analyze_bag(open_loop, period=p, frequency=f)
        removed = extra_torque_removed(ol.metrics.eF, metrics.eF)
    trips: list[Trip] = []
    if DIAGNOSTICS_TOPIC in bag.series:
        params = bag.metadata.get('controller_parameters') or {}
        try:
            rate = float(params.get('rate_hz', 2000.0))
        except (TypeError, ValueError):
            rate = 2000.0
        on_stamps = time_base == 'header stamps'
        t0 = int(sample_ns[keep][0]) if on_stamps else int(recv[0])
        trips = controller_trips(bag.series[DIAGNOSTICS_TOPIC], t0, rate if rate > 0 else 2000.0,
                                 stamps=on_stamps)
    return BagAnalysis(Path(path), dict(bag.metadata), p, p_src, f, f_src, time_base, t, xd,
                       torque, error, voltage, internals, metrics, response, ol, removed,
                       tuple(warnings), tuple(trips),
                       AFTC_LOOP_RECORD if blocks else ELS_JOINT_STATES)


SIGNALS = ('auto', 'topics', 'loop_record')
"""Where :func:`analyze_bag` takes the samples from."""


def _use_blocks(bag: BagData, signals: str) -> bool:
    if signals not in SIGNALS:
        raise ReportError(f'signals must be one of {", ".join(SIGNALS)}, got {signals!r}')
    has = AFTC_LOOP_RECORD in bag.series
    if signals == 'loop_record' and not has:
        raise BagError(f'{bag.path}: no {AFTC_LOOP_RECORD} blocks (has: '
                       f'{", ".join(sorted(bag.series))})')
    if signals == 'auto':
        return has and (bag.metadata.get('signals') == AFTC_LOOP_RECORD
                        or ELS_JOINT_STATES not in bag.series)
    return signals == 'loop_record'


def loop_record_of(bag: BagData) -> LoopRecord:
    """The bag's aftc/loop_record blocks, unpacked.

    Raises:
        BagError: no blocks, or blocks of another layout.
    """
    try:
        return unpack_blocks(bag.topic(AFTC_LOOP_RECORD).fields['blocks'])
    except (KeyError, LoopRecordError) as exc:
        raise BagError(f'{bag.path}: {AFTC_LOOP_RECORD}: {exc}') from None


def _block_signals(bag: BagData) -> tuple[np.ndarray, ...]:
    """(stamp ns, Tl, xd, u, the tick's node time ns) of each sample the controller
    used, from the tick that first used it, in stamp order."""
    rec = loop_record_of(bag)
    idx = rec.samples()
    return (rec.stamp_ns[idx], rec.torque[idx], rec.xd[idx], rec.u[idx], rec.tick_ns[idx])


def invalid_reasons(analysis: BagAnalysis) -> list[str]:
    """Why loading_test marked the bag INVALID (its metadata ``validity``); empty if it
    did not (or the bag was recorded by something else)."""
    validity = analysis.metadata.get('validity') or {}
    if validity.get('valid', True):
        return []
    return [str(r) for r in validity.get('reasons', [])] or ['marked invalid']
