"""The side-by-side tables of the AFTC and the lab baselines
(ptss_sim.closed_loop.lab_baselines): which laws, built for which delay, and the tables'
shape on short runs."""
from __future__ import annotations

import pytest

from ptss_sim.closed_loop import lab_baselines as lb


def test_the_laws_are_the_pid_fuzzy_aftc_and_the_two_observer_baselines():
    assert lb.law_names() == ('PID (retuned)', 'fuzzy', 'AFTC (default)', 'ADRC (default)',
                              'DOB (default)')
    laws = dict(lb.LAWS)
    for label in ('ADRC (default)', 'DOB (default)'):  # (the AFTC's is built the same way)
        assert laws[label](2).gains.loop_delay == 2  # built for the loop's delay
    assert laws['PID (retuned)'](2).name == 'pid'


def test_a_case_reports_the_noise_free_error_and_whether_it_stayed_bounded():
    row = lb.run_case('ADRC (default)', 'extra_torque', delay=1, duration=1.0)
    assert set(row) == {'eF', 'eM', 'saturated', 'bounded'}
    assert row['bounded'] and 0.0 < row['eF'] < row['eM'] < 12.0


def test_the_evidence_table_has_a_row_per_delay_and_test():
    text = lb.evidence(duration=1.0, delays=(0, 3), laws=('DOB (default)',))
    rows = [line for line in text.splitlines() if line.startswith('| ') and '---' not in line]
    assert rows[0] == '| delay | test | DOB (default) |'
    assert [r.split(' | ')[0:2] for r in rows[1:]] == [
        ['| 0', 'extra torque eF (removed)'], ['| 0', '6 Hz eF (% of 40)'],
        ['| 3', 'extra torque eF (removed)']]
    assert all('%' in r for r in rows[1:])


def test_the_mismatch_table_ends_with_the_mean_over_the_set():
    text = lb.mismatch(duration=1.0, laws=('ADRC (default)',))
    lines = text.strip().splitlines()
    assert len(lines) == 2 + 1 + len(lb.MISMATCH_SET) + 1
    assert lines[-1].startswith('| **mean over the mismatch set** | ')


def test_without_friction_the_aftcs_friction_estimate_has_nothing_to_do():
    # Tc = Ts = 0: T̂c (D7) stays near 0, so the AFTC with and without it agree; with the
    # calibrated friction the estimate is what separates them (5 s: D12 shares the
    # learning among its rules, and after 2 s it has removed less than half).
    text = lb.friction(duration=5.0, factors=(0.0, 1.0))
    rows = [line.split(' | ') for line in text.splitlines()[2:]]
    on, off = float(rows[0][1]), float(rows[0][2])
    assert off == pytest.approx(on, rel=0.1)
    assert float(rows[1][2]) > 2.0 * float(rows[1][1])
