"""Checks of a loading test's record made while it is still being written, so that
their verdict goes into the bag's ``validity`` (``loading_test``). No rclpy.

:func:`rate_warnings` flags a starved driver or loop (the result is degraded, still
valid); :func:`window_problem` flags a test window the recorder did not fill: the
samples that carry a torque reference cover too little of it for the metrics, so the
result is INVALID (a loading-test process or loop that stalled for a large part of the
test on a loaded machine; the record itself is kept).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

RATE_WARN = 0.9
"""A test whose set-points or samples came at less than this fraction of rate_hz is
reported with a warning (a starved real-time loop: the result is degraded)."""
MIN_WINDOW_COVERAGE = 0.5
"""A test whose recorded samples (with a torque reference) stamped inside its window
number less than this fraction of duration · rate_hz is INVALID."""


def rate_warnings(duration: float, rate: float, ticks: int, samples: int, span_ns: int,
                  end_phase: float) -> list[str]:
    """Warnings when the driver's ``ticks`` set-points or the ``samples`` recorded fell
    short of ``rate`` (Hz) over a test of ``duration`` s plus its ``end_phase`` s
    (``span_ns``: the test window, 0 if it never started)."""
    out = []
    expected = (duration + end_phase) * rate
    if ticks < RATE_WARN * expected:
        out.append(f'{ticks} set-points published of {expected:.0f} at rate_hz {rate:g} '
                   f'({100.0 * ticks / expected:.0f} %): the driver was starved, the '
                   'result is degraded')
    if span_ns > 0 and samples < RATE_WARN * expected:
        out.append(f'{samples} els/joint_states samples recorded of about {expected:.0f} '
                   f'({100.0 * samples / expected:.0f} %): the loop was starved, the result '
                   'is degraded')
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
