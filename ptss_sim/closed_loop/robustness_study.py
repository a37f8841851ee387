"""Robustness and tuning studies: thousands of batch runs on a dask.distributed cluster.

A study file (study_spec: YAML, validated, expanded into runs) lists controllers,
scenarios, plant factors, delays, noise levels and seeds; every combination is one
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
from dataclasses import replace
import json
import math
import os
from pathlib import Path
import sys
import time
import uuid
from typing import Any, Callable

import numpy as np

from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.baselines import PID_PRESETS
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.metrics import MetricsError, is_bounded
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import simulate
from ptss_sim.plant import PlantError
from ptss_sim.closed_loop.study_runs import Condition
from ptss_sim.closed_loop.study_spec import (FACTORS, StudyError, code_digest, expand, load_study,
                                             run_inputs, run_key)

__all__ = ['CSV_COLUMNS', 'run_one', 'Progress', 'execute', 'with_removal', 'write_csv',
           'main']

CSV_COLUMNS = (
    'key', 'role', 'label', 'controller', 'preset', 'gains', 'scenario', 'duration',
    'set', 'sample', *FACTORS, 'delay', 'noise', 'seed',
    'eM', 'eF', 'rms', 'eF_true', 'removal_pct', 'saturated', 'diverged', 'error', 'wall_s')


def run_one(spec: dict[str, Any]) -> dict[str, Any]:
    """One batch run of a study, never raising for a run that fails.

    Parameters
    ----------
    spec : dict
        One run from ``study_spec.expand``: ``controller``, ``preset``, ``gains`` (field
        overrides), ``scenario``, ``duration`` (s), the plant factors of
        ``study_spec.FACTORS`` (multipliers of Table 1), ``delay`` (samples), ``noise``
        (N·m, torque-sensor σ), ``seed``.

    Returns
    -------
    dict
        ``eM``, ``eF``, ``rms`` of the measured torque error and ``eF_true`` of the
        noise-free one (N·m); ``saturated``: share of samples at the 10 V limit (0-1);
        ``diverged``: not bounded (``loading.metrics.is_bounded``); ``error``: why the
        run failed, '' if it did not (then the metrics are NaN); ``wall_s``: its wall
        time (s).
    """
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
                     seed=spec['seed'], delay_samples=spec['delay'], internals=False)
        m = r.metrics
        sat = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
        # As study_runs.run_job's "bounded": no saturation to speak of and no error beyond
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

    A task whose worker dies is rescheduled by dask; one that still fails after
    ``retries`` (or kills workers repeatedly: KilledWorker) is reported in the row's
    ``error`` and not cached, so the next invocation tries it again.

    Parameters
    ----------
    specs : list of dict
        The runs (``study_spec.expand``); identical inputs run once.
    cache : Path
        Directory of the cached rows, one JSON file per run key (created if missing).
    client : distributed.Client, optional
        Where the runs go; else to ``scheduler``, else to a new LocalCluster.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://HOST:8786``).
    workers : int, optional
        The LocalCluster's single-threaded worker processes (default: one per core).
    task : callable, optional
        What computes a row from a spec (default :func:`run_one`).
    progress : bool, optional
        Whether to draw a progress line on stderr.
    retries : int, optional
        Times dask reruns a task that failed.

    Returns
    -------
    rows : list of dict
        Per spec, in order: its ``key``, its inputs (``gains`` as JSON) and its outputs
        (:func:`run_one`).
    counts : dict
        ``cached``, ``ran``, ``failed``: how many rows came from each.
    """
    cache.mkdir(parents=True, exist_ok=True)
    digest = code_digest()
    keys = [run_key(run_inputs(s), digest) for s in specs]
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
    """``robustness_study STUDY.yaml --out DIR``: run a study, write ``study.csv`` and
    ``study.md`` with its figures.

    Parameters
    ----------
    argv : list of str, optional
        The command line after the program name (default: ``sys.argv[1:]``);
        ``--help`` lists the options.

    Returns
    -------
    int
        The exit status: 0, 1 if a run failed (its row says why), 2 for a study file
        that cannot be run.
    """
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
