"""Loading-test report of a bag: the Markdown summary, report.md with its plots, and
the ``bag_report`` command.

The plots come from :mod:`ptss_aftc.loading.figures`, the numbers from
:func:`ptss_aftc.loading.analysis.analyze_bag`. No rclpy.
"""
from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
import os
from pathlib import Path
import sys
from typing import Any

from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX
from ptss_aftc.errors import PtssError
from ptss_aftc.cli import OneLineParser
from ptss_aftc.loading.analysis import BagAnalysis, ReportError, analyze_bag, invalid_reasons
from ptss_aftc.loading.figures import require_matplotlib, write_plots


_START_MODES = {'fresh': 'fresh', 'carried_over': 'carried over'}
_SYMBOLS = {'lambda1_hat': 'λ̂1', 'lambda2_hat': 'λ̂2', 'Tc_hat': 'T̂c (N·m)',
            'Jm_hat': 'Ĵm (kg·m²)', 'Bm_hat': 'B̂m (N·m·s/rad)', 'kappa_hat': 'κ̂',
            **{f'theta_f{i}': f'θ̂f{i} (N·m, D12 rule {i})' for i in range(FRICTION_RULES_MAX)}}


def _num(x: float | None, fmt: str = '.3f') -> str:
    return '—' if x is None else format(x, fmt)


def _when(part: Mapping[str, Any], relation: str) -> str:
    age = part.get('age_s')
    return part.get('source', '?') + ('' if age is None else f', {age:.4f} s {relation}')


def adaptive_section(record: Mapping[str, Any] | None) -> list[str]:
    """Markdown lines of the bag's ``adaptive_state`` (loading_test, ptss_aftc.ros.fresh_start):
    fresh or carried over, and each estimate at the start and the end of the test; none
    for a bag without it (recorded otherwise, e.g. ``ros2 bag record``)."""
    if not isinstance(record, Mapping) or not record:
        return []
    start, end = record.get('start') or {}, record.get('end') or {}
    sv, ev = start.get('values') or {}, end.get('values') or {}
    names = [n for n in record.get('quantities') or sorted({*sv, *ev}) if n in sv or n in ev]
    mode = _START_MODES.get(record.get('start_mode'), str(record.get('start_mode')))
    why = {'fresh': ' (reset to the initial values through ~/reset_adaptation)',
           'carried_over': ' (what the previous test and the idle loop since left)'}
    lines = ['', f'## Adaptive state: started {mode}', '',
             f'Started {mode}{why.get(record.get("start_mode"), "")}. '
             f'Start: {_when(start, "before the first set-point")}. '
             f'End: {_when(end, "after the end phase")}.', '']
    if not names:
        return lines + ['The controller reported no adaptive estimates (a law without them).']
    lines += ['| quantity | start | end |', '|---|---|---|']
    lines += [f'| {_SYMBOLS.get(n, n)} | {_num(sv.get(n), ".6g")} | {_num(ev.get(n), ".6g")} |'
              for n in names]
    return lines


def markdown_summary(analysis: BagAnalysis, plots: Sequence[str | os.PathLike[str]] = ()) -> str:
    """The Markdown report of an analysis; ``plots`` are linked by file name."""
    a, m = analysis, analysis.metrics
    scenario = a.metadata.get('scenario') or {}
    adaptive = a.metadata.get('adaptive_state')
    adaptive = adaptive if isinstance(adaptive, Mapping) else {}
    lines = [
        f'# Loading test report: {a.path.name}', '',
        *([f'**INVALID: {"; ".join(invalid_reasons(a))}.** The numbers below were recorded '
           'while the controller was not in control; do not use them.', '']
          if invalid_reasons(a) else []),
        '| item | value |', '|---|---|',
        f'| bag | `{a.path}` |',
        f'| scenario | {scenario.get("name", "not stored")}'
        + (f' — {scenario["description"]}' if scenario.get('description') else '') + ' |',
        f'| package version | {a.metadata.get("package_version", "not stored")} |',
        f'| samples | {m.samples} over {a.t[-1]:.3f} s (time base: {a.time_base}; from '
        f'{a.signals}) |',
        f'| period t_p | {a.period:g} s ({a.period_source}) |',
        f'| test frequency | {_num(a.frequency, "g")} Hz ({a.frequency_source}) |',
        *([f'| adaptive state at the start | {_START_MODES.get(adaptive.get("start_mode"))} |']
          if adaptive else []),
    ]
    params = a.metadata.get('controller_parameters')
    if params:
        lines += ['', '## Controller parameters', '', '| parameter | value |', '|---|---|']
        lines += [f'| {k} | {v} |' for k, v in params.items()]
    lines += ['', '## Tracking error e1 = Tl − xd (N·m)', '',
              '| eM | eF (last two periods) | RMS | RMS (last two periods) |',
              '|---|---|---|---|',
              f'| {m.eM:.3f} | {m.eF:.3f} | {m.rms:.3f} | {m.rms_final:.3f} |']
    lines += adaptive_section(adaptive)
    if a.open_loop is not None:
        ol = a.open_loop.metrics
        lines += ['', f'Open-loop reference `{a.open_loop.path}`: eM = {ol.eM:.3f} N·m, '
                  f'eF = {ol.eF:.3f} N·m. Extra torque removed (eF basis): '
                  f'**{a.extra_torque_removed:.1f} %**.']
    r = a.response
    if r is not None:
        lines += ['', f'## Response at {r.frequency:g} Hz', '',
                  f'Projection onto sin/cos over the last {r.periods} whole period(s), '
                  f't = {r.t_start:.3f} … {r.t_end:.3f} s.', '',
                  '| xd amplitude (N·m) | Tl amplitude (N·m) | Tl/xd | phase lag of Tl (deg) '
                  '| e1 amplitude (N·m) |', '|---|---|---|---|---|',
                  f'| {r.reference_amplitude:.3f} | {r.measured_amplitude:.3f} | '
                  f'{_num(r.amplitude_ratio, ".4f")} | {_num(r.phase_lag_deg, ".2f")} | '
                  f'{r.error_amplitude:.3f} |']
    if a.trips:
        lines += ['', '## Controller trips (from /diagnostics; dashed lines on the plots)', '',
                  '| t (s) | cause | detail |', '|---|---|---|']
        lines += [f'| {tr.t:.4f} | {tr.cause} | {tr.detail} |' for tr in a.trips]
    if plots:
        lines += ['', '## Plots', '']
        lines += [f'![{Path(p).stem}]({Path(p).name})' for p in plots]
    if a.warnings:
        lines += ['', '## Warnings', ''] + [f'- {w}' for w in a.warnings]
    return '\n'.join(lines) + '\n'


def write_report(analysis: BagAnalysis, out_dir: str | os.PathLike[str], *,
                 force: bool = False) -> Path:
    """Write report.md and the plots into ``out_dir``; returns the Markdown file.

    Raises:
        ReportError: ``out_dir`` exists and ``force`` is false, or it cannot be created.
        FigureError: matplotlib cannot be imported (checked before anything is written).
        OSError: a file cannot be written.
    """
    out = Path(out_dir)
    if out.exists() and not force:
        raise ReportError(f'{out} exists already; use --force to overwrite')
    require_matplotlib()  # before the directory: a failed report leaves nothing behind
    try:
        out.mkdir(parents=True, exist_ok=force)
    except OSError as exc:
        raise ReportError(f'cannot create {out}: {exc.strerror or exc}') from None
    plots = write_plots(analysis, out)
    md = out / 'report.md'
    md.write_text(markdown_summary(analysis, plots), encoding='utf8')
    return md


# --- command line ---------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='bag_report', description='Report of a loading-test bag: eM, eF, RMS, '
                'extra torque removed, response at the test frequency, Markdown and PNG plots.')
    p.add_argument('bag', help='the rosbag2 bag (directory, or .mcap/.db3 file)')
    p.add_argument('--open-loop', metavar='BAG', help='open-loop run of the same test, for '
                   'the percentage of extra torque removed')
    p.add_argument('--out', metavar='DIR', help='output directory (default: BAG_report)')
    p.add_argument('--period', type=float, metavar='S', help='period t_p of the test signal '
                   '(s) for eF; default: from the bag\'s scenario')
    p.add_argument('--frequency', type=float, metavar='HZ', help='test frequency (Hz) for '
                   'the response; default: from the bag\'s scenario, else 1/period')
    p.add_argument('--force', action='store_true', help='write into an existing output '
                   'directory')
    p.add_argument('--allow-invalid', action='store_true', help='report a bag that '
                   'loading_test marked INVALID (the controller tripped or was inactive '
                   'during the test); the report then says so')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The ``bag_report`` command; returns the exit status (0 ok, 1 bad input, 2 usage)."""
    args = _parser().parse_args(argv)
    out = Path(args.out) if args.out else Path(f'{str(args.bag).rstrip("/")}_report')
    try:
        if out.exists() and not args.force:  # before the analysis, to fail fast
            raise ReportError(f'{out} exists already; use --force to overwrite')
        analysis = analyze_bag(args.bag, period=args.period, frequency=args.frequency,
                               open_loop=args.open_loop)
        invalid = invalid_reasons(analysis)
        if invalid and not args.allow_invalid:
            raise ReportError(f'{args.bag} is marked INVALID by loading_test: '
                              f'{"; ".join(invalid)}; no numbers without --allow-invalid')
        md = write_report(analysis, out, force=args.force)
    except (PtssError, OSError) as exc:
        print(f'bag_report: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    for w in analysis.warnings:
        print(f'bag_report: warning: {w}', file=sys.stderr)
    if invalid:
        print(f'bag_report: warning: INVALID bag, reported on request: {"; ".join(invalid)}',
              file=sys.stderr)
    print(md)
    return 0


if __name__ == '__main__':
    sys.exit(main())
