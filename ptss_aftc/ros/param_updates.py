"""Live parameter updates of the controller node: a preset brings its gains, a set is
checked as a whole, the loop's own parameters are refused while it runs.

Plain functions over rclpy ``Parameter`` objects (no node, no DDS); the node calls
them from its pre-set and on-set parameter callbacks and hands the resulting
configuration to its supervisor, which swaps it in at the start of the next tick.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping

from rclpy.parameter import Parameter

from ptss_aftc.params.controller_params import ControllerConfig, controller_table, with_preset
from ptss_aftc.params.spec import ParameterError, Value

# Parameters that would stop or break the running loop, refused while active (why).
LOOP_PARAMS: dict[str, str] = {
    'use_sim_time': 'the loop timer runs on the node clock, and switching clocks stops it '
                    '(no tick, no 0 V, no /diagnostics) until the other clock runs',
    'trigger': 'the loop is built for one trigger at activation (a timer or the sample '
               'callback)',
}


def add_preset_gains(params: list[Parameter]) -> list[Parameter]:
    """``params``, and when they set a ``<controller>.preset`` (``aftc.preset``) to a known
    preset, every gain of that preset they do not set themselves (an unknown preset is
    left to the check, which names it)."""
    given = {p.name: p.value for p in params}
    try:
        filled = with_preset(given)
    except ParameterError:
        return params
    return params + [Parameter(n, value=v) for n, v in filled.items() if n not in given]


def refused_while_active(params: list[Parameter], current: Callable[[str], Any],
                         node_name: str) -> str | None:
    """Why the running loop refuses ``params`` (a loop parameter changing from its
    ``current(name)`` value), or None."""
    for p in params:
        if p.name in LOOP_PARAMS and p.value != current(p.name):
            return (f'parameter {p.name} cannot change while the controller is active: '
                    f'{LOOP_PARAMS[p.name]}; deactivate it first (ros2 lifecycle set '
                    f'{node_name} deactivate)')
    return None


def checked_update(values: Mapping[str, Value],
                   params: list[Parameter]) -> tuple[dict[str, Value], ControllerConfig]:
    """``values`` with ``params`` applied (names outside the table ignored), each value
    and the whole set checked: the new values and their configuration.

    Raises:
        ParameterError: a value out of its range, or a set that is not a valid
            configuration; the message names the parameter.
    """
    table = controller_table()
    proposed = dict(values)
    for p in params:
        if p.name in table:
            proposed[p.name] = table[p.name].check(p.value)
    return proposed, ControllerConfig.from_values(proposed)
