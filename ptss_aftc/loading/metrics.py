"""Tracking metrics of a loading test, as defined in the paper's Table 2.

eM = max |e1| over the whole run; eF = max |e1| over the last two periods of the
actuator command (t_f - 2 t_p <= t <= t_f); the extra torque removed is
1 - eF / eF(open loop). Plain numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ptss_aftc.errors import PtssError

__all__ = ['MetricsError', 'TrackingMetrics', 'tracking_metrics', 'OPEN_LOOP_EF',
           'is_bounded', 'extra_torque_removed']


class MetricsError(PtssError, ValueError):
    """Time series that no metric can be computed from."""


@dataclass(frozen=True)
class TrackingMetrics:
    """Torque tracking error figures, N·m."""

    eM: float
    eF: float
    rms: float
    rms_final: float
    samples: int


def tracking_metrics(t, error, period: float, t_start: float | None = None) -> TrackingMetrics:
    """eM, eF and RMS of a torque error e1 = Tl - xd sampled at times t (s).

    ``period`` is the period t_p of the test signal (s); eF and ``rms_final`` use the
    last two periods. ``t_start`` drops samples before it (default: keep all).

    Raises:
        MetricsError: mismatched or empty arrays, non-finite values, a non-positive
            period, or a record shorter than two periods.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(error, dtype=float)
    if t.ndim != 1 or t.shape != e.shape:
        raise MetricsError(f'time and error must be 1-D of equal length, got {t.shape} and {e.shape}')
    if t_start is not None:
        keep = t >= t_start
        t, e = t[keep], e[keep]
    if t.size < 2:
        raise MetricsError(f'need at least 2 samples, got {t.size}')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(e))):
        raise MetricsError('time and error must be finite')
    if not (np.isfinite(period) and period > 0.0):
        raise MetricsError(f'period must be a finite number > 0 s, got {period!r}')
    t_f = t[-1]
    if t_f - t[0] < 2.0 * period - 1e-9:
        raise MetricsError(
            f'record spans {t_f - t[0]:.4g} s, shorter than two periods ({2 * period:.4g} s)')
    final = t >= t_f - 2.0 * period - 1e-9
    return TrackingMetrics(
        eM=float(np.max(np.abs(e))),
        eF=float(np.max(np.abs(e[final]))),
        rms=float(np.sqrt(np.mean(e ** 2))),
        rms_final=float(np.sqrt(np.mean(e[final] ** 2))),
        samples=int(t.size),
    )


# Open-loop eF of the extra-torque test on the nominal plant (make paper-batch), N·m.
OPEN_LOOP_EF = 12.433


def is_bounded(eM: float, saturated_share: float) -> bool:
    """A closed-loop run that kept control: no saturation to speak of (under 0.1 % of
    the samples at the voltage limit) and no error beyond twice the open loop's eF."""
    return bool(np.isfinite(eM) and eM < 2.0 * OPEN_LOOP_EF and saturated_share < 1e-3)


def extra_torque_removed(eF_open_loop: float, eF: float) -> float:
    """Percentage of the open-loop extra torque removed, on the eF basis (Table 2)."""
    if not (np.isfinite(eF_open_loop) and eF_open_loop > 0.0):
        raise MetricsError(f'open-loop eF must be > 0 N·m, got {eF_open_loop!r}')
    return float(100.0 * (1.0 - eF / eF_open_loop))
