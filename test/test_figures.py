"""Tests of ptss_aftc.loading.figures: what each figure draws (from bags of known
sinusoids, loading_fixtures), the shared set-up, bad input."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from loading_fixtures import error_amplitude, write_sine_test, write_tripped_test
from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.loading.analysis import analyze_bag
from ptss_aftc.loading.figures import (ErrorTrace, FigureError, bode_figure, error_overlay,
                                       membership_figure, new_figure, plot_figures,
                                       require_matplotlib, save_figure, write_bode_plot,
                                       write_error_overlay, write_membership_functions,
                                       write_plots)

PNG = b'\x89PNG\r\n\x1a\n'

def test_new_figure_gives_rows_by_cols_axes_saved_as_png(tmp_path):
    fig, axes = new_figure(6.0, 4.0, 2, 3)
    assert len(axes) == 6 and tuple(fig.get_size_inches()) == (6.0, 4.0)
    assert axes[4].get_subplotspec().rowspan.start == 1  # row by row
    path = save_figure(fig, tmp_path / 'f.png', dpi=50)
    assert path.read_bytes()[:8] == PNG
    with pytest.raises(OSError):
        save_figure(fig, tmp_path / 'missing' / 'f.png')


def test_without_matplotlib_figures_say_how_to_install_it(monkeypatch):
    for name in ('matplotlib', 'matplotlib.figure', 'matplotlib.backends.backend_agg'):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError
    with pytest.raises(FigureError, match='pip install matplotlib'):
        require_matplotlib()
    with pytest.raises(FigureError, match='python3-matplotlib'):
        new_figure(1.0, 1.0)


def test_plots_follow_the_topics_present(tmp_path):
    write_sine_test(tmp_path / 'full')
    write_sine_test(tmp_path / 'plain', extras=False)
    full = plot_figures(analyze_bag(tmp_path / 'full'))
    assert sorted(full) == ['adaptive.png', 'error.png', 'torque.png', 'voltage.png']
    assert sorted(plot_figures(analyze_bag(tmp_path / 'plain'))) == ['error.png', 'torque.png']
    written = write_plots(analyze_bag(tmp_path / 'plain'), tmp_path)
    assert sorted(p.name for p in written) == ['error.png', 'torque.png']
    assert all(p.read_bytes()[:8] == PNG for p in written)


def test_report_plots_draw_the_bags_signals(tmp_path):
    write_sine_test(tmp_path / 'closed')
    write_sine_test(tmp_path / 'open', ratio=0.6, lag_deg=40.0, extras=False)
    a = analyze_bag(tmp_path / 'closed', open_loop=tmp_path / 'open')
    figures = plot_figures(a)
    full, zoom = figures['torque.png'].axes
    xd, tl = full.get_lines()
    np.testing.assert_array_equal(xd.get_ydata(), a.xd)
    np.testing.assert_array_equal(tl.get_ydata(), a.torque)
    assert zoom.get_lines()[0].get_xdata()[0] == pytest.approx(a.t[-1] - 2 * a.period, abs=1e-3)
    ol, e1 = figures['error.png'].axes[0].get_lines()
    np.testing.assert_array_equal(ol.get_ydata(), a.open_loop.error)
    np.testing.assert_array_equal(e1.get_ydata(), a.error)
    (u,) = figures['voltage.png'].axes[0].get_lines()
    np.testing.assert_array_equal(u.get_ydata(), a.voltage)
    lam1, lam2 = (ax.get_lines()[0] for ax in figures['adaptive.png'].axes)
    np.testing.assert_array_equal(lam1.get_ydata(), a.internals['lambda1_hat'])
    np.testing.assert_array_equal(lam2.get_ydata(), a.internals['lambda2_hat'])


def test_trips_from_diagnostics_are_marked_on_the_time_series_plots(tmp_path):
    figures = plot_figures(analyze_bag(write_tripped_test(tmp_path / 'tripped')))

    def trip_lines(ax):
        return [(float(line.get_xdata()[0]), line.get_label()) for line in ax.get_lines()
                if line.get_label().startswith('trip:')
                and line.get_xdata()[0] == line.get_xdata()[1]]

    def trip_texts(ax):
        return [x.get_text().strip() for x in ax.texts]

    full, zoom = figures['error.png'].axes
    assert trip_lines(full) == [(pytest.approx(1.2), 'trip: torque_limit'),
                                (pytest.approx(2.4), 'trip: command_timeout')]
    assert trip_texts(full) == ['trip: torque_limit', 'trip: command_timeout']
    # The zoom (last two periods, 2.0-3.0 s) shows only the trip inside it.
    assert trip_lines(zoom) == [(pytest.approx(2.4), 'trip: command_timeout')]
    assert len(trip_lines(figures['torque.png'].axes[0])) == 2
    assert len(trip_lines(figures['voltage.png'].axes[0])) == 2
    # A bag without /diagnostics: no markers.
    write_sine_test(tmp_path / 'plain')
    assert trip_lines(plot_figures(analyze_bag(tmp_path / 'plain'))['error.png'].axes[0]) == []


def test_error_overlay_draws_one_line_per_controller_from_bags(tmp_path):
    ratios = {'open loop': (0.5, 30.0), 'PID': (0.9, 10.0), 'AFTC': (0.99, 1.0)}
    traces = []
    for i, (label, (ratio, lag)) in enumerate(ratios.items()):
        write_sine_test(tmp_path / f'bag{i}', ratio=ratio, lag_deg=lag, extras=False)
        traces.append(ErrorTrace.from_analysis(label, analyze_bag(tmp_path / f'bag{i}')))
    fig = error_overlay(traces, 'Fig. 4: synthetic')
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == list(ratios)
    for ln, tr in zip(lines, traces):
        np.testing.assert_array_equal(ln.get_ydata(), tr.error)
        # e1 = Tl − xd of a sinusoid: its peak is the amplitude A·|R e^{−jφ} − 1|.
        assert np.max(np.abs(ln.get_ydata())) == pytest.approx(
            error_amplitude(*ratios[tr.label]), rel=1e-3)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(ratios)
    assert ax.get_title() == 'Fig. 4: synthetic' and 'N·m' in ax.get_ylabel()
    png = write_error_overlay(traces, tmp_path / 'fig4.png', 'Fig. 4: synthetic')
    assert png.read_bytes()[:8] == PNG


def test_error_overlay_refuses_no_traces_and_mismatched_arrays():
    with pytest.raises(FigureError, match='no traces'):
        error_overlay([], 'x')
    with pytest.raises(FigureError, match="trace 'bad'"):
        error_overlay([ErrorTrace('bad', np.arange(3.0), np.zeros(4))], 'x')


def test_membership_figure_draws_the_seven_functions_of_the_fuzzy_module(tmp_path):
    from ptss_aftc.control import fuzzy
    (ax,) = membership_figure().axes
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == list(fuzzy.LABELS)
    for ln, b in zip(lines, fuzzy.CENTERS):
        z, mu = ln.get_xdata(), ln.get_ydata()
        assert z[0] == -3.0 and z[-1] == 3.0
        # Eq. (12) peaks at 1 on its centre; h = 0.4247 makes neighbours cross at 0.5.
        assert mu[np.argmin(np.abs(z - b))] == pytest.approx(1.0)
        for half in (b - 0.5, b + 0.5):
            if -3.0 <= half <= 3.0:
                assert mu[np.argmin(np.abs(z - half))] == pytest.approx(0.5, abs=1e-3)
    png = write_membership_functions(tmp_path / 'fig3.png')
    assert png.read_bytes()[:8] == PNG


class _Samples:
    def __init__(self, omega, response):
        self.omega, self.response = np.asarray(omega), np.asarray(response)


def test_bode_figure_draws_data_models_and_marks(tmp_path):
    g = TransferFunction.from_coefficients([7328.0], [1.0, 108.0, 7372.0])  # Eq. (71)
    w = np.geomspace(1.0, 500.0, 30)
    fig = bode_figure(_Samples(w, g.freqresp(w)), {'Ga': g}, title='t', marks={'-3 dB': 90.0})
    mag, ph = fig.axes
    data, model = mag.get_lines()[:2]
    np.testing.assert_allclose(data.get_ydata(), 20 * np.log10(np.abs(g.freqresp(w))))
    np.testing.assert_allclose(model.get_ydata(),
                               20 * np.log10(np.abs(g.freqresp(model.get_xdata()))))
    assert model.get_xdata()[0] == w[0] and model.get_xdata()[-1] == w[-1]
    np.testing.assert_allclose(ph.get_lines()[0].get_ydata(),
                               np.degrees(np.unwrap(np.angle(g.freqresp(w)))))
    assert [ln.get_xdata()[0] for ln in ph.get_lines()[2:]] == [90.0]
    assert mag.get_title() == 't'
    assert write_bode_plot(tmp_path / 'b.png', _Samples(w, g.freqresp(w))).read_bytes()[:8] == PNG
    with pytest.raises(OSError):
        write_bode_plot(tmp_path / 'missing' / 'b.png', _Samples(w, g.freqresp(w)))


def test_bode_figure_refuses_no_samples(tmp_path):
    with pytest.raises(FigureError, match='no frequency-response samples'):
        bode_figure(_Samples([], []))
