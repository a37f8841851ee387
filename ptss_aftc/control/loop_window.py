"""The control loop over one /diagnostics window: how its counts grew, its span, and the
age of the sample each tick used.

:class:`LoopWindow` is fed by the supervisor: opened at the first tick after a start,
one age per tick that ran the law, closed by each report, which gets a
:class:`WindowSummary` (loop rate, count increases, sample-age percentiles) and opens
the next window. The ages go into a buffer preallocated at construction, so a tick
allocates nothing. Plain Python; no ROS.
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass
import math
from typing import Mapping


@dataclass(frozen=True)
class WindowSummary:
    """One closed window.

    span: s of clock time from the window's start to its close (0 when it never opened).
    increases: how much each count grew over the window (all 0 for the first window).
    ages: the age (periods) of the sample each tick used, ascending.
    """

    span: float
    increases: Mapping[str, int]
    ages: tuple[float, ...]

    @property
    def rate(self) -> float:
        """Ticks per second over the window (Hz); NaN when the span is 0."""
        return self.increases['ticks'] / self.span if self.span > 0.0 else math.nan

    @property
    def age_p50(self) -> float:
        """Median sample age (periods); NaN without ages."""
        return self.ages[len(self.ages) // 2] if self.ages else math.nan

    @property
    def age_p99(self) -> float:
        """99th-percentile sample age (periods); NaN without ages."""
        n = len(self.ages)
        return self.ages[min(n - 1, int(0.99 * n))] if n else math.nan

    @property
    def age_max(self) -> float:
        """Largest sample age (periods); NaN without ages."""
        return self.ages[-1] if self.ages else math.nan


class LoopWindow:
    """Counts and sample ages between two reports; ``capacity`` ages at most per window
    (later ones are not kept)."""

    def __init__(self, capacity: int) -> None:
        self._ages = array('d', bytes(8 * capacity))
        self._n = 0
        self.start_ns: int | None = None
        self._counts: dict[str, int] = {}

    def restart(self) -> None:
        """A new start of the loop: no window open, no ages."""
        self.start_ns = None
        self._n = 0

    def open(self, now_ns: int, counts: Mapping[str, int]) -> None:
        """Open a window at ``now_ns`` (ns) with ``counts`` as its base."""
        self.start_ns, self._counts = now_ns, dict(counts)

    def add_age(self, periods: float) -> None:
        """The age (periods) of the sample this tick used."""
        if self._n < len(self._ages):
            self._ages[self._n] = periods
            self._n += 1

    def close(self, now_ns: int, counts: Mapping[str, int], running: bool) -> WindowSummary:
        """The summary up to ``now_ns`` (ns); the next window starts now if ``running``,
        else at the next :meth:`open`."""
        span = 0.0
        if running and self.start_ns is not None:
            span = (now_ns - self.start_ns) * 1e-9
        base = self._counts
        increases = {k: v - base[k] if base else 0 for k, v in counts.items()}
        self.start_ns, self._counts = (now_ns if running else None), dict(counts)
        ages = tuple(sorted(self._ages[:self._n]))
        self._n = 0
        return WindowSummary(span, increases, ages)
