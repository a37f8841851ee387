"""Tests of ptss_sim.closed_loop.rates: the paper preset at several sampling rates.

Why the faster loop must do better: the printed law is a continuous-time design whose
torque loop has the gain k1·Ks = 1.1·1964.7 ≈ 2161 rad/s. Sampled with period T, a
loop of gain K behaves like its continuous design only while K·T ≪ 1: at 2 kHz
K·T ≈ 1.08 (past the edge of the sampled cascade's stability, which the voltage limit
turns into a limit cycle on the rails), at 10 kHz K·T ≈ 0.22. So at 10 kHz the preset
must remove more of the extra torque than at 2 kHz, saturate on few samples instead
of most, and do at least what the paper's AFTC did on the rig (Table 2: 82 %).
"""
from __future__ import annotations

import pytest

from ptss_sim.plant import PlantParams
from ptss_sim.closed_loop.rates import RATES_HZ, main, rate_runs, run_at_rate, saturation_share

PAPER_REMOVED = 100.0 * (1.0 - 2.231 / 12.461)  # Table 2, AFTC: 82 %


@pytest.fixture(scope='module')
def extra_torque():
    """Extra-torque test, 1 s (four periods of θd), at 2 and 10 kHz."""
    return {r.rate_hz: r for r in rate_runs((2000.0, 10000.0), ('extra_torque',), duration=1.0)}


def test_extra_torque_removed_by_the_paper_preset_is_better_at_10_than_at_2_khz(extra_torque):
    slow, fast = extra_torque[2000.0], extra_torque[10000.0]
    assert fast.removed > slow.removed
    assert fast.removed >= PAPER_REMOVED
    assert slow.saturation > 0.5 and fast.saturation < 0.1


def test_removal_is_measured_against_the_open_loop_at_the_same_rate(extra_torque):
    for r in extra_torque.values():
        assert r.open_loop_eF is not None and r.open_loop_eF > 0.0
        assert r.removed == pytest.approx(100.0 * (1.0 - r.metrics.eF / r.open_loop_eF))


@pytest.mark.parametrize('rate_hz', RATES_HZ)
def test_plant_sub_step_is_at_most_50_us_at_every_rate(rate_hz):
    dt = 1.0 / rate_hz
    n = PlantParams().substeps(dt)
    assert dt / n <= 50e-6 * (1 + 1e-12)
    assert dt / (n - 1) > 50e-6 if n > 1 else True  # no more sub-steps than needed


def test_a_rate_whose_sub_step_would_exceed_50_us_is_refused():
    with pytest.raises(ValueError, match='exceeds 50 µs'):
        run_at_rate('extra_torque', 2000.0, duration=1.0, plant_params=PlantParams(substep=1e-3))


def test_saturation_share_counts_samples_at_the_limit():
    assert saturation_share([0.0, 9.99, -10.0, 9.0]) == 0.5
    assert saturation_share([]) == 0.0


def test_experiments_without_extra_torque_have_no_removal():
    r = run_at_rate('gradient', 2000.0, duration=1.1)
    assert r.removed is None and r.open_loop_eF is None


def test_command_prints_one_row_per_experiment_and_rate(capsys, tmp_path):
    out = tmp_path / 'rates.md'
    assert main(['--rates', '2000', '5000', '--experiments', 'extra_torque', 'static_6hz',
                 '--duration', '0.6', '--output', str(out)]) == 0
    text = capsys.readouterr().out
    rows = [ln for ln in text.splitlines() if ln.startswith('| extra_torque')
            or ln.startswith('| static_6hz')]
    assert len(rows) == 4
    assert '| extra_torque | 5 kHz | 200 | 50 × 4 |' in text
    assert 'run length 0.6 s' in text
    assert out.read_text() == text.rstrip('\n') + '\n'


@pytest.mark.parametrize('argv, message', [
    (['--rates', '-5'], 'rate must be'),
    (['--experiments', 'nope'], 'unknown scenario'),
    (['--duration', '0.1'], 'at least two periods'),
    (['--preset', 'nope'], 'unknown AFTC preset'),
])
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('paper_rates: error:') and message in err[0]
