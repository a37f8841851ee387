"""ptss_sim.closed_loop.study_report: study.md and its figures from rows whose figures
are known by construction (no simulation): percentiles with a diverged run at ∞, the
worst cases first, a heatmap per controller over the grid, the Monte Carlo CDF, and the
runs that failed on the cluster."""
from __future__ import annotations

import pytest

from ptss_sim.closed_loop.study_report import write_report
from ptss_sim.closed_loop.study_spec import FACTORS, ControllerSpec, Study

pytest.importorskip('matplotlib')

SCENARIO = ('extra_torque', 2.0)


def _row(label, eF, *, set_='grid', Jm=1.0, Ks=1.0, diverged=False, error='', role='run'):
    return {'role': role, 'label': label, 'controller': 'aftc', 'scenario': SCENARIO[0],
            'duration': SCENARIO[1], 'set': set_, 'sample': 0,
            **{k: 1.0 for k in FACTORS}, 'Jm': Jm, 'Ks': Ks, 'delay': 0, 'noise': 0.0, 'seed': 0,
            'eM': 2 * eF, 'eF': eF, 'rms': eF / 2, 'eF_true': eF,
            'removal_pct': 100.0 * (1.0 - eF / 12.0), 'saturated': 0.0, 'diverged': diverged,
            'error': error}


def _study(mc: int = 0) -> Study:
    ctls = (ControllerSpec('A', 'aftc', 'default'), ControllerSpec('B', 'pid', 'retuned'))
    grid = tuple({'Jm': j, 'Ks': k} for j in (0.8, 1.2) for k in (0.9, 1.1))
    return Study('synthetic', ctls, (SCENARIO,), grid, tuple({'Km': 1.0}
                                                             for _ in range(mc)),
                 (0,), (0.0,), (0,), ())


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    """(the directory, study.md's text) of one report, which the tests below only read."""
    tmp_path = tmp_path_factory.mktemp('study')
    rows = [_row('open loop', 12.0, role='reference')]
    # A: eF 1..10 N·m over ten runs (a 2 × 2 grid and six Monte Carlo plants).
    cells = [(j, k) for j in (0.8, 1.2) for k in (0.9, 1.1)]
    for i, ef in enumerate(range(1, 11)):
        j, k = cells[i] if i < 4 else (1.0, 1.0)
        rows.append(_row('A', float(ef), set_='grid' if i < 4 else 'mc', Jm=j, Ks=k))
    # B: the same grid, one run diverged, one failed on the cluster.
    for i, (j, k) in enumerate(cells):
        rows.append(_row('B', 3.0, Jm=j, Ks=k, diverged=(i == 0),
                         error='task failed: KilledWorker: boom' if i == 1 else ''))
    for i in range(6):
        rows.append(_row('B', 4.0, set_='mc'))
    path = write_report(_study(mc=6), rows, tmp_path, wall=1.5,
                        counts={'ran': 19, 'cached': 2, 'failed': 1}, source='s.yaml')
    return tmp_path, path.read_text(encoding='utf-8')


def _table_row(text, start):
    line = next(ln for ln in text.splitlines() if ln.startswith(start))
    return [c.strip() for c in line.strip('|').split('|')]


def test_percentiles_per_controller_are_the_order_statistics_of_its_runs(report):
    _, text = report
    a = _table_row(text, '| A | extra_torque')
    # runs, diverged, eF p50 p90 p99 max, removal p50 p10 min; eF 1..10, open loop 12.
    assert a[2:8] == ['10', '0', '5.000', '9.000', '10.000', '10.000']
    assert a[8] == f'{100 * (1 - 6 / 12):.1f} %'   # removal p50: the 5th best, eF = 6
    assert a[10] == f'{100 * (1 - 10 / 12):.1f} %'  # removal min: eF = 10


def test_a_diverged_run_is_the_worst_percentile_and_the_first_worst_case(report):
    _, text = report
    b = _table_row(text, '| B | extra_torque')
    assert b[2:4] == ['10', '1'] and b[7] == '∞' and b[10] == '−∞ %'
    worst = text.split('## Worst cases')[1].splitlines()[4]
    assert worst.startswith('| B |') and worst.endswith('**yes** |')


def test_failed_cluster_runs_are_listed(report):
    _, text = report
    assert '**1 runs failed on the cluster**' in text
    assert 'task failed: KilledWorker: boom' in text


def test_the_grid_gets_a_heatmap_per_controller_and_the_monte_carlo_set_a_cdf(report):
    out, text = report
    figs = sorted(p.name for p in (out / 'study_figures').glob('*.png'))
    assert figs == ['cdf_eF_extra_torque.png',
                    'heatmap_removal_pct_Jm_Ks_A_extra_torque.png',
                    'heatmap_removal_pct_Jm_Ks_B_extra_torque.png']
    for name in figs:
        assert f'(study_figures/{name})' in text
        assert (out / 'study_figures' / name).stat().st_size > 5_000
    assert '6 plants drawn (Km)' in text


def test_the_header_says_what_ran(report):
    _, text = report
    assert text.startswith('# Robustness study: synthetic\n')
    assert '19 ran, 2 from the cache, 1 failed; 1.5 s wall' in text
    assert '`robustness_study s.yaml`: 21 runs (1 open-loop references), 42 s simulated' in text
