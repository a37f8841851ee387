"""The controller registry: one :class:`ControllerEntry` per control law (its name, gains
presets, how to build it, when new gains keep its state), and one factory for all.

A new controller is its module (a law implementing
:class:`~ptss_aftc.control.contract.Controller`, its gains a frozen dataclass whose fields
carry the parameter metadata) plus one :func:`register` call; the parameter table
(``ptss_aftc.params.controller_params``), the batch runner and the controller node
take it from here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ptss_aftc.control.adrc import ADRC_PRESETS, AdrcController, AdrcGains
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import PRESETS, AftcGains, NominalModel
from ptss_aftc.control.baselines import (FUZZY_PRESETS, PID_PRESETS, FuzzyController,
                                         OpenLoop, PidController)
from ptss_aftc.control.contract import Controller, LoopSettings
from ptss_aftc.control.dob import DOB_PRESETS, DobController, DobGains
from ptss_aftc.errors import PtssError

__all__ = ['RegistryError', 'ControllerEntry', 'register', 'unregister', 'controller_names',
           'controller_entries', 'controller_entry', 'make_controller']


class RegistryError(PtssError, ValueError):
    """An unknown controller or preset, or a name registered twice."""


def _always(old: Any, new: Any) -> bool:
    return True


@dataclass(frozen=True, eq=False)
class ControllerEntry:
    """One control law of the registry.

    ``presets`` maps preset names to gains (instances of one frozen dataclass whose
    fields become the ``<name>.<field>`` parameters); the first is the default; empty
    for a law without gains. ``build(gains, settings)`` makes a fresh controller.
    ``keeps_state(old_gains, new_gains)`` says whether a controller built with
    ``old_gains`` may take ``new_gains`` in place (``retune``), given the same rate and
    plant model. ``preset_parameter``, if given, is the description of a
    ``<name>.preset`` parameter that loads a preset's gains.
    """

    name: str
    build: Callable[[Any, LoopSettings], Controller]
    presets: Mapping[str, Any] = field(default_factory=dict)
    keeps_state: Callable[[Any, Any], bool] = _always
    preset_parameter: str = ''

    @property
    def default_gains(self) -> Any:
        """The gains of the first preset (None for a law without gains)."""
        return next(iter(self.presets.values()), None)

    def gains(self, preset: str) -> Any:
        """The gains of preset ``preset``.

        Raises:
            RegistryError: no such preset.
        """
        if preset not in self.presets:
            known = ', '.join(sorted(self.presets)) or 'none'
            raise RegistryError(f'unknown {self.name} preset {preset!r}; known: {known}')
        return self.presets[preset]


_REGISTRY: dict[str, ControllerEntry] = {}


def register(entry: ControllerEntry) -> ControllerEntry:
    """Add ``entry`` to the registry (after the ones there); returns it.

    Raises:
        RegistryError: its name is taken, or not a parameter name part.
    """
    if entry.name in _REGISTRY:
        raise RegistryError(f'controller {entry.name!r} is registered already')
    if not entry.name.isidentifier():
        raise RegistryError(f'controller name {entry.name!r} must be an identifier')
    _REGISTRY[entry.name] = entry
    return entry


def unregister(name: str) -> None:
    """Remove controller ``name`` from the registry.

    Raises:
        RegistryError: it is not registered.
    """
    controller_entry(name)
    del _REGISTRY[name]


def controller_names() -> tuple[str, ...]:
    """The registered controllers' names, in registration order."""
    return tuple(_REGISTRY)


def controller_entries() -> tuple[ControllerEntry, ...]:
    """The registered controllers, in registration order."""
    return tuple(_REGISTRY.values())


def controller_entry(name: str) -> ControllerEntry:
    """The entry of controller ``name``.

    Raises:
        RegistryError: no such controller.
    """
    if name not in _REGISTRY:
        raise RegistryError(f'unknown controller {name!r}; known: {", ".join(_REGISTRY)}')
    return _REGISTRY[name]


def make_controller(name: str, gains: Any = None, *, voltage_limit: float = 10.0,
                    rate_hz: float = 2000.0, model: NominalModel = NominalModel(),
                    adapt: bool = True, latency: int = 0) -> Controller:
    """A fresh controller of a registered law, in its initial state.

    Parameters
    ----------
    name : str
        A registered controller (:func:`controller_names`: ``'aftc'``, ``'pid'``,
        ``'fuzzy'``, ``'open_loop'``, ``'adrc'``, ``'dob'`` and any registered since).
    gains : gains object, str or None, optional
        The law's gains: an instance of its gains dataclass (for the AFTC
        :class:`~ptss_aftc.control.aftc_gains.AftcGains`, whose fields state their
        units), the name of one of its presets (``'default'``, ``'paper'``, ...), or
        None for its first preset. Ignored by a law without gains.
    voltage_limit : float, optional
        Output clamp (V, > 0): every voltage the controller returns is within
        ±voltage_limit.
    rate_hz : float, optional
        Control rate (Hz, > 0) the law is built for (the AFTC's observer
        discretization and loop-gain box); ``step`` still takes each period's ``dt``
        (s).
    model : NominalModel, optional
        The off-line identified plant (Table 1: Km N·m/V, Ks N·m/rad, Jm kg·m²,
        Bm N·m·s/rad, g1_min, g2_min) a model-based law compensates with.
    adapt : bool, optional
        Whether the adaptive laws run (False holds them at their initial values; a
        law without adaptation ignores it).
    latency : int, optional
        The loop's sample-to-voltage latency (samples, >= 0) that the AFTC's
        ``loop_delay`` 'auto' is designed for (ptss_aftc.control.loop_delay).

    Returns
    -------
    Controller
        A law on the common step interface
        (:class:`~ptss_aftc.control.contract.Controller`): ``step(inp, dt)`` returns
        the voltage (V). The AFTC runs its law compiled where numba is installed and
        ``PTSS_NO_JIT`` is unset (its backend 'auto'), with the same numbers.

    Raises
    ------
    RegistryError
        Unknown controller or preset name.
    ValueError
        The law refuses the gains or settings (its message says why).
    """
    entry = controller_entry(name)
    if isinstance(gains, str):
        gains = entry.gains(gains)
    elif gains is None:
        gains = entry.default_gains
    return entry.build(gains, LoopSettings(rate_hz, voltage_limit, model, adapt, latency))


def _aftc_keeps_state(old: AftcGains, new: AftcGains) -> bool:
    # The actuator-model observer is built for its bandwidth (D6).
    return old.observer_bandwidth == new.observer_bandwidth


def _build_aftc(gains: AftcGains, s: LoopSettings) -> Controller:
    """The AFTC, its law compiled where numba is installed and PTSS_NO_JIT unset (the
    same numbers as Python: AftcController's backend 'auto')."""
    return AftcController(gains, s.model, voltage_limit=s.voltage_limit, rate_hz=s.rate_hz,
                          adapt=s.adapt, latency=s.latency)


register(ControllerEntry(
    'aftc', _build_aftc,
    PRESETS, _aftc_keeps_state,
    'AFTC gain preset; setting it loads the preset into every aftc.* gain not set in the '
    'same call'))
register(ControllerEntry('pid', lambda g, s: PidController(g, voltage_limit=s.voltage_limit),
                         PID_PRESETS))
register(ControllerEntry('fuzzy', lambda g, s: FuzzyController(g, voltage_limit=s.voltage_limit),
                         FUZZY_PRESETS))
register(ControllerEntry('open_loop', lambda g, s: OpenLoop(voltage_limit=s.voltage_limit)))


def _adrc_keeps_state(old: AdrcGains, new: AdrcGains) -> bool:
    # The voltage history and the actuator-model observer are built for these.
    return (old.loop_delay, old.sync_bandwidth, old.velocity_sync) == (
        new.loop_delay, new.sync_bandwidth, new.velocity_sync)


def _dob_keeps_state(old: DobGains, new: DobGains) -> bool:
    # The Q-filters are built for their bandwidth, as in ADRC the history and observer.
    return (old.q_bandwidth, old.loop_delay, old.sync_bandwidth, old.velocity_sync) == (
        new.q_bandwidth, new.loop_delay, new.sync_bandwidth, new.velocity_sync)


register(ControllerEntry(
    'adrc', lambda g, s: AdrcController(g, s.model, s.voltage_limit, s.rate_hz),
    ADRC_PRESETS, _adrc_keeps_state))
register(ControllerEntry(
    'dob', lambda g, s: DobController(g, s.model, s.voltage_limit, s.rate_hz),
    DOB_PRESETS, _dob_keeps_state))
