"""The controller contract: the :class:`Controller` protocol every control law implements
and the :class:`LoopSettings` every controller is built for.

A controller turns one sample into one voltage, ``step(inp, dt) -> volts`` (V, clamped
to ``±voltage_limit``), reports its internal signals (``internals()``, floats by label,
at least :data:`~ptss_aftc.control.control_input.INTERNAL_LABELS`), goes back to rest
(``reset()``) and takes new gains and limits in place, keeping its state
(``retune``). Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.control_input import ControlInput

__all__ = ['LoopSettings', 'Controller']


@dataclass(frozen=True)
class LoopSettings:
    """What every controller is built for, whatever its law: the control rate (Hz), the
    output clamp (V), the identified plant it may use (Table 1, Eq. 71) and whether its
    adaptive laws run (a law without adaptation ignores ``adapt``); ``latency`` is the
    loop's sample-to-voltage latency (samples) that a law designed for its delay takes
    when told ``auto`` (the AFTC's ``loop_delay``; ptss_aftc.control.loop_delay)."""

    rate_hz: float = 2000.0
    voltage_limit: float = 10.0
    model: NominalModel = NominalModel()
    adapt: bool = True
    latency: int = 0


@runtime_checkable
class Controller(Protocol):
    """A control law on the common step interface."""

    name: str
    voltage_limit: float  # V, the output clamp

    def step(self, inp: ControlInput, dt: float) -> float:
        """One control period of ``dt`` s: the voltage (V), within ±voltage_limit.

        Raises:
            ControllerInputError: dt <= 0 or not finite, or a non-finite input.
        """

    def reset(self) -> None:
        """Back to rest: every state (estimates, filters, integrals) at its initial value."""

    def internals(self) -> dict[str, float]:
        """The signals of the last step by label (a copy)."""

    def retune(self, gains: Any, settings: LoopSettings) -> None:
        """Take ``gains`` (the law's gains dataclass, or None for a law without gains)
        and the voltage limit and adaptation switch of ``settings`` in place, keeping
        the state (the caller keeps rate and model: a controller is built for those)."""
