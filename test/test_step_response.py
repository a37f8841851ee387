"""Tests of ptss_aftc.lab.step_response: the smoothed square wave and the step metrics.

The metrics are checked on responses whose rise time, overshoot and settling time have
closed forms: a first-order lag (10-90 % rise τ·ln 9, no overshoot, 2 % settling
τ·ln 50) and an underdamped second-order system (overshoot exp(-πζ/√(1-ζ²))).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ptss_aftc.lab.step_response import (SmoothedSquare, StepError, StepMetrics, edge_metrics,
                                         step_metrics, step_scenario, worst)

DT = 5e-4  # s, 2 kHz


def test_first_order_lag_gives_the_closed_form_rise_and_settling_and_no_overshoot():
    tau = 0.004
    t = np.arange(0.0, 0.1, DT)
    y = 10.0 + 30.0 * (1.0 - np.exp(-t / tau))           # from 10 to 40 N·m
    m = step_metrics(t, y, 10.0, 40.0)
    assert m.rise == pytest.approx(tau * math.log(9.0), abs=DT / 20)
    assert m.settling == pytest.approx(tau * math.log(50.0), abs=DT / 20)
    assert m.overshoot == 0.0


def test_a_falling_step_is_measured_like_a_rising_one():
    tau = 0.004
    t = np.arange(0.0, 0.1, DT)
    m = step_metrics(t, 40.0 - 80.0 * (1.0 - np.exp(-t / tau)), 40.0, -40.0)
    assert m.rise == pytest.approx(tau * math.log(9.0), abs=DT / 20)
    assert m.overshoot == 0.0


def test_second_order_overshoot_is_the_closed_form_and_settling_comes_after_the_peak():
    zeta, wn = 0.3, 2 * math.pi * 40.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = np.arange(0.0, 0.3, DT / 10)
    y = 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                        * np.sin(wd * t))
    m = step_metrics(t, y, 0.0, 1.0)
    expected = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))  # 37.2 %
    assert m.overshoot == pytest.approx(expected, rel=1e-3)
    # The envelope exp(-ζ wn t)/√(1-ζ²) bounds |y - 1|: the 2 % band holds after it
    # falls under 0.02, and the response leaves the band after the first peak.
    envelope_t = math.log(1.0 / (0.02 * math.sqrt(1 - zeta ** 2))) / (zeta * wn)
    assert math.pi / wd < m.settling <= envelope_t


def test_a_response_that_never_settles_or_never_rises_says_so():
    t = np.arange(0.0, 0.05, DT)
    m = step_metrics(t, 0.5 + 0.2 * np.sin(2 * np.pi * 100 * t), 0.0, 1.0)
    assert m.rise is None and m.settling is None and m.overshoot == 0.0
    with pytest.raises(StepError, match='yf != y0'):
        step_metrics(t, t, 1.0, 1.0)
    with pytest.raises(StepError, match='1-D'):
        step_metrics(t[:1], t[:1], 0.0, 1.0)


def test_smoothed_square_has_raised_cosine_edges_and_its_analytic_slope():
    sig = SmoothedSquare(40.0, 0.5, 0.02, 3)
    assert list(sig.edge_times()) == [0.0, 0.25, 0.5]
    assert list(sig.levels()) == [40.0, -40.0, 40.0]
    t = np.arange(-0.01, 0.75, 1e-5)
    x = sig.value(t)
    assert x[0] == 0.0 and sig.value(0.02) == pytest.approx(40.0) and sig.value(0.1) == 40.0
    assert sig.value(0.26) == pytest.approx(0.0, abs=1e-9)            # mid-edge of 80 N·m
    assert sig.value(0.7) == 40.0
    # Central differences, exact to h·max|xd''|/4 = 2.5 N·m/s at an edge's ends (peak
    # slope 80·π/(2·0.02) = 6283 N·m/s).
    np.testing.assert_allclose(sig.derivative(t[1:-1]), (x[2:] - x[:-2]) / 2e-5, atol=3.0)
    for bad in (dict(edge=0.3), dict(amplitude=-1.0), dict(edges=0)):
        kw = dict(amplitude=40.0, period=0.5, edge=0.02, edges=3) | bad
        with pytest.raises(StepError):
            SmoothedSquare(**kw)


def test_edge_metrics_of_the_reference_itself_are_those_of_a_raised_cosine():
    # A raised cosine 0.5(1 - cos πs) reaches 10 % at s = acos(0.8)/π and 90 % at
    # acos(-0.8)/π; it never overshoots and is inside 2 % from s = acos(-0.96)/π.
    sc = step_scenario(40.0, 0.5, 0.02, 4)
    t = np.arange(0.0, sc.duration + DT / 2, DT / 10)
    ms = edge_metrics(t, sc.reference.value(t), sc.reference)
    assert len(ms) == 4
    for m in ms:
        assert m.rise == pytest.approx(0.02 * (math.acos(-0.8) - math.acos(0.8)) / math.pi,
                                       abs=DT / 10)
        assert m.overshoot == 0.0
        assert m.settling == pytest.approx(0.02 * math.acos(-0.96) / math.pi, abs=DT / 10)
    with pytest.raises(StepError, match='record ends'):
        edge_metrics(t[t < 0.6], sc.reference.value(t[t < 0.6]), sc.reference)


def test_worst_takes_the_largest_and_none_wins():
    a, b = StepMetrics(0.01, 2.0, 0.03), StepMetrics(0.02, 1.0, None)
    assert worst([a, b]) == StepMetrics(0.02, 2.0, None)
    assert worst([a]) == a
