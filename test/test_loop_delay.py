"""aftc.loop_delay auto (ptss_aftc.control.loop_delay): an explicit number wins, sim time
has no latency, real time starts conservative and settles on the measured p99 + 1 with
hysteresis, never below the p99 of the window it settles on."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, PAPER_GAINS
from ptss_aftc.control.loop_delay import (HYSTERESIS, MIN_AGES, WINDOW_REPORTS,
                                          LoopDelayResolver, checked_latency, needed_delay,
                                          uses_loop_delay)

AGES = 1000  # a 0.5 s report at 2 kHz


def feed(r: LoopDelayResolver, p99: float, reports: int) -> list:
    return [c for c in (r.observe(p99, AGES) for _ in range(reports)) if c is not None]


@pytest.mark.parametrize('lockstep', [False, True])
def test_an_explicit_delay_wins_and_no_measurement_moves_it(lockstep):
    r = LoopDelayResolver(3, lockstep)
    assert r.choice.delay == 3 and 'explicitly' in r.choice.reason and not r.measuring
    assert feed(r, 9.0, WINDOW_REPORTS + 1) == [] and r.choice.delay == 3
    assert LoopDelayResolver('4', lockstep).choice.delay == 4  # a ROS string parameter's text


def test_on_sim_time_auto_is_zero_whatever_the_ages_say():
    r = LoopDelayResolver('auto', lockstep=True)
    assert r.choice.delay == 0 and 'sim time' in r.choice.reason
    assert feed(r, 4.0, WINDOW_REPORTS) == [] and r.choice.delay == 0


def test_in_real_time_auto_starts_at_six_and_settles_on_p99_plus_one_after_a_window():
    # The conservative start is the 6-sample box of the latency_tolerant preset.
    r = LoopDelayResolver('auto', lockstep=False)
    assert r.choice.delay == 6 and 'measured' in r.choice.reason
    assert feed(r, 0.4, WINDOW_REPORTS - 1) == [] and r.choice.delay == 6  # not yet
    (settled,) = feed(r, 0.4, 1)
    assert settled.delay == 2 and '0.40' in settled.reason  # ceil(0.4) + 1


def test_a_report_that_needs_more_raises_the_delay_at_once():
    r = LoopDelayResolver('auto', lockstep=False)
    feed(r, 0.4, WINDOW_REPORTS)
    (up,) = feed(r, 2.3, 1)
    assert up.delay == 4 and r.choice.delay >= 2.3  # ceil(2.3) + 1; never below the p99
    (beyond,) = feed(r, 7.5, 1)
    assert beyond.delay == 9


def test_never_below_the_largest_p99_of_the_window_it_settles_on():
    r = LoopDelayResolver('auto', lockstep=False)
    for k in range(WINDOW_REPORTS):
        changed = r.observe(3.2 if k == 7 else 0.4, AGES)  # one slow report in the window
    assert changed is not None and changed.delay == 5  # ceil(3.2) + 1, not ceil(0.4) + 1
    # A lower delay needs a whole window measured after the change.
    assert feed(r, 0.4, WINDOW_REPORTS - 1) == [] and r.choice.delay == 5
    assert [c.delay for c in feed(r, 0.4, 1)] == [2]


def test_hysteresis_holds_a_delay_whose_need_is_within_a_quarter_period():
    r = LoopDelayResolver('auto', lockstep=False)
    feed(r, 1.02, WINDOW_REPORTS)
    assert r.choice.delay == 3
    # 0.8 periods alone needs 2 samples, but 0.8 + HYSTERESIS needs 3: it stays.
    assert needed_delay(0.8) == 2 and needed_delay(0.8 + HYSTERESIS) == 3
    assert feed(r, 0.8, 3 * WINDOW_REPORTS) == [] and r.choice.delay == 3
    assert [c.delay for c in feed(r, 0.7, WINDOW_REPORTS)] == [2]


def test_reports_too_short_or_without_ages_do_not_count():
    r = LoopDelayResolver('auto', lockstep=False)
    for _ in range(WINDOW_REPORTS):
        assert r.observe(9.0, MIN_AGES - 1) is None
        assert r.observe(math.nan, AGES) is None
    assert r.choice.delay == 6


@pytest.mark.parametrize('bad', ['fast', -1, 21, 2.5, True, '3.0'])
def test_a_setting_neither_auto_nor_0_to_20_samples_is_refused(bad):
    with pytest.raises(ValueError, match='loop_delay'):
        LoopDelayResolver(bad, lockstep=False)


@pytest.mark.parametrize('bad', [-1, 1.0, True, None])
def test_a_latency_must_be_a_whole_number_of_samples(bad):
    with pytest.raises(ValueError, match='latency'):
        checked_latency(bad)


def test_the_paper_preset_is_designed_for_no_delay_the_default_is():
    # The printed law has no gain box (D2) and no reference lead (D9).
    assert not uses_loop_delay(PAPER_GAINS) and uses_loop_delay(DEFAULT_GAINS)
    assert needed_delay(0.0) == 1 and needed_delay(1.0) == 2 and needed_delay(99.0) == 20
