"""``tune_baselines``: the stated search that gives the ADRC and DOB baselines their presets.

Everything runs on the nominal plant (Table 1, the calibrated friction, the simulated
5th-order actuator, no noise) and on tuning signals that are none of the paper's tests
nor the bandwidth sweep:

* ``static``: shaft fixed, xd = 30 sin(2π·3 t) + 10 sin(2π·11 t) N·m (two tones,
  Schroeder phases);
* ``motion``: θd = 0.06 sin(2π·2.5 t) + 0.015 sin(2π·7 t) rad, xd = 0.

Each run lasts :data:`DURATION` s. The objective of a candidate is

    J = RMS(e)/RMS(xd) on ``static`` + RMS(e)/RMS(e of the open loop) on ``motion``,

the noise-free torque error over the last second (1 for no control on either signal),
at :data:`DESIGN_DELAY` samples of delay (the AFTC default's loop_delay). A candidate
counts only if it keeps control (:func:`keeps_control`) on both signals in each of
the :data:`CHECKS`: in the lockstep loop (no delay), with one sample more delay, and
with the motor's torque constant 10 dB above the identified value at the design
delay: the margins the AFTC's gain box (D2) keeps.

The search (:data:`SEARCHES`, :func:`search`): for the ADRC a grid over (omega_o,
omega_c, b0_scale), checked in order of J, whose first feasible point starts the
coordinate search; for the DOB a stated conservative start. Then each gain in turn is
moved by the factors :data:`STEPS` (b0_scale by 0.7 and 1.4; a gain that may be 0 also
to 0, or from 0 to a first value; loop_delay by one sample), a move kept when it
lowers J and stays feasible, until a pass changes nothing or after :data:`PASSES`.

``python -m ptss_sim.closed_loop.tune_baselines {adrc,dob,all}`` prints the search and
its result as Markdown; the registry's ``default`` presets hold that result. Serial,
ROS-free.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace
import itertools
import math
import sys
import time
from typing import Any, Callable

import numpy as np

from ptss_aftc.control.adrc import AdrcGains
from ptss_aftc.control.dob import DobGains
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import MultiSine, Scenario

from ptss_sim.batch import emit, simulate
from ptss_sim.plant import PlantParams

__all__ = ['DURATION', 'DESIGN_DELAY', 'GAIN_MARGIN_DB', 'TUNING_SCENARIOS', 'Check', 'checks', 'CHECKS', 'keeps_control',
           'objective', 'feasible', 'Trial', 'STEPS', 'PASSES', 'Search', 'SEARCHES', 'search',
           'main']

DURATION = 3.0  # s per tuning run: the metrics take the last second
DESIGN_DELAY = 3  # samples: the AFTC default's loop_delay, the real-time loop's latency
GAIN_MARGIN_DB = 10.0  # the AFTC default's gain_margin_db (D2)

TUNING_SCENARIOS: dict[str, Scenario] = {
    'static': Scenario('tune_static', 'tuning: shaft fixed, xd = 30 sin(2π·3t) + 10 sin(2π·11t) N·m',
                       DURATION, 1.0, reference=MultiSine((30.0, 10.0), (3.0, 11.0)),
                       fixed_shaft=True),
    'motion': Scenario('tune_motion', 'tuning: θd = 0.06 sin(2π·2.5t) + 0.015 sin(2π·7t) rad, '
                       'xd = 0', DURATION, 1.0,
                       theta_d_signal=MultiSine((0.06, 0.015), (2.5, 7.0))),
}


@dataclass(frozen=True)
class Check:
    """A loop a candidate must keep control in: actual delay (samples) and the motor's
    torque constant as a factor on the identified one."""

    label: str
    delay: int
    Km_factor: float = 1.0


def checks(delay: int = DESIGN_DELAY) -> tuple[Check, ...]:
    """The loops a candidate designed for ``delay`` samples must keep control in:
    lockstep, one sample more delay, and Km +GAIN_MARGIN_DB at ``delay``."""
    return (Check('lockstep (no delay)', 0),
            Check(f'delay {delay + 1} (one sample beyond the design)', delay + 1),
            Check(f'Km +{GAIN_MARGIN_DB:g} dB at delay {delay}', delay,
                  10.0 ** (GAIN_MARGIN_DB / 20.0)))


CHECKS: tuple[Check, ...] = checks()


def _run(name: str, gains: Any, which: str, delay: int = DESIGN_DELAY, Km_factor: float = 1.0):
    p = PlantParams()
    return simulate(make_controller(name, gains), TUNING_SCENARIOS[which],
                    plant_params=replace(p, Km=p.Km * Km_factor), delay_samples=delay,
                    internals=False)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def keeps_control(t: np.ndarray, error: np.ndarray, voltage: np.ndarray, limit: float = 10.0
                  ) -> bool:
    """Under 0.1 % of the samples at the voltage limit, every error finite and below
    the sensor's 300 N·m, and the RMS error of the last second not above 1.1 times
    the second before's (a loop that grows is not kept)."""
    if not np.all(np.isfinite(error)) or np.max(np.abs(error)) >= 300.0:
        return False
    if np.mean(np.abs(voltage) >= 0.999 * limit) >= 1e-3:
        return False
    last, before = t >= t[-1] - 1.0, (t >= t[-1] - 2.0) & (t < t[-1] - 1.0)
    return _rms(error[last]) <= 1.1 * _rms(error[before])


_OPEN_LOOP_RMS: dict[str, float] = {}


def _open_loop_rms() -> float:
    if 'motion' not in _OPEN_LOOP_RMS:
        r = _run('open_loop', None, 'motion', delay=0)
        _OPEN_LOOP_RMS['motion'] = _rms((r.torque_true - r.xd)[r.t >= r.t[-1] - 1.0])
    return _OPEN_LOOP_RMS['motion']


def objective(name: str, gains: Any, delay: int = DESIGN_DELAY) -> float:
    """J of the module docstring at ``delay`` samples (1: no better than no control on
    either signal); inf if the design-delay runs themselves lose control."""
    total = 0.0
    for which in ('static', 'motion'):
        r = _run(name, gains, which, delay)
        e = r.torque_true - r.xd
        if not keeps_control(r.t, e, r.voltage):
            return math.inf
        last = r.t >= r.t[-1] - 1.0
        ref = _rms(r.xd[last]) if which == 'static' else _open_loop_rms()
        total += _rms(e[last]) / ref
    return total


def feasible(name: str, gains: Any, delay: int = DESIGN_DELAY) -> str:
    """'' if the candidate keeps control in every check of :func:`checks` (``delay``),
    else the first check it fails."""
    for check in checks(delay):
        for which in ('static', 'motion'):
            r = _run(name, gains, which, check.delay, check.Km_factor)
            if not keeps_control(r.t, r.torque_true - r.xd, r.voltage):
                return f'{check.label}, {which}'
    return ''


@dataclass(frozen=True)
class Trial:
    """One candidate of a search: its gains, J, and the check it failed ('' none,
    '—' not checked)."""

    gains: Any
    J: float
    failed: str = '—'


def _scaled(*factors: float) -> Callable[[float], tuple[float, ...]]:
    return lambda v: tuple(v * f for f in factors)


def _or_zero(first: float, *factors: float) -> Callable[[float], tuple[float, ...]]:
    """Moves of a gain that may be 0: scaled and 0, or ``first`` from 0."""
    return lambda v: (first,) if v == 0.0 else tuple(v * f for f in factors) + (0.0,)


def _delays(v: int) -> tuple[int, ...]:
    return tuple(d for d in (v - 1, v + 1) if 0 <= d <= DESIGN_DELAY + 1)


STEPS = (0.5, 0.7, 1.4, 2.0)
PASSES = 5


@dataclass(frozen=True)
class Search:
    """The search of one law: the gains it starts from, an optional grid (values per
    gain, the rest of the gains the start's) whose best feasible point becomes the start,
    and, per gain, the values a move of the coordinate search tries from the current
    one."""

    name: str
    start: Any
    moves: dict[str, Callable[[Any], tuple[Any, ...]]]
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)


SEARCHES: dict[str, Search] = {
    'adrc': Search('adrc', AdrcGains(omega_o=1000.0, omega_c=200.0, b0_scale=2.0,
                                     loop_delay=DESIGN_DELAY),
                   {'omega_o': _scaled(*STEPS), 'omega_c': _scaled(*STEPS),
                    'b0_scale': _scaled(0.7, 1.4), 'loop_delay': _delays},
                   {'omega_o': (1000.0, 1400.0, 2000.0, 2800.0, 4000.0),
                    'omega_c': (140.0, 200.0, 280.0, 400.0),
                    'b0_scale': (1.4, 2.0, 2.8, 4.0)}),
    'dob': Search('dob', DobGains(q_bandwidth=150.0, kp=0.005, ki=0.5, kd=2e-5,
                                  loop_delay=DESIGN_DELAY),
                  {'q_bandwidth': _scaled(*STEPS), 'kp': _or_zero(0.005, *STEPS),
                   'ki': _or_zero(0.5, *STEPS), 'kd': _or_zero(1e-5, *STEPS),
                   'loop_delay': _delays}),
}


def search(law: str, progress: Callable[[str], None] | None = None
           ) -> tuple[Trial, list[Trial]]:
    """The search of ``law`` (:data:`SEARCHES`): J on every grid point and the checks in
    order of J, the first feasible point the start (without a grid, the stated start);
    then the coordinate search: each gain in turn moved to each of its values, a move
    kept when it lowers J and keeps control in every check; at most :data:`PASSES`
    passes, fewer if one changes nothing.

    Returns:
        The best trial and every trial (in search order).

    Raises:
        RuntimeError: no grid point, or the stated start, keeps control in every check.
    """
    spec = SEARCHES[law]
    trials: list[Trial] = []
    best = None
    if spec.grid:
        keys = tuple(spec.grid)
        for values in itertools.product(*spec.grid.values()):
            g = replace(spec.start, **dict(zip(keys, values)))
            trials.append(Trial(g, objective(law, g)))
            if progress:
                progress(f'{law} grid {_text(g)}: J {trials[-1].J:.4f}')
        for i in sorted(range(len(trials)), key=lambda i: trials[i].J):
            if not math.isfinite(trials[i].J):
                break
            trials[i] = replace(trials[i], failed=feasible(law, trials[i].gains))
            if not trials[i].failed:
                best = trials[i]
                break
    else:
        best = Trial(spec.start, objective(law, spec.start), feasible(law, spec.start))
        trials.append(best)
    if best is None or best.failed:
        raise RuntimeError(f'no {law} start keeps control in every check')
    seen = {tr.gains for tr in trials}
    for _ in range(PASSES):
        moved = False
        for key, values in spec.moves.items():
            for value in values(getattr(best.gains, key)):
                g = replace(best.gains, **{key: value})
                if g in seen:
                    continue
                seen.add(g)
                tr = Trial(g, objective(law, g))
                if tr.J < best.J:
                    tr = replace(tr, failed=feasible(law, g))
                trials.append(tr)
                if progress:
                    progress(f'{law} {_text(g)}: J {tr.J:.4f} {tr.failed}')
                if tr.J < best.J and not tr.failed:
                    best, moved = tr, True
        if not moved:
            break
    return best, trials


def _text(g: Any) -> str:
    keys = SEARCHES['adrc' if isinstance(g, AdrcGains) else 'dob'].moves
    return ', '.join(f'{k} {getattr(g, k):.4g}' for k in keys)


def _how(spec: Search) -> str:
    if spec.grid:
        return 'Grid ' + ' × '.join(f'{k} {{{", ".join(f"{v:g}" for v in vs)}}}'
                                     for k, vs in spec.grid.items()) + ', then coordinate search'
    return f'Coordinate search from {_text(spec.start)}'


def _table(best: Trial, trials: list[Trial], top: int) -> str:
    lines = [f'Result: **{_text(best.gains)}**, J = {best.J:.4f}.', '',
             f'| candidate (the {top} lowest J) | J | check failed |', '|---|---|---|']
    for tr in sorted(trials, key=lambda t: t.J)[:top]:
        lines.append(f'| {_text(tr.gains)} | {tr.J:.4f} | {tr.failed or "none"} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """``python -m ptss_sim.closed_loop.tune_baselines {adrc,dob,all} [--output FILE]``:
    the searches, as Markdown on stdout (exit 0)."""
    parser = argparse.ArgumentParser(prog='tune_baselines', description=__doc__.split('\n')[0])
    parser.add_argument('law', choices=('adrc', 'dob', 'all'))
    parser.add_argument('--output', help='also write the Markdown here')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()

    def say(s: str) -> None:
        print(f'  {s}', file=sys.stderr)
    parts = []
    for law in ('adrc', 'dob'):
        if args.law in (law, 'all'):
            best, trials = search(law, say)
            parts += [f'### {law.upper()} (python -m ptss_sim.closed_loop.tune_baselines {law})',
                      '', f'{_how(SEARCHES[law])}; {len(trials)} candidates.', '',
                      _table(best, trials, 10)]
    emit('\n'.join(parts), args.output, t0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
