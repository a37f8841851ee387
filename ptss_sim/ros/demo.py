"""``ptss_demo`` (``make demo``): the paper's experiments through the ROS graph, a report.

Every run is a loading test in one process, in lockstep
(:func:`ptss_sim.ros.lockstep_test.record_lockstep`: controller node, simulator node,
scenario driver and bag recorder on one executor), recorded into its own rosbag2 bag
``<out>/bags/<scenario>_<controller>``. The runs: Table 2's extra-torque experiment for
open loop, PID (retuned), fuzzy, AFTC (default preset) and AFTC (paper preset); the
static 1 Hz and 6 Hz and the gradient experiments for PID, fuzzy and AFTC. The
numbers in ``<out>/report.md`` are the bags' (``report.analyze_bag``), each beside
the batch runner's (``ptss_sim.batch.run``, no ROS, same core code, same scenario and
duration) and, for Table 2, the paper's. Figures (``report.write_plots``) go to
``<out>/figures/<scenario>_<controller>/``; the paper's figures (``write_paper_figures``:
Fig. 3, the membership functions; Figs. 4, 5, 7, 9, the controllers' errors overlaid
from the bags; velocity synchronization on and off, from batch runs) to
``<out>/figures/paper/``.

The graph runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``: nodes in one process still
connect, and nothing reaches or leaves other processes on the host, whatever their
ROS_DOMAIN_ID.
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
import math
import os
from pathlib import Path
import shutil
import sys
import time
from typing import Any

from rclpy.executors import ExternalShutdownException
import rclpy.logging

from ptss_aftc import __version__
from ptss_aftc.control import fuzzy
from ptss_aftc.control.baselines import PID_PRESETS
from ptss_aftc.loading.bagio import BagError
from ptss_sim.ros.graph import GraphError
from ptss_aftc.ros.loading_test import LoadingTestError
from ptss_sim.ros.lockstep_test import LockstepRecording, record_lockstep
from ptss_aftc.loading.metrics import MetricsError, TrackingMetrics, extra_torque_removed
from ptss_aftc.params.controller_params import LOSS_OF_CONTROL_OFF
from ptss_aftc.loading.report import (
    ErrorTrace,
    ReportError,
    write_error_overlay,
    write_membership_functions,
    write_plots,
)
from ptss_aftc.loading.scenarios import Scenario, ScenarioError, get_scenario
from ptss_aftc.cli import OneLineParser
from ptss_sim.batch import PAPER_TABLE2, run as batch_run
from ptss_sim.closed_loop.velocity_sync import CASES as SYNC_CASES, velocity_sync_runs


@dataclass(frozen=True)
class Controller:
    """A controller as the demo runs it: the controller node's parameters, from which the
    batch runner builds the same controller."""

    key: str
    label: str
    params: dict[str, Any]


# The paper preset's row shows what the printed law does, unsupervised, as the batch
# runner computes it: with the node's loss_of_control trip on, the run would stop at
# 0 V 50 ms in (README.md, "Safety under faults and bad input").
CONTROLLERS: dict[str, Controller] = {c.key: c for c in (
    Controller('open_loop', 'open loop', {'controller': 'open_loop'}),
    Controller('pid', 'PID (retuned)', {'controller': 'pid'}),
    Controller('fuzzy', 'fuzzy', {'controller': 'fuzzy'}),
    Controller('aftc', 'AFTC (default preset)', {'controller': 'aftc'}),
    Controller('aftc_paper', 'AFTC (paper preset)',
               {'controller': 'aftc', 'aftc.preset': 'paper', **LOSS_OF_CONTROL_OFF}),
)}
TABLE2 = ('open_loop', 'pid', 'fuzzy', 'aftc', 'aftc_paper')
LOADING = ('static_1hz', 'static_6hz', 'gradient')
LOADING_CONTROLLERS = ('pid', 'fuzzy', 'aftc')
AMPLITUDE = {'static_1hz': 80.0, 'static_6hz': 40.0, 'gradient': 20.0}
"""Torque amplitude of each loading experiment (N·m), for eF as a percentage."""
DEFAULT_DURATION = 5.0
"""Length of every run (s). The scenarios' own 10 s would take about 5 min here (the
recorded graph runs at 0.65-1 simulated s per wall s on this 2-core machine)."""
PAPER_KEY = {'open_loop': 'open_loop', 'fuzzy': 'fuzzy', 'aftc': 'aftc'}
PAPER_FIGURES: tuple[tuple[int, str, str], ...] = (
    (4, 'static_1hz', 'static loading, 80 N·m at 1 Hz, shaft fixed'),
    (5, 'static_6hz', 'static loading, 40 N·m at 6 Hz, shaft fixed'),
    (7, 'extra_torque', 'extra-torque elimination, θd = 0.1 sin(8πt) rad, xd = 0'),
    (9, 'gradient', 'gradient loading, xd = 100·θd, θd = 0.2 sin(4πt) rad'),
)
"""(paper's figure number, scenario, title) of the error overlays."""
OVERLAY: tuple[tuple[str, str], ...] = (
    ('open_loop', '0.6'), ('pid', 'tab:blue'), ('fuzzy', 'tab:orange'), ('aftc', 'tab:red'))
"""Controllers of the overlays, in drawing order (the first behind), and their colours.
The paper preset is left out: saturated, its ±50 N·m error would flatten the others."""
SYNC_STYLE = {'on': ('tab:red', '-'), 'command_withheld': ('tab:purple', '--'),
              'off': ('0.3', '-')}


def plan() -> list[tuple[str, str]]:
    """(scenario, controller key) of every run, open loop first (the others' overlay)."""
    return ([('extra_torque', c) for c in TABLE2]
            + [(s, c) for s in LOADING for c in LOADING_CONTROLLERS])


@dataclass(frozen=True)
class DemoRun:
    """One run: the ROS recording, the batch runner's metrics and timings (s)."""

    scenario: Scenario
    controller: Controller
    recording: LockstepRecording
    batch: TrackingMetrics
    wall_ros: float
    wall_batch: float
    plots: tuple[Path, ...]

    @property
    def key(self) -> str:
        return f'{self.scenario.name}_{self.controller.key}'

    @property
    def metrics(self) -> TrackingMetrics:
        """The bag's metrics (report.analyze_bag)."""
        return self.recording.analysis.metrics


def run_one(scenario: Scenario, controller: Controller, out: Path, *,
            open_loop: Path | None = None) -> DemoRun:
    """Record one run through the ROS graph, analyse and plot it, and run the batch
    runner on the same scenario, controller and duration.

    Raises:
        GraphError, BagError, LoadingTestError, ReportError, MetricsError: as
            record_lockstep and the report.
    """
    key = f'{scenario.name}_{controller.key}'
    t0 = time.perf_counter()
    rec = record_lockstep(scenario, out / 'bags' / key, controller.params,
                          open_loop=open_loop)
    wall_ros = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch = batch_run(controller.params, scenario.name, duration=scenario.duration).metrics
    wall_batch = time.perf_counter() - t0
    fig_dir = out / 'figures' / key
    fig_dir.mkdir(parents=True)
    plots = tuple(write_plots(rec.analysis, fig_dir))
    return DemoRun(scenario, controller, rec, batch, wall_ros, wall_batch, plots)


# --- the report ---------------------------------------------------------------------------

def _f(x: float) -> str:
    return f'{x:.3f}' if math.isfinite(x) and abs(x) < 1e4 else 'diverged'


def _saturated(r: DemoRun) -> bool:
    v = r.recording.analysis.voltage
    return v is not None and float((abs(v) >= 0.999 * 10.0).mean()) > 0.5


def _rel(out: Path, p: Path) -> str:
    return p.relative_to(out).as_posix()


def report_markdown(runs: Sequence[DemoRun], out: Path, wall: float,
                    paper_figures: PaperFigures | None = None) -> str:
    """The demo's report.md (figures and bags linked relative to ``out``)."""
    by = {(r.scenario.name, r.controller.key): r for r in runs}
    durations = sorted({r.scenario.duration for r in runs})
    lines = [
        '# The paper\'s experiments through the ROS graph', '',
        f'Generated by `make demo` (`ptss_demo`), package version {__version__}, in '
        f'{wall:.0f} s wall time. Each run is a loading test in one process: the controller '
        'node, the simulator node and the loading test (scenario driver and rosbag2 '
        'recorder) on one executor, in lockstep at 2 kHz (the simulator owns /clock), one '
        f'bag per run under `bags/`. Run length: {", ".join(f"{d:g}" for d in durations)} s '
        '(simulated); the duration is part of the scenario, and the batch runner ran the '
        'same. Nominal plant, seed 0.', '',
        'Numbers: eM = max |e1| over the run, eF = max |e1| over the last two periods of the '
        'command (the paper\'s Table 2 definitions), e1 = Tl − xd in N·m, computed from each '
        'bag by `report.analyze_bag`. "batch" is `ptss_sim.batch.run` on the same scenario, '
        'controller and duration, without ROS.', '',
        '## Table 2: extra torque, θd = 0.1 sin(8πt) rad, xd = 0 (N·m)', '',
        '| controller | eM | eF | removed (eF) | batch eM | batch eF | paper eM | paper eF '
        '| paper removed |', '|---|---|---|---|---|---|---|---|---|']
    e_open = by[('extra_torque', 'open_loop')].metrics.eF
    p_open = PAPER_TABLE2['open_loop'][1]
    for key in TABLE2:
        r = by[('extra_torque', key)]
        m = r.metrics
        removed = ('—' if key == 'open_loop'
                   else f'{extra_torque_removed(e_open, m.eF):.1f} %'
                   + (' (saturated)' if _saturated(r) else ''))
        if key in PAPER_KEY:
            pm, pf = PAPER_TABLE2[PAPER_KEY[key]]
            paper = (f'{pm:.3f} | {pf:.3f} | '
                     + ('—' if key == 'open_loop' else f'{100 * (1 - pf / p_open):.0f} %'))
        else:
            paper = '— | — | —'
        lines.append(f'| {r.controller.label} | {_f(m.eM)} | {_f(m.eF)} | {removed} | '
                     f'{_f(r.batch.eM)} | {_f(r.batch.eF)} | {paper} |')
    lines += ['', 'The paper compares open loop, fuzzy and AFTC; PID (retuned) and the AFTC '
              'with the paper\'s printed gains are added for honesty (docs/deviations.md: the '
              'printed law saturates the ±10 V card; it runs with the loss_of_control trip '
              'off, which would stop it at 0 V 50 ms in).', '',
              '## Static and gradient loading: eM / eF in N·m (eF as % of the amplitude)', '',
              '| controller | static 80 N·m, 1 Hz | static 40 N·m, 6 Hz | gradient 100 N·m/rad, '
              '2 Hz (20 N·m) |', '|---|---|---|---|']
    for key in LOADING_CONTROLLERS:
        cells = []
        for sc in LOADING:
            m = by[(sc, key)].metrics
            cells.append(f'{_f(m.eM)} / {_f(m.eF)} ({100 * m.eF / AMPLITUDE[sc]:.1f} %)')
        lines.append(f'| {CONTROLLERS[key].label} | ' + ' | '.join(cells) + ' |')
    lines += ['', '## Figures', '',
              'Table 2, AFTC: tracking error with the open-loop error behind it.', '',
              f'![extra torque, AFTC error]({_rel(out, _plot(by, "extra_torque", "aftc", "error"))})',
              '', 'Static loading at 6 Hz, AFTC: reference and measured torque.', '',
              f'![static 6 Hz, AFTC torque]({_rel(out, _plot(by, "static_6hz", "aftc", "torque"))})',
              '', 'Gradient loading, AFTC: adaptive estimates.', '',
              f'![gradient, AFTC adaptive]({_rel(out, _plot(by, "gradient", "aftc", "adaptive"))})']
    if paper_figures is not None:
        lines += paper_figures_markdown(paper_figures, out)
    lines += ['', '## Every run', '',
              '| run | bag | messages | eF (bag) | eF (batch) | figures | ROS wall (s) '
              '| sim-s per wall-s (graph) |', '|---|---|---|---|---|---|---|---|']
    for r in runs:
        rec = r.recording
        figs = ', '.join(f'[{p.stem}]({_rel(out, p)})' for p in r.plots)
        lines.append(f'| {r.scenario.name} / {r.controller.label} | [`{_rel(out, rec.bag)}`]'
                     f'({_rel(out, rec.bag)}) | {sum(rec.recorded.values())} | '
                     f'{_f(r.metrics.eF)} | {_f(r.batch.eF)} | {figs} | {r.wall_ros:.1f} | '
                     f'{rec.sim_per_wall:.2f} |')
    d_em = max(abs(r.metrics.eM - r.batch.eM) for r in runs)
    d_ef = max(abs(r.metrics.eF - r.batch.eF) for r in runs)
    lines += ['', f'ROS graph against the batch runner, over all {len(runs)} runs: largest '
              f'|ΔeM| = {d_em:.2g} N·m, |ΔeF| = {d_ef:.2g} N·m. Every bag holds as many '
              'messages per topic as the nodes published (lockstep, no loss).']
    return '\n'.join(lines) + '\n'


@dataclass(frozen=True)
class PaperFigures:
    """The paper-like figures of a demo: ``paths`` by key ('fig3', 'fig4', 'fig5', 'fig7',
    'fig9', 'velocity_sync'; an overlay only when its scenario was run) and the
    velocity-synchronization runs' metrics by case key."""

    paths: dict[str, Path]
    sync: dict[str, TrackingMetrics]
    sync_duration: float | None


def write_paper_figures(runs: Sequence[DemoRun], out: Path) -> PaperFigures:
    """Figures like the paper's into ``out/figures/paper/``: Fig. 3 (membership
    functions of ptss_aftc.control.fuzzy), and for each scenario of PAPER_FIGURES that was run,
    the torque errors of the OVERLAY controllers that were run, read from their bags
    (``recording.analysis``). With an extra-torque run, also velocity synchronization
    on and off (three batch runs of ptss_sim.closed_loop.velocity_sync on the same scenario).

    Raises:
        ReportError: as report.write_error_overlay.
        ValueError: as ptss_sim.batch.simulate.
    """
    fig_dir = out / 'figures' / 'paper'
    fig_dir.mkdir(parents=True, exist_ok=True)
    by = {(r.scenario.name, r.controller.key): r for r in runs}
    paths = {'fig3': write_membership_functions(fig_dir / 'fig3_membership_functions.png')}
    for number, scenario, title in PAPER_FIGURES:
        traces = []
        for key, color in OVERLAY:
            r = by.get((scenario, key))
            if r is not None:
                label = f'{r.controller.label}: eF {_f(r.metrics.eF)} N·m'
                traces.append(ErrorTrace.from_analysis(label, r.recording.analysis, color))
        if traces:
            paths[f'fig{number}'] = write_error_overlay(
                traces, fig_dir / f'fig{number}_{scenario}_errors.png',
                f'Fig. {number}: {title}, torque errors')
    sync: dict[str, TrackingMetrics] = {}
    duration = None
    et = next((r.scenario for r in runs if r.scenario.name == 'extra_torque'), None)
    if et is not None:
        results = velocity_sync_runs(et)
        sync = {k: r.metrics for k, r in results.items()}
        duration = et.duration
        traces = [ErrorTrace(f'{c.label}: eF {_f(sync[c.key].eF)} N·m', results[c.key].t,
                             results[c.key].error, *SYNC_STYLE[c.key]) for c in SYNC_CASES]
        paths['velocity_sync'] = write_error_overlay(
            traces, fig_dir / 'velocity_sync_extra_torque.png',
            'Velocity synchronization (Eq. 28) on and off: AFTC, extra-torque test (batch)')
    return PaperFigures(paths, sync, duration)


def _pid(g) -> str:
    return f'kP = {g.kp:g}, kI = {g.ki:g}, kD = {g.kd:g}'


def paper_figures_markdown(figs: PaperFigures, out: Path) -> list[str]:
    """The report's lines for the paper-like figures, with captions saying where each
    figure's data came from; images linked relative to ``out``."""
    p = figs.paths
    lines = ['', '## Figures like the paper\'s', '',
             'Fig. 3: the seven Gaussian membership functions NB … PB of Eq. (12), drawn from '
             f'`ptss_aftc/control/fuzzy.py` (centres {fuzzy.CENTERS[0]:g} … {fuzzy.CENTERS[-1]:g}, '
             f'h = {fuzzy.H:.4f}; neighbours cross at 0.5).', '',
             f'![Fig. 3, membership functions]({_rel(out, p["fig3"])})']
    captions = {
        4: 'Fig. 4: static loading, 80 N·m at 1 Hz, shaft fixed.',
        5: 'Fig. 5: static loading, 40 N·m at 6 Hz, shaft fixed.',
        7: 'Fig. 7: extra-torque elimination (the paper compares open loop, fuzzy and AFTC).',
        9: 'Fig. 9: gradient loading (the paper compares fuzzy and AFTC).'}
    for number, scenario, _ in PAPER_FIGURES:
        key = f'fig{number}'
        if key in p:
            lines += ['', f'{captions[number]} Torque error e1 = Tl − xd of each controller '
                      'run, read from its bag. PID is our retuned PID '
                      f'({_pid(PID_PRESETS["retuned"])}), not the paper\'s '
                      f'{_pid(PID_PRESETS["paper"])}; fuzzy is our rule table '
                      '(docs/deviations.md, decision 9).', '',
                      f'![Fig. {number}, {scenario}]({_rel(out, p[key])})']
    if 'velocity_sync' in p:
        m = figs.sync
        lines += ['', f'Velocity synchronization on and off: the AFTC\'s error in the '
                  f'extra-torque test, three batch runs ({figs.sync_duration:g} s, '
                  '`ptss_sim.closed_loop.velocity_sync`). The AFTC has no switch for μ2, so "off" is '
                  'made from outside the law: '
                  + '; '.join(f'**{c.label}** (eF {_f(m[c.key].eF)} N·m): {c.how}'
                              for c in SYNC_CASES)
                  + '. Withholding θd alone does not switch μ2 off, because the D6 observer '
                  'still estimates ω̂a from the measured angle; only with the observer off '
                  'as well is ω̂a ≡ 0.', '',
                  f'![velocity synchronization on and off]({_rel(out, p["velocity_sync"])})']
    return lines


def _plot(by: dict[tuple[str, str], DemoRun], scenario: str, key: str, stem: str) -> Path:
    return next(p for p in by[(scenario, key)].plots if p.stem == stem)


# --- command line -------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='ptss_demo', description='Run the paper\'s experiments through the ROS '
                'graph (lockstep, one process), one bag per run, and write report.md.')
    p.add_argument('--out', default='results', metavar='DIR',
                   help='output directory (default: %(default)s)')
    p.add_argument('--duration', type=float, default=DEFAULT_DURATION, metavar='S',
                   help='length of every run, ROS and batch alike (s, more than 2 s: two '
                   'periods of the 1 Hz test; the scenarios\' own is 10 s); default: '
                   '%(default)s')
    p.add_argument('--force', action='store_true', help='replace report.md, bags/ and '
                   'figures/ of an existing output directory (nothing else in it is touched)')
    return p


def _prepare(out: Path, force: bool) -> None:
    """Make ``out`` ready for a fresh demo.

    Raises:
        ReportError: it exists without ``force``, or cannot be cleared or created.
    """
    ours = [out / 'report.md', out / 'bags', out / 'figures']
    if out.exists() and not force:
        raise ReportError(f'{out} exists already; pass --force to replace its report.md, '
                          'bags/ and figures/')
    try:
        for path in ours:
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f'cannot prepare {out}: {exc.strerror or exc}') from None


def main(argv: Sequence[str] | None = None) -> int:
    """The ``ptss_demo`` command: 0 done, 1 a run failed, 2 bad arguments."""
    args = _parser().parse_args(argv)
    out = Path(args.out)
    try:
        scenarios = {name: get_scenario(name) for name in ('extra_torque', *LOADING)}
        if not (math.isfinite(args.duration) and args.duration > 2.0):
            raise ScenarioError(f'--duration must be a number > 2 s, got {args.duration!r}')
        scenarios = {k: s.with_duration(args.duration) for k, s in scenarios.items()}
        _prepare(out, args.force)
    except (ScenarioError, ReportError) as exc:
        print(f'ptss_demo: error: {exc}', file=sys.stderr)
        return 2
    # Before rclpy creates a participant: the graph lives inside this process only.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    # The nodes' start-up lines would break the progress lines; warnings still show.
    for name in ('els_simulator', 'aftc_controller', 'scenario_driver'):
        rclpy.logging.set_logger_level(name, rclpy.logging.LoggingSeverity.WARN)
    runs: list[DemoRun] = []
    todo = plan()
    t_start = time.perf_counter()
    try:
        for i, (sc_name, key) in enumerate(todo, 1):
            scenario, controller = scenarios[sc_name], CONTROLLERS[key]
            print(f'[{i:2d}/{len(todo)}] {sc_name:12s} {controller.label:22s} '
                  f'{scenario.duration:g} s ...', end='', flush=True)
            ol = out / 'bags' / 'extra_torque_open_loop' if sc_name == 'extra_torque' else None
            r = run_one(scenario, controller, out, open_loop=ol if key != 'open_loop' else None)
            runs.append(r)
            print(f' eM {_f(r.metrics.eM)}, eF {_f(r.metrics.eF)} N·m (batch {_f(r.batch.eF)}); '
                  f'ROS {r.wall_ros:.1f} s (graph {r.recording.sim_per_wall:.2f} sim-s/s), '
                  f'batch {r.wall_batch:.1f} s', flush=True)
    except (GraphError, BagError, LoadingTestError, ReportError, MetricsError, ValueError) as exc:
        print(f'\nptss_demo: error: {exc}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        print('\nptss_demo: interrupted', file=sys.stderr)
        return 130
    try:
        print('paper figures (overlays from the bags; velocity synchronization in batch) ...',
              end='', flush=True)
        figs = write_paper_figures(runs, out)
        print(f' {len(figs.paths)} figures', flush=True)
    except (ReportError, ValueError) as exc:
        print(f'\nptss_demo: error: {exc}', file=sys.stderr)
        return 1
    wall = time.perf_counter() - t_start
    report = out / 'report.md'
    report.write_text(report_markdown(runs, out, wall, figs), encoding='utf8')
    print(f'ptss_demo: {len(runs)} runs in {wall:.0f} s; wrote {report}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
