"""ptss_sim.closed_loop.pid_tuning: the PID searched per loop delay is a feasible result
of the stated search, better on its objective than the retuned preset it starts near."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.baselines import PID_PRESETS
from ptss_sim.closed_loop import pid_tuning, tune_baselines as tb

pytestmark = pytest.mark.slow  # each delay: eight 3 s runs of the checks and the objective


@pytest.mark.parametrize('delay', sorted(pid_tuning.PID_FOR_DELAY))
def test_pid_for_each_delay_keeps_control_in_every_check_and_beats_the_retuned_preset(delay):
    gains = pid_tuning.pid_for_delay(delay)
    assert tb.feasible('pid', gains, delay) == ''
    J = tb.objective('pid', gains, delay)
    assert math.isfinite(J)
    assert J <= tb.objective('pid', PID_PRESETS['retuned'], delay)


def test_checks_follow_the_design_delay():
    assert [c.delay for c in tb.checks(1)] == [0, 2, 1]
    assert tb.checks() == tb.CHECKS


def test_a_delay_without_a_search_result_is_refused_with_the_tuned_ones():
    with pytest.raises(ValueError, match=r'delay of 7 samples; tuned: \[0, 1, 2, 3\]'):
        pid_tuning.pid_for_delay(7)
