"""The loop's /diagnostics window: count increases, span, rate and sample-age percentiles."""
from __future__ import annotations

import math

from ptss_aftc.control.loop_window import LoopWindow, WindowSummary


def test_a_closed_window_gives_the_increases_span_and_rate_and_opens_the_next():
    w = LoopWindow(16)
    w.open(1_000_000_000, {'ticks': 5})
    s = w.close(1_500_000_000, {'ticks': 1005}, running=True)
    assert s.span == 0.5 and s.increases == {'ticks': 1000} and s.rate == 2000.0
    s = w.close(2_000_000_000, {'ticks': 1505}, running=True)
    assert s.span == 0.5 and s.increases == {'ticks': 500}


def test_the_first_window_and_a_stopped_loop_have_no_span_and_no_rate():
    w = LoopWindow(16)
    s = w.close(1_000_000_000, {'ticks': 7}, running=True)
    assert s.increases == {'ticks': 0} and s.span == 0.0 and math.isnan(s.rate)
    w.open(1_000_000_000, {'ticks': 7})
    s = w.close(2_000_000_000, {'ticks': 9}, running=False)
    assert s.span == 0.0 and s.increases == {'ticks': 2}
    assert w.start_ns is None  # the next window opens at the next start's first tick


def test_percentiles_of_the_sample_ages():
    w = LoopWindow(200)
    for a in [3.0] + [1.0] * 98 + [7.0]:
        w.add_age(a)
    s = w.close(0, {'ticks': 0}, running=False)
    assert len(s.ages) == 100 and s.ages == tuple(sorted(s.ages))
    assert (s.age_p50, s.age_p99, s.age_max) == (1.0, 7.0, 7.0)
    assert w.close(0, {'ticks': 0}, running=False).ages == ()  # the close empties it


def test_no_ages_give_nan_percentiles():
    s = WindowSummary(0.5, {'ticks': 1}, ())
    assert math.isnan(s.age_p50) and math.isnan(s.age_p99) and math.isnan(s.age_max)


def test_ages_beyond_the_capacity_are_not_kept_and_restart_drops_them():
    w = LoopWindow(3)
    for a in (1.0, 2.0, 3.0, 4.0):
        w.add_age(a)
    assert w.close(0, {}, running=False).ages == (1.0, 2.0, 3.0)
    w.add_age(5.0)
    w.open(0, {})
    w.restart()
    assert w.start_ns is None and w.close(0, {}, running=False).ages == ()
