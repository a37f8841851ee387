"""Tests of ptss_aftc.lab.bandwidth_bag: Tl/xd per stepped-sine step of a known linear
system (bandwidth_fixtures), from its bag and from its arrays, and bags it refuses."""
from __future__ import annotations

import numpy as np
import pytest

from bandwidth_fixtures import FREQS, LOOP, WN, known_run, write_known_bag
from ptss_aftc.cli import CliError
from ptss_aftc.lab.bandwidth import bandwidth_report, stepped_sine_scenario
from ptss_aftc.lab.bandwidth_bag import response_from_bag, response_from_run


@pytest.fixture(scope='module')
def known_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('known') / 'bag'
    return path, write_known_bag(path)


def _assert_is_the_loop(report) -> None:
    g = LOOP.freqresp(report.omega)
    np.testing.assert_allclose(report.amplitude_ratio, np.abs(g), rtol=0.01)
    np.testing.assert_allclose(report.phase_lag_deg, -np.degrees(np.unwrap(np.angle(g))),
                               atol=1.0)
    # The lag is 90° exactly at wn, a test frequency.
    assert report.minus_90deg == pytest.approx(WN, rel=0.01)


def test_known_linear_system_reproduces_analytic_amplitude_and_phase(known_bag):
    path, scenario = known_bag
    report = bandwidth_report(response_from_bag(path, scenario))
    np.testing.assert_allclose(report.omega, 2 * np.pi * np.array([float(f) for f in FREQS]))
    _assert_is_the_loop(report)


def test_the_loops_arrays_give_the_analytic_response_too():
    scenario = stepped_sine_scenario(40.0, [float(f) for f in FREQS], periods=5)
    t, xd, tl = known_run(scenario)
    _assert_is_the_loop(bandwidth_report(response_from_run(t, xd, tl, scenario.reference)))


def test_bag_of_another_scenario_is_refused(known_bag):
    path, _ = known_bag
    other = stepped_sine_scenario(40.0, [2.0, 10.0], periods=5)
    with pytest.raises(CliError, match='pass the --amplitude, --frequencies'):
        response_from_bag(path, other)


def test_unreadable_bag_and_short_record_are_one_line_errors(known_bag, tmp_path):
    with pytest.raises(CliError, match='no bag at'):
        response_from_bag(tmp_path / 'none', stepped_sine_scenario(40.0, [2.0], periods=5))
    scenario = stepped_sine_scenario(40.0, [float(f) for f in FREQS], periods=5)
    t, xd, tl = known_run(scenario)
    half = t.size // 2
    with pytest.raises(CliError):
        response_from_run(t[:half], xd[:half], tl[:half], scenario.reference)
