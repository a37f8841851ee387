"""Loading-test scenarios: the paper's four experiments and test signals.

A scenario generates the actuator angle command θd(t) (rad), the torque reference
xd(t) (N·m) and its derivative xd'(t) (N·m/s), all analytic, for scalar or array t.
``period`` is the t_p used by eF (Table 2: the last two periods of the command).
Plain numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from ptss_aftc.errors import PtssError

__all__ = ['ScenarioError', 'Signal', 'Sine', 'Chirp', 'MultiSine', 'Table', 'Scenario',
           'K_TG', 'SCENARIOS', 'get_scenario', 'load_csv_scenario', 'table_scenario']


class ScenarioError(PtssError, ValueError):
    """An unknown scenario or invalid signal parameters."""


@dataclass(frozen=True)
class Signal:
    """Base: the zero signal."""

    def value(self, t):
        return np.zeros_like(np.asarray(t, dtype=float))

    def derivative(self, t):
        return np.zeros_like(np.asarray(t, dtype=float))


@dataclass(frozen=True)
class Sine(Signal):
    """amplitude · sin(2π f t + phase)."""

    amplitude: float
    frequency: float
    phase: float = 0.0

    def value(self, t):
        return self.amplitude * np.sin(2 * np.pi * self.frequency * np.asarray(t, float) + self.phase)

    def derivative(self, t):
        w = 2 * np.pi * self.frequency
        return self.amplitude * w * np.cos(w * np.asarray(t, float) + self.phase)


@dataclass(frozen=True)
class Chirp(Signal):
    """Linear chirp amplitude · sin(2π (f0 t + (f1 - f0) t² / (2 T))), f0 → f1 over T s,
    faded in and out over ``fade`` s so it starts and ends at rest."""

    amplitude: float
    f0: float
    f1: float
    sweep_time: float
    fade: float = 0.25

    def _phase(self, t):
        k = (self.f1 - self.f0) / self.sweep_time
        return 2 * np.pi * (self.f0 * t + 0.5 * k * t * t), 2 * np.pi * (self.f0 + k * t)

    def _window(self, t):
        tt = np.clip(t, 0.0, self.sweep_time)
        f = self.fade
        up = np.clip(tt / f, 0.0, 1.0)
        down = np.clip((self.sweep_time - tt) / f, 0.0, 1.0)
        w = np.sin(0.5 * np.pi * np.minimum(up, down)) ** 2
        dw_up = np.where((tt < f) & (up <= down), np.pi / f * np.sin(np.pi * up) / 2, 0.0)
        dw_down = np.where((self.sweep_time - tt < f) & (down < up), -np.pi / f * np.sin(np.pi * down) / 2, 0.0)
        return w, dw_up + dw_down

    def value(self, t):
        t = np.asarray(t, float)
        tt = np.clip(t, 0.0, self.sweep_time)
        ph, _ = self._phase(tt)
        w, _ = self._window(t)
        return self.amplitude * w * np.sin(ph)

    def derivative(self, t):
        t = np.asarray(t, float)
        tt = np.clip(t, 0.0, self.sweep_time)
        ph, dph = self._phase(tt)
        w, dw = self._window(t)
        inside = (t >= 0.0) & (t <= self.sweep_time)
        return np.where(inside, self.amplitude * (dw * np.sin(ph) + w * dph * np.cos(ph)), 0.0)


@dataclass(frozen=True)
class MultiSine(Signal):
    """Σ a_i sin(2π f_i t + φ_i) with Schroeder phases (low crest factor)."""

    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]

    def _phases(self):
        n = len(self.frequencies)
        return np.array([-np.pi * k * (k + 1) / n for k in range(n)])

    def value(self, t):
        t = np.asarray(t, float)[..., None]
        a, f = np.asarray(self.amplitudes), np.asarray(self.frequencies)
        return np.sum(a * np.sin(2 * np.pi * f * t + self._phases()), axis=-1)

    def derivative(self, t):
        t = np.asarray(t, float)[..., None]
        a, f = np.asarray(self.amplitudes), np.asarray(self.frequencies)
        return np.sum(a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + self._phases()), axis=-1)


@dataclass(frozen=True)
class Table(Signal):
    """Samples (t_i, v_i) interpolated linearly, held at the ends (e.g. from a CSV)."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    def value(self, t):
        return np.interp(np.asarray(t, float), self.times, self.values)

    def derivative(self, t):
        tt, vv = np.asarray(self.times), np.asarray(self.values)
        slopes = np.diff(vv) / np.diff(tt)
        idx = np.clip(np.searchsorted(tt, np.asarray(t, float), side='right') - 1, 0, len(slopes) - 1)
        inside = (np.asarray(t, float) >= tt[0]) & (np.asarray(t, float) < tt[-1])
        return np.where(inside, slopes[idx], 0.0)


@dataclass(frozen=True)
class Scenario:
    """One loading test: actuator command, torque reference and how to judge it.

    If ``gradient`` is set, the torque reference is gradient · θd(t) (gradient
    loading, N·m/rad) and ``reference`` is ignored.
    """

    name: str
    description: str
    duration: float
    period: float
    theta_d_signal: Signal = field(default_factory=Signal)
    reference: Signal = field(default_factory=Signal)
    gradient: float | None = None
    fixed_shaft: bool = False

    def theta_d(self, t):
        return self.theta_d_signal.value(t)

    def xd(self, t):
        if self.gradient is not None:
            return self.gradient * self.theta_d_signal.value(t)
        return self.reference.value(t)

    def xd_dot(self, t):
        if self.gradient is not None:
            return self.gradient * self.theta_d_signal.derivative(t)
        return self.reference.derivative(t)

    @property
    def moves_actuator(self) -> bool:
        return not self.fixed_shaft and type(self.theta_d_signal) is not Signal

    def with_duration(self, duration: float) -> 'Scenario':
        if not (math.isfinite(duration) and duration >= 2 * self.period):
            raise ScenarioError(
                f'duration must be at least two periods ({2 * self.period} s), got {duration!r}')
        return Scenario(self.name, self.description, duration, self.period, self.theta_d_signal,
                        self.reference, self.gradient, self.fixed_shaft)


K_TG = 100.0  # N·m/rad, the paper's gradient-loading coefficient


def _builtin() -> dict[str, Scenario]:
    return {
        'static_1hz': Scenario(
            'static_1hz', 'static loading, shaft fixed, xd = 80 sin(2π·1 t) N·m (Fig. 4)',
            duration=10.0, period=1.0, reference=Sine(80.0, 1.0), fixed_shaft=True),
        'static_6hz': Scenario(
            'static_6hz', 'static loading, shaft fixed, xd = 40 sin(2π·6 t) N·m (Fig. 5)',
            duration=10.0, period=1.0 / 6.0, reference=Sine(40.0, 6.0), fixed_shaft=True),
        'extra_torque': Scenario(
            'extra_torque', 'extra-torque elimination, θd = 0.1 sin(8π t) rad, xd = 0 (Fig. 7, Table 2)',
            duration=10.0, period=0.25, theta_d_signal=Sine(0.1, 4.0)),
        'gradient': Scenario(
            'gradient', 'gradient loading, θd = 0.2 sin(4π t) rad, xd = 100 θd N·m (Figs. 8-9)',
            duration=10.0, period=0.5, theta_d_signal=Sine(0.2, 2.0), gradient=K_TG),
        'chirp': Scenario(
            'chirp', 'actuator chirp 0.05 rad, 0.2 → 15 Hz in 20 s, xd = 0 (extra torque vs '
            'frequency; actuator identification)',
            duration=20.0, period=1.0, theta_d_signal=Chirp(0.05, 0.2, 15.0, 20.0)),
        'multisine': Scenario(
            'multisine', 'actuator multi-sine, 30 tones 0.5-15 Hz on a 0.5 Hz grid, 0.005 rad '
            'each, Schroeder phases, xd = 0 (actuator identification)',
            duration=12.0, period=2.0,
            theta_d_signal=MultiSine((0.005,) * 30, tuple(0.5 * k for k in range(1, 31)))),
    }


SCENARIOS: dict[str, Scenario] = _builtin()


def get_scenario(name: str) -> Scenario:
    """A built-in scenario by name.

    Raises:
        ScenarioError: unknown name (the message lists the known ones).
    """
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ScenarioError(
            f'unknown scenario {name!r}; known: {", ".join(sorted(SCENARIOS))}') from None


def load_csv_scenario(path: str, period: float, name: str | None = None) -> Scenario:
    """A scenario from a CSV file with a header and columns t, theta_d, xd (s, rad, N·m).

    Raises:
        ScenarioError: unreadable file, missing columns, non-finite or non-increasing t.
    """
    try:
        data = np.genfromtxt(path, delimiter=',', names=True)
    except (OSError, ValueError) as exc:
        raise ScenarioError(f'cannot read scenario CSV {path}: {exc}') from exc
    names = data.dtype.names or ()
    missing = [c for c in ('t', 'theta_d', 'xd') if c not in names]
    if missing:
        raise ScenarioError(f'{path}: missing column(s) {missing}; need t, theta_d, xd')
    t = np.atleast_1d(data['t'])
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ScenarioError(f'{path}: column t must hold >= 2 finite, increasing times')
    th, xd = np.atleast_1d(data['theta_d']), np.atleast_1d(data['xd'])
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(xd))):
        raise ScenarioError(f'{path}: theta_d and xd must be finite')
    duration = float(t[-1])
    if duration < 2 * period:
        raise ScenarioError(f'{path}: spans {duration} s, shorter than two periods of {period} s')
    moves = bool(np.any(th != 0.0))
    return Scenario(name or f'csv:{path}', f'table from {path}', duration, period,
                    theta_d_signal=Table(tuple(t), tuple(th)) if moves else Signal(),
                    reference=Table(tuple(t), tuple(xd)), fixed_shaft=not moves)


def table_scenario(t, theta_d, xd, period: float, name: str) -> Scenario:
    """A scenario from columns t, theta_d, xd (s, rad, N·m), as :func:`load_csv_scenario`
    builds one from a file (a loading test sends a CSV's table inline to the nodes that
    play it, ``ptss_aftc.loading.play``).

    Raises:
        ScenarioError: columns of different lengths, fewer than two rows, non-finite
            values, non-increasing t, a span shorter than two periods.
    """
    t, th, x = (np.atleast_1d(np.asarray(c, dtype=float)) for c in (t, theta_d, xd))
    if not (t.ndim == th.ndim == x.ndim == 1 and t.size == th.size == x.size):
        raise ScenarioError('scenario table: columns t, theta_d, xd must be of one length')
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ScenarioError('scenario table: column t must hold >= 2 finite, increasing times')
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(x))):
        raise ScenarioError('scenario table: theta_d and xd must be finite')
    if not (math.isfinite(period) and period > 0.0):
        raise ScenarioError(f'scenario table: period must be > 0 s, got {period!r}')
    duration = float(t[-1])
    if duration < 2 * period:
        raise ScenarioError(f'scenario table: spans {duration} s, shorter than two periods '
                            f'of {period} s')
    moves = bool(np.any(th != 0.0))
    return Scenario(name, 'table sent inline', duration, period,
                    theta_d_signal=Table(tuple(t), tuple(th)) if moves else Signal(),
                    reference=Table(tuple(t), tuple(x)), fixed_shaft=not moves)
