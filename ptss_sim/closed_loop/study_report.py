"""``study.md`` and its PNG figures from the rows of a robustness study.

Worst cases, percentiles of eF and removal % per controller, heatmaps of a metric
over two factors (the worst value over every other factor: a tolerance study asks
what the controller does at its worst in each cell) and the CDF of eF per controller
over the Monte Carlo set. Figures set up by ``ptss_aftc.loading.figures`` (Agg; no display).
"""
from __future__ import annotations

from collections import defaultdict
import math
from pathlib import Path
from typing import Any

import numpy as np

from ptss_aftc.loading.figures import grid, new_figure, save_figure
from ptss_sim.closed_loop.study_spec import AXES, FACTORS, Study

# For each metric, which way is worse: removal % worse when lower, errors when higher.
_WORSE_LOW = {'removal_pct'}
_UNITS = {'eF': 'N·m', 'eM': 'N·m', 'rms': 'N·m', 'eF_true': 'N·m', 'removal_pct': '%',
          'saturated': 'share'}


def _f(x: Any, nd: int = 3) -> str:
    if isinstance(x, float):
        return f'{x:.{nd}f}' if math.isfinite(x) else ('∞' if x > 0 else '−∞' if x < 0 else '—')
    return str(x)


def _varying_axes(runs: list[dict[str, Any]]) -> list[str]:
    return [a for a in AXES if len({r[a] for r in runs}) > 1]


def _inputs(r: dict[str, Any], axes: list[str]) -> str:
    parts = [f'{a} {r[a]:g}' if a in FACTORS else f'{a} {r[a]}' for a in axes]
    return ', '.join(parts) or 'nominal'


def _heatmap(runs, x, y, metric, path: Path, title: str) -> None:
    xs = sorted({r[x] for r in runs})
    ys = sorted({r[y] for r in runs})
    worst = min if metric in _WORSE_LOW else max
    cells: dict[tuple, list[float]] = defaultdict(list)
    for r in runs:
        v = r[metric]
        # A diverged run counts as the worst possible value, not as a gap.
        if r['diverged'] or not math.isfinite(v):
            v = -math.inf if metric in _WORSE_LOW else math.inf
        cells[(r[x], r[y])].append(v)
    z = np.full((len(ys), len(xs)), np.nan)
    for (cx, cy), vals in cells.items():
        z[ys.index(cy), xs.index(cx)] = worst(vals)
    shown = np.where(np.isfinite(z), z, np.nan)
    fig, (ax,) = new_figure(1.2 + 0.9 * len(xs), 1.2 + 0.6 * len(ys), layout='tight')
    cmap = 'viridis' if metric in _WORSE_LOW else 'viridis_r'
    im = ax.imshow(shown, origin='lower', aspect='auto', cmap=cmap)
    for i in range(len(ys)):
        for j in range(len(xs)):
            v = z[i, j]
            text = 'div.' if np.isinf(v) else ('' if np.isnan(v) else f'{v:.1f}' if metric == 'removal_pct' else f'{v:.2f}')
            ax.text(j, i, text, ha='center', va='center', fontsize=8, color='w' if np.isinf(v) else 'k')
    ax.set_xticks(range(len(xs)), [f'{v:g}' for v in xs])
    ax.set_yticks(range(len(ys)), [f'{v:g}' for v in ys])
    ax.set_xlabel(x + (' factor' if x in FACTORS else ' (samples)' if x == 'delay' else ' (N·m)' if x == 'noise' else ''))
    ax.set_ylabel(y + (' factor' if y in FACTORS else ' (samples)' if y == 'delay' else ' (N·m)' if y == 'noise' else ''))
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label=f'{metric} ({_UNITS[metric]})')
    save_figure(fig, path, dpi=110)


def _cdf(mc_by_ctl: dict[str, list[float]], path: Path, title: str) -> None:
    fig, (ax,) = new_figure(6.0, 3.8, layout='tight')
    for label, vals in mc_by_ctl.items():
        v = np.sort(np.where(np.isfinite(vals), vals, np.inf))
        p = np.arange(1, v.size + 1) / v.size
        ax.step(v[np.isfinite(v)], p[np.isfinite(v)], where='post', label=label)
    ax.set_xscale('log')
    ax.set_xlabel('eF (N·m)')
    ax.set_ylabel('share of Monte Carlo runs ≤ eF')
    ax.set_title(title, fontsize=9)
    grid(ax, 'both')
    ax.legend(fontsize=8)
    save_figure(fig, path, dpi=110)


def write_report(study: Study, rows: list[dict[str, Any]], out: Path, *, wall: float,
                 counts: dict[str, int], source: str) -> Path:
    """Write ``out/study.md`` and ``out/study_figures/*.png``; return the .md path."""
    figs = out / 'study_figures'
    figs.mkdir(parents=True, exist_ok=True)
    runs = [r for r in rows if r['role'] == 'run']
    labels = [c.label for c in study.controllers]
    axes = _varying_axes(runs)
    sim_s = sum(r['duration'] for r in rows)
    lines = [f'# Robustness study: {study.name}', '',
             f'`robustness_study {source}`: {len(rows)} runs ({len(rows) - len(runs)} open-loop '
             f'references), {sim_s:.0f} s simulated; {counts["ran"]} ran, {counts["cached"]} from '
             f'the cache, {counts["failed"]} failed; {wall:.1f} s wall. Table: `study.csv` '
             '(one row per run, every input and output).', '',
             'eM, eF, RMS: of the measured torque error (N·m; eF over the last two periods, Table 2). '
             'removal: 1 − eF / eF of the open loop on the same plant. Diverged: saturated in '
             '≥ 0.1 % of the samples, or eM ≥ twice the nominal open-loop eF '
             '(study_runs.run_job\'s "bounded").', '',
             '## Percentiles per controller', '',
             '| controller | scenario | runs | diverged | eF p50 | eF p90 | eF p99 | eF max '
             '| removal p50 | removal p10 | removal min |', '|---|---|---|---|---|---|---|---|---|---|---|']
    for label in labels:
        for sc, dur in study.scenarios:
            sel = [r for r in runs if r['label'] == label and r['scenario'] == sc and r['duration'] == dur]
            if not sel:
                continue
            ef = np.array([r['eF'] if not r['diverged'] else np.inf for r in sel], float)
            rem = np.array([r['removal_pct'] if not r['diverged'] else -np.inf for r in sel], float)
            q = lambda a, p, nd=3: _f(float(np.percentile(a, p, method='inverted_cdf')), nd)  # noqa: E731
            lines.append(f'| {label} | {sc} ({dur:g} s) | {len(sel)} | {sum(r["diverged"] for r in sel)} '
                         f'| {q(ef, 50)} | {q(ef, 90)} | {q(ef, 99)} | {q(ef, 100)} '
                         f'| {q(rem, 50, 1)} % | {q(rem, 10, 1)} % | {q(rem, 0, 1)} % |')
    lines += ['', 'A diverged run counts as eF = ∞ and removal = −∞ in the percentiles.', '',
              '## Worst cases', '', '| controller | scenario | inputs | eM | eF | removal | saturated | diverged |',
              '|---|---|---|---|---|---|---|---|']
    worst = sorted(runs, key=lambda r: (not r['diverged'], -(r['eF'] if math.isfinite(r['eF']) else math.inf)))
    for r in worst[:12]:
        lines.append(f'| {r["label"]} | {r["scenario"]} | {_inputs(r, axes)} | {_f(r["eM"])} | {_f(r["eF"])} '
                     f'| {_f(r["removal_pct"], 1)} % | {100 * r["saturated"]:.2f} % | '
                     f'{"**yes**" if r["diverged"] else "no"}{" (" + r["error"] + ")" if r["error"] else ""} |')
    failed = [r for r in rows if str(r.get('error', '')).startswith('task failed')]
    if failed:
        lines += ['', f'**{len(failed)} runs failed on the cluster** (not cached; run the study again):', '']
        lines += [f'- {r["label"]} {r["scenario"]} {_inputs(r, axes)}: {r["error"]}' for r in failed]
    maps = list(study.heatmaps)
    if not maps:
        grid_runs = [r for r in runs if r['set'] == 'grid']
        va = _varying_axes(grid_runs)
        if len(va) >= 2:
            maps = [(va[0], va[1], 'removal_pct')]
    if maps:
        lines += ['', '## Heatmaps', '',
                  'Each cell: the worst value over every other input of the grid (noise, seeds, '
                  'the other factors), per controller and scenario; "div." = a diverged run.', '']
    for x, y, metric in maps:
        for label in labels:
            for sc, dur in study.scenarios:
                sel = [r for r in runs if r['label'] == label and r['scenario'] == sc
                       and r['duration'] == dur and r['set'] == 'grid']
                if len({r[x] for r in sel}) < 2 and len({r[y] for r in sel}) < 2:
                    continue
                name = f'heatmap_{metric}_{x}_{y}_{_slug(label)}_{sc}.png'
                _heatmap(sel, x, y, metric, figs / name, f'{label}, {sc} {dur:g} s: worst {metric}')
                lines += [f'![{metric} over {x} × {y}, {label}, {sc}](study_figures/{name})', '']
    mc = [r for r in runs if r['set'] == 'mc']
    if mc:
        lines += ['## Monte Carlo set', '',
                  f'{len(study.monte_carlo)} plants drawn ({", ".join(sorted(study.monte_carlo[0]))}); '
                  'CDF of eF per controller over every Monte Carlo run (diverged runs sit at ∞, '
                  'off the axis, so their curve ends below 1).', '']
        for sc, dur in study.scenarios:
            by = {label: [r['eF'] if not r['diverged'] else math.inf for r in mc
                          if r['label'] == label and r['scenario'] == sc and r['duration'] == dur]
                  for label in labels}
            by = {k: v for k, v in by.items() if v}
            name = f'cdf_eF_{sc}.png'
            _cdf(by, figs / name, f'{sc} {dur:g} s, Monte Carlo plants')
            lines += [f'![CDF of eF, {sc}](study_figures/{name})', '']
    path = out / 'study.md'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def _slug(s: str) -> str:
    return ''.join(c if c.isalnum() else '_' for c in s).strip('_')
