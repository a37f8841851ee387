"""ptss_sim.closed_loop.friction_study: the family of friction curves and the table of a
(short) study over it."""
from __future__ import annotations

import pytest

from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX
from ptss_sim.closed_loop import friction_study

HUMP = (3.3, 9.9, 0.5)  # Tc, Ts (N·m), ωs (rad/s): a broad Stribeck hump, Ts = 3 Tc


def test_the_friction_family_spans_the_ranges_asked_for():
    curves = friction_study.family()
    ratios = {round(ts / tc, 9) for tc, ts, _ in curves}
    assert min(ratios) == 1.0 and max(ratios) == 3.0
    assert min(ws for *_, ws in curves) == 0.01 and max(ws for *_, ws in curves) == 0.5
    tcs = [tc for tc, *_ in curves]
    assert min(tcs) == pytest.approx(0.5 * 3.3) and max(tcs) == pytest.approx(2.0 * 3.3)
    assert len(set(curves)) == len(curves) == 22
    assert curves[0] == (3.3, 4.6, 0.05)  # the nominal plant's, first


def test_friction_study_table_has_a_row_per_curve_and_the_worst_removal():
    st = friction_study.friction_study(duration=1.0, curves=[(3.3, 4.6, 0.05), HUMP], workers=1,
                                       variants=friction_study.VARIANTS[:2])
    text = friction_study.table(st)
    rows = [line for line in text.splitlines() if line.startswith('| 3.3 |')]
    assert len(rows) == 2 and '**worst removal**' in text and '**all bounded**' in text
    assert all(o['eF'] > r['eF'] for o, r in zip(st['open'], st['runs'][st['labels'][0]]))
    assert st['runs'][st['labels'][0]][1]['weights'] != (0.0,) * FRICTION_RULES_MAX
