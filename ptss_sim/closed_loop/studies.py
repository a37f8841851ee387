"""Long-run evidence for the AFTC in a loop with delay and noise (ROS-free).

Four studies, each a Markdown table from fresh batch runs (``python -m ptss_sim.closed_loop.studies``):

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

Runs go to a process pool (one worker per core); each is deterministic (seeded).
"""
from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
import math
import multiprocessing
import os
import sys
import time
from typing import Any, Callable

import numpy as np

from ptss_aftc.control.aftc_gains import PRESETS, AftcGains
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.loading.metrics import OPEN_LOOP_EF, extra_torque_removed, is_bounded
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import emit, simulate
from ptss_sim.plant import FrictionParams, PlantParams

ADAPTIVE_STATE = ('lambda1_hat', 'lambda2_hat', 'Tc_hat', 'Jm_hat', 'Bm_hat', 'kappa_hat')


@dataclass(frozen=True)
class Condition:
    """A plant condition: factors on the nominal plant, noise, and an optional ramp
    (Km and friction factors reached linearly between ramp[0] and ramp[1] s)."""

    label: str
    Jm: float = 1.0
    Bm: float = 1.0
    Km: float = 1.0
    Ks: float = 1.0
    friction: float = 1.0
    noise: float = 0.0
    ramp: tuple[float, float] | None = None
    ramp_Km: float = 1.0
    ramp_friction: float = 1.0

    def params(self, Km_f: float = 1.0, fr_f: float = 1.0) -> PlantParams:
        p, f = PlantParams(), FrictionParams()
        fr = self.friction * fr_f
        return replace(p, Jm=p.Jm * self.Jm, Bm=p.Bm * self.Bm, Km=p.Km * self.Km * Km_f,
                       Ks=p.Ks * self.Ks, torque_noise_std=self.noise,
                       friction=replace(f, Tc=f.Tc * fr, Ts=f.Ts * fr))

    def schedule(self) -> Callable[[float], PlantParams] | None:
        if self.ramp is None:
            return None
        t0, t1 = self.ramp
        cache: dict[float, PlantParams] = {}

        def at(t: float) -> PlantParams:
            s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
            s = round(s, 3)  # 1000 distinct plants over the ramp
            if s not in cache:
                cache[s] = self.params(1.0 + s * (self.ramp_Km - 1.0),
                                       1.0 + s * (self.ramp_friction - 1.0))
            return cache[s]
        return at


NOMINAL = Condition('nominal')
MISMATCH_SET: tuple[Condition, ...] = (
    Condition('Jm ×0.6', Jm=0.6), Condition('Jm ×1.5', Jm=1.5),
    Condition('Bm ×0.6', Bm=0.6), Condition('Bm ×1.5', Bm=1.5),
    Condition('Km ×0.8', Km=0.8), Condition('Km ×1.2', Km=1.2),
    Condition('Ks ×0.85', Ks=0.85), Condition('Ks ×1.15', Ks=1.15),
    Condition('friction ×0.5', friction=0.5), Condition('friction ×2', friction=2.0),
    Condition('heating: Km −20 %, friction ×1.5 over 10 s', ramp=(10.0, 20.0),
              ramp_Km=0.8, ramp_friction=1.5),
    Condition('noise 0.2 N·m', noise=0.2), Condition('noise 0.5 N·m', noise=0.5),
)


class Frozen:
    """An AFTC whose adaptive estimates are held at given values (adapt off)."""

    name = 'aftc'

    def __init__(self, gains: AftcGains, values: dict[str, float]):
        self.inner = AftcController(gains, adapt=False)
        self.values = values

    def reset(self) -> None:
        self.inner.reset()
        for k, v in self.values.items():
            setattr(self.inner.state, k, v)

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    def step(self, inp, dt):
        return self.inner.step(inp, dt)


GAP_RATE = 2000.0  # Hz, the batch runs' rate: a gap's onset (s) as a tick index


class Stalled:
    """A controller that does not run for ``periods`` ticks from tick ``first``: its
    last voltage is held, and the samples of those ticks never reach it."""

    def __init__(self, inner, first: int, periods: int) -> None:
        self.inner, self.first, self.periods = inner, first, periods
        self.name = inner.name
        self._k, self._u = 0, 0.0

    def reset(self) -> None:
        self.inner.reset()
        self._k, self._u = 0, 0.0

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    def step(self, inp, dt):
        k, self._k = self._k, self._k + 1
        if not self.first <= k < self.first + self.periods:
            self._u = self.inner.step(inp, dt)
        return self._u


@dataclass(frozen=True)
class Job:
    """One batch run: what to build and where to run it."""

    gains: AftcGains
    scenario: str
    duration: float
    condition: Condition = NOMINAL
    delay: int = 0
    frozen: tuple[tuple[str, float], ...] | None = None
    adapt: bool = True
    seed: int = 0
    gap: tuple[float, int] | None = None  # (s, periods): the controller stalls then


def run_job(job: Job) -> dict[str, Any]:
    """eF, eM of the noise-free torque, saturation share, final adaptive state."""
    if job.frozen is not None:
        ctl = Frozen(job.gains, dict(job.frozen))
    else:
        ctl = AftcController(job.gains, adapt=job.adapt)
    sc = get_scenario(job.scenario).with_duration(job.duration)
    if job.gap is not None:
        ctl = Stalled(ctl, int(round(job.gap[0] * GAP_RATE)), job.gap[1])
    r = simulate(ctl, sc, plant_params=job.condition.params(), seed=job.seed,
                 delay_samples=job.delay, schedule=job.condition.schedule())
    m = r.metrics_true
    state = {k: float(r.internals[k][-1]) for k in ADAPTIVE_STATE if k in r.internals}
    saturated = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
    row = {'eF': m.eF, 'eM': m.eM, 'rms': m.rms, 'bounded': is_bounded(m.eM, saturated),
           'saturated': saturated, 'state': state}
    if job.gap is not None:
        near = (r.t >= job.gap[0] - 0.1) & (r.t <= job.gap[0] + 0.5)
        row['gap_max'] = float(np.max(np.abs(r.torque_true - r.xd)[near]))
    return row


def run_all(jobs: list[Job], workers: int | None = None) -> list[dict[str, Any]]:
    """Every job's row, in job order, on ``workers`` processes (default: one per core).

    The workers are spawned, not forked: a child forked from a process that has used
    rclpy (a test session, a node) inherits its DDS objects and can deadlock when its
    garbage collector finalizes them.
    """
    workers = workers or os.cpu_count() or 1
    if workers <= 1 or len(jobs) == 1:
        return [run_job(j) for j in jobs]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
        return list(pool.map(run_job, jobs))


def _f(x: float) -> str:
    return f'{x:.3f}' if math.isfinite(x) and abs(x) < 1e4 else 'diverged'


def _removed(ef: float) -> str:
    return f'{extra_torque_removed(OPEN_LOOP_EF, ef):.1f} %'


def evidence(duration: float = 120.0, delays=(0, 1, 2, 3, 4, 6), noise: float = 0.2,
             workers: int | None = None) -> str:
    """The evidence table: delays × (loop_delay = d, loop_delay = d - 1), eF of the
    noise-free torque (N·m) on the extra-torque and 6 Hz static tests."""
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
    """The adaptive-vs-frozen table; also returns (mean eF reduction over the mismatch
    set, change on the nominal plant), both in %."""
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
    ('D7 friction estimate off', lambda g: replace(g, friction_rate=0.0), True),
    ('λ̂1, λ̂2 frozen (T̂c, D8 adaptive)', lambda g: replace(g, Gamma1=0.0, Gamma2=0.0), True),
    ('everything frozen (adapt off)', None, False),
    ('‖ξ‖² held at 1', lambda g: replace(g, fuzzy_basis=False), True),
    ('D8 learned model off', lambda g: replace(g, adapt_rate_Jm=0.0, adapt_rate_Bm=0.0,
                                                adapt_rate_Km=0.0), True),
)


def ablation(duration: float = 30.0, delay: int = 3, workers: int | None = None) -> str:
    """The ablation table: each part of the law off alone, eF (N·m) on the nominal plant
    and its mean over the mismatch set."""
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
    """The gap table: the largest |e| (true torque, N·m) from 0.1 s before to 0.5 s
    after one stall of n periods of the default AFTC, at two points of the extra-torque
    cycle, with ``delay`` samples of loop delay (the shipped gains)."""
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='aftc_studies', description=__doc__.split('\n')[0])
    parser.add_argument('study', choices=('evidence', 'adaptation', 'ablation', 'gaps', 'all'))
    parser.add_argument('--duration', type=float, default=None, help='s per run')
    parser.add_argument('--delay', type=int, default=None,
                        help='samples (adaptation, ablation: default 3; gaps: default 2)')
    parser.add_argument('--workers', type=int, default=None)
    parser.add_argument('--output', help='also write the Markdown here')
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
    emit('\n'.join(parts), args.output, t0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
