"""study_spec: a study file validated before any run (each fault named by its field),
its expansion into runs, Monte Carlo draws from their seeds, and cache keys that follow
the inputs and the code that decides the numbers."""
from __future__ import annotations

import json
from pathlib import Path
import shutil

import pytest

from ptss_sim.closed_loop import study_spec as ss
from test_architecture import modules, project_edges

ROOT = Path(__file__).resolve().parent.parent

STUDY = """
name: three plants
controllers:
  - {label: AFTC, controller: aftc, preset: default}
  - {label: PID, controller: pid, preset: retuned}
scenarios: [{name: extra_torque, duration: 1.0}, {name: static_6hz, duration: 0.5}]
plant:
  grid: {Jm: [0.7, 1.3], Ks: [0.9, 1.0, 1.1]}
delay: [0, 1]
noise: [0.2]
seeds: [4, 5]
"""


def _study(tmp_path: Path, text: str) -> Path:
    p = tmp_path / 'study.yaml'
    p.write_text(text, encoding='utf-8')
    return p


BAD = {
    'unknown factor': (
        STUDY.replace('grid: {Jm:', 'grid: {Jx:'),
        'plant.grid.Jx: unknown key; known: Jm, Bm, Km, Ks, friction'),
    'negative duration': (
        STUDY.replace('duration: 1.0', 'duration: -2'),
        'scenarios[0].duration: must be > 0, got -2'),
    'distribution without a seed': (
        STUDY.replace('grid: {Jm: [0.7, 1.3], Ks: [0.9, 1.0, 1.1]}',
                      'monte_carlo: {samples: 5, factors: {Km: {uniform: [0.8, 1.2]}}}'),
        'plant.monte_carlo.factors.Km.seed: a distribution needs a seed'),
    'distribution drawing a factor <= 0': (
        STUDY.replace('grid: {Jm: [0.7, 1.3], Ks: [0.9, 1.0, 1.1]}',
                      'monte_carlo: {samples: 50, factors: {Km: {normal: [1.0, 2.0], seed: 1}}}'),
        'plant.monte_carlo.factors.Km: draws a factor <= 0'),
    'unknown controller': (
        STUDY.replace('controller: pid', 'controller: lqr'),
        "controllers[1].controller: unknown controller 'lqr'; known: aftc, pid, fuzzy, open_loop"),
    'unknown gain': (
        STUDY.replace('preset: retuned}', 'preset: retuned, gains: {kq: 1}}'),
        'controllers[1].gains.kq: unknown key'),
    'duplicate label': (STUDY.replace('label: PID', 'label: AFTC'), 'controllers: labels must be unique'),
    'unknown scenario': (STUDY.replace('static_6hz', 'square'), "scenarios[1].name: unknown scenario 'square'"),
    'negative delay': (STUDY.replace('delay: [0, 1]', 'delay: [1, -1]'), 'delay: must be >= 0'),
    'unknown heatmap metric': (STUDY + 'report: {heatmaps: [{x: Jm, y: Ks, metric: speed}]}\n',
                               "report.heatmaps[0].metric: unknown metric 'speed'"),
    'not YAML': ('name: [unclosed', 'not valid YAML'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_study_file_raises_one_line_naming_the_file_and_the_field(case, tmp_path):
    text, expected = BAD[case]
    path = _study(tmp_path, text)
    with pytest.raises(ss.StudyError) as exc:
        ss.load_study(path)
    msg = str(exc.value)
    assert msg.startswith(f'{path}: ') and expected in msg and '\n' not in msg, msg


def test_missing_study_file_is_a_study_error(tmp_path):
    with pytest.raises(ss.StudyError, match='cannot read'):
        ss.load_study(tmp_path / 'absent.yaml')


def test_expansion_is_the_product_of_the_lists_plus_one_open_loop_reference_per_plant(tmp_path):
    specs = ss.expand(ss.load_study(_study(tmp_path, STUDY)))
    refs = [s for s in specs if s['role'] == 'reference']
    runs = [s for s in specs if s['role'] == 'run']
    plants, scenarios = 2 * 3, 2
    assert len(refs) == plants * scenarios
    assert len(runs) == plants * scenarios * 2 * 2 * 1 * 2  # controllers, delays, noises, seeds
    assert specs[:len(refs)] == refs  # references first
    assert {(r['controller'], r['delay'], r['noise']) for r in refs} == {('open_loop', 0, 0.0)}
    assert {(s['Jm'], s['Ks']) for s in runs} == {(j, k) for j in (0.7, 1.3) for k in (0.9, 1.0, 1.1)}
    assert {s['Bm'] for s in specs} == {1.0}  # a factor not varied is nominal
    assert {(s['scenario'], s['duration']) for s in specs} == {('extra_torque', 1.0), ('static_6hz', 0.5)}
    assert json.loads(json.dumps(specs)) == specs  # plain JSON: a task for any worker


def test_monte_carlo_draws_are_reproducible_from_their_seeds_and_within_their_range(tmp_path):
    text = STUDY.replace('grid: {Jm: [0.7, 1.3], Ks: [0.9, 1.0, 1.1]}', 'monte_carlo: {samples: 40, factors: '
                         '{Km: {normal: [1.0, 0.05], seed: 9}, Jm: {uniform: [0.7, 1.3], seed: 2}}}')
    a = ss.load_study(_study(tmp_path, text)).monte_carlo
    b = ss.load_study(_study(tmp_path, text)).monte_carlo
    other = ss.load_study(_study(tmp_path, text.replace('seed: 2', 'seed: 3'))).monte_carlo
    assert a == b and len(a) == 40 and len({p['Km'] for p in a}) == 40
    assert [p['Jm'] for p in a] != [p['Jm'] for p in other]
    assert [p['Km'] for p in a] == [p['Km'] for p in other]  # each factor has its own seed
    assert all(0.7 <= p['Jm'] <= 1.3 for p in a)
    assert 0.95 < sum(p['Km'] for p in a) / 40 < 1.05  # mean 1.0, std 0.05 / sqrt(40) ≈ 0.008


def test_run_key_follows_the_inputs_and_the_code_but_not_the_label(tmp_path):
    specs = ss.expand(ss.load_study(_study(tmp_path, STUDY)))
    keys = [ss.run_key(ss.run_inputs(s), 'code') for s in specs]
    assert len(set(keys)) == len(keys)
    relabelled = {**specs[-1], 'label': 'another name', 'set': 'mc', 'sample': 7}
    assert ss.run_key(ss.run_inputs(relabelled), 'code') == keys[-1]
    assert ss.run_key(ss.run_inputs(specs[-1]), 'other code') != keys[-1]


def test_code_digest_hashes_every_module_a_batch_run_depends_on():
    # The modules batch.simulate and study_runs.Condition import, transitively, read from
    # the import graph: a module missing from the list would leave stale rows in the cache.
    edges, mods = project_edges(), modules()
    todo, seen = ['ptss_sim.batch', 'ptss_sim.closed_loop.study_runs'], set()
    while todo:
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo += edges[n]
    needed = {mods[n].relative_to(ROOT).as_posix() for n in seen if mods[n].name != '__init__.py'}
    assert set(ss._RESULT_MODULES) == needed


def test_code_digest_changes_with_the_source_of_a_result_module(tmp_path):
    for rel in ss._RESULT_MODULES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / rel, tmp_path / rel)
    assert ss.code_digest(tmp_path) == ss.code_digest()
    plant = tmp_path / 'ptss_sim' / 'plant.py'
    plant.write_text(plant.read_text(encoding='utf-8') + '\n', encoding='utf-8')
    assert ss.code_digest(tmp_path) != ss.code_digest()


def test_shipped_study_files_are_valid_and_the_default_fits_the_5_minute_budget():
    root = ROOT / 'config' / 'studies'
    default = ss.load_study(root / 'default.yaml')
    integrity = ss.load_study(root / 'control_integrity.yaml')
    assert [c.label for c in default.controllers] == [
        'AFTC default', 'AFTC latency_tolerant', 'PID retuned']
    assert default.monte_carlo and len(default.grid) > 1
    assert integrity.delays == tuple(range(7)) and integrity.noises == (0.2,)
    # Simulated seconds: at ≥ 10× real time per core on 2 cores, well inside 300 s.
    assert sum(s['duration'] for s in ss.expand(default)) <= 2 * 10 * 300 / 3
