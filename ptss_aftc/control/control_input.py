"""What every controller gets each tick, and the checks all of them share."""
from __future__ import annotations

from dataclasses import dataclass
import math

from ptss_aftc.errors import PtssError

__all__ = ['INTERNAL_LABELS', 'ControllerInputError', 'ControlInput', 'check_step', 'clamp',
           'FilteredRate']

INTERNAL_LABELS: tuple[str, ...] = (
    'xd', 'x1', 'e1', 'e2', 'mu', 'omega_a_hat', 'lambda1_hat', 'lambda2_hat',
    'K1', 'K2', 'psi1', 'psi2', 'Tc_hat', 'u')
"""What every controller's ``internals()`` holds and the node publishes on aftc/internal,
in this order (docs/interface.md): reference and torque xd, x1 (N·m); errors e1 (N·m), e2
(rad/s); virtual velocity μ and actuator velocity estimate ω̂a (rad/s); the adaptive
scalars λ̂1, λ̂2; the loop gains K1 = k1 + λ̂1ψ1 (rad/s per N·m) and K2 = k2 + λ̂2ψ2 (V per
rad/s) after their D2 bounds; the robust terms ψ1, ψ2; the Coulomb friction estimate T̂c
(N·m, D7); the voltage u (V). A controller without a quantity reports 0 for it."""


class ControllerInputError(PtssError, ValueError):
    """A sample or a time step that a controller must not act on."""


@dataclass(frozen=True)
class ControlInput:
    """One sample of the loop, SI units.

    torque: x1 = Tl, the torque-sensor reading (N·m); theta_m, omega_m: loading-motor
    angle (rad) and velocity x2 (rad/s); theta_d: actuator angle command (rad);
    xd: torque reference (N·m); xd_dot: its derivative (N·m/s) when the reference
    generator knows it, else None (the controller then filters a derivative).
    """

    torque: float
    theta_m: float
    omega_m: float
    theta_d: float
    xd: float
    xd_dot: float | None = None


def check_step(inp: ControlInput, dt: float) -> None:
    """Raise ControllerInputError unless dt > 0 and every field is finite."""
    try:
        total = inp.torque + inp.theta_m + inp.omega_m + inp.theta_d + inp.xd + dt
        if inp.xd_dot is not None:
            total += inp.xd_dot
        if dt > 0.0 and math.isfinite(total):
            return  # fast path: a sum is finite only if every term is
    except TypeError:
        pass
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ControllerInputError(f'time step dt must be a finite number > 0 s, got {dt!r}')
    for name in ('torque', 'theta_m', 'omega_m', 'theta_d', 'xd'):
        v = getattr(inp, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ControllerInputError(f'input {name} must be a finite number, got {v!r}')
    if inp.xd_dot is not None and not (isinstance(inp.xd_dot, (int, float)) and math.isfinite(inp.xd_dot)):
        raise ControllerInputError(f'input xd_dot must be a finite number or None, got {inp.xd_dot!r}')


def clamp(value: float, limit: float) -> float:
    return limit if value > limit else (-limit if value < -limit else value)


class FilteredRate:
    """Rate of a sampled signal: the backward difference through a first-order
    low-pass, y += a·((x - x_prev)/dt - y), a = 1 - exp(-2π·cutoff_hz·dt); 0 until a
    second sample. ``hold(x)`` records a sample without filtering (when the rate is
    known analytically)."""

    def __init__(self, cutoff_hz: float):
        self.cutoff_hz = cutoff_hz
        self.reset()

    def reset(self) -> None:
        self.prev: float | None = None
        self.value = 0.0

    def hold(self, x: float) -> None:
        self.prev = x

    def update(self, x: float, dt: float) -> float:
        if self.prev is not None:
            a = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
            self.value += a * ((x - self.prev) / dt - self.value)
        self.prev = x
        return self.value
