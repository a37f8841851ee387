"""One factory for every controller on the common step interface."""
from __future__ import annotations

from ptss_aftc.control.aftc import PRESETS, AftcController, AftcGains, NominalModel
from ptss_aftc.control.baselines import PID_PRESETS, FuzzyController, FuzzyGains, OpenLoop, PidController, PidGains
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput, ControllerInputError

CONTROLLERS: tuple[str, ...] = ('aftc', 'pid', 'fuzzy', 'open_loop')

__all__ = ['CONTROLLERS', 'INTERNAL_LABELS', 'ControlInput', 'ControllerInputError',
           'make_controller']


def make_controller(name: str, *, voltage_limit: float = 10.0, rate_hz: float = 2000.0,
                    aftc_gains: AftcGains | str = 'default', model: NominalModel = NominalModel(),
                    adapt: bool = True, pid_gains: PidGains | str = 'retuned',
                    fuzzy_gains: FuzzyGains = FuzzyGains()):
    """A controller by name: 'aftc', 'pid', 'fuzzy' or 'open_loop'.

    ``aftc_gains`` and ``pid_gains`` take a gains object or a preset name.

    Raises:
        ValueError: unknown controller or preset name.
    """
    if name == 'aftc':
        if isinstance(aftc_gains, str):
            if aftc_gains not in PRESETS:
                raise ValueError(f'unknown AFTC preset {aftc_gains!r}; known: {sorted(PRESETS)}')
            aftc_gains = PRESETS[aftc_gains]
        return AftcController(aftc_gains, model, voltage_limit=voltage_limit, rate_hz=rate_hz,
                              adapt=adapt)
    if name == 'pid':
        if isinstance(pid_gains, str):
            if pid_gains not in PID_PRESETS:
                raise ValueError(f'unknown PID preset {pid_gains!r}; known: {sorted(PID_PRESETS)}')
            pid_gains = PID_PRESETS[pid_gains]
        return PidController(pid_gains, voltage_limit=voltage_limit)
    if name == 'fuzzy':
        return FuzzyController(fuzzy_gains, voltage_limit=voltage_limit)
    if name == 'open_loop':
        return OpenLoop(voltage_limit=voltage_limit)
    raise ValueError(f'unknown controller {name!r}; known: {", ".join(CONTROLLERS)}')
