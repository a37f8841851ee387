"""Baseline controllers on the AFTC's step interface: open loop, PID, fuzzy.

All take a ControlInput and dt (s) and return a voltage (V) clamped to the limit.
The torque error is e = xd - Tl (N·m). Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import (INTERNAL_LABELS, ControlInput, FilteredRate,
                                             check_step, clamp)
from ptss_aftc.control.fuzzy import CENTERS, memberships, scale

__all__ = ['OpenLoop', 'PidGains', 'PID_PRESETS', 'PidController', 'FuzzyGains',
           'FUZZY_PRESETS', 'rule_consequent', 'FuzzyController']


def _internals(inp: ControlInput, u: float) -> dict[str, float]:
    """INTERNAL_LABELS for a baseline: xd, x1 = Tl, e1 = x1 - xd (N·m) and u (V); the
    AFTC's other quantities are 0."""
    out = dict.fromkeys(INTERNAL_LABELS, 0.0)
    out.update(xd=inp.xd, x1=inp.torque, e1=inp.torque - inp.xd, u=u)
    return out


_REST = ControlInput(0.0, 0.0, 0.0, 0.0, 0.0)


class _ErrorFeedback:
    """What PID and fuzzy share: gains, voltage limit, the filtered error rate, internals."""

    def __init__(self, gains, voltage_limit: float):
        self.gains = gains
        self.voltage_limit = voltage_limit
        self.reset()

    def reset(self) -> None:
        self._rate = FilteredRate(self.gains.derivative_cutoff_hz)
        self._internals = _internals(_REST, 0.0)

    def internals(self) -> dict[str, float]:
        return dict(self._internals)

    def retune(self, gains: PidGains | FuzzyGains, settings: LoopSettings) -> None:
        """New gains and voltage limit in place; the filtered error rate (and PID's
        integral) carry over."""
        self.gains = gains
        self.voltage_limit = settings.voltage_limit

    def _error_and_rate(self, inp: ControlInput, dt: float) -> tuple[float, float]:
        """e = xd - Tl (N·m) and its filtered rate (N·m/s), after checking the input."""
        check_step(inp, dt)
        e = inp.xd - inp.torque
        self._rate.cutoff_hz = self.gains.derivative_cutoff_hz
        return e, self._rate.update(e, dt)


class OpenLoop:
    """u = 0: the motor is driven only by the actuator (Table 2's open-loop row)."""

    name = 'open_loop'

    def __init__(self, voltage_limit: float = 10.0):
        self.voltage_limit = voltage_limit
        self._internals = _internals(_REST, 0.0)

    def reset(self) -> None:
        self._internals = _internals(_REST, 0.0)

    def internals(self) -> dict[str, float]:
        return dict(self._internals)

    def retune(self, gains: None, settings: LoopSettings) -> None:
        """The new voltage limit (nothing else to take)."""
        self.voltage_limit = settings.voltage_limit

    def step(self, inp: ControlInput, dt: float) -> float:
        check_step(inp, dt)
        self._internals = _internals(inp, 0.0)
        return 0.0


@dataclass(frozen=True)
class PidGains:
    """kp (V/N·m), ki (V/(N·m·s)), kd (V·s/N·m); derivative low-pass cut-off (Hz)."""

    kp: float = field(metadata=dict(
        unit='V/(N·m)', low=0.0, high=100.0,
        description='PID proportional gain on the torque error xd - Tl; >= 0, as a '
                    'negative gain is positive feedback'))
    ki: float = field(metadata=dict(
        unit='V/(N·m·s)', low=0.0, high=1e5,
        description='PID integral gain on the torque error xd - Tl; >= 0'))
    kd: float = field(metadata=dict(
        unit='V·s/(N·m)', low=0.0, high=10.0,
        description='PID derivative gain on the filtered rate of xd - Tl; >= 0'))
    derivative_cutoff_hz: float = field(default=200.0, metadata=dict(
        unit='Hz', low=0.0, low_open=True, high=1e5,
        description='cut-off of the first-order low-pass on the PID error rate'))


PID_PRESETS: dict[str, PidGains] = {
    # Retuned for the 2 kHz sampled loop: a lower proportional gain and enough derivative
    # to damp the shaft resonance (sqrt(Ks/Jm) = 209 rad/s, ζ = 0.11 open loop). The
    # first preset is the default.
    'retuned': PidGains(kp=0.15, ki=10.0, kd=2e-4, derivative_cutoff_hz=500.0),
    # Section 5.1 of the paper, read in SI units.
    'paper': PidGains(kp=0.7, ki=0.1, kd=0.0001),
}


class PidController(_ErrorFeedback):
    """Parallel PID on the torque error, derivative on the filtered error, output limit
    with anti-windup by conditional integration (the integrator holds while the output
    saturates in the direction of the error)."""

    name = 'pid'

    def __init__(self, gains: PidGains = PID_PRESETS['retuned'], voltage_limit: float = 10.0):
        for key in ('kp', 'ki', 'kd'):
            v = getattr(gains, key)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'PID gain {key} must be finite and >= 0, got {v!r}')
        super().__init__(gains, voltage_limit)

    def reset(self) -> None:
        super().reset()
        self._integral = 0.0

    def step(self, inp: ControlInput, dt: float) -> float:
        e, de = self._error_and_rate(inp, dt)
        g = self.gains
        u = g.kp * e + g.ki * self._integral + g.kd * de
        u_out = clamp(u, self.voltage_limit)
        if u == u_out or (u > u_out) != (e > 0.0):
            self._integral += e * dt
        self._internals = _internals(inp, u_out)
        return u_out


@dataclass(frozen=True)
class FuzzyGains:
    """Scaling of the fuzzy PD controller (decision 9).

    e_span (N·m) and de_span (N·m/s) map the error and its rate onto [-3, 3]; the
    defuzzified output in [-1, 1] is multiplied by u_scale (V).
    """

    e_span: float = field(default=30.0, metadata=dict(
        unit='N·m', low=1e-2, high=1e4,
        description='fuzzy PD: the torque-error universe mapped onto [-3, 3] (divides)'))
    de_span: float = field(default=6000.0, metadata=dict(
        unit='N·m/s', low=1e-2, high=1e8,
        description='fuzzy PD: the error-rate universe mapped onto [-3, 3] (divides)'))
    u_scale: float = field(default=4.0, metadata=dict(
        unit='V', low=0.0, high=100.0,
        description='fuzzy PD: voltage of a defuzzified output of 1; >= 0, as a negative '
                    'scale is positive feedback'))
    derivative_cutoff_hz: float = field(default=200.0, metadata=dict(
        unit='Hz', low=0.0, low_open=True, high=1e5,
        description='fuzzy PD: cut-off of the first-order low-pass on the error rate'))


FUZZY_PRESETS: dict[str, FuzzyGains] = {'default': FuzzyGains()}


def rule_consequent(i: int, j: int) -> float:
    """Rule table: IF e is L_i AND ė is L_j THEN u = clip((b_i + b_j)/3, -1, 1).

    The classic diagonal (MacVicar-Whelan) table of a fuzzy PD controller: the
    output label grows with the sum of the input labels, saturating at NB/PB.
    """
    return max(-1.0, min(1.0, (CENTERS[i] + CENTERS[j]) / 3.0))


class FuzzyController(_ErrorFeedback):
    """Fuzzy PD controller with the AFTC's membership functions, no adaptation.

    Zero-order T-S inference over the full 7×7 grid (product t-norm, centre-average
    defuzzifier, Eq. 8-11), with the rule table of :func:`rule_consequent`.
    """

    name = 'fuzzy'
    _TABLE = [[rule_consequent(i, j) for j in range(7)] for i in range(7)]

    def __init__(self, gains: FuzzyGains = FuzzyGains(), voltage_limit: float = 10.0):
        super().__init__(gains, voltage_limit)

    def step(self, inp: ControlInput, dt: float) -> float:
        e, de = self._error_and_rate(inp, dt)
        g = self.gains
        me = memberships(scale(e, g.e_span))
        md = memberships(scale(de, g.de_span))
        num = den = 0.0
        for i, a in enumerate(me):
            row = self._TABLE[i]
            for j, b in enumerate(md):
                w = a * b
                num += w * row[j]
                den += w
        u_out = clamp(g.u_scale * num / den, self.voltage_limit)
        self._internals = _internals(inp, u_out)
        return u_out
