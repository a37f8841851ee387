"""``pid_tuning``: the PID retuned for each loop delay, by a stated search on the nominal plant.

The registry's ``retuned`` PID preset is one set of gains, found for the lockstep loop;
with two or more samples of sample-to-voltage delay it loses control. A loop of ``d``
samples gets gains searched for ``d``, by the same rules as the ADRC and DOB baselines
(``tune_baselines``): the objective J on the two tuning signals at ``d`` samples, and
feasible only if control is kept in every loop of ``tune_baselines.checks(d)`` (lockstep,
``d + 1`` samples, Km +10 dB at ``d``).

The search (:func:`search`): J on every point of :data:`GRID` (kp × ki × kd, the
derivative filter at the retuned preset's 500 Hz); the feasible point of lowest J
starts a coordinate search that moves each gain by the factors of
``tune_baselines.STEPS`` (kd also to 0), a move kept when it lowers J and stays
feasible, until a pass changes nothing or after ``tune_baselines.PASSES``.
:data:`PID_FOR_DELAY` holds its result per delay;
``python -m ptss_sim.closed_loop.pid_tuning [DELAY ...]`` runs it again and prints the
result as Markdown. Serial, ROS-free.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import itertools
import math
import sys
import time
from typing import Callable, Sequence

from ptss_aftc.control.baselines import PID_PRESETS, PidGains

from ptss_sim.batch import emit
from ptss_sim.closed_loop.tune_baselines import PASSES, STEPS, feasible, objective

__all__ = ['GRID', 'PID_FOR_DELAY', 'pid_for_delay', 'search', 'main']

GRID: dict[str, tuple[float, ...]] = {
    'kp': (0.025, 0.05, 0.1, 0.15, 0.2),
    'ki': (2.5, 5.0, 10.0, 20.0),
    'kd': (0.0, 5e-5, 1e-4, 2e-4),
}
"""The grid of the search (V/N·m, V/(N·m·s), V·s/N·m): around the retuned preset."""

_START = PID_PRESETS['retuned']

PID_FOR_DELAY: dict[int, PidGains] = {
    0: replace(_START, kp=0.28, ki=56.0, kd=5.6e-4),
    1: replace(_START, kp=0.07, ki=20.0, kd=2e-4),
    2: replace(_START, kp=0.035, ki=10.0, kd=1.4e-4),
    3: replace(_START, kp=0.025, ki=5.0, kd=1e-4),
}
"""The result of :func:`search` per loop delay (samples)."""


def pid_for_delay(delay: int) -> PidGains:
    """The PID gains searched for a loop of ``delay`` samples (:data:`PID_FOR_DELAY`).

    Raises:
        ValueError: no search result for that delay.
    """
    if delay not in PID_FOR_DELAY:
        raise ValueError(f'no PID tuned for a delay of {delay!r} samples; tuned: '
                         f'{sorted(PID_FOR_DELAY)}')
    return PID_FOR_DELAY[delay]


def _moves(key: str, v: float) -> tuple[float, ...]:
    if key == 'kd':
        return (5e-5,) if v == 0.0 else tuple(v * f for f in STEPS) + (0.0,)
    return tuple(v * f for f in STEPS)


def search(delay: int, progress: Callable[[str], None] | None = None
           ) -> tuple[PidGains, float, int]:
    """The search of the module docstring for ``delay`` samples.

    Returns:
        The best gains, their J and the number of candidates tried.

    Raises:
        RuntimeError: no grid point keeps control in every check.
    """
    def say(text: str) -> None:
        if progress:
            progress(f'delay {delay}: {text}')

    scored = []
    for kp, ki, kd in itertools.product(*GRID.values()):
        g = replace(_START, kp=kp, ki=ki, kd=kd)
        scored.append((objective('pid', g, delay), g))
        say(f'grid kp {kp:g} ki {ki:g} kd {kd:g}: J {scored[-1][0]:.4f}')
    best = None
    for J, g in sorted(scored, key=lambda item: item[0]):
        if not math.isfinite(J):
            break
        if not feasible('pid', g, delay):
            best = (g, J)
            break
    if best is None:
        raise RuntimeError(f'no PID grid point keeps control in every check at delay {delay}')
    seen = {g for _, g in scored}
    for _ in range(PASSES):
        moved = False
        for key in ('kp', 'ki', 'kd'):
            for value in _moves(key, getattr(best[0], key)):
                g = replace(best[0], **{key: value})
                if g in seen:
                    continue
                seen.add(g)
                J = objective('pid', g, delay)
                ok = J < best[1] and not feasible('pid', g, delay)
                say(f'{key} {value:.4g}: J {J:.4f}{" kept" if ok else ""}')
                if ok:
                    best, moved = (g, J), True
        if not moved:
            break
    return best[0], best[1], len(seen)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ptss_sim.closed_loop.pid_tuning [DELAY ...] [--output FILE]``: the
    search per delay (default 0-3) as a Markdown table on stdout (exit 0)."""
    parser = argparse.ArgumentParser(prog='pid_tuning', description=__doc__.split('\n')[0])
    parser.add_argument('delays', nargs='*', type=int, default=[0, 1, 2, 3])
    parser.add_argument('--output', help='also write the Markdown here')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    lines = ['| delay (samples) | kp (V/N·m) | ki (V/(N·m·s)) | kd (V·s/N·m) | J | candidates |',
             '|---|---|---|---|---|---|']
    for d in args.delays:
        g, J, n = search(d, lambda s: print(f'  {s}', file=sys.stderr))
        lines.append(f'| {d} | {g.kp:.4g} | {g.ki:.4g} | {g.kd:.4g} | {J:.4f} | {n} |')
    emit('\n'.join(lines) + '\n', args.output, t0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
