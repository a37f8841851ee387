"""What the supervisor (ptss_aftc.control.supervisor) needs of a configuration and of a
core controller, as protocols. Plain Python; no ROS."""
from __future__ import annotations

from typing import Callable, Mapping, Protocol

from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.loss_of_control import LossOfControlLimits

__all__ = ['Core', 'LoopConfig', 'Mover']


class LoopConfig(Protocol):
    """What the supervisor reads of a controller configuration
    (ptss_aftc.params.controller_params.ControllerConfig); times in s, N·m, V."""

    rate_hz: float
    sensor_timeout: float
    command_timeout: float
    reference_timeout: float
    torque_limit: float
    voltage_limit: float
    reference_mode: str
    reference_gradient: float
    loss_of_control: LossOfControlLimits
    input_conflict: str


class Core(Protocol):
    """A core controller (ptss_aftc.control.registry.make_controller's object)."""

    def step(self, inp: ControlInput, dt: float) -> float: ...
    def internals(self) -> Mapping[str, float]: ...
    def reset(self) -> None: ...


# Moves a core to a new configuration: move(core, old, new) -> core.
Mover = Callable[[Core, LoopConfig, LoopConfig], Core]
