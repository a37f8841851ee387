"""``identify_actuator``: the actuator's transfer function from a loading-test bag.

Reads the actuator command (``actuator/command``, std_msgs/Float64, rad) and the
measured actuator angle (``actuator/joint_states`` position, rad, or any Float64 /
JointState topic named on the command line) from a bag recorded during a chirp or
multi-sine scenario, estimates the frequency response θa/θd, fits num(s)/den(s) of
the chosen orders over the chosen band (default order 2, all-pole, as Eq. 71),
prints the fit and its band error, compares the paper's Ga(s) = 7328 / (s² + 108 s +
7372) on the same data, and writes the controller's ``actuator_model`` YAML snippet
and a measured-vs-fitted Bode diagram.

Timing (docs/lab-acceptance.md): a command is held by the actuator from its arrival
for one period T; a JointState sample stamped t_k is θa(t_k). The record is put on
the grid of the output's header stamps (receive times for a Float64 output), and a
command received after sample k (and before sample k+1) is u[k]: y[k] is measured at
t[k], the instant u[k] is applied, the convention of ``frequency_response``, whose
``without_hold(T)`` then removes the hold. Receive order is used, not receive times
against stamps: ``loading_test`` stamps receive times with the wall clock, also in
lockstep, where the header stamps are sim time.

Response estimate: ``tones`` (multi-sine: the tones are found in the command's
spectrum over whole periods of the scenario's period, about the first period skipped
for settling), ``welch`` (chirp: H1, 4 s segments), or ``auto`` (tones when the period is
known and the command's power lies on its harmonics, else Welch). No rclpy.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys
from typing import Sequence

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError

from ptss_aftc.errors import PtssError
from ptss_aftc.control.aftc_gains import GA_DEN, GA_NUM
from ptss_aftc.loading.bag_messages import FLOAT64, JOINT_STATE, BagError, jazzy_typestore
from ptss_aftc.loading.bag_reader import BagData, TopicSeries, read_bag
from ptss_aftc.lab.frequency_response import (FrequencyResponse, IdentificationError,
                                             tone_response, welch_response)
from ptss_aftc.lab.tf_fit import (FitQuality, TfFit, fit_quality, fit_transfer_function,
                                  format_polynomial, write_actuator_yaml)
from ptss_aftc.loading.figures import write_bode_plot
from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.cli import CliError, OneLineParser

PAPER_GA = TransferFunction.from_coefficients(GA_NUM, GA_DEN)
"""The paper's identified actuator, Eq. (71): 7328 / (s² + 108 s + 7372)."""

WELCH_SEGMENT = 4.0     # s: Welch segment length, resolution 2π/4 = 1.57 rad/s
TONE_POWER_SHARE = 0.99  # auto: share of the command's AC power on the period's harmonics
TONE_LEVEL = 0.01       # a harmonic whose amplitude is >= 1 % of the largest is a tone
METHODS = ('auto', 'tones', 'welch')


@dataclass(frozen=True)
class IoRecord:
    """Command and measured angle on one uniform grid (frequency_response's convention).

    Attributes:
        t: s from the first kept sample, uniform step ``dt``.
        u: command held at each t (rad).
        y: measured actuator angle at t (rad).
        dt: sample period, s.
        period: the scenario's period (s) stored in the bag, if any.
        notes: what was read and how it was aligned, for the printout.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    period: float | None
    notes: tuple[str, ...]


def _interface_series(bag: BagData, topic: str) -> TopicSeries | None:
    """The series of ``topic`` if read_bag matched it to an interface name."""
    want = topic if topic.startswith('/') else f'/{topic}'
    for name, series in bag.series.items():
        if series.topic == want or name == topic.lstrip('/'):
            return series
    return None


def _read_other_topic(path: Path, topic: str, msgtype: str) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray | None]:
    """(receive ns, value, stamp ns or None) of a Float64 / JointState topic outside the
    loading-test interface, read with rosbags' strict decoder."""
    recv, values, stamps = [], [], []
    try:
        with AnyReader([path], default_typestore=jazzy_typestore()) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, t_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                recv.append(t_ns)
                if msgtype == JOINT_STATE:
                    values.append(float(msg.position[0]) if len(msg.position) else math.nan)
                    stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
                else:
                    values.append(float(msg.data))
    except (AnyReaderError, ReaderError, SerdeError, KeyError, ValueError, OSError) as exc:
        raise CliError(f'{path}: cannot read {topic}: {" ".join(str(exc).split())}') from None
    order = np.argsort(np.asarray(recv, dtype=np.int64), kind='stable')
    stamp = np.asarray(stamps, dtype=np.int64)[order] if msgtype == JOINT_STATE else None
    return np.asarray(recv, dtype=np.int64)[order], np.asarray(values)[order], stamp


def _topic(path: Path, bag: BagData, topic: str) -> tuple[np.ndarray, np.ndarray,
                                                          np.ndarray | None]:
    """(receive ns, value, header stamp ns or None) of a Float64 (data) or JointState
    (first position) topic.

    Raises:
        CliError: no such topic, another type, or no messages.
    """
    series = _interface_series(bag, topic)
    if series is not None:
        if series.msgtype == JOINT_STATE:
            return series.receive_ns, series.fields['position'], series.stamp_ns
        if series.msgtype == FLOAT64:
            return series.receive_ns, series.fields['data'], None
        raise CliError(f'{path}: {series.topic} is a {series.msgtype}; need {FLOAT64} or '
                       f'{JOINT_STATE}')
    name = topic if topic.startswith('/') else f'/{topic}'
    hits = [t for t in bag.other_topics if t == name or t.endswith(name)]
    if len(hits) != 1:
        present = sorted({s.topic for s in bag.series.values()} | set(bag.other_topics))
        raise CliError(f'{path}: ' + (f'topic {topic} is ambiguous: {", ".join(hits)}' if hits
                                      else f'no topic {topic} (has: {", ".join(present)})'))
    msgtype = bag.other_topics[hits[0]]
    if msgtype not in (FLOAT64, JOINT_STATE):
        raise CliError(f'{path}: {hits[0]} is a {msgtype}; need {FLOAT64} or {JOINT_STATE}')
    recv, values, stamps = _read_other_topic(path, hits[0], msgtype)
    if recv.size == 0:
        raise CliError(f'{path}: topic {hits[0]} holds no messages')
    return recv, values, stamps


def read_io(path: str | os.PathLike[str], input_topic: str = 'actuator/command',
            output_topic: str = 'actuator/joint_states') -> IoRecord:
    """Command and measured angle of a bag on the output's sample grid (module docstring).

    Output times are the header stamps of a JointState (receive times for a Float64,
    or when the stamps are missing or not increasing). Each command is applied from the
    last output sample received at or before it (receive order, one clock for all
    topics; loading_test stamps receive times with the wall clock even in lockstep,
    where a command published at clock τ_k is received after the sample stamped τ_k
    and before the next). A jittered grid is resampled onto a uniform one (y linearly,
    u held). Samples before the first command and after the last are dropped.

    Raises:
        CliError: an unreadable bag, a missing or empty topic, an output without
            positions, or fewer than 8 usable samples.
    """
    path = Path(path)
    try:
        bag = read_bag(path)
    except BagError as exc:
        raise CliError(str(exc)) from None
    notes = list(bag.warnings)
    u_recv, u_val, _ = _topic(path, bag, input_topic)
    y_recv, y_val, y_stamp = _topic(path, bag, output_topic)
    base = 'header stamps'
    if y_stamp is None or np.ptp(y_stamp) <= 0 or np.any(np.diff(y_stamp) <= 0):
        if y_stamp is not None:
            notes.append(f'{output_topic} header stamps missing or not increasing; '
                         'using receive times')
        y_ns, base = y_recv, 'receive times'
    else:
        y_ns = y_stamp
    if not np.all(np.isfinite(y_val)):
        raise CliError(f'{path}: {output_topic}: {int(np.sum(~np.isfinite(y_val)))} of '
                       f'{y_val.size} samples carry no position')
    if not np.all(np.isfinite(u_val)):
        raise CliError(f'{path}: {input_topic}: non-finite commands')
    # Sample index each command is applied from, then the command held at each sample.
    applied_from = np.searchsorted(y_recv, u_recv, side='right') - 1
    idx = np.searchsorted(applied_from, np.arange(y_ns.size), side='right') - 1
    keep = (idx >= 0) & (np.arange(y_ns.size) <= applied_from[-1])
    if np.count_nonzero(keep) < 8:
        raise CliError(f'{path}: fewer than 8 samples of {output_topic} fall while '
                       f'{input_topic} is being received')
    y_ns, y_val, u_val = y_ns[keep], y_val[keep].astype(float), u_val[idx[keep]].astype(float)
    steps = np.diff(y_ns)
    if np.any(steps <= 0):
        raise CliError(f'{path}: {output_topic}: sample times are not increasing')
    dt_ns = float(np.median(steps))
    jitter = float(np.max(np.abs(steps - dt_ns)))
    if jitter <= 1e-6 * dt_ns + 1.0:
        t, u, y = (y_ns - y_ns[0]) * 1e-9, u_val, y_val
    else:
        grid = y_ns[0] + dt_ns * np.arange(int(math.floor((y_ns[-1] - y_ns[0]) / dt_ns)) + 1)
        y = np.interp(grid, y_ns.astype(float), y_val)
        u = u_val[np.searchsorted(y_ns, grid, side='right') - 1]
        t = (grid - grid[0]) * 1e-9
        notes.append(f'{output_topic} steps jitter by up to {jitter * 1e-3:.1f} µs; '
                     f'resampled onto a uniform {dt_ns * 1e-6:.4g} ms grid')
    notes.insert(0, f'input {input_topic} ({u_recv.size} messages, each held from the last '
                    f'sample received before it), output {output_topic} ({base}): '
                    f'{t.size} samples at dt = {dt_ns * 1e-6:.4g} ms over {t[-1]:.3f} s')
    scenario = bag.scenario or {}
    period = scenario.get('period')
    return IoRecord(t, u, y, dt_ns * 1e-9, float(period) if period else None, tuple(notes))


def find_tones(t: np.ndarray, u: np.ndarray, period: float) -> tuple[np.ndarray, float, float]:
    """Tones of a periodic command: (ω of the harmonics of 1/period carrying >= 1 % of
    the largest amplitude (rad/s), share of the AC power on all harmonics, settling
    time s).

    The record's last whole periods are analysed; what precedes them, at least 0.99
    of a period (so a record one sample short of two periods still gives one), is left
    for settling.

    Raises:
        CliError: fewer than about two periods recorded, or a constant command.
    """
    dt = float(t[1] - t[0])
    per = int(round(period / dt))
    blocks = int(math.floor((t.size - per) / per + 0.01)) if per > 0 else 0
    if per < 4 or blocks < 1:
        raise CliError(f'the record ({t.size * dt:.4g} s) holds fewer than two periods of '
                       f'{period:g} s; tones need one to settle and one to analyse')
    block = u[t.size - blocks * per:]
    spectrum = np.abs(np.fft.rfft(block - block.mean()))
    harmonics = spectrum[blocks::blocks]
    total = float(np.sum(spectrum[1:] ** 2))
    if total == 0.0 or harmonics.size == 0:
        raise CliError('the command is constant: nothing excites the actuator')
    share = float(np.sum(harmonics ** 2)) / total
    k = np.flatnonzero(harmonics >= TONE_LEVEL * harmonics.max()) + 1
    return 2.0 * np.pi * k / (per * dt), share, (t.size - blocks * per) * dt


def estimate_response(rec: IoRecord, method: str = 'auto', period: float | None = None
                      ) -> tuple[FrequencyResponse, str]:
    """θa/θd of a record with the one-sample hold divided out, and how it was made.

    ``period`` (s) overrides the bag's scenario period for ``tones``/``auto``.

    Raises:
        CliError: unknown method, ``tones`` without a period, or unusable data.
    """
    if method not in METHODS:
        raise CliError(f'unknown method {method!r}; use {", ".join(METHODS)}')
    period = rec.period if period is None else period
    if period is not None and not (math.isfinite(period) and period > 0.0):
        raise CliError(f'period must be a finite number > 0 s, got {period!r}')
    try:
        if method in ('auto', 'tones') and period is not None:
            tones, share, settle = find_tones(rec.t, rec.u, period)
            if method == 'tones' or share >= TONE_POWER_SHARE:
                fr = tone_response(rec.t, rec.u, rec.y, tones, settle_time=settle)
                how = (f'tones: {tones.size} harmonics of {1.0 / period:g} Hz, '
                       f'{tones[0]:.4g}-{tones[-1]:.4g} rad/s ({100 * share:.1f} % of the '
                       f'command power), first {settle:.4g} s skipped')
                return fr.without_hold(rec.dt), how
        elif method == 'tones':
            raise CliError('method tones needs the excitation period: the bag stores no '
                           'scenario; pass --period')
        fr = welch_response(rec.t, rec.u, rec.y, segment_time=WELCH_SEGMENT)
        how = f'Welch H1, {WELCH_SEGMENT:g} s Hann segments, 75 % overlap'
        return fr.without_hold(rec.dt), how
    except IdentificationError as exc:
        raise CliError(str(exc)) from None


def quality_line(label: str, q: FitQuality) -> str:
    """One line of band errors (%, degrees)."""
    return (f'{label}: relative error max {100 * q.max_relative_error:.3g} %, RMS '
            f'{100 * q.rms_relative_error:.3g} %, phase error max {q.max_phase_error_deg:.3g} deg')


def tf_text(tf: TransferFunction) -> str:
    """'(num) / (den)' in s."""
    return f'({format_polynomial(tf.num)}) / ({format_polynomial(tf.den)})'


def identify(rec: IoRecord, order: int = 2, num_order: int = 0,
             band: tuple[float, float] = (0.0, 80.0), method: str = 'auto',
             period: float | None = None) -> tuple[TfFit, FrequencyResponse, str]:
    """The fit over ``band`` (rad/s), the band's response samples, and the method used.

    Raises:
        CliError: bad orders or band, or unusable data.
    """
    fr, how = estimate_response(rec, method, period)
    try:
        fr_band = fr.in_band(*band)
        fit = fit_transfer_function(fr_band, order=order, num_order=num_order)
    except IdentificationError as exc:
        raise CliError(str(exc)) from None
    return fit, fr_band, how


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='identify_actuator', description='Fit the actuator transfer function '
                'θa/θd from a chirp or multi-sine loading-test bag; print it with its band '
                "error and the paper's Ga on the same data; write the controller's "
                'actuator_model YAML and a Bode plot.')
    p.add_argument('bag', help='rosbag2 bag (directory, or .mcap/.db3 file)')
    p.add_argument('--order', type=int, default=2, help='denominator order (default 2, as '
                   'Eq. 71)')
    p.add_argument('--num-order', type=int, default=0, help='numerator order (default 0)')
    p.add_argument('--band', type=float, nargs=2, metavar=('W0', 'W1'), default=(0.0, 80.0),
                   help='fit band, rad/s (default 0 80)')
    p.add_argument('--input-topic', default='actuator/command', help='command topic, '
                   'std_msgs/Float64 (rad)')
    p.add_argument('--output-topic', default='actuator/joint_states', help='measured angle: '
                   'JointState (position[0], header stamps) or Float64 (receive times), rad')
    p.add_argument('--method', choices=METHODS, default='auto', help='tones (multi-sine), '
                   'welch (chirp) or auto (default)')
    p.add_argument('--period', type=float, metavar='S', help="excitation period, s, for "
                   "tones (default: the bag's scenario period)")
    p.add_argument('--yaml', metavar='OUT', help='write the actuator_model parameter snippet')
    p.add_argument('--plot', metavar='OUT.png', help='write the measured-vs-fitted Bode plot')
    p.add_argument('--force', action='store_true', help='overwrite existing --yaml/--plot files')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The ``identify_actuator`` command; exit status 0 ok, 1 bad input or unstable fit,
    2 usage."""
    args = _parser().parse_args(argv)
    prog = 'identify_actuator'
    try:
        w0, w1 = args.band
        if not (math.isfinite(w0) and math.isfinite(w1) and 0.0 <= w0 < w1):
            raise CliError(f'--band must satisfy 0 <= W0 < W1 (rad/s), got {w0:g} {w1:g}')
        for out in (args.yaml, args.plot):
            if out and Path(out).exists() and not args.force:
                raise CliError(f'{out} exists already; use --force to overwrite')
        rec = read_io(args.bag, args.input_topic, args.output_topic)
        fit, fr, how = identify(rec, args.order, args.num_order, (w0, w1), args.method,
                                args.period)
        print(f'{prog}: {args.bag}')
        for note in rec.notes:
            print(f'  {note}')
        print(f'  frequency response: {how}; one-sample hold divided out')
        print(f'fit: order {args.order}, numerator order {args.num_order}')
        print('  ' + fit.summary().replace('\n', '\n  '))
        print(f'paper Ga(s) = {tf_text(PAPER_GA)}, same data:')
        print('  ' + quality_line(f'band {fr.omega[0]:g}-{fr.omega[-1]:g} rad/s',
                                  fit_quality(PAPER_GA, fr)))
        if not fit.stable:
            raise CliError(f'the order-{args.order} fit is unstable (poles '
                           + ', '.join(f'{p:.4g}' for p in fit.tf.poles())
                           + '); nothing written: try another order or band')
        if args.yaml:
            q = fit.quality
            write_actuator_yaml(args.yaml, fit.tf, comment=(
                f'identify_actuator {args.bag}: order {args.order}/{args.num_order}, band '
                f'{w0:g}-{w1:g} rad/s, {how}\n'
                + quality_line('fit against the data', q)))
            print(f'wrote {args.yaml}')
        if args.plot:
            write_bode_plot(args.plot, fr, {f'fit, order {args.order}': fit.tf,
                                            'paper Ga, Eq. (71)': PAPER_GA},
                            title=f'actuator θa/θd: {Path(args.bag).name}')
            print(f'wrote {args.plot}')
    except (PtssError, OSError) as exc:
        print(f'{prog}: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
