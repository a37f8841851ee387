"""robustness_study: a study on a 2-worker LocalCluster against direct batch runs, the
cache, a bad study file stopping the command before any run, and a worker dying
mid-study. (The study file itself: test_study_spec.py.)"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.closed_loop import robustness_study as rs
from ptss_sim.closed_loop.study_spec import expand, load_study
from ptss_sim.batch import simulate
from ptss_sim.closed_loop.study_runs import Condition

DURATION = 1.0  # s simulated per run: short, the engine is under test, not the law

STUDY_2X2 = f"""
name: two by two
controllers:
  - {{label: AFTC, controller: aftc, preset: default}}
  - {{label: PID, controller: pid, preset: retuned}}
scenarios: [{{name: extra_torque, duration: {DURATION}}}]
plant:
  grid: {{Jm: [0.7, 1.3]}}
delay: [1]
noise: [0.2]
seeds: [4]
"""


# The tests on a cluster: its two worker processes start, import the simulator and load
# its compiled kernels before the first run, seconds of work for each.
needs_cluster = pytest.mark.slow


@pytest.fixture(scope='module')
def client():
    distributed = pytest.importorskip('distributed')
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=':0', silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _study(tmp_path: Path, text: str) -> Path:
    p = tmp_path / 'study.yaml'
    p.write_text(text, encoding='utf-8')
    return p


def _direct(spec: dict) -> tuple[float, float, float]:
    """The same run through ptss_sim.batch directly, not through the study code."""
    kw = {'gains': spec['preset']} if spec['controller'] in ('aftc', 'pid') else {}
    cond = Condition('direct', Jm=spec['Jm'], noise=spec['noise'])
    r = simulate(make_controller(spec['controller'], **kw),
                 get_scenario(spec['scenario']).with_duration(spec['duration']),
                 plant_params=cond.params(), seed=spec['seed'], delay_samples=spec['delay'])
    m = r.metrics
    return m.eM, m.eF, m.rms


@needs_cluster
def test_2x2_study_on_two_workers_gives_exactly_the_direct_batch_results(tmp_path, client):
    specs = expand(load_study(_study(tmp_path, STUDY_2X2)))
    runs = [s for s in specs if s['role'] == 'run']
    assert len(runs) == 4 and len(specs) == 6  # 2 controllers × 2 plants + 2 open-loop references
    rows, counts = rs.execute(specs, tmp_path / 'cache', client=client, progress=False)
    assert counts == {'cached': 0, 'ran': 6, 'failed': 0}
    workers_used = len(client.scheduler_info()['workers'])
    assert workers_used == 2
    for row in rows:
        assert (row['eM'], row['eF'], row['rms']) == _direct(row)  # the same bits
        assert row['error'] == '' and row['wall_s'] > 0.0
    rows = rs.with_removal(rows)
    for row in rows:
        if row['role'] == 'run':
            ref = next(r for r in rows if r['role'] == 'reference' and r['Jm'] == row['Jm'])
            assert row['removal_pct'] == pytest.approx(100.0 * (1.0 - row['eF'] / ref['eF']))
    rs.write_csv(rows, tmp_path / 'study.csv')
    lines = (tmp_path / 'study.csv').read_text().splitlines()
    assert lines[0].split(',') == list(rs.CSV_COLUMNS) and len(lines) == 7


def _fails_on_jm_13(spec):
    """A task that dies (as if interrupted) on the Jm = 1.3 plant."""
    if spec['Jm'] == 1.3:
        raise RuntimeError('interrupted')
    return rs.run_one(spec)


@needs_cluster
def test_resuming_an_interrupted_study_reuses_the_cache_and_runs_only_the_rest(tmp_path, client):
    specs = expand(load_study(_study(tmp_path, STUDY_2X2)))
    cache = tmp_path / 'cache'
    first, c1 = rs.execute(specs, cache, client=client, task=_fails_on_jm_13, progress=False,
                           retries=0)
    assert c1 == {'cached': 0, 'ran': 3, 'failed': 3}
    assert all(r['error'].startswith('task failed') for r in first if r['Jm'] == 1.3)
    # A cache file cut short by the interruption is not trusted: that run goes again.
    done = sorted(cache.glob('*.json'))
    assert len(done) == 3
    done[0].write_text('{"eM": 1.0, "eF"', encoding='utf-8')
    second, c2 = rs.execute(specs, cache, client=client, progress=False)
    assert c2 == {'cached': 2, 'ran': 4, 'failed': 0}
    third, c3 = rs.execute(specs, cache, client=None, progress=False)  # no cluster needed
    assert c3 == {'cached': 6, 'ran': 0, 'failed': 0}
    strip = lambda rows: [{k: v for k, v in r.items()} for r in rows]  # noqa: E731
    assert strip(second) == strip(third)
    for a, b in zip(first, second):
        if not a['error']:
            assert (a['eM'], a['eF']) == (b['eM'], b['eF'])


def _dies_once(spec):
    """Kills its worker process the first time it runs the PID on the Jm = 0.7 plant."""
    marker = Path(os.environ['PTSS_TEST_MARKER'])
    if spec['controller'] == 'pid' and spec['Jm'] == 0.7 and not marker.exists():
        marker.write_text('died', encoding='utf-8')
        os._exit(1)
    return rs.run_one(spec)


@needs_cluster
def test_a_worker_dying_mid_study_loses_and_duplicates_no_result(tmp_path, client):
    marker = tmp_path / 'died'
    os.environ['PTSS_TEST_MARKER'] = str(marker)
    client.run(lambda p=str(marker): os.environ.__setitem__('PTSS_TEST_MARKER', p))
    specs = expand(load_study(_study(tmp_path, STUDY_2X2)))
    rows, counts = rs.execute(specs, tmp_path / 'cache', client=client, task=_dies_once,
                              progress=False)
    assert marker.exists()  # a worker did die
    assert counts == {'cached': 0, 'ran': 6, 'failed': 0}
    keys = [r['key'] for r in rows]
    assert len(set(keys)) == len(keys) == 6
    assert sorted(p.stem for p in (tmp_path / 'cache').glob('*.json')) == sorted(keys)
    for row in rows:
        assert row['error'] == ''
        assert (row['eM'], row['eF'], row['rms']) == _direct(row)
    client.wait_for_workers(2, timeout=60)


BAD = {
    'unknown factor': (
        STUDY_2X2.replace('grid: {Jm: [0.7, 1.3]}', 'grid: {Jx: [0.7, 1.3]}'),
        'plant.grid.Jx: unknown key; known: Jm, Bm, Km, Ks, friction'),
    'negative delay': (STUDY_2X2.replace('delay: [1]', 'delay: [1, -1]'), 'delay: must be >= 0'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_study_file_fails_before_any_run_with_one_line_naming_the_field(
        case, tmp_path, monkeypatch, capsys):
    text, expected = BAD[case]
    path = _study(tmp_path, text)

    def no_run(*a, **kw):
        raise AssertionError('a run started')
    monkeypatch.setattr(rs, 'execute', no_run)
    monkeypatch.setattr(rs, 'run_one', no_run)
    assert rs.main([str(path), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1, err
    assert err.startswith(f'robustness_study: {path}: ') and expected in err, err
    assert not (tmp_path / 'out').exists()
