"""The loss-of-control monitor without ROS: when it fires and when it must not.

Unit behaviour on synthetic sequences (2 kHz ticks), then the defaults against the
batch runner: never a trip in the paper's experiments (and the chirp and multi-sine
tests) with the shipped controllers that work, and a trip within 0.1 s of the onset
of each saturated limit cycle the batch runner produces.
"""
from __future__ import annotations

import math
import subprocess
import sys


import numpy as np
import pytest

from ptss_aftc.loading.scenarios import SCENARIOS
from ptss_aftc.control.loss_of_control import (CAUSE, LossOfControlLimits,
                                               LossOfControlMonitor, SupervisorError, first_trip)
from ptss_sim.batch import run

T = 0.0005  # s, 2 kHz
DEFAULTS = LossOfControlLimits()
SATURATION_ONLY = LossOfControlLimits(saturation_time=0.05, error_limit=0.0)
ERROR_ONLY = LossOfControlLimits(saturation_time=0.0, error_limit=40.0, error_time=0.05)


def feed(monitor, u, e1=0.0, n=1):
    """n ticks of (u, e1); every answer."""
    return [monitor.step(u, e1, T) for _ in range(n)]


def test_saturation_fires_after_saturation_time_not_before():
    m = LossOfControlMonitor(SATURATION_ONLY)
    assert feed(m, 10.0, n=100) == [None] * 100  # 100 ticks = 0.05 s: not longer than it
    cause, detail = m.step(-10.0, 3.0, T)         # either rail counts
    assert cause == CAUSE == 'loss_of_control'
    assert 'saturation_time 0.05 s' in detail and '0.0505 s' in detail


def test_saturation_threshold_is_999_per_mille_of_the_limit():
    m = LossOfControlMonitor(SATURATION_ONLY)
    assert feed(m, 9.98, n=1000) == [None] * 1000 and m.saturated_for == 0.0
    assert feed(m, 9.99, n=100) == [None] * 100 and m.saturated_for == pytest.approx(0.05)
    assert m.step(9.99, 0.0, T) is not None


def test_rail_to_rail_limit_cycle_is_one_episode():
    # The measured shape of a ±10 V limit cycle: a few ticks at each rail, 1-7 ticks
    # through the linear range in between (module docstring of ptss_aftc.control.loss_of_control).
    cycle = [10.0] * 6 + [6.0, 1.0, -4.0] + [-10.0] * 6 + [-6.0, -1.0, 4.0]
    m = LossOfControlMonitor(SATURATION_ONLY)
    answers = [m.step(u, 0.0, T) for u in cycle * 10]
    k = next(i for i, a in enumerate(answers) if a is not None)
    assert (k + 1) * T > 0.05 and k * T <= 0.05 + T  # the first saturated tick past 0.05 s


def test_short_saturation_bursts_separated_by_more_than_gap_time_do_not_fire():
    m = LossOfControlMonitor(SATURATION_ONLY)
    for _ in range(20):
        assert feed(m, 10.0, n=90) == [None] * 90   # 45 ms at the limit
        assert feed(m, 2.0, n=21) == [None] * 21    # 10.5 ms off it > gap_time 10 ms
    assert m.saturated_for == 0.0


def test_error_fires_after_error_time_not_before_on_either_sign():
    m = LossOfControlMonitor(ERROR_ONLY)
    assert feed(m, 0.0, 41.0, n=50) + feed(m, 0.0, -41.0, n=50) == [None] * 100
    cause, detail = m.step(0.0, 41.0, T)
    assert cause == CAUSE and 'error_limit 40 N·m' in detail and 'e1 = 41.000' in detail


def test_error_at_the_limit_is_not_above_it():
    m = LossOfControlMonitor(ERROR_ONLY)
    assert feed(m, 0.0, 40.0, n=2000) == [None] * 2000 and m.error_for == 0.0


def test_reset_forgets_both_episodes():
    m = LossOfControlMonitor(DEFAULTS)
    feed(m, 10.0, 50.0, n=100)
    assert m.saturated_for == pytest.approx(0.05) and m.error_for == pytest.approx(0.05)
    m.reset()
    assert m.saturated_for == 0.0 and m.error_for == 0.0
    assert feed(m, 10.0, 50.0, n=100) == [None] * 100
    assert m.step(10.0, 50.0, T) is not None


@pytest.mark.parametrize('limits, u, e1', [
    (LossOfControlLimits(saturation_time=0.0), 10.0, 0.0),
    (LossOfControlLimits(error_limit=0.0), 0.0, 250.0),
])
def test_a_zero_limit_disables_its_condition(limits, u, e1):
    m = LossOfControlMonitor(limits)
    assert all(a is None for a in feed(m, u, e1, n=20_000))  # 10 s


def test_new_limits_between_ticks_keep_the_episode():
    m = LossOfControlMonitor(SATURATION_ONLY)
    feed(m, 10.0, n=60)
    m.limits = LossOfControlLimits(saturation_time=0.02, error_limit=0.0)
    assert m.step(10.0, 0.0, T) is not None


@pytest.mark.parametrize('dt', [0.0, -T, math.nan, math.inf, None, '0.0005'])
def test_bad_dt_raises_and_leaves_the_state(dt):
    m = LossOfControlMonitor(DEFAULTS)
    feed(m, 10.0, n=10)
    with pytest.raises(SupervisorError, match='dt'):
        m.step(10.0, 0.0, dt)
    assert isinstance(SupervisorError('x'), ValueError)
    assert m.saturated_for == pytest.approx(10 * T)


@pytest.mark.parametrize('u, e1', [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0)])
def test_non_finite_input_raises(u, e1):
    with pytest.raises(SupervisorError, match='finite'):
        LossOfControlMonitor().step(u, e1, T)


@pytest.mark.parametrize('field, value', [('voltage_limit', 0.0), ('saturation_time', -0.1),
                                          ('error_limit', math.nan), ('error_time', math.inf),
                                          ('gap_time', '0.01'), ('voltage_limit', True)])
def test_bad_limits_are_refused_naming_the_field(field, value):
    with pytest.raises(SupervisorError, match=field):
        LossOfControlLimits(**{field: value})


def test_first_trip_replays_a_record_and_checks_lengths():
    u = [0.0] * 10 + [10.0] * 200
    k, detail = first_trip(SATURATION_ONLY, u, [0.0] * len(u), T)
    assert k == 10 + 100 and 'saturation_time' in detail
    assert first_trip(SATURATION_ONLY, u[:110], [0.0] * 110, T) is None
    with pytest.raises(SupervisorError, match='length'):
        first_trip(DEFAULTS, u, [0.0], T)


def test_the_monitor_imports_no_rclpy():
    code = ('import sys, ptss_aftc.control.loss_of_control; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


# --- the defaults against the batch runner ------------------------------------------------

# The shipped controllers that work: label -> (controller name or parameters, keyword
# arguments of run).
WORKING = {'aftc': ('aftc', {}),
           'aftc_latency_tolerant': ({'controller': 'aftc', 'aftc.preset': 'latency_tolerant'}, {}),
           'pid': ('pid', {}), 'fuzzy': ('fuzzy', {})}


def _longest_saturation(u: np.ndarray) -> int:
    """Longest run of consecutive ticks at the limit."""
    best = cur = 0
    for at in np.abs(u) >= 0.999 * DEFAULTS.voltage_limit:
        cur = cur + 1 if at else 0
        best = max(best, cur)
    return best


@pytest.mark.parametrize('scenario', sorted(SCENARIOS))
@pytest.mark.parametrize('controller', sorted(WORKING))
def test_defaults_never_trip_a_working_controller_and_keep_a_margin(controller, scenario):
    name, kw = WORKING[controller]
    r = run(name, scenario, **kw)
    u, e1 = r.internals['u'], r.error
    assert first_trip(DEFAULTS, u, e1, T) is None
    # Margins: these loops never reach the voltage limit, and their largest error is
    # under half of error_limit (the worst, fuzzy at 1 Hz: 14.2 N·m).
    assert _longest_saturation(u) == 0
    assert np.max(np.abs(e1)) < 0.5 * DEFAULTS.error_limit
    print(f'{controller} {scenario}: longest saturation 0 ticks, max |e1| '
          f'{np.max(np.abs(e1)):.2f} N·m (error_limit {DEFAULTS.error_limit:g})')


# Saturated limit cycles of the batch runner: (controller, scenario, keyword arguments).
# The first is the one of the brief: the default preset with two samples of delay goes
# into a ±10 V cycle with |e1| up to 76 N·m at the top of the chirp.
# The default AFTC, designed for 3 samples of latency, holds up to 10 in the batch runner;
# designed for none (loop_delay 0, its widest loop-gain box) and run with two samples it
# falls into a saturated limit cycle of about 70 N·m, the kind of loop this trip is for.
LIMIT_CYCLES = [
    ({'controller': 'aftc', 'aftc.loop_delay': 0}, 'extra_torque',
     {'delay_samples': 2, 'duration': 3.0}),
    ('pid', 'extra_torque', {'delay_samples': 2, 'duration': 1.0}),
    ({'controller': 'aftc', 'aftc.preset': 'paper'}, 'extra_torque', {'duration': 1.0}),
    ({'controller': 'aftc', 'aftc.preset': 'paper'}, 'static_1hz', {'duration': 2.0}),
]


@pytest.mark.parametrize('controller, scenario, kw', LIMIT_CYCLES)
def test_defaults_catch_a_saturated_limit_cycle_within_a_tenth_of_a_second(controller, scenario,
                                                                           kw):
    r = run(controller, scenario, **kw)
    u, e1 = r.internals['u'], r.error
    onset = int(np.flatnonzero(np.abs(u) >= 0.999 * DEFAULTS.voltage_limit)[0])
    trip = first_trip(DEFAULTS, u, e1, T)
    assert trip is not None
    k, detail = trip
    assert 0 < (k - onset) * T <= 0.1, (onset, k)
    # Once past the trip the loop stays lost: it is saturated most of the next 0.2 s.
    after = np.abs(u[k:k + 400]) >= 0.999 * DEFAULTS.voltage_limit
    assert after.mean() > 0.5
    print(f'{controller} {kw} {scenario}: saturated from {onset * T:.4f} s, trip at '
          f'{k * T:.4f} s ({(k - onset) * T * 1e3:.1f} ms later), max |e1| in the next '
          f'0.2 s {np.max(np.abs(e1[k:k + 400])):.1f} N·m: {detail}')
