"""``lab_baselines``: the AFTC beside what a lab would pick instead, ROS-free.

The controllers of :data:`LAWS` (the retuned PID, the fuzzy PD, the AFTC default and
the two observer baselines, ADRC and DOB, with their registered presets) side by side
on three of the evidence sets; the paper's experiments are ``python -m ptss_sim.batch
--paper``, whose tables hold the same controllers.

* ``mismatch``: the extra-torque test on the nominal plant and over the mismatch set
  (``study_runs.MISMATCH_SET``) at three samples of delay, the presets' design delay.
* ``evidence``: the delay-and-noise cases, 0.2 N·m sensor noise, the metric on the
  noise-free torque, each delay-aware law given loop_delay = the actual delay.
* ``bandwidth``: the stepped-sine static loading (40 N·m, the acceptance grid) at no
  delay and three samples, loop_delay matched: double ten, -3 dB.
* ``friction``: the extra-torque test against the friction level, with the AFTC also
  without its Coulomb friction estimate (D7): what the observer baselines lack.

``python -m ptss_sim.closed_loop.lab_baselines {mismatch,evidence,bandwidth,friction,all}``
prints the tables as Markdown. Serial, deterministic (seeded noise).
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import math
import sys
import time
from typing import Callable, Sequence

import numpy as np

from ptss_aftc.control.adrc import ADRC_PRESETS
from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.contract import Controller
from ptss_aftc.control.dob import DOB_PRESETS
from ptss_aftc.control.registry import make_controller
from ptss_aftc.lab.bandwidth import bandwidth_report, stepped_sine_scenario
from ptss_aftc.lab.bandwidth_bag import DEFAULT_AMPLITUDE, DEFAULT_FREQUENCIES, response_from_run
from ptss_aftc.loading.metrics import OPEN_LOOP_EF, extra_torque_removed, is_bounded
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import emit, simulate
from ptss_sim.closed_loop.study_runs import MISMATCH_SET, NOMINAL, Condition

__all__ = ['LAWS', 'law_names', 'run_case', 'mismatch', 'evidence', 'FRICTION_FACTORS',
           'NO_FRICTION_ESTIMATE', 'friction', 'bandwidth', 'main']

LAWS: tuple[tuple[str, Callable[[int], Controller]], ...] = (
    ('PID (retuned)', lambda d: make_controller('pid')),
    ('fuzzy', lambda d: make_controller('fuzzy')),
    ('AFTC (default)', lambda d: make_controller(
        'aftc', replace(PRESETS['default'], loop_delay=d))),
    ('ADRC (default)', lambda d: make_controller(
        'adrc', replace(ADRC_PRESETS['default'], loop_delay=d))),
    ('DOB (default)', lambda d: make_controller(
        'dob', replace(DOB_PRESETS['default'], loop_delay=d))),
)
"""(label, controller for a loop of d samples of delay): the AFTC, ADRC and DOB take
loop_delay = d, the PID and the fuzzy PD have no such setting."""


def law_names() -> tuple[str, ...]:
    return tuple(label for label, _ in LAWS)


def _law(label: str) -> Callable[[int], Controller]:
    return dict(LAWS)[label]


def _f(x: float) -> str:
    return f'{x:.3f}' if math.isfinite(x) and abs(x) < 1e4 else 'diverged'


def run_case(label: str, scenario: str, *, delay: int = 0, condition: Condition = NOMINAL,
             duration: float | None = None, loop_delay: int | None = None) -> dict:
    """One run of law ``label`` (:data:`LAWS`): built for ``loop_delay`` (default: the
    actual ``delay``), on the plant ``condition``.

    Returns:
        ``eF``, ``eM`` of the noise-free torque error (N·m), ``saturated`` (share of
        samples at the 10 V limit) and ``bounded`` (``loading.metrics.is_bounded``).
    """
    sc = get_scenario(scenario)
    if duration is not None:
        sc = sc.with_duration(duration)
    ctl = _law(label)(delay if loop_delay is None else loop_delay)
    r = simulate(ctl, sc, plant_params=condition.params(), delay_samples=delay,
                 schedule=condition.schedule(), internals=False)
    m = r.metrics_true
    saturated = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
    return {'eF': m.eF, 'eM': m.eM, 'saturated': saturated,
            'bounded': is_bounded(m.eM, saturated)}


def _cell(row: dict) -> str:
    return _f(row['eF']) + ('' if row['bounded'] else ' (lost)')


def mismatch(duration: float = 20.0, delay: int = 3, laws: Sequence[str] | None = None,
             progress: Callable[[str], None] | None = None) -> str:
    """Extra-torque eF (N·m, noise-free torque) per plant condition and law, at ``delay``
    samples, the laws built for it; the last row the mean over the mismatch set."""
    laws = tuple(laws or law_names())
    conds = (NOMINAL,) + MISMATCH_SET
    res = {}
    for label in laws:
        for c in conds:
            if progress:
                progress(f'mismatch {label}, {c.label}')
            res[label, c.label] = run_case(label, 'extra_torque', delay=delay, condition=c,
                                           duration=duration)
    lines = ['| plant condition | ' + ' | '.join(laws) + ' |', '|---|' + '---|' * len(laws)]
    for c in conds:
        lines.append(f'| {c.label} | ' + ' | '.join(_cell(res[label, c.label]) for label in laws)
                     + ' |')
    means = [float(np.mean([res[label, c.label]['eF'] for c in MISMATCH_SET])) for label in laws]
    lines.append('| **mean over the mismatch set** | ' + ' | '.join(_f(m) for m in means) + ' |')
    return '\n'.join(lines) + '\n'


def evidence(duration: float = 20.0, delays: Sequence[int] = (0, 1, 2, 3, 4, 6),
             noise: float = 0.2, laws: Sequence[str] | None = None,
             progress: Callable[[str], None] | None = None) -> str:
    """The delay-and-noise cases: per actual delay, each law's extra-torque eF (N·m and the
    share removed against the nominal open loop) and, for delays up to 2, its 6 Hz
    static eF (% of 40 N·m); "(lost)" where the run did not stay bounded."""
    laws = tuple(laws or law_names())
    cond = Condition(f'noise {noise}', noise=noise)
    lines = ['| delay | test | ' + ' | '.join(laws) + ' |', '|---|---|' + '---|' * len(laws)]
    for d in delays:
        for sc in ('extra_torque', 'static_6hz'):
            if sc == 'static_6hz' and d > 2:
                continue
            cells = []
            for label in laws:
                if progress:
                    progress(f'evidence {label}, delay {d}, {sc}')
                row = run_case(label, sc, delay=d, condition=cond, duration=duration)
                if sc == 'extra_torque':
                    text = (f'{_f(row["eF"])} '
                            f'({extra_torque_removed(OPEN_LOOP_EF, row["eF"]):.1f} %)')
                else:
                    text = f'{_f(row["eF"])} ({100 * row["eF"] / 40.0:.2f} %)'
                cells.append(text + ('' if row['bounded'] else ' (lost)'))
            what = 'extra torque eF (removed)' if sc == 'extra_torque' else '6 Hz eF (% of 40)'
            lines.append(f'| {d} | {what} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


FRICTION_FACTORS: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0)
NO_FRICTION_ESTIMATE = 'AFTC, D7 off'


def _aftc_without_d7(d: int) -> Controller:
    return make_controller('aftc', replace(PRESETS['default'], loop_delay=d, friction_rate=0.0))


def friction(duration: float = 20.0, delay: int = 3, factors: Sequence[float] = FRICTION_FACTORS,
             progress: Callable[[str], None] | None = None) -> str:
    """Extra-torque eF (N·m, noise-free torque) against the friction (Tc and Ts times a
    factor, 0: none) at ``delay`` samples, for the AFTC, the AFTC without its Coulomb
    friction estimate (D7) and the observer baselines, each built for the delay."""
    laws = {'AFTC (default)': _law('AFTC (default)'), NO_FRICTION_ESTIMATE: _aftc_without_d7,
            'ADRC (default)': _law('ADRC (default)'), 'DOB (default)': _law('DOB (default)')}
    sc = get_scenario('extra_torque').with_duration(duration)
    lines = ['| friction × | ' + ' | '.join(laws) + ' |', '|---|' + '---|' * len(laws)]
    for k in factors:
        cond = Condition(f'friction ×{k:g}', friction=k)
        cells = []
        for label, make in laws.items():
            if progress:
                progress(f'friction ×{k:g}, {label}')
            r = simulate(make(delay), sc, plant_params=cond.params(), delay_samples=delay,
                         internals=False)
            cells.append(_f(r.metrics_true.eF))
        lines.append(f'| {k:g} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _hz(w: float | None) -> str:
    return '—' if w is None else f'{w / (2 * math.pi):.3g} Hz'


def bandwidth(delays: Sequence[int] = (0, 3), laws: Sequence[str] | None = None,
              progress: Callable[[str], None] | None = None) -> str:
    """Double-ten and -3 dB bandwidth (Hz) of Tl/xd per law and delay, from the
    acceptance study's stepped sine (``bandwidth_bag.DEFAULT_FREQUENCIES``, 40 N·m,
    crossings interpolated between its steps)."""
    laws = tuple(laws or law_names())
    scenario = stepped_sine_scenario(DEFAULT_AMPLITUDE, DEFAULT_FREQUENCIES)
    lines = ['| law | ' + ' | '.join(f'delay {d}: double ten, −3 dB' for d in delays) + ' |',
             '|---|' + '---|' * len(delays)]
    for label in laws:
        cells = []
        for d in delays:
            if progress:
                progress(f'bandwidth {label}, delay {d}')
            run = simulate(_law(label)(d), scenario, delay_samples=d, internals=False)
            rep = bandwidth_report(response_from_run(run.t, run.xd, run.torque,
                                                     scenario.reference))
            ten = (_hz(rep.double_ten) if rep.double_ten is not None else
                   'fails at the lowest step' if not rep.passes()[0] else 'above the top')
            cells.append(f'{ten}, {_hz(rep.minus_3db)}')
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """``python -m ptss_sim.closed_loop.lab_baselines
    {mismatch,evidence,bandwidth,friction,all} [--duration S] [--output FILE]``: the tables as Markdown on stdout (exit 0)."""
    parser = argparse.ArgumentParser(prog='lab_baselines', description=__doc__.split('\n')[0])
    parser.add_argument('table', choices=('mismatch', 'evidence', 'bandwidth', 'friction', 'all'))
    parser.add_argument('--duration', type=float, default=20.0,
                        help='s per mismatch and evidence run (default %(default)s)')
    parser.add_argument('--output', help='also write the Markdown here')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()

    def say(s: str) -> None:
        print(f'  {s}', file=sys.stderr)
    cmd = 'python -m ptss_sim.closed_loop.lab_baselines'
    parts = []
    if args.table in ('mismatch', 'all'):
        parts += [f'### Extra torque over the mismatch set, delay 3, {args.duration:g} s runs '
                  f'(`{cmd} mismatch`)', '', mismatch(args.duration, progress=say)]
    if args.table in ('evidence', 'all'):
        parts += [f'### Delay and 0.2 N·m noise, {args.duration:g} s runs, loop_delay = delay '
                  f'(`{cmd} evidence`)', '', evidence(args.duration, progress=say)]
    if args.table in ('bandwidth', 'all'):
        parts += [f'### Static loading bandwidth, 40 N·m stepped sine (`{cmd} bandwidth`)', '',
                  bandwidth(progress=say)]
    if args.table in ('friction', 'all'):
        parts += [f'### Extra torque against friction, delay 3, {args.duration:g} s runs '
                  f'(`{cmd} friction`)', '', friction(args.duration, progress=say)]
    emit('\n'.join(parts), args.output, t0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
