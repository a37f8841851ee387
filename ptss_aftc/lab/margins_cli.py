"""``aftc_margins``: the loop-gain box of the AFTC for each loop delay, as a table.

For each delay d (samples between a sample and its voltage) it runs
:func:`ptss_aftc.control.margins.design_bounds` on the nominal model (Table 1) at the sample
rate and prints a Markdown table: the bounds K1_max, K2_max, the gain and phase margins
of the box's worst corner, and the disturbance gain |Tl/u_d| at the upper corner (the
largest over the paper's 4 Hz and 6 Hz test frequencies). With ``--plot FILE.png`` it
draws, per delay, the grid points of the (K1, K2) plane whose frozen loop is stable
and meets the margins, with the chosen box. Exit status 0 ok, 2 bad input or no gains
meet the margins (one line on stderr). No rclpy.
"""
from __future__ import annotations

import math
from pathlib import Path
import sys
from typing import Any, Sequence

from ptss_aftc.errors import PtssError
from ptss_aftc.control.aftc_gains import PRESETS, NominalModel
from ptss_aftc.cli import OneLineParser
from ptss_aftc.control.margins import (K1_GRID, K2_GRID, GainBounds, MarginError, design_bounds,
                                       loop_margins, margin_maps)
from ptss_aftc.loading.figures import new_figure, save_figure

PROG = 'aftc_margins'
DEFAULT_DELAYS: tuple[int, ...] = (0, 1, 2, 3, 4, 6)


def _parser() -> OneLineParser:
    base = PRESETS['default']
    model = NominalModel()
    p = OneLineParser(prog=PROG, description=__doc__.split('\n\n')[0])
    p.add_argument('--rate', type=float, default=2000.0, help='sample rate (Hz), default 2000')
    p.add_argument('--delay', type=int, nargs='+', default=list(DEFAULT_DELAYS),
                   help='loop delays (samples), default 0 1 2 3 4 6')
    p.add_argument('--gain-margin', type=float, default=base.gain_margin_db,
                   help=f'dB, default {base.gain_margin_db:g} (the default preset\'s)')
    p.add_argument('--phase-margin', type=float, default=base.phase_margin_deg,
                   help=f'degrees, default {base.phase_margin_deg:g}')
    p.add_argument('--k1', type=float, default=base.k1,
                   help=f'base torque-loop gain k1 (rad/s per N·m), default {base.k1:g}')
    p.add_argument('--k2', type=float, default=base.k2,
                   help=f'base velocity-loop gain k2 (V per rad/s), default {base.k2:g}')
    p.add_argument('--km', type=float, default=model.Km, help=f'N·m/V, default {model.Km:g}')
    p.add_argument('--ks', type=float, default=model.Ks, help=f'N·m/rad, default {model.Ks:g}')
    p.add_argument('--jm', type=float, default=model.Jm, help=f'kg·m², default {model.Jm:g}')
    p.add_argument('--bm', type=float, default=model.Bm,
                   help=f'N·m/(rad/s), default {model.Bm:g}')
    p.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                   help='draw the margin-meeting region and the box per delay')
    return p


def _check(args) -> None:
    """Raises MarginError naming the first value outside its range."""
    for name, value in (('--rate', args.rate), ('--km', args.km), ('--ks', args.ks),
                        ('--jm', args.jm)):
        if not (math.isfinite(value) and value > 0.0):
            raise MarginError(f'{name} must be a finite number > 0, got {value!r}')
    for name, value in (('--bm', args.bm), ('--gain-margin', args.gain_margin),
                        ('--phase-margin', args.phase_margin), ('--k1', args.k1),
                        ('--k2', args.k2)):
        if not (math.isfinite(value) and value >= 0.0):
            raise MarginError(f'{name} must be a finite number >= 0, got {value!r}')
    if args.phase_margin >= 180.0:
        raise MarginError(f'--phase-margin must be < 180 degrees, got {args.phase_margin!r}')
    for d in args.delay:
        if d < 0:
            raise MarginError(f'--delay must be >= 0 samples, got {d}')


Model = tuple[float, float, float, float]
"""(Km, Ks, Jm, Bm) of the frozen loop, SI units."""


def format_table(rows: Sequence[GainBounds], model: Model, gain_margin_db: float,
                 phase_margin_deg: float) -> str:
    """The Markdown table of the boxes, one row per delay. The disturbance gain is the
    upper corner's (K1_max, K2_max), the one design_bounds minimizes."""
    lines = [f'Loop-gain box for {gain_margin_db:g} dB and {phase_margin_deg:g}° at '
             f'{rows[0].rate_hz:g} Hz', '',
             '| delay (samples) | k1 | k2 | K1_max | K2_max | worst-corner GM (dB) '
             '| worst-corner PM (deg) | disturbance gain (N·m/V) |',
             '|---:|---:|---:|---:|---:|---:|---:|---:|']
    for b in rows:
        w = b.worst
        top = loop_margins(b.K1_max, b.K2_max, b.loop_delay, b.rate_hz, *model)
        lines.append(f'| {b.loop_delay} | {b.k1:g} | {b.k2:g} | {b.K1_max:g} | {b.K2_max:g} '
                     f'| {w.gain_margin_db:.2f} | {w.phase_margin_deg:.1f} '
                     f'| {top.disturbance_gain:.3g} |')
    return '\n'.join(lines) + '\n'


def margins_figure(rows: Sequence[GainBounds], model: Model, gain_margin_db: float,
                   phase_margin_deg: float) -> Any:
    """Per delay, the (K1, K2) grid points whose frozen loop is stable, those meeting
    the margins (dB, degrees), and the chosen box: one panel per row, three a line.

    Raises:
        FigureError: matplotlib cannot be imported.
    """
    n = len(rows)
    cols = min(n, 3)
    nrows = math.ceil(n / cols)
    fig, axes = new_figure(4.2 * cols, 3.8 * nrows, nrows, cols, layout='tight')
    from matplotlib.patches import Rectangle  # after new_figure: it checked matplotlib

    for ax, b in zip(axes, rows):
        ok1, ok2, st1, st2 = [], [], [], []
        # The grid design_bounds searched (cached): the same margins as loop_margins point
        # by point, from one frequency response per K1 instead of one per point.
        grid = margin_maps(K1_GRID, K2_GRID, b.loop_delay, b.rate_hz, *model)
        for i, K1 in enumerate(K1_GRID):
            for j, K2 in enumerate(K2_GRID):
                m = grid.at(i, j)
                if m.meets(gain_margin_db, phase_margin_deg):
                    ok1.append(K1)
                    ok2.append(K2)
                elif m.stable:
                    st1.append(K1)
                    st2.append(K2)
        ax.scatter(st1, st2, s=4, c='0.75', label='stable')
        ax.scatter(ok1, ok2, s=4, c='tab:green', label='meets margins')
        ax.add_patch(Rectangle((b.k1, b.k2), b.K1_max - b.k1, b.K2_max - b.k2, fill=False,
                               ec='tab:red', lw=1.5, label='box'))
        ax.set_title(f'delay {b.loop_delay} samples')
        ax.set_xlabel('K1 (rad/s per N·m)')
        ax.set_ylabel('K2 (V per rad/s)')
        ax.set_xlim(0.0, K1_GRID[-1] * 1.02)
        ax.set_ylim(0.0, K2_GRID[-1] * 1.02)
    for ax in axes[n:]:
        ax.set_visible(False)
    axes[0].legend(loc='upper right', fontsize=7)
    fig.suptitle(f'Frozen AFTC loop at {rows[0].rate_hz:g} Hz: {gain_margin_db:g} dB, '
                 f'{phase_margin_deg:g}°')
    return fig


def write_plot(path: Path, rows: Sequence[GainBounds], model: Model, gain_margin_db: float,
               phase_margin_deg: float) -> Path:
    """:func:`margins_figure` as a PNG at ``path`` (its directory is created).

    Raises:
        FigureError: matplotlib cannot be imported.
        OSError: the file cannot be written.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(margins_figure(rows, model, gain_margin_db, phase_margin_deg), path,
                       dpi=110)


def main(argv: Sequence[str] | None = None) -> int:
    """The ``aftc_margins`` command; exit status 0 ok, 2 bad input or no gains."""
    args = _parser().parse_args(argv)
    try:
        _check(args)
        model = (args.km, args.ks, args.jm, args.bm)
        rows = [design_bounds(d, args.rate, args.km, args.ks, args.jm, args.bm, args.k1,
                              args.k2, args.gain_margin, args.phase_margin)
                for d in args.delay]
    except MarginError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    print(format_table(rows, model, args.gain_margin, args.phase_margin), end='')
    if args.plot is not None:
        try:
            write_plot(args.plot, rows, model, args.gain_margin, args.phase_margin)
        except (PtssError, OSError) as exc:
            print(f'{PROG}: error: cannot write {args.plot}: {exc}', file=sys.stderr)
            return 2
        print(f'\nplot: {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
