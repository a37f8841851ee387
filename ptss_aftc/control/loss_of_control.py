"""Loss-of-control supervision: a saturated limit cycle or a lasting large torque error.

The supervisor's other trips watch the inputs (stale samples, |Tl| beyond the sensor
range); none of them sees a loop that has diverged into a ±voltage_limit limit cycle
with a large torque error still below ``torque_limit``. :class:`LossOfControlMonitor`,
fed once per controller tick with the voltage u (V) the law gave and e1 = Tl − xd
(N·m), reports ``loss_of_control`` when

* |u| has stayed at the voltage limit (|u| >= 0.999 · voltage_limit) for longer than
  ``saturation_time``, or
* |e1| has stayed above ``error_limit`` for longer than ``error_time``.

"Stayed" bridges lapses of up to ``gap_time``: a condition's episode starts at its
first true tick and ends only when it has been false for longer than ``gap_time``. A
±10 V limit cycle swings from rail to rail through the linear range in 1-7 ticks
(0.5-3.5 ms at 2 kHz, measured in the batch runner: default preset with two or three
samples of delay, PID with two, the paper presets), so counting only consecutive
ticks at the limit gives at most 9-16 ticks (4.5-8 ms) in such a cycle however long
it lasts.

A ``saturation_time`` or an ``error_limit`` of 0 disables that condition. Times are
sums of the ``dt`` passed in, compared with a 1 ns tolerance for float rounding.
Plain Python; no ROS. The defaults and their measured margins: docs/safety.md,
"Loss of control".
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from ptss_aftc.errors import PtssError

__all__ = ['CAUSE', 'SATURATION_SHARE', 'SupervisorError', 'LossOfControlLimits',
           'LossOfControlMonitor', 'first_trip']

CAUSE = 'loss_of_control'
SATURATION_SHARE = 0.999  # |u| >= this · voltage_limit counts as at the limit
_TIME_TOLERANCE = 1e-9    # s: "longer than" despite the rounding of a sum of dt


class SupervisorError(PtssError, ValueError):
    """Invalid limits, time step or input of the loss-of-control monitor."""


@dataclass(frozen=True)
class LossOfControlLimits:
    """What the monitor trips on.

    voltage_limit: the controller's output clamp (V), > 0.
    saturation_time: s at the limit before a trip, >= 0; 0 disables.
    error_limit: |e1| (N·m) that must not last, >= 0; 0 disables.
    error_time: s above ``error_limit`` before a trip, >= 0.
    gap_time: longest lapse (s) that does not end an episode, >= 0.

    Raises:
        SupervisorError: a value that is not a finite number in its range.
    """

    voltage_limit: float = 10.0
    saturation_time: float = 0.05
    error_limit: float = 40.0
    error_time: float = 0.05
    gap_time: float = 0.01

    def __post_init__(self) -> None:
        for name in ('voltage_limit', 'saturation_time', 'error_limit', 'error_time',
                     'gap_time'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and v >= 0.0):
                raise SupervisorError(f'{name} must be a finite number >= 0, got {v!r}')
        if self.voltage_limit == 0.0:
            raise SupervisorError('voltage_limit must be > 0, got 0')


class _Episode:
    """How long a condition has held, bridging lapses of up to ``gap_time``."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.elapsed: float | None = None  # s since the episode's first tick, or None
        self.lapse = 0.0                   # s since the condition was last true

    def update(self, active: bool, dt: float, gap_time: float) -> float:
        """The episode's length (s) through this tick if ``active``, else 0."""
        if active:
            self.elapsed = (0.0 if self.elapsed is None else self.elapsed + self.lapse) + dt
            self.lapse = 0.0
            return self.elapsed
        if self.elapsed is not None:
            self.lapse += dt
            if self.lapse > gap_time + _TIME_TOLERANCE:
                self.reset()
        return 0.0


class LossOfControlMonitor:
    """Watches a running loop for loss of control (module docstring).

    ``limits`` may be replaced between ticks (a parameter update); the episodes
    carry over. :meth:`reset` when the loop restarts from rest.
    """

    def __init__(self, limits: LossOfControlLimits = LossOfControlLimits()) -> None:
        self.limits = limits
        self._saturation = _Episode()
        self._error = _Episode()

    def reset(self) -> None:
        """Forget both episodes."""
        self._saturation.reset()
        self._error.reset()

    @property
    def saturated_for(self) -> float:
        """Length (s) of the current saturation episode, 0 if none."""
        return self._saturation.elapsed or 0.0

    @property
    def error_for(self) -> float:
        """Length (s) of the current large-error episode, 0 if none."""
        return self._error.elapsed or 0.0

    def step(self, u: float, e1: float, dt: float) -> tuple[str, str] | None:
        """One tick: u (V) as the law gave it, e1 = Tl − xd (N·m), dt (s).

        Returns (``CAUSE``, detail) while a condition holds for longer than its time,
        else None.

        Raises:
            SupervisorError: dt not a finite number > 0, u or e1 not finite; the
                episodes are left as they were.
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise SupervisorError(f'time step dt must be a finite number > 0 s, got {dt!r}')
        if not (math.isfinite(u) and math.isfinite(e1)):
            raise SupervisorError(f'u and e1 must be finite, got u = {u!r} V, e1 = {e1!r} N·m')
        lim = self.limits
        saturated = lim.saturation_time > 0.0 and abs(u) >= SATURATION_SHARE * lim.voltage_limit
        large = lim.error_limit > 0.0 and abs(e1) > lim.error_limit
        t_sat = self._saturation.update(saturated, dt, lim.gap_time)
        t_err = self._error.update(large, dt, lim.gap_time)
        if saturated and t_sat > lim.saturation_time + _TIME_TOLERANCE:
            return CAUSE, (f'|u| at the ±{lim.voltage_limit:g} V limit for {t_sat:.4f} s > '
                           f'saturation_time {lim.saturation_time:g} s (lapses up to '
                           f'gap_time {lim.gap_time:g} s bridged); e1 = {e1:.3f} N·m')
        if large and t_err > lim.error_time + _TIME_TOLERANCE:
            return CAUSE, (f'|e1| above error_limit {lim.error_limit:g} N·m for {t_err:.4f} s '
                           f'> error_time {lim.error_time:g} s (lapses up to gap_time '
                           f'{lim.gap_time:g} s bridged); e1 = {e1:.3f} N·m')
        return None


def first_trip(limits: LossOfControlLimits, u: Sequence[float], e1: Sequence[float],
               dt: float) -> tuple[int, str] | None:
    """Replay a recorded run (u in V and e1 in N·m per tick, e.g. a batch run's
    ``internals['u']`` and ``error``) through a fresh monitor: (tick index, detail)
    of the first trip, or None.

    Raises:
        SupervisorError: as :meth:`LossOfControlMonitor.step`, or u and e1 of
            different lengths.
    """
    if len(u) != len(e1):
        raise SupervisorError(f'u and e1 must have the same length, got {len(u)} and {len(e1)}')
    monitor = LossOfControlMonitor(limits)
    for k, (uk, ek) in enumerate(zip(u, e1)):
        trip = monitor.step(float(uk), float(ek), dt)
        if trip is not None:
            return k, trip[1]
    return None
