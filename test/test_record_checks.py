"""The checks loading_test makes of its record before closing the bag (ROS-free)."""
from __future__ import annotations

import numpy as np

from ptss_aftc.loading.record_checks import MIN_WINDOW_COVERAGE, rate_warnings, window_problem

T0 = 1_700_000_000_000_000_000
RATE = 2000.0


def _stamps(start: float, end: float) -> np.ndarray:
    """Stamps (ns) of samples at 2 kHz from ``start`` to ``end`` s after T0."""
    return T0 + np.arange(int(round(start * RATE)), int(round(end * RATE)) + 1) * 500_000


def test_a_filled_window_has_no_problem_and_one_that_is_not_is_named():
    window = (T0, T0 + 10 ** 9)
    assert window_problem(_stamps(-0.2, 1.3), *window, RATE, 0.25) is None
    # The 0.24 s a starved recorder kept of a 1 s window (CI, 2026-12-17).
    problem = window_problem(_stamps(0.76, 1.3), *window, RATE, 0.25)
    assert problem is not None
    assert '481 els/joint_states samples' in problem and '(24 %)' in problem
    assert 'spanning 0.24 s (the metrics need 0.5 s)' in problem
    assert 'no metrics' in window_problem([], *window, RATE, 0.25)


def test_the_window_needs_both_the_samples_and_the_span_of_two_periods():
    window = (T0, T0 + 10 ** 9)
    # Enough samples but bunched into less than two periods of eF...
    assert window_problem(_stamps(0.6, 1.0), *window, 1000.0, 0.25) is not None
    # ...and the full span with too few samples: every fifth of them.
    sparse = _stamps(0.0, 1.0)[::5]
    assert sparse.size < MIN_WINDOW_COVERAGE * RATE
    assert 'spanning 1 s' in window_problem(sparse, *window, RATE, 0.25)
    assert window_problem(_stamps(0.0, 1.0)[::2], *window, RATE, 0.25) is None


def test_rate_warnings_name_a_starved_driver_and_a_starved_loop():
    assert rate_warnings(1.0, RATE, 2400, 2400, 10 ** 9, 0.2) == []
    driver, loop = rate_warnings(1.0, RATE, 1000, 1000, 10 ** 9, 0.2)
    assert '1000 set-points published of 2400' in driver and '(42 %)' in driver
    assert '1000 els/joint_states samples recorded of about 2400' in loop
    # A test that never started (no window) warns about its driver only.
    assert len(rate_warnings(1.0, RATE, 0, 0, 0, 0.2)) == 1
