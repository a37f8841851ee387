"""A robustness study's file, validated, and its runs: what is run, not how.

A study file (YAML) lists controllers (presets and gain overrides), scenarios and
their durations, plant factors on a grid and/or drawn Monte Carlo (uniform or normal,
each with its seed), delays, noise levels and noise seeds; ``load_study`` checks every
field before anything runs. ``expand`` makes every combination one *run* (a plain
JSON-able dict of its inputs), each plant condition with its open-loop reference, and
``run_key`` names a run's cached row by the hash of its inputs and of the source of
every module that decides its numbers (``code_digest``). The engine that runs them is
``robustness_study``; the report, ``study_report``.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
import hashlib
import itertools
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from ptss_aftc.errors import PtssError
from ptss_aftc.control.aftc_gains import PRESETS, AftcGains
from ptss_aftc.control.baselines import PID_PRESETS, PidGains
from ptss_aftc.control.registry import controller_names
from ptss_aftc.loading.scenarios import SCENARIOS, ScenarioError, get_scenario

__all__ = ['FACTORS', 'DISTRIBUTIONS', 'METRICS', 'AXES', 'RUN_VERSION', 'StudyError',
           'ControllerSpec', 'Study', 'load_study', 'code_digest', 'run_key', 'expand',
           'run_inputs']

FACTORS: tuple[str, ...] = ('Jm', 'Bm', 'Km', 'Ks', 'friction')
"""Plant factors a study may vary: multipliers of Table 1's Jm, Bm, Km, Ks and of the
friction torques Tc, Ts (study_runs.Condition)."""
DISTRIBUTIONS = ('uniform', 'normal')
METRICS = ('eF', 'eM', 'rms', 'removal_pct', 'eF_true', 'saturated')
AXES = FACTORS + ('delay', 'noise', 'seed')
# Modules whose source decides a run's numbers: their hash is part of every cache key.
_RESULT_MODULES = ('ptss_aftc/control/adrc.py', 'ptss_aftc/control/aftc.py',
                   'ptss_aftc/control/aftc_gains.py', 'ptss_aftc/control/aftc_kernel.py',
                   'ptss_aftc/control/aftc_layout.py', 'ptss_aftc/control/aftc_state.py',
                   'ptss_aftc/control/baselines.py', 'ptss_aftc/control/contract.py',
                   'ptss_aftc/control/control_input.py', 'ptss_aftc/control/dob.py',
                   'ptss_aftc/control/fuzzy.py',
                   'ptss_aftc/control/input_conflict.py',
                   'ptss_aftc/control/loop_delay.py', 'ptss_aftc/control/loop_parts.py',
                   'ptss_aftc/control/loss_of_control.py',
                   'ptss_aftc/control/lti.py',
                   'ptss_aftc/control/margins.py', 'ptss_aftc/control/registry.py',
                   'ptss_aftc/errors.py',
                   'ptss_aftc/jit.py', 'ptss_aftc/loading/metrics.py',
                   'ptss_aftc/loading/scenarios.py',
                   'ptss_aftc/params/controller_params.py', 'ptss_aftc/params/spec.py',
                   'ptss_sim/actuator.py', 'ptss_sim/batch.py',
                   'ptss_sim/closed_loop/study_runs.py', 'ptss_sim/loop_kernel.py', 'ptss_sim/plant.py',
                   'ptss_sim/plant_kernel.py')
# robustness_study.run_one's definition of a row: bump it when run_one changes what it
# computes (the report and the engine may change without invalidating the cache).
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


# ----------------------------------------------------------------------------- runs and their keys

def code_digest(root: Path | None = None) -> str:
    """Hash of the source of every module that decides a run's numbers, read under
    ``root`` (the repository; default: the one this module is in)."""
    root = root or Path(__file__).resolve().parents[2]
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


def run_inputs(spec: dict[str, Any]) -> dict[str, Any]:
    """The part of a spec that decides its numbers (labels and set names do not)."""
    return {k: spec[k] for k in ('controller', 'preset', 'gains', 'scenario', 'duration',
                                 *FACTORS, 'delay', 'noise', 'seed')}
