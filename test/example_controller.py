"""A test-only control law, to show that a new controller is one module plus one registry
entry: proportional control of the torque error, u = kp·(xd - Tl) (V), clamped.

``ENTRY`` is its registry entry; a test registers it (``registry.register(ENTRY)``) and
removes it again.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput, check_step, clamp
from ptss_aftc.control.registry import ControllerEntry


@dataclass(frozen=True)
class ExampleGains:
    """The one gain of the law."""

    kp: float = field(default=0.1, metadata=dict(
        unit='V/(N·m)', low=0.0, high=1.0, description='example: proportional gain on xd - Tl'))


class ExampleController:
    """u = kp·(xd - Tl), clamped to ±voltage_limit; no state."""

    name = 'example'

    def __init__(self, gains: ExampleGains, voltage_limit: float) -> None:
        self.gains = gains
        self.voltage_limit = voltage_limit
        self.reset()

    def step(self, inp: ControlInput, dt: float) -> float:
        check_step(inp, dt)
        u = clamp(self.gains.kp * (inp.xd - inp.torque), self.voltage_limit)
        self._internals.update(xd=inp.xd, x1=inp.torque, e1=inp.torque - inp.xd, u=u)
        return u

    def reset(self) -> None:
        self._internals = {k: 0.0 for k in INTERNAL_LABELS}

    def internals(self) -> dict[str, float]:
        return dict(self._internals)

    def retune(self, gains: ExampleGains, settings: LoopSettings) -> None:
        self.gains = gains
        self.voltage_limit = settings.voltage_limit


ENTRY = ControllerEntry('example', lambda g, s: ExampleController(g, s.voltage_limit),
                        {'default': ExampleGains()})
