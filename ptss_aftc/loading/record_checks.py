"""Checks of a loading test's record made while it is still being written, so that
their verdict goes into the bag's ``validity`` (``loading_test``). No rclpy.

:func:`rate_warnings` names a starved set-point source (the driver or the nodes'
players) or loop, :func:`loop_problems` a loop that was not held inside the test
window (samples or voltages missing, or a gap in either), :func:`window_problem` a test
window the recorder did not fill (the samples that carry a torque reference cover too
little of it for the metrics). Each makes the result INVALID: a torque error measured
while the loop was not held is the machine's, not the controller's, and a "degraded"
result reported as valid gets used. The record itself is kept. :func:`block_problems` judges a loop from the
controller's own record of its ticks (``aftc/loop_record``), which a real-time test the
nodes play records instead of the 2 kHz topics.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ptss_aftc.loading.loop_record import LoopRecord

MAX_MISSING = 0.01
"""Fraction of the expected set-points, els/joint_states samples or els/motor_voltage
messages of a test window that may be missing before the result is INVALID. A loop
that holds its rate loses none in lockstep and about 1 % in real time with both nodes
SCHED_FIFO on a 2-core machine; without priority it loses 3 % or more, and its eF then
measures the stalls."""
MAX_GAP_PERIODS = 10
"""Longest gap (in control periods, 1/rate_hz) between two consecutive samples (by
header stamp) or voltages (by receive time) inside the test window of a valid result.
The latency_tolerant preset is designed for a 6-sample loop delay; over 10 periods the
plant ran on a held voltage (or held θd) longer than any delay the AFTC's margins
cover, so the torque error then is not the controller's."""
RATE_WARN = 1.0 - MAX_MISSING
"""Set-points or samples below this fraction of the expected count: INVALID."""
MIN_WINDOW_COVERAGE = 0.5
"""A test whose recorded samples (with a torque reference) stamped inside its window
number less than this fraction of duration · rate_hz is INVALID."""


def rate_warnings(duration: float, rate: float, ticks: int, samples: int, span_ns: int,
                  end_phase: float) -> list[str]:
    """Reasons (INVALID) when the ``ticks`` set-points played or the ``samples``
    recorded fell short of ``rate`` (Hz) by more than MAX_MISSING over a test of
    ``duration`` s plus its ``end_phase`` s (``span_ns``: the test window, 0 if it never
    started)."""
    out = []
    expected = (duration + end_phase) * rate
    if ticks < RATE_WARN * expected:
        out.append(f'{ticks} set-points published of {expected:.0f} at rate_hz {rate:g} '
                   f'({100.0 * ticks / expected:.0f} %): the set-point source was '
                   'starved, the loop was not held')
    if span_ns > 0 and samples < RATE_WARN * expected:
        out.append(f'{samples} els/joint_states samples recorded of about {expected:.0f} '
                   f'({100.0 * samples / expected:.0f} %): the loop was starved, it was not '
                   'held')
    return out


def window_problem(stamps_ns: Sequence[int] | np.ndarray, start_ns: int, end_ns: int,
                   rate: float, period: float) -> str | None:
    """Why the samples recorded for a test window [``start_ns``, ``end_ns``] cannot
    give its metrics, or None.

    ``stamps_ns`` are the header stamps (ns) of the els/joint_states samples recorded
    once a torque reference had been recorded (the analysis holds the reference at each
    sample, so earlier ones carry none); ``rate`` (Hz) is the control rate and
    ``period`` (s) the t_p of eF, whose last two periods the metrics need.
    """
    duration = (end_ns - start_ns) * 1e-9
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    inside = stamps[(stamps >= start_ns) & (stamps <= end_ns)]
    expected = duration * rate
    span = (int(inside[-1]) - int(inside[0])) * 1e-9 if inside.size else 0.0
    if inside.size >= MIN_WINDOW_COVERAGE * expected and span >= 2.0 * period:
        return None
    return (f'{inside.size} els/joint_states samples with a torque reference were recorded '
            f'inside the {duration:.3g} s test window, of about {expected:.0f} '
            f'({100.0 * inside.size / max(expected, 1.0):.0f} %), spanning {span:.3g} s '
            f'(the metrics need {2.0 * period:.3g} s): the recorder or the loop was starved, '
            'no metrics')


def _gaps(times_ns: np.ndarray, limit_ns: float) -> tuple[int, float]:
    """(number of gaps longer than ``limit_ns``, the longest gap in ns) of sorted times."""
    if times_ns.size < 2:
        return 0, 0.0
    d = np.diff(times_ns)
    return int(np.count_nonzero(d > limit_ns)), float(d.max())


def _voltage_gaps(volts_ns: np.ndarray, samples_received_ns: np.ndarray,
                  limit_ns: float) -> tuple[int, float]:
    """(number, longest in ns) of the gaps longer than ``limit_ns`` between sorted voltage
    receive times during which the recorder kept receiving samples, none of them more
    than ``limit_ns`` apart: the recorder was running, and no voltage came. A gap over
    which the samples' receive times have such a gap too is the recorder's own stall
    (every topic's messages then arrive late, together, by reliable QoS); the count of
    voltages judges what the loop lost meanwhile."""
    if volts_ns.size < 2:
        return 0, 0.0
    d = np.diff(volts_ns)
    loop = []
    for k in np.flatnonzero(d > limit_ns):
        a, b = volts_ns[k], volts_ns[k + 1]
        inside = samples_received_ns[np.searchsorted(samples_received_ns, a, side='right'):
                                     np.searchsorted(samples_received_ns, b, side='left')]
        if np.diff(np.concatenate(([a], inside, [b]))).max() <= limit_ns:
            loop.append(float(d[k]))
    return len(loop), max(loop, default=0.0)


def loop_problems(joint_stamps: Sequence[int] | np.ndarray,
                  joint_received: Sequence[int] | np.ndarray,
                  voltage_received: Sequence[int] | np.ndarray, start_ns: int, end_ns: int,
                  rate: float, voltage_gaps: bool = True) -> list[str]:
    """Why the loop was not held inside the test window [``start_ns``, ``end_ns``]
    (node-clock ns), as reasons (empty: it was).

    ``joint_stamps`` and ``joint_received`` are the header stamps and receive times
    (ns, the recorder's wall clock) of the els/joint_states samples recorded,
    ``voltage_received`` the receive times of the els/motor_voltage messages; ``rate``
    (Hz) the control rate. The samples are judged by stamp; the voltages (which carry
    no stamp) are those received between the first and the last sample of the window,
    judged by count and by receive time: a gap in their receive times counts when
    samples kept arriving at the recorder meanwhile (:func:`_voltage_gaps`; a stall of
    the recorder itself delays every topic alike, while the samples' stamps show
    whether the plant ran on). ``voltage_gaps=False`` (lockstep, where
    wall time says nothing of the loop's timing) judges the voltages by count only.
    """
    period_ns = 1e9 / rate
    limit_ns = MAX_GAP_PERIODS * period_ns
    expected = (end_ns - start_ns) * 1e-9 * rate
    stamps = np.asarray(joint_stamps, dtype=np.int64)
    received = np.asarray(joint_received, dtype=np.int64)
    inside = (stamps >= start_ns) & (stamps <= end_ns)
    out = []
    if not np.any(inside):
        return [f'no els/joint_states sample stamped inside the {expected / rate:.3g} s test '
                'window']
    win = np.sort(stamps[inside])
    # Stamps of the window's edges count as samples: a loop stopped before its end
    # leaves a gap to end_ns.
    edges = np.concatenate(([start_ns], win, [end_ns]))
    counts = {'els/joint_states samples': win.size}
    gaps = {'els/joint_states samples (by header stamp)': _gaps(edges, limit_ns)}
    r = received[inside]
    volts = np.sort(np.asarray(voltage_received, dtype=np.int64))
    volts = volts[(volts >= r.min()) & (volts <= r.max())]
    # One voltage per sample period over the span of the window's sample stamps (their
    # receive times would stretch with a stall of the recorder).
    counts['els/motor_voltage messages'] = volts.size
    v_expected = (int(win[-1]) - int(win[0])) * 1e-9 * rate
    if voltage_gaps:
        gaps['els/motor_voltage messages (by receive time at the recorder, samples '
             'arriving meanwhile)'] = _voltage_gaps(volts, np.sort(received), limit_ns)
    for what, n in counts.items():
        want = expected if what.startswith('els/joint') else max(v_expected, 1.0)
        missing = 1.0 - n / want
        if missing > MAX_MISSING:
            out.append(f'{n} {what} inside the test window of about {want:.0f} expected '
                       f'({100.0 * missing:.1f} % missing > {100.0 * MAX_MISSING:g} %): the '
                       'loop was not held')
    for what, (n, longest) in gaps.items():
        if n:
            out.append(f'{n} gap(s) in the {what} longer than {MAX_GAP_PERIODS} periods '
                       f'({limit_ns * 1e-6:.3g} ms), the longest {longest * 1e-6:.3g} ms: '
                       'the loop was not held')
    return out


def block_problems(record: LoopRecord, start_ns: int, end_ns: int, rate: float) -> list[str]:
    """Why the loop was not held inside the test window [``start_ns``, ``end_ns``]
    (node-clock ns), judged from the controller's own record of its ticks
    (``aftc/loop_record`` blocks, :mod:`~ptss_aftc.loading.loop_record`), as reasons
    (empty: it was).

    INVALID when a block is missing (a hole in the tick numbers, or a window edge more
    than MAX_GAP_PERIODS periods from the nearest recorded tick); when more than
    MAX_MISSING of the expected ticks (voltages) or of the expected samples (the
    els/joint_states messages the controller received) are missing; when ticks, or the
    samples the ticks used (by header stamp), have a gap over MAX_GAP_PERIODS periods;
    or when more than MAX_MISSING of the ticks held no sample or one older than
    MAX_GAP_PERIODS periods (stale).
    """
    period_ns = 1e9 / rate
    limit_ns = MAX_GAP_PERIODS * period_ns
    expected = (end_ns - start_ns) * 1e-9 * rate
    inside = (record.tick_ns >= start_ns) & (record.tick_ns <= end_ns)
    if not np.any(inside):
        return [f'no aftc/loop_record tick inside the {expected / rate:.3g} s test window '
                f'({record.blocks.size} blocks recorded): the blocks were lost or the loop '
                'did not run']
    where = np.flatnonzero(inside)
    # One row either side of the window, where there is one, shows a hole at its edges.
    lo, hi = max(where[0] - 1, 0), min(where[-1] + 1, len(record) - 1)
    lost = int(np.sum(np.clip(np.diff(record.tick[lo:hi + 1]) - 1, 0, None)))
    out = []
    ticks = record.tick_ns[where]
    if lost or ticks[0] - start_ns > limit_ns or end_ns - ticks[-1] > limit_ns:
        out.append(f'aftc/loop_record blocks missing in the test window ({lost} ticks lost '
                   f'inside, first tick {(ticks[0] - start_ns) * 1e-6:.3g} ms after its '
                   f'start, last {(end_ns - ticks[-1]) * 1e-6:.3g} ms before its end; '
                   f'{record.missing_blocks()} of {record.blocks[-1] - record.blocks[0] + 1} '
                   'blocks missing in all): the record is incomplete')
    before = record.received[lo] if lo < where[0] else record.received[where[0]]
    delivered = int(record.received[where[-1]] - before)
    used = record.samples()
    used = used[(record.stamp_ns[used] >= start_ns) & (record.stamp_ns[used] <= end_ns)]
    age = record.tick_ns[where] - record.stamp_ns[where]
    stale = int(np.sum(~record.has_sample[where] | (age > limit_ns)))
    for what, n, want in (('ticks (voltages)', where.size + lost, expected),
                          ('els/joint_states samples received by the controller',
                           delivered, expected)):
        missing = 1.0 - n / max(want, 1.0)
        if missing > MAX_MISSING:
            out.append(f'{n} {what} inside the test window of about {want:.0f} expected '
                       f'({100.0 * missing:.1f} % missing > {100.0 * MAX_MISSING:g} %): the '
                       'loop was not held')
    if stale > MAX_MISSING * where.size:
        out.append(f'{stale} of {where.size} ticks inside the test window held no sample or '
                   f'one older than {MAX_GAP_PERIODS} periods ({100.0 * stale / where.size:.1f} '
                   f'% > {100.0 * MAX_MISSING:g} %): the loop was not held')
    for what, times in (('ticks (by node-clock time)', ticks),
                        ('samples the ticks used (by header stamp)',
                         np.sort(record.stamp_ns[used]))):
        n, longest = _gaps(np.concatenate(([start_ns], times, [end_ns])), limit_ns)
        if n:
            out.append(f'{n} gap(s) in the {what} longer than {MAX_GAP_PERIODS} periods '
                       f'({limit_ns * 1e-6:.3g} ms), the longest {longest * 1e-6:.3g} ms: '
                       'the loop was not held')
    return out
