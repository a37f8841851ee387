"""ptss_sim.closed_loop.studies: the evidence table built from its jobs, and the studies'
claims in miniature (adaptive beats frozen on a mismatched plant; bounded with delay
and noise for a minute)."""
from __future__ import annotations

from dataclasses import replace

import pytest

from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.loading.metrics import OPEN_LOOP_EF, extra_torque_removed
from ptss_sim.closed_loop.studies import evidence
from ptss_sim.closed_loop.study_runs import NOMINAL, Condition, Job, run_job


def test_evidence_table_has_a_row_per_delay_and_design_with_the_jobs_numbers():
    text = evidence(duration=1.0, delays=(0, 1), noise=0.2, workers=1)
    rows = [ln for ln in text.splitlines()[2:] if ln]
    assert [tuple(r.split('|')[1:3]) for r in rows] == [(' 0 ', ' 0 '), (' 1 ', ' 1 '), (' 1 ', ' 0 ')]
    g = replace(PRESETS['default'], loop_delay=0)
    ef = run_job(Job(g, 'extra_torque', 1.0, Condition('n', noise=0.2), delay=1))['eF']
    assert rows[2].split('|')[3].strip() == f'{ef:.3f}'


def test_adapted_model_and_friction_beat_their_best_nominal_constants_on_a_mismatched_plant():
    # Friction twice the nominal: the adaptive estimates (T̂c, Ĵm, B̂m, κ̂; D7, D8) follow
    # the plant, the same law frozen at the values it converges to on the nominal plant
    # cannot (the adaptation study: -65 %).
    g = PRESETS['default']
    nominal = run_job(Job(g, 'extra_torque', 15.0, NOMINAL, delay=3))['state']
    plant = Condition('friction x2', friction=2.0)
    adaptive = run_job(Job(g, 'extra_torque', 15.0, plant, delay=3))['eF']
    frozen = run_job(Job(g, 'extra_torque', 15.0, plant, delay=3,
                         frozen=tuple(sorted(nominal.items()))))['eF']
    assert adaptive < 0.6 * frozen, (adaptive, frozen)


@pytest.mark.parametrize('designed, actual', [(3, 3), (3, 4), (6, 6)])
def test_default_aftc_stays_bounded_for_a_minute_with_delay_and_noise(designed, actual):
    # The delay the loop gains are designed for (loop_delay) and one sample more, with
    # 0.2 N·m sensor noise, judged on the noise-free torque after 60 s: long enough for
    # a slow drift into a ±10 V limit cycle to show (gains designed for no delay do
    # within 40 s at 2 samples). 85 %: Table 2's 82 % with a margin.
    g = replace(PRESETS['default'], loop_delay=designed)
    r = run_job(Job(g, 'extra_torque', 60.0, Condition('noise', noise=0.2), delay=actual))
    assert r['bounded'] and r['saturated'] == 0.0
    assert extra_torque_removed(OPEN_LOOP_EF, r['eF']) >= 85.0, r['eF']
