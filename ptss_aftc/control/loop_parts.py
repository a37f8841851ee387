"""What the observer-based baselines (``adrc``, ``dob``) share: the AFTC's actuator-velocity
estimate and the velocity-synchronizing voltage it gives, the reference's rates, and the
voltages still on their way to the plant.

* :class:`ActuatorSync`: ω̂a, ω̂a' from the identified actuator model (Eq. 71) driven by
  θd and, with an observer bandwidth, corrected by the measured actuator angle
  θm - Tl/Ks_hat (Eq. 16): the estimate the AFTC's μ2 (Eq. 28) and D6 use, built the same
  way. The voltage that moves the unloaded motor with the actuator,
  u_sync = (Jm_hat·ω̂a' + Bm_hat·ω̂a)/Km_hat (Eq. 15 with Tl = Tf = 0), is the feed-forward
  the AFTC's D4 gives along μ2.
* :class:`ReferenceRates`: xd' (analytic when the reference generator gives it, else a
  filtered difference, decision 6) and xd'' (the same filter on xd').
* :class:`VoltageHistory`: the voltage the plant holds now, ``delay`` ticks after it was
  computed, for an observer that compares the plant with the voltage it really got.

Plain Python; no ROS.
"""
from __future__ import annotations

from collections import deque

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.control_input import ControlInput, FilteredRate
from ptss_aftc.control.lti import DiscreteLti, LtiObserver, TransferFunction

__all__ = ['ActuatorSync', 'ReferenceRates', 'VoltageHistory']


class ActuatorSync:
    """ω̂a (rad/s), ω̂a' (rad/s²) and the velocity-synchronizing voltage u_sync (V).

    Raises:
        ValueError: an unstable actuator model (ω̂a would diverge).
        LtiError: no observer for the model at this bandwidth (lti.LtiObserver).
    """

    def __init__(self, model: NominalModel, bandwidth: float, dt: float):
        self.model = model
        self.bandwidth = float(bandwidth)
        self._tf = TransferFunction.from_coefficients(model.actuator_num, model.actuator_den)
        if not self._tf.is_stable():
            raise ValueError(f'actuator model {model.actuator_num}/{model.actuator_den} is '
                             f'unstable (poles {self._tf.poles()}): ω̂a would diverge')
        self._est = self._make(dt)

    def _make(self, dt: float) -> DiscreteLti:
        if self.bandwidth > 0.0:
            return LtiObserver(self._tf, dt, self.bandwidth)
        return DiscreteLti(self._tf, dt)

    def reset(self) -> None:
        self._est.reset()

    def step(self, inp: ControlInput, dt: float) -> tuple[float, float]:
        """(ω̂a, ω̂a') after this sample; a new dt rediscretizes, keeping the state."""
        est = self._est
        if abs(est.dt - dt) > 1e-12 * dt:
            x = est.x
            est = self._est = self._make(dt)
            est.x = x
        if isinstance(est, LtiObserver):
            _, w, a = est.correct_and_step(inp.theta_d, inp.theta_m - inp.torque / self.model.Ks)
        else:
            _, w, a = est.step(inp.theta_d)
        return w, a

    def voltage(self, omega_a: float, alpha_a: float) -> float:
        """u_sync = (Jm_hat·ω̂a' + Bm_hat·ω̂a)/Km_hat (V): Eq. (15) for ωm = ω̂a, unloaded."""
        m = self.model
        return (m.Jm * alpha_a + m.Bm * omega_a) / m.Km


class ReferenceRates:
    """(xd', xd'') in N·m/s, N·m/s²: xd' analytic if the sample carries it, else the
    backward difference through a first-order low-pass at ``cutoff_hz``; xd'' the same
    filter on xd'."""

    def __init__(self, cutoff_hz: float):
        self._rate = FilteredRate(cutoff_hz)
        self._rate2 = FilteredRate(cutoff_hz)

    def reset(self) -> None:
        self._rate.reset()
        self._rate2.reset()

    def step(self, inp: ControlInput, dt: float) -> tuple[float, float]:
        if inp.xd_dot is not None:
            self._rate.hold(inp.xd)
            xd_dot = inp.xd_dot
        else:
            xd_dot = self._rate.update(inp.xd, dt)
        return xd_dot, self._rate2.update(xd_dot, dt)


class VoltageHistory:
    """The voltages computed but not yet applied: ``push(u)`` returns the one the plant
    holds over this period, computed ``delay`` ticks ago (0 V before the first)."""

    def __init__(self, delay: int):
        self.delay = int(delay)
        self.reset()

    def reset(self) -> None:
        self._queue: deque[float] = deque([0.0] * self.delay)

    def pending(self) -> tuple[float, ...]:
        """The voltages the plant holds over the coming ``delay`` periods, the first one
        now (``push`` returns it next)."""
        return tuple(self._queue)

    def push(self, u: float) -> float:
        if self.delay == 0:
            return u
        self._queue.append(u)
        return self._queue.popleft()
