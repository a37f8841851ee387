"""Every figure of a loading test, and the figure set-up all the package's plots share.

Set-up: :func:`new_figure` (a bare matplotlib Figure on its own Agg canvas, so
pyplot's global backend is left alone and no display is needed), :func:`save_figure`
(PNG) and :func:`grid` (the axes style). Figures: a bag's report plots like the
paper's Figs. 4-9 (:func:`plot_figures`: torque, error, voltage, adaptive
estimates, the controller's trips marked), the overlay of several controllers' errors
on one axis (:func:`error_overlay`, Figs. 4, 5, 7, 9), the membership functions
(:func:`membership_figure`, Fig. 3) and the Bode diagram of a measured frequency
response with fitted models (:func:`bode_figure`: actuator identification, torque-loop
bandwidth). matplotlib is imported when a figure is made, not with the module.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.errors import PtssError
from ptss_aftc.loading.analysis import BagAnalysis, Trip

ADAPTIVE_LABELS = {'lambda1_hat': r'$\hat{\lambda}_1$', 'lambda2_hat': r'$\hat{\lambda}_2$'}
"""aftc/internal labels plotted as the adaptive estimates, with their axis labels."""

TRIP_COLOR = 'black'


class FigureError(PtssError, ValueError):
    """A figure that cannot be made: matplotlib missing, or nothing or bad data to draw."""


class FrequencySamples(Protocol):
    """A measured frequency response: ``omega`` (rad/s, increasing) and the complex
    ``response`` there (e.g. ``ptss_aftc.lab.frequency_response.FrequencyResponse``)."""

    omega: np.ndarray
    response: np.ndarray


# --- set-up -----------------------------------------------------------------------

def require_matplotlib() -> None:
    """Raises FigureError, saying how to install it, when matplotlib cannot be imported."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except ImportError as exc:
        raise FigureError(f'the plots need matplotlib, which cannot be imported ({exc}): '
                          'install it (sudo apt install python3-matplotlib, or rosdep '
                          'install --from-paths src --ignore-src, or pip install '
                          'matplotlib)') from None


def new_figure(width: float, height: float, rows: int = 1, cols: int = 1, *,
               sharex: bool = False, layout: str = 'constrained') -> tuple[Any, list[Any]]:
    """A Figure of ``width`` × ``height`` inches on an Agg canvas of its own, and its
    rows × cols axes as a list, row by row. ``layout`` is matplotlib's layout engine
    ('constrained' or 'tight').

    Raises:
        FigureError: matplotlib cannot be imported.
    """
    require_matplotlib()
    # Imported here: matplotlib is slow to import and only the plots need it.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig, list(fig.subplots(rows, cols, sharex=sharex, squeeze=False).flat)


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG at ``path`` (its directory must exist); returns the path.

    Raises:
        OSError: the file cannot be written.
    """
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path


def grid(ax: Any, which: str = 'major') -> None:
    """The package's axes grid: light lines at the ``which`` ticks ('major', 'both')."""
    ax.grid(True, which=which, alpha=0.3)


# --- a bag's report -------------------------------------------------------------------

def _figure(rows: int) -> tuple[Any, list[Any]]:
    return new_figure(8.0, 2.6 * rows, rows)


def _final_window(a: BagAnalysis) -> np.ndarray:
    return a.t >= a.t[-1] - 2.0 * a.period - 1e-9


def mark_trips(ax, trips: Sequence[Trip], t_lo: float, t_hi: float) -> int:
    """A dashed vertical line at each trip in [t_lo, t_hi] on ``ax``, labelled with its
    cause (``trip: <cause>``, legend label and text at the top). Returns how many."""
    n = 0
    for trip in trips:
        if not (t_lo - 1e-9 <= trip.t <= t_hi + 1e-9):
            continue
        ax.axvline(trip.t, color=TRIP_COLOR, ls='--', lw=1.0, label=f'trip: {trip.cause}')
        ax.text(trip.t, 0.98, f' trip: {trip.cause} ', transform=ax.get_xaxis_transform(),
                rotation=90, ha='right', va='top', fontsize='small', color=TRIP_COLOR)
        n += 1
    return n


def plot_figures(analysis: BagAnalysis) -> dict[str, Any]:
    """The report's figures by file name: torque.png (xd and Tl, whole run and last two
    periods), error.png (e1, with the open-loop e1 when given), voltage.png (u) and
    adaptive.png (λ̂1, λ̂2) when the bag has them. Every time axis marks the
    controller's trips that fall in its span (:func:`mark_trips`).

    Raises:
        FigureError: matplotlib cannot be imported.
    """
    a = analysis
    title = f'{a.path.name} ({a.scenario_name})'
    fin = _final_window(a)
    figures: dict[str, Any] = {}
    span = (float(a.t[0]), float(a.t[-1]))
    zoom_span = (float(a.t[fin][0]), float(a.t[-1]))

    fig, (full, zoom) = _figure(2)
    for ax, sel, what in ((full, slice(None), 'whole run'), (zoom, fin, 'last two periods')):
        ax.plot(a.t[sel], a.xd[sel], label='reference xd', color='tab:blue')
        ax.plot(a.t[sel], a.torque[sel], label='measured Tl', color='tab:red', lw=0.8)
        ax.set(xlabel='t (s)', ylabel='torque (N·m)', title=f'{title}: torque, {what}')
        grid(ax)
        mark_trips(ax, a.trips, *(span if sel is not fin else zoom_span))
    full.legend(loc='upper right', ncols=2, fontsize='small', framealpha=0.85)
    figures['torque.png'] = fig

    fig, (full, zoom) = _figure(2)
    for ax, sel, what in ((full, slice(None), 'whole run'), (zoom, fin, 'last two periods')):
        if a.open_loop is not None:
            ol = a.open_loop
            ol_sel = slice(None) if sel is not fin else _final_window(ol)
            ax.plot(ol.t[ol_sel], ol.error[ol_sel], color='0.6', lw=0.8,
                    label=f'open loop ({ol.path.name})')
        ax.plot(a.t[sel], a.error[sel], color='tab:red', lw=0.8, label='e1 = Tl − xd')
        ax.set(xlabel='t (s)', ylabel='error (N·m)', title=f'{title}: tracking error, {what}')
        grid(ax)
        mark_trips(ax, a.trips, *(span if sel is not fin else zoom_span))
    full.legend(loc='upper right', ncols=2, fontsize='small', framealpha=0.85)
    figures['error.png'] = fig

    if a.voltage is not None:
        fig, (ax,) = _figure(1)
        ax.plot(a.t, a.voltage, color='tab:green', lw=0.8)
        ax.set(xlabel='t (s)', ylabel='u (V)', title=f'{title}: motor voltage')
        grid(ax)
        mark_trips(ax, a.trips, *span)
        figures['voltage.png'] = fig

    labels = [x for x in ADAPTIVE_LABELS if x in a.internals]
    if labels:
        fig, axes = _figure(len(labels))
        for ax, label in zip(axes, labels):
            ax.plot(a.t, a.internals[label], color='tab:purple')
            ax.set(xlabel='t (s)', ylabel=ADAPTIVE_LABELS[label],
                   title=f'{title}: adaptive estimate {ADAPTIVE_LABELS[label]} ({label})')
            grid(ax)
            mark_trips(ax, a.trips, *span)
        figures['adaptive.png'] = fig
    return figures


def write_plots(analysis: BagAnalysis, out_dir: str | os.PathLike[str]) -> list[Path]:
    """:func:`plot_figures` as PNG files in an existing directory; returns the files
    written.

    Raises:
        FigureError: matplotlib cannot be imported.
        OSError: a file cannot be written.
    """
    out = Path(out_dir)
    return [save_figure(fig, out / name) for name, fig in plot_figures(analysis).items()]


@dataclass(frozen=True)
class ErrorTrace:
    """One controller's torque error for an overlay: ``label`` (legend), ``t`` (s),
    ``error`` e1 = Tl − xd (N·m), optional matplotlib ``color`` and ``style``."""

    label: str
    t: np.ndarray
    error: np.ndarray
    color: str | None = None
    style: str = '-'

    @classmethod
    def from_analysis(cls, label: str, analysis: BagAnalysis, color: str | None = None
                      ) -> ErrorTrace:
        """The error of an analysed bag (:func:`analyze_bag`)."""
        return cls(label, analysis.t, analysis.error, color)


def error_overlay(traces: Sequence[ErrorTrace], title: str):
    """A figure like the paper's Figs. 4, 5, 7 and 9: the torque errors of several
    controllers over time on one axis, drawn in the given order (the first behind),
    one line per trace, with a legend.

    Raises:
        FigureError: no traces, or a trace whose t and error differ in shape.
    """
    if not traces:
        raise FigureError(f'{title}: no traces to overlay')
    fig, (ax,) = new_figure(8.0, 3.6)
    for tr in traces:
        t, e = np.asarray(tr.t, dtype=float), np.asarray(tr.error, dtype=float)
        if t.ndim != 1 or t.shape != e.shape:
            raise FigureError(f'{title}: trace {tr.label!r} has t {t.shape} and error {e.shape}')
        ax.plot(t, e, tr.style, color=tr.color, lw=0.8, label=tr.label)
    ax.set(xlabel='t (s)', ylabel='e1 = Tl − xd (N·m)', title=title)
    grid(ax)
    ax.legend(loc='upper right', fontsize='small', framealpha=0.85)
    return fig


def write_error_overlay(traces: Sequence[ErrorTrace], path: str | os.PathLike[str],
                        title: str) -> Path:
    """:func:`error_overlay` saved as a PNG at ``path`` (its directory must exist).

    Raises:
        FigureError: as error_overlay.
        OSError: the file cannot be written.
    """
    return save_figure(error_overlay(traces, title), path)


def membership_figure():
    """The paper's Fig. 3: the seven Gaussian membership functions NB … PB of
    ``ptss_aftc.control.fuzzy`` (Eq. 12) over the universe [−3, 3].

    Raises:
        FigureError: matplotlib cannot be imported.
    """
    from ptss_aftc.control import fuzzy

    z = np.linspace(-fuzzy.UNIVERSE, fuzzy.UNIVERSE, 601)
    mu = np.array([fuzzy.memberships(float(v)) for v in z])
    fig, (ax,) = new_figure(8.0, 3.2)
    for k, (label, b) in enumerate(zip(fuzzy.LABELS, fuzzy.CENTERS)):
        ax.plot(z, mu[:, k], lw=1.2, label=label)
        ax.annotate(label, (b, 1.0), textcoords='offset points', xytext=(0, 4),
                    ha='center', fontsize='small')
    ax.set(xlabel='z (scaled input, universe [−3, 3])', ylabel='membership μk(z)',
           ylim=(0.0, 1.12),
           title=f'Membership functions, Eq. (12): μk(z) = exp(−(z − bk)²/(2h²)), '
           f'bk = {fuzzy.CENTERS[0]:g} … {fuzzy.CENTERS[-1]:g}, h = {fuzzy.H:.4f}')
    grid(ax)
    return fig


def write_membership_functions(path: str | os.PathLike[str]) -> Path:
    """:func:`membership_figure` saved as a PNG at ``path`` (its directory must exist).

    Raises:
        OSError: the file cannot be written.
    """
    return save_figure(membership_figure(), path)


# --- frequency responses ------------------------------------------------------------

def bode_figure(measured: FrequencySamples, models: Mapping[str, TransferFunction] | None = None,
                title: str = '', marks: Mapping[str, float] | None = None,
                measured_label: str = 'measured') -> Any:
    """Bode diagram: magnitude (dB) and phase (deg) over log frequency (rad/s).

    Args:
        measured: data, drawn as markers.
        models: label -> transfer function, drawn as lines over the data's span.
        title: figure title.
        marks: label -> frequency (rad/s), drawn as vertical lines.
        measured_label: legend entry of the data.

    Raises:
        FigureError: no samples to draw.
    """
    w = np.asarray(measured.omega, dtype=float)
    h = np.asarray(measured.response, dtype=complex)
    if w.size == 0:
        raise FigureError('nothing to plot: no frequency-response samples')
    fig, (ax_mag, ax_ph) = new_figure(8.0, 6.5, 2, sharex=True, layout='tight')
    ax_mag.semilogx(w, 20 * np.log10(np.abs(h)), 'o', ms=3, label=measured_label)
    ax_ph.semilogx(w, np.degrees(np.unwrap(np.angle(h))), 'o', ms=3)
    dense = np.geomspace(w[0], w[-1], 400) if w.size > 1 else w
    for label, tf in (models or {}).items():
        g = tf.freqresp(dense)
        ax_mag.semilogx(dense, 20 * np.log10(np.abs(g)), '-', label=label)
        ax_ph.semilogx(dense, np.degrees(np.unwrap(np.angle(g))), '-')
    for label, wm in (marks or {}).items():
        for ax in (ax_mag, ax_ph):
            ax.axvline(wm, ls='--', lw=0.8, color='gray')
        ax_mag.annotate(label, (wm, 0.02), xycoords=('data', 'axes fraction'),
                        rotation=90, fontsize=8, ha='right', va='bottom')
    ax_mag.set_ylabel('magnitude (dB)')
    ax_ph.set_ylabel('phase (deg)')
    ax_ph.set_xlabel('frequency (rad/s)')
    for ax in (ax_mag, ax_ph):
        grid(ax, 'both')
    ax_mag.legend(fontsize=8)
    if title:
        ax_mag.set_title(title)
    return fig


def write_bode_plot(path: str | os.PathLike[str], measured: FrequencySamples,
                    models: Mapping[str, TransferFunction] | None = None, title: str = '',
                    marks: Mapping[str, float] | None = None,
                    measured_label: str = 'measured') -> Path:
    """:func:`bode_figure` saved as a PNG at ``path`` (its directory must exist).

    Raises:
        FigureError: as bode_figure.
        OSError: the file cannot be written.
    """
    return save_figure(bode_figure(measured, models, title, marks, measured_label), path,
                       dpi=120)
