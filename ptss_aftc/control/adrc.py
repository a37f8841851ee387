"""Linear active disturbance rejection control (ADRC) of the loading torque: a baseline a
lab would pick instead of the AFTC.

The torque dynamics of Eq. (15)-(17), with ωa the actuator velocity, are

    Tl'' = b0·u - a0·Tl - a1·Tl' - (Ks/Jm)·(Jm·ωa' + Bm·ωa) + f,
    b0 = Ks·Km/Jm,  a0 = Ks/Jm,  a1 = Bm/Jm,

f the rest (friction Tf, Td, model error; Ks, Km, Jm, Bm here are the identified values
of Table 1). A third-order extended state observer (ESO) estimates z1 = Tl, z2 = Tl' and
the total disturbance z3 = f from the measured torque, with the nominal shaft dynamics
(a0, a1) and the actuator's motion, estimated as the AFTC estimates it (ω̂a, ω̂a':
``loop_parts.ActuatorSync``), in its model. The law cancels what the observer knows
and places the error dynamics at the controller bandwidth ωc:

    u0 = ωc²·(r - p1) + 2ωc·(r' - p2) + xd''
    u  = (u0 + a0·p1 + a1·p2 - p3 + b0n·u_sync)/b0,   u_sync = (Jm·ω̂a' + Bm·ω̂a)/Km

u_sync is the velocity-synchronizing feed-forward (the voltage that moves the unloaded
motor with the actuator; the AFTC's μ2 with its D4 feed-forward), b0n = Ks·Km/Jm and
b0 = b0_scale·b0n the input gain of observer and law (LADRC's third tuning knob). A
voltage computed now acts ``loop_delay`` = d periods later, so the law acts on the
state then: p = (p1, p2, p3) is the observer's estimate run d periods on through its
model with the voltages already on their way (a state predictor), and r, r' the
reference d periods on (Taylor in xd', xd''). The ESO is the exact zero-order-hold
discretization of its model, a current estimator whose three poles sit at
exp(-ωo·T) (Ackermann's formula on the time-scaled model), fed the voltage the plant
really holds, clamped and d ticks old: that is also its anti-windup, as the only
integrator of the law is z3. Plain Python (numpy for the design only); no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput, check_step, clamp
from ptss_aftc.control.loop_parts import ActuatorSync, ReferenceRates, VoltageHistory
from ptss_aftc.control.lti import zoh

__all__ = ['AdrcGains', 'ADRC_PRESETS', 'eso_design', 'AdrcController']


@dataclass(frozen=True)
class AdrcGains:
    """ESO and controller bandwidths (rad/s), the input gain's scale, the latency the law
    is designed for, the velocity synchronization and the reference-rate filter.

    The preset ``default`` is the result of
    ``python -m ptss_sim.closed_loop.tune_baselines adrc``: a grid over (omega_o,
    omega_c, b0_scale) then a coordinate search over those and loop_delay, on the
    nominal plant with tuning signals that are none of the paper's tests (a fixed-shaft
    two-tone reference and a two-tone actuator motion) at three samples of delay; the
    objective is the sum of the two runs' RMS torque errors relative to the reference
    and to the open loop, among the candidates that keep control with no delay, with
    one sample more than three, and with the motor's torque constant 10 dB above its
    identified value (the margins the AFTC's gain box keeps, D2). docs/baselines.md
    gives its figures.
    """

    omega_o: float = field(metadata=dict(
        unit='rad/s', low=1.0, high=2e4,
        description='ADRC: bandwidth of the extended state observer, its three poles at '
                    'exp(-omega_o·T)'))
    omega_c: float = field(metadata=dict(
        unit='rad/s', low=0.0, high=1e4,
        description='ADRC: controller bandwidth, u0 = omega_c²·(xd - z1) + '
                    '2·omega_c·(xd\' - z2) + xd\'\''))
    b0_scale: float = field(default=1.0, metadata=dict(
        unit='1', low=0.1, high=10.0,
        description='ADRC: the input gain b0 of observer and law as a multiple of the '
                    'identified Ks·Km/Jm (above 1: a lower loop gain, more margin)'))
    loop_delay: int = field(default=3, metadata=dict(
        unit='samples', low=0, high=20,
        description='ADRC: the sample-to-voltage latency designed for: the observer takes '
                    'the voltage this many ticks old, the law the state and reference '
                    'predicted this far ahead'))
    velocity_sync: bool = field(default=True, metadata=dict(
        description='ADRC: velocity-synchronizing feed-forward (Jm·ω̂a\' + Bm·ω̂a)/Km and '
                    'the actuator motion in the observer model (off: ablation only)'))
    sync_bandwidth: float = field(default=300.0, metadata=dict(
        unit='rad/s', low=0.0, high=1e4,
        description='ADRC: bandwidth of the actuator-model observer behind ω̂a, as the '
                    'AFTC\'s observer_bandwidth (D6); 0 = open-loop model'))
    reference_cutoff_hz: float = field(default=100.0, metadata=dict(
        unit='Hz', low=0.0, low_open=True, high=1e5,
        description='ADRC: cut-off of the low-pass on the filtered xd\' and on xd\'\', '
                    'the reference feed-forward and prediction'))


ADRC_PRESETS: dict[str, AdrcGains] = {
    # The search's result (AdrcGains' docstring), as it prints it.
    'default': AdrcGains(omega_o=1000.0, omega_c=400.0, b0_scale=2.0, loop_delay=3),
}


def eso_design(model: NominalModel, dt: float, omega_o: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ad, Bd, Lc) of the ESO for a period dt (s): z[k+1] = Ad·ẑ[k] + Bd·v[k] with
    v = b0·u + the actuator terms (N·m/s²) held, ẑ = z + Lc·(Tl - z1) the current
    estimate; eig(Ad - Ad·Lc·C) = exp(-omega_o·dt), three times.

    Raises:
        ValueError: dt or omega_o not a finite number > 0.
    """
    if not (math.isfinite(dt) and dt > 0.0 and math.isfinite(omega_o) and omega_o > 0.0):
        raise ValueError(f'ESO needs dt > 0 s and omega_o > 0 rad/s, got {dt!r}, {omega_o!r}')
    a0, a1 = model.Ks / model.Jm, model.Bm / model.Jm
    a = np.array([[0.0, 1.0, 0.0], [-a0, -a1, 1.0], [0.0, 0.0, 0.0]])
    b = np.array([0.0, 1.0, 0.0])
    ad, bd = zoh(a, b, dt)
    # Ackermann on the time-scaled state (z1, dt·z2, dt²·z3): its observability matrix
    # is well conditioned where the plain one has a condition number near dt^-3.
    s = np.diag([1.0, dt, dt * dt])
    ad_s = s @ ad @ np.linalg.inv(s)
    c = np.array([1.0, 0.0, 0.0])
    obs = np.vstack([c, c @ ad_s, c @ ad_s @ ad_s])
    p = math.exp(-omega_o * dt)
    shifted = ad_s - p * np.eye(3)
    lp_s = shifted @ shifted @ shifted @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0]))
    lc = np.linalg.solve(s, np.linalg.solve(ad_s, lp_s))
    return ad, bd, lc


class AdrcController:
    """The linear ADRC torque loop on the common step interface.

    Raises:
        ValueError: a voltage_limit or a gain that is not a finite number in its range,
            or an unstable actuator model.
    """

    name = 'adrc'

    def __init__(self, gains: AdrcGains = ADRC_PRESETS['default'],
                 model: NominalModel = NominalModel(), voltage_limit: float = 10.0,
                 rate_hz: float = 2000.0):
        if not (math.isfinite(voltage_limit) and voltage_limit > 0.0):
            raise ValueError(f'voltage_limit must be a finite number > 0 V, got {voltage_limit!r}')
        for key in ('omega_o', 'omega_c', 'sync_bandwidth'):
            v = getattr(gains, key)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'ADRC gain {key} must be finite and >= 0, got {v!r}')
        self.model = model
        self.voltage_limit = float(voltage_limit)
        self.gains = gains
        self._b0_nominal = model.Ks * model.Km / model.Jm
        self._b0 = self._b0_nominal * gains.b0_scale
        self._a0, self._a1 = model.Ks / model.Jm, model.Bm / model.Jm
        self._sync = ActuatorSync(model, gains.sync_bandwidth, 1.0 / rate_hz)
        self._refs = ReferenceRates(gains.reference_cutoff_hz)
        self._history = VoltageHistory(gains.loop_delay)
        self._design(1.0 / rate_hz)
        self.reset()

    def _design(self, dt: float) -> None:
        ad, bd, lc = eso_design(self.model, dt, self.gains.omega_o)
        self._dt = dt
        self._ad = [list(map(float, row)) for row in ad]
        self._bd = list(map(float, bd))
        self._lc = list(map(float, lc))

    def reset(self) -> None:
        """Back to rest: the observer at z = 0, the actuator model at rest, no voltage on
        its way."""
        self._sync.reset()
        self._refs.reset()
        self._history.reset()
        self._z = [0.0, 0.0, 0.0]  # the ESO's prediction for the coming sample
        self._internals = dict.fromkeys(INTERNAL_LABELS, 0.0)
        self._internals.update(z1=0.0, z2=0.0, z3=0.0, d_hat=0.0, u_sync=0.0)

    def internals(self) -> dict[str, float]:
        """INTERNAL_LABELS (the AFTC's quantities this law has not are 0; omega_a_hat is
        ω̂a) and z1 (N·m), z2 (N·m/s), z3 (N·m/s²), the total disturbance as a voltage
        d_hat = z3/b0 and u_sync (V)."""
        return dict(self._internals)

    def retune(self, gains: AdrcGains, settings: LoopSettings) -> None:
        """New bandwidths and voltage limit in place: the observer state carries over
        (the registry rebuilds the law for a new loop_delay or sync_bandwidth)."""
        self.gains = gains
        self.voltage_limit = settings.voltage_limit
        self._b0 = self._b0_nominal * gains.b0_scale
        self._refs = ReferenceRates(gains.reference_cutoff_hz)
        self._design(self._dt)

    def _advance(self, z1: float, z2: float, z3: float, v: float
                 ) -> tuple[float, float, float]:
        """The ESO model one period on from (z1, z2, z3) with v (N·m/s²) held."""
        ad, bd = self._ad, self._bd
        return (ad[0][0] * z1 + ad[0][1] * z2 + ad[0][2] * z3 + bd[0] * v,
                ad[1][0] * z1 + ad[1][1] * z2 + ad[1][2] * z3 + bd[1] * v,
                ad[2][0] * z1 + ad[2][1] * z2 + ad[2][2] * z3 + bd[2] * v)

    def step(self, inp: ControlInput, dt: float) -> float:
        """One control period: the voltage u (V), clamped to ±voltage_limit.

        Raises:
            ControllerInputError: dt <= 0 or not finite, or a non-finite input.
        """
        check_step(inp, dt)
        if abs(dt - self._dt) > 1e-12 * dt:
            self._design(dt)
        g, b0 = self.gains, self._b0
        omega_a = alpha_a = u_sync = 0.0
        if g.velocity_sync:
            omega_a, alpha_a = self._sync.step(inp, dt)
            u_sync = self._sync.voltage(omega_a, alpha_a)
        xd_dot, xd_ddot = self._refs.step(inp, dt)
        zb, lc = self._z, self._lc
        innovation = inp.torque - zb[0]
        z1, z2, z3 = (zb[0] + lc[0] * innovation, zb[1] + lc[1] * innovation,
                      zb[2] + lc[2] * innovation)
        # The voltage computed now acts loop_delay periods on: the law takes the observer's
        # state and the reference then, the state predicted with the voltages on their way.
        f_sync = self._b0_nominal * u_sync  # the actuator terms of the model (N·m/s²)
        p1, p2, p3 = z1, z2, z3
        for u_j in self._history.pending():
            p1, p2, p3 = self._advance(p1, p2, p3, b0 * u_j - f_sync)
        tau = g.loop_delay * dt
        wc = g.omega_c
        r_dot = xd_dot + tau * xd_ddot
        r = inp.xd + tau * (xd_dot + 0.5 * tau * xd_ddot)
        u0 = wc * wc * (r - p1) + 2.0 * wc * (r_dot - p2) + xd_ddot
        u = (u0 + self._a0 * p1 + self._a1 * p2 - p3 + f_sync) / b0
        if math.isfinite(u):
            u_out = clamp(u, self.voltage_limit)
        else:  # an input beyond the rig's ranges overflowed: 0 V, the observer to rest
            u_out, z1, z2, z3 = 0.0, inp.torque, 0.0, 0.0
        self._z = list(self._advance(z1, z2, z3, b0 * self._history.push(u_out) - f_sync))
        out = self._internals
        out.update(xd=inp.xd, x1=inp.torque, e1=inp.torque - inp.xd, omega_a_hat=omega_a,
                   u=u_out, z1=z1, z2=z2, z3=z3, d_hat=z3 / b0, u_sync=u_sync)
        return u_out
