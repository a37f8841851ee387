"""ptss_aftc.loading.metrics: eM, eF and RMS as Table 2 defines them, on signals whose
figures are known in closed form; the extra torque removed; the 'bounded' criterion;
and the refusals."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.metrics import (OPEN_LOOP_EF, MetricsError, extra_torque_removed,
                                       is_bounded, tracking_metrics)
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import simulate

T = 5e-4  # s, the 2 kHz control period


def test_em_is_the_whole_run_and_ef_the_last_two_periods():
    # A 10 N·m transient in the first second, then a 1 N·m, 4 Hz sine: eM = 10, eF = 1
    # (the sine's crests fall on samples), over t_p = 0.25 s.
    t = np.arange(0, 3.0 + T / 2, T)
    e = np.where(t < 1.0, 10.0, np.sin(2 * np.pi * 4.0 * t))
    m = tracking_metrics(t, e, 0.25)
    assert m.eM == 10.0
    assert m.eF == pytest.approx(1.0, abs=1e-12)
    assert m.samples == t.size


def test_ef_window_starts_exactly_two_periods_before_the_end():
    # A single 5 N·m spike just inside t_f - 2 t_p counts, one sample earlier does not.
    t = np.arange(0, 2.0 + T / 2, T)
    period = 0.5
    inside, outside = np.zeros_like(t), np.zeros_like(t)
    k = int(round((t[-1] - 2 * period) / T))
    inside[k], outside[k - 1] = 5.0, 5.0
    assert tracking_metrics(t, inside, period).eF == 5.0
    assert tracking_metrics(t, outside, period).eF == 0.0


def test_rms_of_a_sine_over_whole_periods_is_amplitude_over_root_two():
    t = np.arange(0, 2.0, T)  # 8 whole periods of 4 Hz, endpoint excluded
    e = 3.0 * np.sin(2 * np.pi * 4.0 * t)
    m = tracking_metrics(t, e, 0.25)
    assert m.rms == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)
    assert m.rms_final == pytest.approx(3.0 / math.sqrt(2), rel=1e-3)


def test_t_start_drops_the_samples_before_it():
    t = np.arange(0, 2.0 + T / 2, T)
    e = np.where(t < 0.5, 50.0, 2.0)
    m = tracking_metrics(t, e, 0.25, t_start=0.5)
    assert m.eM == 2.0 and m.samples == int(np.sum(t >= 0.5))


@pytest.mark.parametrize('t, e, period, match', [
    (np.arange(10.0), np.zeros(9), 1.0, 'equal length'),
    (np.array([0.0]), np.array([0.0]), 0.1, 'at least 2 samples'),
    (np.arange(10.0), np.r_[np.zeros(9), np.nan], 1.0, 'finite'),
    (np.arange(10.0), np.zeros(10), 0.0, 'period must be'),
    (np.arange(10.0), np.zeros(10), float('nan'), 'period must be'),
    (np.arange(10.0), np.zeros(10), 5.0, 'shorter than two periods'),
])
def test_unusable_series_are_refused_with_the_reason(t, e, period, match):
    with pytest.raises(MetricsError, match=match):
        tracking_metrics(t, e, period)


def test_extra_torque_removed_is_one_minus_the_ef_ratio_in_percent():
    assert extra_torque_removed(12.0, 3.0) == pytest.approx(75.0)
    assert extra_torque_removed(12.0, 12.0) == 0.0
    assert extra_torque_removed(12.0, 24.0) == pytest.approx(-100.0)  # worse than open loop
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(MetricsError, match='open-loop eF'):
            extra_torque_removed(bad, 1.0)


def test_open_loop_ef_constant_is_the_nominal_plants_and_the_papers():
    ef = simulate(make_controller('open_loop'), get_scenario('extra_torque')).metrics.eF
    assert OPEN_LOOP_EF == pytest.approx(ef, abs=5e-4)  # the constant, to its 3 decimals
    assert OPEN_LOOP_EF == pytest.approx(12.461, rel=0.01)  # Table 2, open loop


@pytest.mark.parametrize('eM, saturated, bounded', [
    (0.5, 0.0, True),
    (2 * OPEN_LOOP_EF - 1e-9, 0.0, True),
    (2 * OPEN_LOOP_EF, 0.0, False),      # twice the open loop's error: lost
    (0.5, 0.999e-3, True),
    (0.5, 1e-3, False),                  # 0.1 % of the samples on the rail
    (float('nan'), 0.0, False),
    (float('inf'), 0.0, False),
])
def test_bounded_means_no_saturation_and_less_than_twice_the_open_loop_error(eM, saturated, bounded):
    assert is_bounded(eM, saturated) is bounded
