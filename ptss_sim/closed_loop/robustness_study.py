"""Robustness and tuning studies: thousands of batch runs on a dask.distributed cluster.

A study file (YAML) lists controllers (presets and gain overrides), scenarios and
their durations, plant factors on a grid and/or drawn Monte Carlo (uniform or normal,
each with its seed), delays, noise levels and noise seeds. Every combination is one
*run*: one deterministic ``ptss_sim.batch.simulate`` call, the same bits wherever it
runs. Runs are tasks on a dask.distributed cluster (a ``LocalCluster`` with one
single-threaded worker process per core, or ``--scheduler tcp://HOST:8786``).

Each run's row is cached as one small JSON file named by the hash of its inputs and
of the source of every module that decides the result, so an interrupted study
resumes and a repeated one costs nothing, and a change to the law or the plant
invalidates the cache by itself. Results: ``study.csv`` (one row per run, every input
and output), ``study.md`` (worst cases, percentiles per controller, heatmaps over two
factors, the CDF of eF per controller over the Monte Carlo set) and PNG figures.

For each plant condition, scenario and duration the study also runs the open loop
(0 V) on the same plant: the removal % of a run is 1 - eF / eF(open loop on that
plant), the extra torque removed of Table 2 (for static loading the open-loop error
is the reference itself, so it reads as 1 - eF / amplitude).

Usage: ``robustness_study config/studies/default.yaml --out results`` (``make study``).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, fields, replace
import hashlib
import itertools
import json
import math
import os
from pathlib import Path
import sys
import time
import uuid
from typing import Any, Callable, Iterable

import numpy as np
import yaml

from ptss_aftc.errors import PtssError
from ptss_aftc.control.aftc_gains import PRESETS, AftcGains
from ptss_aftc.control.baselines import PID_PRESETS, PidGains
from ptss_aftc.control.registry import controller_names, make_controller
from ptss_aftc.loading.metrics import MetricsError, is_bounded
from ptss_aftc.loading.scenarios import SCENARIOS, ScenarioError, get_scenario

from ptss_sim.batch import simulate
from ptss_sim.plant import PlantError
from ptss_sim.closed_loop.studies import Condition

FACTORS: tuple[str, ...] = ('Jm', 'Bm', 'Km', 'Ks', 'friction')
"""Plant factors a study may vary: multipliers of Table 1's Jm, Bm, Km, Ks and of the
friction torques Tc, Ts (studies.Condition)."""
DISTRIBUTIONS = ('uniform', 'normal')
METRICS = ('eF', 'eM', 'rms', 'removal_pct', 'eF_true', 'saturated')
AXES = FACTORS + ('delay', 'noise', 'seed')
CSV_COLUMNS = (
    'key', 'role', 'label', 'controller', 'preset', 'gains', 'scenario', 'duration',
    'set', 'sample', *FACTORS, 'delay', 'noise', 'seed',
    'eM', 'eF', 'rms', 'eF_true', 'removal_pct', 'saturated', 'diverged', 'error', 'wall_s')
# Modules whose source decides a run's numbers: their hash is part of every cache key.
_RESULT_MODULES = ('ptss_aftc/control/aftc.py', 'ptss_aftc/control/baselines.py', 'ptss_aftc/control/fuzzy.py',
                   'ptss_aftc/control/lti.py', 'ptss_aftc/control/margins.py', 'ptss_aftc/control/registry.py',
                   'ptss_aftc/control/control_input.py', 'ptss_aftc/loading/metrics.py',
                   'ptss_aftc/control/aftc_gains.py', 'ptss_aftc/params/controller_params.py',
                   'ptss_aftc/loading/scenarios.py', 'ptss_sim/batch.py', 'ptss_sim/plant.py',
                   'ptss_sim/actuator.py', 'ptss_sim/closed_loop/studies.py')
# run_one's own definition of a row: bump it when run_one changes what it computes (this
# module's report and engine code may change without invalidating the cache).
RUN_VERSION = 1


class StudyError(PtssError, ValueError):
    """A study file that cannot be run; the message names the field and the reason."""


# ----------------------------------------------------------------------------- the study file

@dataclass(frozen=True)
class ControllerSpec:
    """One controller row of a study: a name, a preset and gain overrides."""

    label: str
    controller: str
    preset: str | None
    gains: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class Study:
    """A validated study: every list the runs are the product of."""

    name: str
    controllers: tuple[ControllerSpec, ...]
    scenarios: tuple[tuple[str, float], ...]          # (name, duration s)
    grid: tuple[dict[str, float], ...]                # plant points of the grid
    monte_carlo: tuple[dict[str, float], ...]         # drawn plant points
    delays: tuple[int, ...]
    noises: tuple[float, ...]
    seeds: tuple[int, ...]
    heatmaps: tuple[tuple[str, str, str], ...]        # (x axis, y axis, metric)


def _fail(path: str, field: str, reason: str) -> StudyError:
    return StudyError(f'{path}: {field}: {reason}')


def _number(v: Any, path: str, field: str, *, positive: bool = False,
            nonneg: bool = False, integer: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(path, field, f'must be a finite number, got {v!r}')
    if integer and int(v) != v:
        raise _fail(path, field, f'must be an integer, got {v!r}')
    if positive and not v > 0:
        raise _fail(path, field, f'must be > 0, got {v!r}')
    if nonneg and v < 0:
        raise _fail(path, field, f'must be >= 0 (negative values are meaningless here), got {v!r}')
    return int(v) if integer else float(v)


def _list(v: Any, path: str, field: str) -> list:
    if v is None:
        raise _fail(path, field, 'is required')
    items = v if isinstance(v, list) else [v]
    if not items:
        raise _fail(path, field, 'must not be empty')
    return items


def _check_keys(d: Any, allowed: Iterable[str], path: str, field: str) -> dict:
    if not isinstance(d, dict):
        raise _fail(path, field, f'must be a mapping, got {type(d).__name__}')
    allowed = tuple(allowed)
    for k in d:
        if k not in allowed:
            raise _fail(path, f'{field}.{k}' if field else str(k),
                        f'unknown key; known: {", ".join(allowed)}')
    return d


def _controller(d: Any, path: str, i: int) -> ControllerSpec:
    f = f'controllers[{i}]'
    if isinstance(d, str):
        d = {'controller': d}
    d = _check_keys(d, ('label', 'controller', 'preset', 'gains'), path, f)
    name = d.get('controller')
    if name not in controller_names():
        raise _fail(path, f'{f}.controller', f'unknown controller {name!r}; known: {", ".join(controller_names())}')
    preset = d.get('preset')
    presets, gain_type = {'aftc': (PRESETS, AftcGains), 'pid': (PID_PRESETS, PidGains)}.get(name, ({}, None))
    if preset is not None and preset not in presets:
        raise _fail(path, f'{f}.preset', f'unknown preset {preset!r} for {name}; '
                    f'known: {", ".join(sorted(presets)) or "none"}')
    if presets and preset is None:
        preset = 'default' if name == 'aftc' else 'retuned'
    gains = d.get('gains') or {}
    if gains and gain_type is None:
        raise _fail(path, f'{f}.gains', f'{name} has no gains to override')
    known = {fl.name: fl for fl in fields(gain_type)} if gain_type else {}
    _check_keys(gains, known, path, f'{f}.gains')
    for k, v in gains.items():
        if isinstance(getattr(presets[preset], k), bool):
            if not isinstance(v, bool):
                raise _fail(path, f'{f}.gains.{k}', f'must be true or false, got {v!r}')
        else:
            _number(v, path, f'{f}.gains.{k}', integer=isinstance(getattr(presets[preset], k), int))
    if gain_type is not None:
        try:
            replace(presets[preset], **gains)
        except (TypeError, ValueError) as exc:
            raise _fail(path, f'{f}.gains', str(exc).splitlines()[0]) from None
    label = d.get('label') or ' '.join(
        [name] + ([preset] if preset else []) + [f'{k}={v}' for k, v in sorted(gains.items())])
    return ControllerSpec(str(label), name, preset, tuple(sorted(gains.items())))


def _draws(d: Any, path: str, field: str, n: int) -> list[float]:
    d = _check_keys(d, DISTRIBUTIONS + ('seed',), path, field)
    kinds = [k for k in DISTRIBUTIONS if k in d]
    if len(kinds) != 1:
        raise _fail(path, field, f'give exactly one distribution ({" or ".join(DISTRIBUTIONS)})')
    if 'seed' not in d:
        raise _fail(path, f'{field}.seed', 'a distribution needs a seed (runs must be reproducible)')
    seed = _number(d['seed'], path, f'{field}.seed', integer=True, nonneg=True)
    kind, args = kinds[0], d[kinds[0]]
    if not (isinstance(args, list) and len(args) == 2):
        raise _fail(path, f'{field}.{kind}', f'must be [{"low, high" if kind == "uniform" else "mean, std"}]')
    a, b = (_number(x, path, f'{field}.{kind}') for x in args)
    rng = np.random.default_rng(seed)
    if kind == 'uniform':
        if not b > a:
            raise _fail(path, f'{field}.uniform', f'high must exceed low, got [{a}, {b}]')
        values = rng.uniform(a, b, n)
    else:
        if not b >= 0:
            raise _fail(path, f'{field}.normal', f'std must be >= 0, got {b}')
        values = rng.normal(a, b, n)
    if np.any(values <= 0):
        raise _fail(path, field, 'draws a factor <= 0 (a plant with no inertia, damping, ...); '
                    'narrow the distribution')
    return [float(v) for v in values]


def load_study(path: str | os.PathLike) -> Study:
    """Read and validate a study file; nothing runs before this returns.

    Raises:
        StudyError: one line naming the file, the field and the reason.
    """
    p = str(path)
    try:
        with open(p, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise StudyError(f'{p}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise StudyError(f'{p}: not valid YAML: {str(exc).splitlines()[0]}') from None
    doc = _check_keys(doc, ('name', 'duration', 'controllers', 'scenarios', 'plant', 'delay',
                            'noise', 'seeds', 'report'), p, '')
    default_duration = doc.get('duration')
    if default_duration is not None:
        default_duration = _number(default_duration, p, 'duration', positive=True)
    ctls = tuple(_controller(c, p, i) for i, c in enumerate(_list(doc.get('controllers'), p, 'controllers')))
    labels = [c.label for c in ctls]
    if len(set(labels)) != len(labels):
        raise _fail(p, 'controllers', f'labels must be unique, got {labels}')
    scenarios = []
    for i, s in enumerate(_list(doc.get('scenarios'), p, 'scenarios')):
        f = f'scenarios[{i}]'
        s = _check_keys({'name': s} if isinstance(s, str) else s, ('name', 'duration'), p, f)
        if s.get('name') not in SCENARIOS:
            raise _fail(p, f'{f}.name', f'unknown scenario {s.get("name")!r}; known: {", ".join(sorted(SCENARIOS))}')
        dur = s.get('duration', default_duration)
        if dur is None:
            dur = get_scenario(s['name']).duration
        dur = _number(dur, p, f'{f}.duration', positive=True)
        try:
            get_scenario(s['name']).with_duration(dur)
        except ScenarioError as exc:
            raise _fail(p, f'{f}.duration', str(exc)) from None
        scenarios.append((s['name'], dur))
    plant = _check_keys(doc.get('plant') or {}, ('grid', 'monte_carlo'), p, 'plant')
    grid_def = _check_keys(plant.get('grid') or {}, FACTORS, p, 'plant.grid')
    axes = {}
    for k, v in grid_def.items():
        axes[k] = [_number(x, p, f'plant.grid.{k}', positive=True) for x in _list(v, p, f'plant.grid.{k}')]
    grid = tuple(dict(zip(axes, combo)) for combo in itertools.product(*axes.values()))
    if not plant.get('monte_carlo'):
        grid = grid or ({},)
    mc: tuple[dict[str, float], ...] = ()
    if plant.get('monte_carlo'):
        m = _check_keys(plant['monte_carlo'], ('samples', 'factors'), p, 'plant.monte_carlo')
        n = _number(m.get('samples'), p, 'plant.monte_carlo.samples', integer=True, positive=True)
        fac = _check_keys(m.get('factors') or {}, FACTORS, p, 'plant.monte_carlo.factors')
        if not fac:
            raise _fail(p, 'plant.monte_carlo.factors', 'must name at least one factor')
        draws = {k: _draws(v, p, f'plant.monte_carlo.factors.{k}', n) for k, v in fac.items()}
        mc = tuple({k: draws[k][i] for k in draws} for i in range(n))
    delays = tuple(_number(d, p, 'delay', integer=True, nonneg=True) for d in _list(doc.get('delay', [0]), p, 'delay'))
    noises = tuple(_number(x, p, 'noise', nonneg=True) for x in _list(doc.get('noise', [0.0]), p, 'noise'))
    seeds = tuple(_number(s, p, 'seeds', integer=True, nonneg=True) for s in _list(doc.get('seeds', [0]), p, 'seeds'))
    report = _check_keys(doc.get('report') or {}, ('heatmaps',), p, 'report')
    maps = []
    for i, h in enumerate(report.get('heatmaps') or []):
        f = f'report.heatmaps[{i}]'
        h = _check_keys(h, ('x', 'y', 'metric'), p, f)
        for ax in ('x', 'y'):
            if h.get(ax) not in AXES:
                raise _fail(p, f'{f}.{ax}', f'unknown factor {h.get(ax)!r}; known: {", ".join(AXES)}')
        metric = h.get('metric', 'removal_pct')
        if metric not in METRICS:
            raise _fail(p, f'{f}.metric', f'unknown metric {metric!r}; known: {", ".join(METRICS)}')
        maps.append((h['x'], h['y'], metric))
    return Study(str(doc.get('name') or Path(p).stem), ctls, tuple(scenarios), grid, mc,
                 delays, noises, seeds, tuple(maps))


# ----------------------------------------------------------------------------- runs

def code_digest(root: Path | None = None) -> str:
    """Hash of the source of every module that decides a run's numbers."""
    root = root or Path(__file__).resolve().parent.parent
    h = hashlib.sha256(f'run_one v{RUN_VERSION}'.encode())
    for rel in _RESULT_MODULES:
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    return h.hexdigest()[:16]


def run_key(spec: dict[str, Any], digest: str) -> str:
    """Cache key of one run: the hash of its inputs and of the code."""
    blob = json.dumps({'spec': spec, 'code': digest}, sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def expand(study: Study) -> list[dict[str, Any]]:
    """Every run of the study as a plain JSON-able dict (its inputs), open-loop
    references first."""
    points = [('grid', i, g) for i, g in enumerate(study.grid)]
    points += [('mc', i, m) for i, m in enumerate(study.monte_carlo)]
    runs, refs = [], {}
    for (sc, dur), (set_, i, point) in itertools.product(study.scenarios, points):
        factors = {k: float(point.get(k, 1.0)) for k in FACTORS}
        ref = {'role': 'reference', 'label': 'open loop', 'controller': 'open_loop', 'preset': None,
               'gains': {}, 'scenario': sc, 'duration': dur, **factors,
               'delay': 0, 'noise': 0.0, 'seed': 0}
        refs[json.dumps(ref, sort_keys=True)] = ref
        for c, d, nz, seed in itertools.product(study.controllers, study.delays, study.noises,
                                               study.seeds):
            runs.append({'role': 'run', 'label': c.label, 'controller': c.controller,
                         'preset': c.preset, 'gains': dict(c.gains), 'scenario': sc,
                         'duration': dur, 'set': set_, 'sample': i, **factors, 'delay': d,
                         'noise': nz, 'seed': seed})
    return list(refs.values()) + runs


def _inputs(spec: dict[str, Any]) -> dict[str, Any]:
    """The part of a spec that decides its numbers (labels and set names do not)."""
    return {k: spec[k] for k in ('controller', 'preset', 'gains', 'scenario', 'duration',
                                 *FACTORS, 'delay', 'noise', 'seed')}


def run_one(spec: dict[str, Any]) -> dict[str, Any]:
    """One batch run: the outputs of ``spec`` (a dict from ``expand``)."""
    t0 = time.perf_counter()
    kw: dict[str, Any] = {}
    if spec['controller'] == 'aftc':
        kw['gains'] = replace(PRESETS[spec['preset']], **spec['gains'])
    elif spec['controller'] == 'pid':
        kw['gains'] = replace(PID_PRESETS[spec['preset']], **spec['gains'])
    cond = Condition('study', **{k: spec[k] for k in FACTORS}, noise=spec['noise'])
    sc = get_scenario(spec['scenario']).with_duration(spec['duration'])
    out: dict[str, Any] = {'eM': math.nan, 'eF': math.nan, 'rms': math.nan, 'eF_true': math.nan,
                           'saturated': math.nan, 'diverged': True, 'error': ''}
    try:
        r = simulate(make_controller(spec['controller'], **kw), sc, plant_params=cond.params(),
                     seed=spec['seed'], delay_samples=spec['delay'])
        m = r.metrics
        sat = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
        # As studies.run_job's "bounded": no saturation to speak of and no error beyond
        # twice the open loop's; the open loop itself is the reference, never "diverged".
        bounded = spec['controller'] == 'open_loop' or is_bounded(m.eM, sat)
        out.update(eM=m.eM, eF=m.eF, rms=m.rms, eF_true=r.metrics_true.eF, saturated=sat,
                   diverged=not bounded)
    except (PlantError, MetricsError, OverflowError, ValueError) as exc:
        out['error'] = f'{type(exc).__name__}: {exc}'.splitlines()[0]
    out['wall_s'] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------- engine

class Progress:
    """One status line on stderr: a bar, runs done and left, elapsed and ETA."""

    def __init__(self, total: int, cached: int, stream=sys.stderr, width: int = 30):
        self.total, self.done, self.cached = total, cached, cached
        self.stream, self.width = stream, width
        self.t0 = time.monotonic()
        self._last = 0.0

    def update(self, n: int = 1, force: bool = False) -> None:
        self.done += n
        now = time.monotonic()
        if not force and now - self._last < 0.5 and self.done < self.total:
            return
        self._last = now
        fresh = self.done - self.cached
        left = self.total - self.done
        elapsed = now - self.t0
        eta = f'{elapsed / fresh * left:.0f} s' if fresh else '?'
        filled = int(self.width * self.done / max(self.total, 1))
        self.stream.write(f'\r[{"#" * filled}{"." * (self.width - filled)}] {self.done}/{self.total} '
                          f'done, {left} left, {elapsed:.0f} s elapsed, ETA {eta}   ')
        if self.done >= self.total:
            self.stream.write('\n')
        self.stream.flush()


def _cache_path(cache: Path, key: str) -> Path:
    return cache / f'{key}.json'


def _read_cache(cache: Path, key: str) -> dict[str, Any] | None:
    try:
        return json.loads(_cache_path(cache, key).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None  # absent, or cut short by an interruption: run it again


def _write_cache(cache: Path, key: str, row: dict[str, Any]) -> None:
    tmp = cache / f'.{key}.{os.getpid()}.tmp'
    tmp.write_text(json.dumps(row, sort_keys=True), encoding='utf-8')
    os.replace(tmp, _cache_path(cache, key))  # atomic: a reader sees all or nothing


def execute(specs: list[dict[str, Any]], cache: Path, *, client=None, scheduler: str | None = None,
            workers: int | None = None, task: Callable[[dict], dict] = run_one,
            progress: bool = True, retries: int = 1) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """Outputs of every spec, from the cache or from the cluster, in spec order.

    Runs go to ``client`` if given, else to ``scheduler`` (an address), else to a new
    LocalCluster of ``workers`` single-threaded processes (default: one per core).
    A task whose worker dies is rescheduled by dask; one that still fails after
    ``retries`` (or kills workers repeatedly: KilledWorker) is reported in the row's
    ``error`` and not cached, so the next invocation tries it again.
    Returns (rows, counts: cached, ran, failed).
    """
    cache.mkdir(parents=True, exist_ok=True)
    digest = code_digest()
    keys = [run_key(_inputs(s), digest) for s in specs]
    results: dict[str, dict[str, Any]] = {}
    todo: dict[str, dict[str, Any]] = {}
    for k, s in zip(keys, specs):
        hit = _read_cache(cache, k)
        if hit is not None:
            results[k] = hit
        else:
            todo.setdefault(k, s)  # identical inputs run once
    counts = {'cached': len(results), 'ran': 0, 'failed': 0}
    bar = Progress(len(results) + len(todo), len(results)) if progress else None
    if todo:
        from distributed import Client, LocalCluster, as_completed
        own = None
        if client is None:
            if scheduler:
                client = own = Client(scheduler)
            else:
                cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=':0',
                                       silence_logs=40)
                client = own = Client(cluster)
        try:
            # One dask key per run and invocation: a run is never computed twice in one
            # study, and an erred key of an earlier invocation is not reused.
            token = uuid.uuid4().hex[:8]
            futures = {client.submit(task, s, key=f'ptss-run-{k}-{token}', pure=False,
                                     retries=retries): k for k, s in todo.items()}
            for fut in as_completed(futures):
                k = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - reported in the row, never lost
                    row = {'eM': math.nan, 'eF': math.nan, 'rms': math.nan, 'eF_true': math.nan,
                           'saturated': math.nan, 'diverged': True, 'wall_s': math.nan,
                           'error': f'task failed: {type(exc).__name__}: {exc}'.splitlines()[0]}
                    counts['failed'] += 1
                else:
                    _write_cache(cache, k, row)
                    counts['ran'] += 1
                results[k] = row
                if bar:
                    bar.update()
        finally:
            if own is not None:
                cluster = getattr(own, 'cluster', None)
                own.close()
                if cluster is not None and not scheduler:
                    cluster.close()
    elif bar:
        bar.update(0, force=True)
    rows = []
    for k, s in zip(keys, specs):
        rows.append({'key': k, **s, 'gains': json.dumps(s['gains'], sort_keys=True),
                     **results[k]})
    return rows, counts


def with_removal(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Fill ``removal_pct`` of every run from the open-loop run on the same plant."""
    ref = {}
    for r in rows:
        if r['role'] == 'reference':
            ref[(r['scenario'], r['duration'], *(r[k] for k in FACTORS))] = r['eF']
    for r in rows:
        e_open = ref.get((r['scenario'], r['duration'], *(r[k] for k in FACTORS)), math.nan)
        r['removal_pct'] = (100.0 * (1.0 - r['eF'] / e_open)
                            if r['role'] == 'run' and e_open > 0 and math.isfinite(r['eF']) else math.nan)
        r.setdefault('set', '')
        r.setdefault('sample', '')
    return rows


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """The tidy table: one row per run, CSV_COLUMNS in order, floats in repr (exact)."""
    import csv
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, extrasaction='ignore')
        w.writeheader()
        for r in rows:
            w.writerow({k: ('' if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='robustness_study', description=__doc__.split('\n')[0])
    parser.add_argument('study', help='study file (YAML), e.g. config/studies/default.yaml')
    parser.add_argument('--out', default='results', help='directory for study.csv, study.md, '
                        'figures and the cache (default: results)')
    parser.add_argument('--scheduler', help='address of an existing dask scheduler, '
                        'e.g. tcp://HOST:8786 (default: a LocalCluster on this machine)')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster worker processes (default: one per core)')
    parser.add_argument('--cache', default=None, help='cache directory (default: OUT/study_cache)')
    parser.add_argument('--no-report', action='store_true', help='write the CSV only')
    args = parser.parse_args(argv)
    try:
        study = load_study(args.study)
    except StudyError as exc:
        print(f'robustness_study: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    specs = expand(study)
    t0 = time.perf_counter()
    print(f'robustness_study: {study.name}: {len(specs)} runs '
          f'({sum(s["role"] == "reference" for s in specs)} open-loop references)', file=sys.stderr)
    rows, counts = execute(specs, Path(args.cache) if args.cache else out / 'study_cache',
                           scheduler=args.scheduler, workers=args.workers)
    wall = time.perf_counter() - t0
    rows = with_removal(rows)
    write_csv(rows, out / 'study.csv')
    if not args.no_report:
        from ptss_sim.closed_loop.study_report import write_report
        write_report(study, rows, out, wall=wall, counts=counts, source=args.study)
    print(f'robustness_study: {counts["ran"]} ran, {counts["cached"]} from the cache, '
          f'{counts["failed"]} failed; {wall:.1f} s wall; wrote {out / "study.csv"}'
          + ('' if args.no_report else f', {out / "study.md"}'), file=sys.stderr)
    return 1 if counts['failed'] else 0


if __name__ == '__main__':
    sys.exit(main())
