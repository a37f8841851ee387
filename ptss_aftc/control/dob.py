"""Disturbance-observer-based (DOB) composite torque control: a baseline a lab would pick
instead of the AFTC.

The loading motor's torque balance, Eq. (15), with the measured shaft torque Tl and
motor velocity ωm, gives the voltage-equivalent disturbance

    d = (Jm·ωm' + Bm·ωm + Tl)/Km - u = (Td - Tf)/Km + model error,

(Km, Jm, Bm the identified values of Table 1): the nominal-model inverse of the motor
shows whatever the voltage does not explain. The observer estimates it through a
binomial Q-filter of relative degree 2, Q(s) = (3τs + 1)/(τs + 1)³, τ = 1/q_bandwidth
(so Q·(Jm·s + Bm) is strictly proper, and 1 - Q vanishes to second order at low
frequency):

    d̂ = Q·(Jm·s + Bm)/Km·ωm + Q·Tl/Km - Q·u_held,

u_held the clamped voltage the plant holds, ``loop_delay`` = d ticks old (a time-delay
DOB). The actuator does not enter: its motion reaches the motor only through Tl,
which is measured. The composite law is a PID on the torque error beside the
nominal-model inverse of the torque loop (the voltage that moves the motor along
θm = r/Ks + θa, Eq. 16: the reference's and the velocity-synchronizing feed-forward)
and the disturbance compensation:

    u = kp·e + ki·∫e + kd·ė + (r + (Jm·r'' + Bm·r')/Ks)/Km + u_sync - d̂,
    u_sync = (Jm·ω̂a' + Bm·ω̂a)/Km,   e = xd - Tl,

ω̂a, ω̂a' the AFTC's actuator-velocity estimate (``loop_parts.ActuatorSync``), r the
reference d periods on (Taylor in the filtered xd', xd''), when u acts. Each filter is
the exact zero-order-hold discretization of its transfer function (``lti.DiscreteLti``),
the measurements held over the period they describe: ωm[k], the encoder difference,
is the mean velocity over the last period, Tl over it the mean of its two ends.
Anti-windup: the integral holds while the output saturates in the direction of the
error (as the PID baseline), and the observer takes the clamped voltage, so d̂ does
not wind up either. Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import (INTERNAL_LABELS, ControlInput, FilteredRate,
                                             check_step, clamp)
from ptss_aftc.control.loop_parts import ActuatorSync, ReferenceRates, VoltageHistory
from ptss_aftc.control.lti import DiscreteLti, TransferFunction

__all__ = ['DobGains', 'DOB_PRESETS', 'q_filters', 'DobController']


@dataclass(frozen=True)
class DobGains:
    """Q-filter bandwidth (rad/s), PID gains on the torque error, the latency the law is
    designed for, the velocity synchronization and the reference-rate filter.

    The preset ``default`` is the result of
    ``python -m ptss_sim.closed_loop.tune_baselines dob``: a coordinate search over
    (q_bandwidth, kp, ki, kd, loop_delay) on the nominal plant with tuning signals that
    are none of the paper's tests (a fixed-shaft two-tone reference and a two-tone
    actuator motion) at three samples of delay; the objective is the sum of the two
    runs' RMS torque errors relative to the reference and to the open loop, among the
    candidates that keep control with no delay, with one sample more than three, and
    with the motor's torque constant 10 dB above its identified value (the margins the
    AFTC's gain box keeps, D2). docs/baselines.md gives its figures.
    """

    q_bandwidth: float = field(metadata=dict(
        unit='rad/s', low=1.0, high=2e4,
        description='DOB: bandwidth 1/τ of the Q-filter (3τs + 1)/(τs + 1)³ of the '
                    'disturbance observer'))
    kp: float = field(metadata=dict(
        unit='V/(N·m)', low=0.0, high=100.0,
        description='DOB: proportional gain on the torque error xd - Tl; >= 0, as a '
                    'negative gain is positive feedback'))
    ki: float = field(metadata=dict(
        unit='V/(N·m·s)', low=0.0, high=1e5,
        description='DOB: integral gain on the torque error xd - Tl; >= 0'))
    kd: float = field(default=0.0, metadata=dict(
        unit='V·s/(N·m)', low=0.0, high=10.0,
        description='DOB: derivative gain on the filtered rate of xd - Tl; >= 0 (0: PI)'))
    derivative_cutoff_hz: float = field(default=500.0, metadata=dict(
        unit='Hz', low=0.0, low_open=True, high=1e5,
        description='DOB: cut-off of the first-order low-pass on the error rate'))
    loop_delay: int = field(default=3, metadata=dict(
        unit='samples', low=0, high=20,
        description='DOB: the sample-to-voltage latency designed for: the observer takes '
                    'the voltage this many ticks old, the feed-forward the reference this '
                    'far ahead'))
    velocity_sync: bool = field(default=True, metadata=dict(
        description='DOB: velocity-synchronizing feed-forward (Jm·ω̂a\' + Bm·ω̂a)/Km '
                    '(off: ablation only)'))
    sync_bandwidth: float = field(default=300.0, metadata=dict(
        unit='rad/s', low=0.0, high=1e4,
        description='DOB: bandwidth of the actuator-model observer behind ω̂a, as the '
                    'AFTC\'s observer_bandwidth (D6); 0 = open-loop model'))
    reference_cutoff_hz: float = field(default=100.0, metadata=dict(
        unit='Hz', low=0.0, low_open=True, high=1e5,
        description='DOB: cut-off of the low-pass on the filtered xd\' and xd\'\' that '
                    'predict the reference loop_delay periods ahead'))


DOB_PRESETS: dict[str, DobGains] = {
    # The search's result (DobGains' docstring), as it prints it.
    'default': DobGains(q_bandwidth=210.0, kp=0.01, ki=0.0, kd=2.8e-5, loop_delay=4),
}


def q_filters(model: NominalModel, q_bandwidth: float) -> tuple[TransferFunction,
                                                                 TransferFunction]:
    """(Q, Q·(Jm·s + Bm)/Km): Q(s) = (3τs + 1)/(τs + 1)³, τ = 1/q_bandwidth (s); the
    second maps the motor velocity (rad/s) to a voltage (V).

    Raises:
        ValueError: q_bandwidth not a finite number > 0.
    """
    if not (math.isfinite(q_bandwidth) and q_bandwidth > 0.0):
        raise ValueError(f'DOB gain q_bandwidth must be a finite number > 0 rad/s, got '
                         f'{q_bandwidth!r}')
    tau = 1.0 / q_bandwidth
    num_q = np.array([3.0 * tau, 1.0])
    den_q = np.poly1d([tau, 1.0]) ** 3
    motor = np.array([model.Jm, model.Bm]) / model.Km
    q = TransferFunction.from_coefficients(num_q, den_q.coeffs)
    return q, TransferFunction.from_coefficients(np.polymul(num_q, motor), den_q.coeffs)


class DobController:
    """The DOB composite torque loop on the common step interface.

    Raises:
        ValueError: a voltage_limit or a gain that is not a finite number in its range,
            or an unstable actuator model.
    """

    name = 'dob'

    def __init__(self, gains: DobGains = DOB_PRESETS['default'],
                 model: NominalModel = NominalModel(), voltage_limit: float = 10.0,
                 rate_hz: float = 2000.0):
        if not (math.isfinite(voltage_limit) and voltage_limit > 0.0):
            raise ValueError(f'voltage_limit must be a finite number > 0 V, got {voltage_limit!r}')
        for key in ('kp', 'ki', 'kd', 'sync_bandwidth'):
            v = getattr(gains, key)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'DOB gain {key} must be finite and >= 0, got {v!r}')
        self.model = model
        self.voltage_limit = float(voltage_limit)
        self.gains = gains
        self._sync = ActuatorSync(model, gains.sync_bandwidth, 1.0 / rate_hz)
        self._history = VoltageHistory(gains.loop_delay)
        self._rate = FilteredRate(gains.derivative_cutoff_hz)
        self._refs = ReferenceRates(gains.reference_cutoff_hz)
        self._design(1.0 / rate_hz)
        self.reset()

    def _design(self, dt: float) -> None:
        q, q_motor = q_filters(self.model, self.gains.q_bandwidth)
        self._dt = dt
        self._q_u = DiscreteLti(q, dt)        # Q·u_held
        self._q_w = DiscreteLti(q_motor, dt)  # Q·(Jm·s + Bm)/Km·ωm
        self._q_t = DiscreteLti(q, dt)        # Q·Tl (÷ Km)

    def reset(self) -> None:
        """Back to rest: filters, actuator model and integral at 0, no voltage on its
        way."""
        for part in (self._q_u, self._q_w, self._q_t, self._sync, self._rate, self._refs,
                     self._history):
            part.reset()
        self._integral = 0.0
        self._torque_prev = 0.0
        self._internals = dict.fromkeys(INTERNAL_LABELS, 0.0)
        self._internals.update(d_hat=0.0, u_sync=0.0, u_ff=0.0, integral=0.0)

    def internals(self) -> dict[str, float]:
        """INTERNAL_LABELS (the AFTC's quantities this law has not are 0; omega_a_hat is
        ω̂a) and the disturbance estimate d_hat, u_sync and the reference's feed-forward
        u_ff (V), the error integral (N·m·s)."""
        return dict(self._internals)

    def retune(self, gains: DobGains, settings: LoopSettings) -> None:
        """New PID gains and voltage limit in place: integral and filters carry over (the
        registry rebuilds the law for a new q_bandwidth, loop_delay or sync_bandwidth)."""
        self.gains = gains
        self.voltage_limit = settings.voltage_limit
        self._rate.cutoff_hz = gains.derivative_cutoff_hz
        self._refs = ReferenceRates(gains.reference_cutoff_hz)

    def step(self, inp: ControlInput, dt: float) -> float:
        """One control period: the voltage u (V), clamped to ±voltage_limit.

        Raises:
            ControllerInputError: dt <= 0 or not finite, or a non-finite input.
        """
        check_step(inp, dt)
        filters = (self._q_u, self._q_w, self._q_t)
        if abs(dt - self._dt) > 1e-12 * dt:
            states = [f.x for f in filters]
            self._design(dt)
            for f, x in zip((self._q_u, self._q_w, self._q_t), states):
                f.x = x
        g, m = self.gains, self.model
        omega_a = alpha_a = u_sync = 0.0
        if g.velocity_sync:
            omega_a, alpha_a = self._sync.step(inp, dt)
            u_sync = self._sync.voltage(omega_a, alpha_a)
        # The measurements of the period just ended, then d̂ over it (Q·u_held: u up to now).
        self._q_w.step(inp.omega_m)
        self._q_t.step(0.5 * (inp.torque + self._torque_prev))
        self._torque_prev = inp.torque
        d_hat = (self._q_w.outputs(0.0)[0] + self._q_t.outputs(0.0)[0] / m.Km
                 - self._q_u.outputs(0.0)[0])
        e = inp.xd - inp.torque
        de = self._rate.update(e, dt)
        # The reference loop_delay periods ahead, when the voltage acts, through the inverse.
        xd_dot, xd_ddot = self._refs.step(inp, dt)
        tau = g.loop_delay * dt
        r_dot = xd_dot + tau * xd_ddot
        r = inp.xd + tau * (xd_dot + 0.5 * tau * xd_ddot)
        u_ff = (r + (m.Jm * xd_ddot + m.Bm * r_dot) / m.Ks) / m.Km
        u = g.kp * e + g.ki * self._integral + g.kd * de + u_ff + u_sync - d_hat
        if math.isfinite(u):
            u_out = clamp(u, self.voltage_limit)
            if u == u_out or (u > u_out) != (e > 0.0):
                self._integral += e * dt
            self._q_u.step(self._history.push(u_out))
        else:  # an input beyond the rig's ranges overflowed: 0 V, the filters to rest
            self.reset()
            u_out = d_hat = u_ff = 0.0
        out = self._internals
        out.update(xd=inp.xd, x1=inp.torque, e1=inp.torque - inp.xd, omega_a_hat=omega_a,
                   u=u_out, d_hat=d_hat, u_sync=u_sync, u_ff=u_ff, integral=self._integral)
        return u_out
