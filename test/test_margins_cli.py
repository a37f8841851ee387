"""Tests of ptss_aftc.lab.margins_cli, the ``aftc_margins`` command: the table against
design_bounds, the plot of the (K1, K2) plane, bad input."""
from __future__ import annotations

import pytest

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.margins import K1_GRID, K2_GRID, design_bounds
from ptss_aftc.lab.margins_cli import main, margins_figure, write_plot

RATE = 2000.0
M = NominalModel()
MODEL = (M.Km, M.Ks, M.Jm, M.Bm)


def test_cli_prints_a_table_and_writes_a_png(tmp_path, capsys):
    png = tmp_path / 'margins.png'
    assert main(['--delay', '0', '3', '--plot', str(png)]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith('| ') and line[2].isdigit()]
    assert [r.split('|')[1].strip() for r in rows] == ['0', '3']
    b3 = design_bounds(3, RATE, *MODEL, 0.05, 0.15)
    cells = [c.strip() for c in rows[1].split('|')[1:-1]]
    assert float(cells[3]) == b3.K1_max and float(cells[4]) == b3.K2_max
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('argv, what', [
    (['--delay', '-1'], '--delay'),
    (['--rate', '0'], '--rate'),
    (['--rate', 'fast'], '--rate'),
    (['--delay', '3', '--gain-margin', '40'], 'no loop gains'),
])
def test_cli_bad_input_is_one_line_on_stderr_and_exit_2(argv, what, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and what in err


def test_plot_draws_one_panel_per_delay_with_its_box(tmp_path):
    rows = [design_bounds(d, RATE, *MODEL, 0.05, 0.15) for d in (0, 1, 3, 4)]
    fig = margins_figure(rows, MODEL, 40.0, 30.0)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in shown] == ['delay 0 samples', 'delay 1 samples',
                                                 'delay 3 samples', 'delay 4 samples']
    assert len(fig.axes) == 6  # a 2 × 3 grid, the last two panels hidden
    for ax, b in zip(shown, rows):
        (box,) = ax.patches
        assert box.get_xy() == (b.k1, b.k2)
        assert box.get_width() == pytest.approx(b.K1_max - b.k1)
        assert box.get_height() == pytest.approx(b.K2_max - b.k2)
        assert ax.get_xlim()[1] == pytest.approx(K1_GRID[-1] * 1.02)
        assert ax.get_ylim()[1] == pytest.approx(K2_GRID[-1] * 1.02)
    path = write_plot(tmp_path / 'sub' / 'm.png', rows, MODEL, 40.0, 30.0)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'  # its directory was created
