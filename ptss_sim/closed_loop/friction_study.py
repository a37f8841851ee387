"""The friction study: the AFTC over a family of Stribeck friction curves (ROS-free).

The plant's friction (decision 1) is Tf = (Tc + (Ts - Tc)·exp(-(ω/ωs)²))·tanh(ω/ε). The
family (:func:`family`) spans Ts/Tc from 1 to 3, ωs from 0.01 to 0.5 rad/s and Tc from
0.5× to 2× the nominal 3.3 N·m; a curve with Ts = Tc has no hump, so ωs is not varied
for it. Each curve runs the extra-torque test with ``delay`` samples between a sample
and its voltage, ``aftc.loop_delay`` matched to it, and torque-sensor noise, for the
AFTC's variants (:data:`VARIANTS`: D12's fuzzy friction approximator, D7's single
Coulomb level, no friction compensation) and the open loop on the same plant; the
removal is 1 - eF/eF(open loop on that plant), eF of the noise-free torque.
:func:`figure` draws what D12 learned against the plant's true curve.

``python -m ptss_sim.closed_loop.studies friction`` prints the table and writes the figure.
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
import multiprocessing
import os
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import PRESETS, AftcGains
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.metrics import is_bounded
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import simulate
from ptss_sim.plant import FrictionParams, stribeck_torque
from ptss_sim.closed_loop.study_runs import Condition

__all__ = ['TS_RATIOS', 'OMEGA_S', 'TC_FACTORS', 'VARIANTS', 'family', 'run_curve',
           'friction_study', 'table', 'figure']

TS_RATIOS = (1.0, 2.0, 3.0)           # Ts/Tc
OMEGA_S = (0.01, 0.07, 0.5)           # rad/s, about evenly spaced in log
TC_FACTORS = (0.5, 1.0, 2.0)          # × the nominal Tc = 3.3 N·m

VARIANTS: tuple[tuple[str, Callable[[AftcGains], AftcGains]], ...] = (
    ('D12 fuzzy friction (default)', lambda g: g),
    ('D12 off (D7 level T̂c)', lambda g: replace(g, fuzzy_friction_rules=0)),
    ('D7 as before D12 (T̂c ≤ 10 N·m)', lambda g: replace(g, fuzzy_friction_rules=0,
                                                          friction_max=10.0)),
    ('no friction compensation', lambda g: replace(g, friction_rate=0.0)),
)
"""(label, gains from the default preset's): the approximator; switched off, which
leaves D7's single Coulomb level (with D12's bound of 30 N·m); D7 with its bound of
10 N·m, the default before D12; no friction estimate at all."""


def family() -> list[tuple[float, float, float]]:
    """The curves, (Tc, Ts in N·m, ωs in rad/s): the nominal plant's first, then the
    grid of TC_FACTORS × TS_RATIOS × OMEGA_S, with one ωs (the nominal 0.05 rad/s) where
    Ts/Tc = 1."""
    f0 = FrictionParams()
    tc0, nominal_ws = f0.Tc, f0.omega_s
    out = [(f0.Tc, f0.Ts, f0.omega_s)]
    for f in TC_FACTORS:
        for ratio in TS_RATIOS:
            for ws in (OMEGA_S if ratio != 1.0 else (nominal_ws,)):
                out.append((tc0 * f, tc0 * f * ratio, ws))
    return out


def _condition(curve: tuple[float, float, float], noise: float) -> Condition:
    tc, ts, ws = curve
    return Condition(f'Tc {tc:.3g}, Ts {ts:.3g}, ωs {ws:g}', noise=noise, curve=curve)


def run_curve(args: tuple) -> dict[str, Any]:
    """One run: ``(gains or None for the open loop, curve, duration s, delay samples,
    noise N·m, seed)`` → eF, eM (N·m, noise-free torque), bounded, saturated (0-1),
    and for the AFTC the friction weights (N·m) it ended with."""
    gains, curve, duration, delay, noise, seed = args
    cond = _condition(curve, noise)
    ctl = make_controller('open_loop') if gains is None else AftcController(gains)
    sc = get_scenario('extra_torque').with_duration(duration)
    r = simulate(ctl, sc, plant_params=cond.params(), seed=seed, delay_samples=delay,
                 internals=False)
    m = r.metrics_true
    saturated = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
    row = {'eF': m.eF, 'eM': m.eM, 'saturated': saturated,
           'bounded': gains is None or is_bounded(m.eM, saturated)}
    if gains is not None:
        row['weights'] = ctl.state.friction_weights
        row['Tc_hat'], row['Bm_hat'] = ctl.state.Tc_hat, ctl.state.Bm_hat
    return row


def _map(fn, jobs: list, workers: int | None) -> list:
    workers = workers or os.cpu_count() or 1
    if workers <= 1 or len(jobs) == 1:
        return [fn(j) for j in jobs]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
        return list(pool.map(fn, jobs))


def friction_study(duration: float = 60.0, delay: int = 2, noise: float = 0.2,
                   workers: int | None = None, gains: AftcGains | None = None,
                   curves: Sequence[tuple[float, float, float]] | None = None,
                   variants=VARIANTS, seed: int = 0) -> dict:
    """Every curve × (open loop, each variant) run.

    Parameters
    ----------
    duration : float, optional
        Length of each run (s).
    delay : int, optional
        Samples between a sample and its voltage; also the gains' ``loop_delay``.
    noise : float, optional
        Torque-sensor noise σ (N·m).
    workers : int, optional
        Processes (default: one per core).
    gains : AftcGains, optional
        The base gains (default: the ``default`` preset).
    curves : sequence of (Tc, Ts, ωs), optional
        Default :func:`family`.
    variants : sequence of (label, gains -> gains), optional
        Default :data:`VARIANTS`.
    seed : int, optional
        Seed of the sensor noise.

    Returns
    -------
    dict
        ``curves``, ``labels``, ``open`` (one row per curve), ``runs`` (label → one
        row per curve, :func:`run_curve`), and the settings.
    """
    base = replace(gains or PRESETS['default'], loop_delay=delay)
    curves = list(curves or family())
    jobs = [(None, c, duration, delay, noise, seed) for c in curves]
    for _, change in variants:
        jobs += [(change(base), c, duration, delay, noise, seed) for c in curves]
    res = _map(run_curve, jobs, workers)
    n = len(curves)
    runs = {label: res[(i + 1) * n:(i + 2) * n] for i, (label, _) in enumerate(variants)}
    return dict(curves=curves, labels=[v[0] for v in variants], open=res[:n], runs=runs,
                duration=duration, delay=delay, noise=noise, gains=base)


def _removal(ef: float, open_ef: float) -> float:
    return 100.0 * (1.0 - ef / open_ef) if np.isfinite(ef) else -np.inf


def table(study: dict) -> str:
    """Markdown: a row per curve, open-loop eF and each variant's eF and removal, then
    the worst removal and the mean eF of each variant, and whether every run stayed
    bounded."""
    labels = study['labels']
    head = '| Tc (N·m) | Ts/Tc | ωs (rad/s) | open loop eF | ' + ' | '.join(
        f'{lab}: eF, removed' for lab in labels) + ' |'
    lines = [head, '|---|---|---|---|' + '---|' * len(labels)]
    for k, (tc, ts, ws) in enumerate(study['curves']):
        ol = study['open'][k]['eF']
        cells = []
        for lab in labels:
            r = study['runs'][lab][k]
            flag = '' if r['bounded'] else ' (NOT bounded)'
            cells.append(f'{r["eF"]:.3f}, {_removal(r["eF"], ol):.1f} %{flag}')
        lines.append(f'| {tc:.3g} | {ts / tc if tc else 1.0:.3g} | {ws:g} | {ol:.3f} | ' + ' | '.join(cells) + ' |')
    worst, mean, bounded = [], [], []
    for lab in labels:
        rows = study['runs'][lab]
        worst.append(min(_removal(r['eF'], o['eF']) for r, o in zip(rows, study['open'])))
        mean.append(float(np.mean([r['eF'] for r in rows])))
        bounded.append(all(r['bounded'] for r in rows))
    lines.append('| **worst removal** | | | | ' + ' | '.join(f'{w:.1f} %' for w in worst) + ' |')
    lines.append('| **mean eF** | | | | ' + ' | '.join(f'{m:.3f}' for m in mean) + ' |')
    lines.append('| **all bounded** | | | | ' + ' | '.join('yes' if b else 'NO' for b in bounded)
                 + ' |')
    return '\n'.join(lines) + '\n'


def figure(study: dict, path: str | Path, picks: Sequence[int] | None = None) -> Path:
    """PNG: for some curves of the study (default: the first, the nominal plant's, and
    the broadest humps at the nominal and the largest Tc), the plant's true friction
    Tf(ω) against what the first two variants learned, the friction curve the law
    compensates plus the change of D8's damping estimate, (B̂m - Bm_hat)·ω, over the
    velocities the extra-torque test reaches."""
    from ptss_aftc.loading.figures import new_figure, save_figure
    curves = study['curves']
    if picks is None:
        top = max(c[1] / c[0] for c in curves if c[0] > 0.0), max(c[2] for c in curves)
        picks = [0] + [k for k, c in enumerate(curves) if c[0] > 0.0
                       and (c[1] / c[0], c[2]) == top and c[0] in (curves[0][0],
                                                                max(x[0] for x in curves))]
    fig, axes = new_figure(5.0 * len(picks), 3.8, 1, len(picks))
    axes = np.atleast_1d(axes)
    v = np.linspace(0.0, 3.0, 601)
    gains = study['gains']
    labels = study['labels']
    for ax, k in zip(axes, picks):
        tc, ts, ws = curves[k]
        eps = FrictionParams().epsilon
        ax.plot(v, [stribeck_torque(x, tc, ts - tc, ws, eps) for x in v], 'k-', lw=2,
                label='plant (true)')
        for j, style in ((0, 'C0-'), (1, 'C1--')):
            if j >= len(labels):
                continue
            row = study['runs'][labels[j]][k]
            ctl = AftcController(_VARIANT_GAINS[labels[j]](gains) if labels[j] in _VARIANT_GAINS
                                 else gains)
            for i, w in enumerate(row['weights']):
                setattr(ctl.state, f'theta_f{i}', w)
            ctl.state.Tc_hat = row['Tc_hat']
            damping = (row['Bm_hat'] - ctl.model.Bm) * v
            ax.plot(v, ctl.friction_curve(v) + damping, style, label=f'{labels[j]} (learned)')
        ax.set_title(f'Tc {tc:.3g} N·m, Ts/Tc {ts / tc:.3g}, ωs {ws:g} rad/s')
        ax.set_xlabel('motor velocity (rad/s)')
        ax.set_ylabel('friction torque (N·m)')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, Path(path))


_VARIANT_GAINS = dict(VARIANTS)
