"""Long-run evidence for the AFTC in a loop with delay and noise (ROS-free).

Five studies, each a Markdown table from fresh batch runs (``python -m ptss_sim.closed_loop.studies``):

* ``evidence``: 120 s runs with 0.2 N·m torque-sensor noise, the metric on the
  noise-free torque, at 0-6 samples of delay, with ``loop_delay`` equal to the delay
  and one sample short of it (the actual delay one more than designed for).
* ``adaptation``: the adaptive default against the same controller with every
  adaptive estimate frozen at its best constant value, on the plant mismatches an
  adaptive law exists for (inertia, damping, torque constant, stiffness, friction, a
  motor heating up during the run, noise).
* ``ablation``: one part of the law switched off at a time, on the nominal plant and
  over the mismatch set.
* ``gaps``: one scheduling gap of the controller (no tick for n periods, the plant
  holding its last voltage, as the simulator does) in the extra-torque test: the
  error it leaves, against n.
* ``friction``: the extra-torque test over a family of friction curves, D12's fuzzy
  approximator against D7's single level (:mod:`ptss_sim.closed_loop.friction_study`),
  and a figure of the learned curve against the plant's.

Runs go to a process pool (one worker per core; :mod:`ptss_sim.closed_loop.study_runs`);
each is deterministic (seeded).
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import math
import os
import sys
import time
from typing import Callable, Sequence

import numpy as np

from ptss_aftc.control.aftc_gains import PRESETS, AftcGains
from ptss_aftc.loading.metrics import OPEN_LOOP_EF, extra_torque_removed

from ptss_sim.batch import emit
from ptss_sim.closed_loop import friction_study
from ptss_sim.closed_loop.study_runs import MISMATCH_SET, NOMINAL, Condition, Job, run_all, run_job

__all__ = ['evidence', 'adaptation', 'ABLATIONS', 'ablation', 'GAP_ONSETS', 'GAP_PERIODS',
           'gaps', 'main']


def _f(x: float) -> str:
    return f'{x:.3f}' if math.isfinite(x) and abs(x) < 1e4 else 'diverged'


def _removed(ef: float) -> str:
    return f'{extra_torque_removed(OPEN_LOOP_EF, ef):.1f} %'


def evidence(duration: float = 120.0, delays: Sequence[int] = (0, 1, 2, 3, 4, 6),
             noise: float = 0.2, workers: int | None = None) -> str:
    """The evidence table: delays × (loop_delay = d, loop_delay = d - 1), eF of the
    noise-free torque on the extra-torque and 6 Hz static tests (the latter for d <= 2).

    Parameters
    ----------
    duration : float, optional
        Length of each run (s).
    delays : sequence of int, optional
        Actual loop delays d (samples between a sample and its voltage, >= 0).
    noise : float, optional
        Torque-sensor noise σ (N·m).
    workers : int, optional
        Processes to run on (default: one per core).

    Returns
    -------
    str
        A Markdown table, a row per (d, loop_delay): eF (N·m), the extra torque
        removed (%), the static eF (N·m and % of its 40 N·m amplitude), bounded,
        saturated (% of samples).
    """
    base = PRESETS['default']
    cond = Condition(f'noise {noise}', noise=noise)
    jobs, keys = [], []
    for d in delays:
        for designed in (d, d - 1):
            if designed < 0:
                continue
            g = replace(base, loop_delay=designed)
            for sc in ('extra_torque', 'static_6hz'):
                if sc == 'static_6hz' and d > 2:
                    continue
                jobs.append(Job(g, sc, duration, cond, delay=d))
                keys.append((d, designed, sc))
    res = dict(zip(keys, run_all(jobs, workers)))
    lines = ['| actual delay | loop_delay | extra torque eF | removed | static 6 Hz eF (% of 40 N·m) '
             '| bounded | saturated |', '|---|---|---|---|---|---|---|']
    for d in delays:
        for designed in (d, d - 1):
            if designed < 0:
                continue
            et = res[(d, designed, 'extra_torque')]
            st = res.get((d, designed, 'static_6hz'))
            st_cell = f'{_f(st["eF"])} ({100 * st["eF"] / 40:.2f} %)' if st else '—'
            bounded = et['bounded'] and (st is None or st['bounded'])
            sat = max(et['saturated'], st['saturated'] if st else 0.0)
            lines.append(f'| {d} | {designed} | {_f(et["eF"])} | {_removed(et["eF"])} | {st_cell} '
                         f'| {"yes" if bounded else "NO"} | {100 * sat:.2f} % |')
    return '\n'.join(lines) + '\n'


def _frozen_best(gains: AftcGains, duration: float, delay: int, workers) -> tuple[dict, str]:
    """The adaptive estimates' best constants on the nominal plant: the adaptive run's
    final values, and λ̂1, λ̂2 scaled by 0.5, 1, 2 around them; the lowest eF wins."""
    ref = run_job(Job(gains, 'extra_torque', duration, NOMINAL, delay=delay))
    base = ref['state']
    candidates = []
    for s1 in (0.5, 1.0, 2.0):
        for s2 in (0.5, 1.0, 2.0):
            v = dict(base, lambda1_hat=base['lambda1_hat'] * s1, lambda2_hat=base['lambda2_hat'] * s2)
            candidates.append(v)
    out = run_all([Job(gains, 'extra_torque', duration, NOMINAL, delay=delay,
                       frozen=tuple(sorted(v.items()))) for v in candidates], workers)
    i = int(np.argmin([o['eF'] for o in out]))
    best = candidates[i]
    text = ', '.join(f'{k} = {v:.4g}' for k, v in best.items())
    return best, text


def adaptation(duration: float = 30.0, delay: int = 3, workers: int | None = None,
               gains: AftcGains | None = None) -> tuple[str, float, float]:
    """The adaptive-vs-frozen table: the AFTC against itself with every adaptive
    estimate frozen at its best constant on the nominal plant, extra-torque test, on
    the nominal plant and over the mismatch set (``study_runs.MISMATCH_SET``).

    Parameters
    ----------
    duration : float, optional
        Length of each run (s).
    delay : int, optional
        Loop delay (samples), also the gains' ``loop_delay``.
    workers : int, optional
        Processes to run on (default: one per core).
    gains : AftcGains, optional
        The AFTC's gains (default: the ``default`` preset).

    Returns
    -------
    table : str
        A Markdown table of eF (N·m) adaptive and frozen per plant condition.
    reduction : float
        Mean eF over the mismatch set, adaptive below frozen (%).
    nominal : float
        Change of eF adaptive against frozen on the nominal plant (%, negative: lower).
    """
    g = gains or PRESETS['default']
    g = replace(g, loop_delay=delay)
    best, text = _frozen_best(g, duration, delay, workers)
    frozen = tuple(sorted(best.items()))
    conds = (NOMINAL,) + MISMATCH_SET
    jobs = [Job(g, 'extra_torque', duration, c, delay=delay) for c in conds]
    jobs += [Job(g, 'extra_torque', duration, c, delay=delay, frozen=frozen) for c in conds]
    res = run_all(jobs, workers)
    ad, fr = res[:len(conds)], res[len(conds):]
    lines = [f'Frozen at: {text} (the best of a search on the nominal plant).', '',
             '| plant condition | adaptive eF | frozen eF | adaptive vs frozen |', '|---|---|---|---|']
    ratios = []
    for c, a, f in zip(conds, ad, fr):
        change = 100.0 * (a['eF'] - f['eF']) / f['eF']
        if c is not NOMINAL:
            ratios.append(a['eF'] / f['eF'])
        lines.append(f'| {c.label} | {_f(a["eF"])} | {_f(f["eF"])} | {change:+.1f} % |')
    mean_ad = float(np.mean([a['eF'] for a in ad[1:]]))
    mean_fr = float(np.mean([f['eF'] for f in fr[1:]]))
    reduction = 100.0 * (1.0 - mean_ad / mean_fr)
    nominal = 100.0 * (ad[0]['eF'] - fr[0]['eF']) / fr[0]['eF']
    lines.append(f'| **mean over the mismatch set** | {mean_ad:.3f} | {mean_fr:.3f} | '
                 f'{-reduction:+.1f} % |')
    return '\n'.join(lines) + '\n', reduction, nominal


ABLATIONS: tuple[tuple[str, Callable[[AftcGains], AftcGains] | None, bool], ...] = (
    ('full default', None, True),
    ('no velocity synchronization μ2 (Eq. 28)', lambda g: replace(g, velocity_sync=False), True),
    ('D4 feed-forward off', lambda g: replace(g, feedforward=False), True),
    ('D6 observer off (open-loop Ga)', lambda g: replace(g, observer_bandwidth=0.0), True),
    ('D7 friction estimate off (D12 with it)', lambda g: replace(g, friction_rate=0.0), True),
    ('D12 fuzzy friction off (D7 level)', lambda g: replace(g, fuzzy_friction_rules=0), True),
    ('λ̂1, λ̂2 frozen (T̂c, D8 adaptive)', lambda g: replace(g, Gamma1=0.0, Gamma2=0.0), True),
    ('everything frozen (adapt off)', None, False),
    ('‖ξ‖² held at 1', lambda g: replace(g, fuzzy_basis=False), True),
    ('D8 learned model off', lambda g: replace(g, adapt_rate_Jm=0.0, adapt_rate_Bm=0.0,
                                                adapt_rate_Km=0.0), True),
)


def ablation(duration: float = 30.0, delay: int = 3, workers: int | None = None) -> str:
    """The ablation table: each part of the law off alone (:data:`ABLATIONS`), default
    preset, extra-torque test.

    Parameters
    ----------
    duration : float, optional
        Length of each run (s).
    delay : int, optional
        Loop delay (samples), also the gains' ``loop_delay``.
    workers : int, optional
        Processes to run on (default: one per core).

    Returns
    -------
    str
        A Markdown table: eF (N·m) on the nominal plant and its mean over the mismatch
        set, each also as a multiple of the full law's.
    """
    base = replace(PRESETS['default'], loop_delay=delay)
    conds = (NOMINAL,) + MISMATCH_SET
    jobs = []
    for _, change, adapt in ABLATIONS:
        g = change(base) if change else base
        jobs += [Job(g, 'extra_torque', duration, c, delay=delay, adapt=adapt) for c in conds]
    res = run_all(jobs, workers)
    n = len(conds)
    full_nom = res[0]['eF']
    full_mis = float(np.mean([r['eF'] for r in res[1:n]]))
    lines = ['| part switched off | nominal eF | × full | mean eF over the mismatch set | × full |',
             '|---|---|---|---|---|']
    for i, (label, _, _) in enumerate(ABLATIONS):
        chunk = res[i * n:(i + 1) * n]
        nom = chunk[0]['eF']
        mis = float(np.mean([r['eF'] for r in chunk[1:]]))
        lines.append(f'| {label} | {_f(nom)} | {nom / full_nom:.2f} | {_f(mis)} | {mis / full_mis:.2f} |')
    return '\n'.join(lines) + '\n'


GAP_ONSETS = ((5.0, 'θd crossing 0, the actuator at its fastest'),
              (5.0625, 'θd at its peak, the actuator at rest'))
GAP_PERIODS = (0, 1, 2, 4, 9, 20)


def gaps(duration: float = 10.0, delay: int = 2, workers: int | None = None) -> str:
    """The gap table: the largest |e| of the true torque from 0.1 s before to 0.5 s
    after one stall of n periods (:data:`GAP_PERIODS`) of the default AFTC, at two
    points of the extra-torque cycle (:data:`GAP_ONSETS`), with the shipped gains.

    Parameters
    ----------
    duration : float, optional
        Length of each run (s); the stalls start about 5 s in.
    delay : int, optional
        Actual loop delay (samples); the gains keep their own ``loop_delay``.
    workers : int, optional
        Processes to run on (default: one per core).

    Returns
    -------
    str
        A Markdown table, a row per onset, a column per stall length: |e| (N·m).
    """
    g = PRESETS['default']  # the shipped gains (loop_delay 3)
    jobs = [Job(g, 'extra_torque', duration, delay=delay, gap=(at, n))
            for at, _ in GAP_ONSETS for n in GAP_PERIODS]
    res = run_all(jobs, workers)
    lines = ['| stall at | ' + ' | '.join(f'{n} T' for n in GAP_PERIODS) + ' |',
             '|---|' + '---|' * len(GAP_PERIODS)]
    for i, (at, what) in enumerate(GAP_ONSETS):
        chunk = res[i * len(GAP_PERIODS):(i + 1) * len(GAP_PERIODS)]
        lines.append(f'| {at:g} s ({what}) | ' + ' | '.join(_f(r['gap_max']) for r in chunk)
                     + ' |')
    return '\n'.join(lines) + '\n'


def _link(path: str, output: str | None) -> str:
    """``path`` relative to the directory of ``output`` (the Markdown that links it)."""
    return os.path.relpath(path, os.path.dirname(os.path.abspath(output))) if output else path


def main(argv: list[str] | None = None) -> int:
    """``python -m ptss_sim.closed_loop.studies {evidence,adaptation,ablation,gaps,all}``.

    Parameters
    ----------
    argv : list of str, optional
        The command line after the program name (default: ``sys.argv[1:]``); ``--help``
        lists the options (``--duration`` s, ``--delay`` samples, ``--workers``,
        ``--output`` path).

    Returns
    -------
    int
        The exit status, 0; the tables go to stdout and to ``--output`` if given.
    """
    parser = argparse.ArgumentParser(prog='aftc_studies', description=__doc__.split('\n')[0])
    parser.add_argument('study', choices=('evidence', 'adaptation', 'ablation', 'gaps', 'friction',
                                          'all'))
    parser.add_argument('--duration', type=float, default=None, help='s per run')
    parser.add_argument('--delay', type=int, default=None,
                        help='samples (adaptation, ablation: default 3; gaps: default 2)')
    parser.add_argument('--workers', type=int, default=None)
    parser.add_argument('--output', help='also write the Markdown here')
    parser.add_argument('--figure', default='docs/img/friction_learned.png',
                        help='friction: the learned-curve figure (PNG)')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    parts = []
    if args.study in ('evidence', 'all'):
        parts += ['### Delay and noise, 120 s runs (python -m ptss_sim.closed_loop.studies evidence)', '',
                  evidence(args.duration or 120.0, workers=args.workers)]
    if args.study in ('adaptation', 'all'):
        delay = 3 if args.delay is None else args.delay
        text, red, nom = adaptation(args.duration or 30.0, delay, args.workers)
        parts += [f'### Adaptive vs frozen, extra torque, delay {delay} '
                  f'(python -m ptss_sim.closed_loop.studies adaptation)', '', text,
                  f'Mean eF over the mismatch set: {red:.1f} % lower adaptive than frozen; '
                  f'nominal: {nom:+.1f} %.', '']
    if args.study in ('ablation', 'all'):
        delay = 3 if args.delay is None else args.delay
        parts += [f'### Ablation, extra torque, delay {delay} (python -m ptss_sim.closed_loop.studies ablation)',
                  '', ablation(args.duration or 30.0, delay, args.workers)]
    if args.study in ('gaps', 'all'):
        delay = 2 if args.delay is None else args.delay
        parts += [f'### One stall of the controller, extra torque, delay {delay}: largest |e| '
                  'around it (N·m; python -m ptss_sim.closed_loop.studies gaps)', '',
                  gaps(args.duration or 10.0, delay, args.workers)]
    if args.study in ('friction', 'all'):
        delay = 2 if args.delay is None else args.delay
        st = friction_study.friction_study(args.duration or 60.0, delay, workers=args.workers)
        friction_study.figure(st, args.figure)
        parts += [f'### Friction family, extra torque, delay {delay}, noise 0.2 N·m, '
                  f'{st["duration"]:g} s (python -m ptss_sim.closed_loop.studies friction)', '',
                  friction_study.table(st), f'![learned friction]({_link(args.figure, args.output)})',
                  '']
    emit('\n'.join(parts), args.output, t0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
