"""``aftc.loop_delay: auto``: the delay the AFTC's loop-gain box (D2) and reference lead
(D9) are designed for, chosen from what the loop is. Plain Python; no ROS.

:class:`LoopDelayResolver` makes the choice, each with its reason:

- an explicit number wins;
- on sim time (lockstep) the loop has no latency: 0 (each voltage acts from the sample
  it answers, as ``ptss_sim.batch.simulate`` with ``delay_samples`` 0);
- in real time: :data:`START_DELAY` until the latency is measured; then, from each
  report's 99th-percentile sample age (periods, ``LoopWindow``), the largest over the
  last :data:`WINDOW_REPORTS` reports, rounded up, plus one sample (the voltage acts at
  the next sample at the earliest). A report that needs more raises the delay at once;
  a lower one is taken only after a whole window that needs it with
  :data:`HYSTERESIS` periods to spare, so the delay is never below the p99 of any
  report of the window and does not hunt around a whole number.

A ROS-free run states its latency: ``AftcController(latency=d)``, and
``ptss_sim.batch.simulate(delay_samples=d)`` gives an AFTC on ``auto`` the d it
simulates, as a measurement of that loop would. :class:`PreparedDesign` is a design
computed off the tick path, waiting to be swapped in (``AftcController.install``).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Any

from ptss_aftc.control.aftc_gains import AUTO, MAX_LOOP_DELAY, loop_delay_value

__all__ = ['START_DELAY', 'WINDOW_REPORTS', 'MIN_AGES', 'HYSTERESIS', 'uses_loop_delay',
           'checked_latency', 'needed_delay', 'LoopDelayChoice', 'LoopDelayResolver', 'PreparedDesign']

START_DELAY = 6      # samples: the latency_tolerant box, stable for any loop this rig closes
WINDOW_REPORTS = 20  # reports (10 s at the controller's 2 Hz) a lower delay must hold for
MIN_AGES = 200       # sample ages a report needs for its p99 to count (0.1 s at 2 kHz)
HYSTERESIS = 0.25    # periods of p99 to spare before a lower delay is taken


def uses_loop_delay(gains: Any) -> bool:
    """Whether AFTC gains are designed for a delay: the D2 box or the D9 lead (the
    ``paper`` preset uses neither)."""
    return bool(gains.bound_gains or gains.reference_lead)


def checked_latency(samples: int) -> int:
    """``samples`` as a loop latency.

    Raises:
        ValueError: not a whole number of samples >= 0.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ValueError(f'latency must be a whole number of samples >= 0, got {samples!r}')
    return samples


def needed_delay(p99_periods: float) -> int:
    """The delay (samples) for a measured p99 sample age (periods): rounded up, plus one."""
    return min(MAX_LOOP_DELAY, math.ceil(p99_periods) + 1)


@dataclass(frozen=True)
class LoopDelayChoice:
    """A delay (samples) and why it was chosen."""

    delay: int
    reason: str


class LoopDelayResolver:
    """The AFTC's loop delay for ``setting`` (``'auto'`` or samples) on a loop that is
    ``lockstep`` (sim time) or not; :attr:`choice` is the current one.

    Raises:
        ValueError: a setting that is neither 'auto' nor 0-20 samples.
    """

    def __init__(self, setting: int | str, lockstep: bool) -> None:
        self.setting, self.lockstep = loop_delay_value(setting), bool(lockstep)
        self._p99s: deque[float] = deque(maxlen=WINDOW_REPORTS)
        if self.setting != AUTO:
            self.choice = LoopDelayChoice(self.setting, 'set explicitly (a number wins over auto)')
        elif self.lockstep:
            self.choice = LoopDelayChoice(0, 'auto: on sim time (lockstep) the loop has no '
                                             'latency')
        else:
            self.choice = LoopDelayChoice(START_DELAY, f'auto: real time, {START_DELAY} '
                                                       'samples until the latency is measured')

    @property
    def measuring(self) -> bool:
        """Whether reports move the choice (auto in real time)."""
        return self.setting == AUTO and not self.lockstep

    def observe(self, p99_periods: float, ages: int) -> LoopDelayChoice | None:
        """One report's p99 sample age (periods) over ``ages`` ticks: the new choice, or
        None when it stays (a report of fewer than MIN_AGES ages does not count)."""
        if not self.measuring or ages < MIN_AGES or not math.isfinite(p99_periods):
            return None
        self._p99s.append(p99_periods)
        worst, now = max(self._p99s), self.choice.delay
        up = needed_delay(p99_periods)
        if up > now:
            why = (f'auto: sample-age p99 {p99_periods:.2f} periods needs {up} samples '
                   f'(p99 rounded up + 1) > {now}')
            return self._choose(up, why)
        full = len(self._p99s) == WINDOW_REPORTS
        if full and needed_delay(worst + HYSTERESIS) < now:
            down = needed_delay(worst)
            return self._choose(down, f'auto: sample-age p99 at most {worst:.2f} periods over '
                                      f'{WINDOW_REPORTS} reports: {down} samples (p99 rounded '
                                      f'up + 1)')
        return None

    def _choose(self, delay: int, reason: str) -> LoopDelayChoice:
        self._p99s.clear()  # a lower delay needs a whole window measured from here
        self.choice = LoopDelayChoice(delay, reason)
        return self.choice


@dataclass(frozen=True, eq=False)
class PreparedDesign:
    """The law's parameter array ``p`` designed for ``delay`` samples (with ``bounds``,
    the D2 box, or None), for the gains object and actuator-model discretization it was
    packed from: swapped in only while the controller still has both."""

    gains: Any
    estimator: Any
    delay: int
    bounds: Any
    p: Any
