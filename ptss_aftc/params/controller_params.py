"""The ROS parameters of the controller node: one table, a function of the controller
registry, and the :class:`ControllerConfig` the node, the batch runner and the demo build
controllers from.

Each :class:`ParamSpec` holds a parameter's name, default, unit, allowed range or
choices, description and whether it is read-only. :func:`controller_table` is the
table: the node's own parameters, then for each registered controller
(``ptss_aftc.control.registry``) its ``<name>.preset`` (if it has one) and one
``<name>.<field>`` per field of its gains dataclass (unit, range and description from
the field's metadata, default from its first preset), then the nominal model
(``model.*``, ``actuator_model.*``, from ``NominalModel``'s fields). The node declares
its ROS parameters from the table and validates updates with :meth:`ParamSpec.check`;
``config/aftc_controller.yaml`` holds the same defaults (``python -m
ptss_sim.parameters`` regenerates it). The ``loss_of_control.*`` defaults come from
``LossOfControlLimits()`` (ptss_aftc/control/loss_of_control.py).

This module imports no rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.contract import Controller, LoopSettings
from ptss_aftc.control.input_conflict import MODE_DESCRIPTION, MODES
from ptss_aftc.control.lti import LtiError, TransferFunction
from ptss_aftc.control.registry import (RegistryError, controller_entries, controller_entry,
                                        controller_names)
from ptss_aftc.control.loss_of_control import LossOfControlLimits
from ptss_aftc.loading.scenarios import K_TG
from ptss_aftc.params.spec import (POSITIVE, REALTIME_PARAMS, ParameterError, ParamSpec, Value,
                                   checked, defaults, from_group, group, parameter_name, table)

__all__ = ['controller_table', 'LOSS_OF_CONTROL_OFF', 'gain_values', 'preset_values',
           'with_preset', 'ControllerConfig', 'retune', 'NO_RT_PROFILE', 'profile_values']

_LOSS = LossOfControlLimits()
# The node's own parameters, after ``controller``.
_NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('rate_hz', 2000.0, 'Hz', 'control rate (timer); read-only: the discretization '
              'and the timer are built for it', low=10.0, high=20000.0, read_only=True),
    ParamSpec('voltage_limit', 10.0, 'V', 'clamp of the voltage u published on '
              'els/motor_voltage: |u| <= voltage_limit', low=0.0, low_open=True, high=100.0),
    ParamSpec('autostart', True, '', 'configure and activate the lifecycle node at start-up '
              '(false: wait in unconfigured for lifecycle transitions)', read_only=True),
    ParamSpec('internal_decimation', 1, 'ticks', 'aftc/internal is published every this many '
              'ticks (1: every tick; els/motor_voltage is always published every tick)',
              low=1, high=1000),
    ParamSpec('trigger', 'timer', '', 'what runs the control step: timer = a timer at rate_hz '
              '(node clock); sample = each valid els/joint_states sample, in its callback (the '
              'rig\'s sample clock paces the loop; a watchdog timer still trips a silent '
              'sensor); refused while active', choices=('timer', 'sample')),
    ParamSpec('sensor_timeout', 0.005, 's', 'watchdog: trip (latched 0 V) when the newest valid '
              'els/joint_states sample is older than this, by header stamp against the node '
              'clock; at least 2 control periods', **POSITIVE, high=1.0),
    ParamSpec('command_timeout', 0.1, 's', 'watchdog: trip when actuator/command, once received, '
              'is older than this (the actuator model cannot follow the actuator)', **POSITIVE,
              high=10.0),
    ParamSpec('reference_timeout', 0.1, 's', 'reference.mode topic: once received, a '
              'load/torque_reference older than this is replaced by xd = 0 (unload), no trip',
              **POSITIVE, high=10.0),
    ParamSpec('torque_limit', 250.0, 'N·m', 'trip (latched 0 V) when |Tl| of a sample exceeds '
              'this; references beyond it are refused; below the 300 N·m sensor range',
              **POSITIVE, high=300.0),
    ParamSpec('loss_of_control.saturation_time', _LOSS.saturation_time, 's', 'trip '
              'loss_of_control (latched 0 V) when |u| has stayed at the voltage limit (>= 0.999·'
              'voltage_limit) for longer than this, lapses up to loss_of_control.gap_time '
              'bridged; 0 disables', low=0.0, high=10.0),
    ParamSpec('loss_of_control.error_limit', _LOSS.error_limit, 'N·m', 'trip loss_of_control '
              'when |e1| = |Tl - xd| has stayed above this for longer than '
              'loss_of_control.error_time, lapses up to loss_of_control.gap_time bridged; '
              '0 disables', low=0.0, high=300.0),
    ParamSpec('loss_of_control.error_time', _LOSS.error_time, 's', 'how long |e1| must stay '
              'above loss_of_control.error_limit before loss_of_control trips', **POSITIVE,
              high=10.0),
    ParamSpec('loss_of_control.gap_time', _LOSS.gap_time, 's', 'longest lapse that does not '
              'end a saturation or large-error episode (a ±limit limit cycle swings rail to '
              'rail in 0.5-3.5 ms at 2 kHz); shorter than the enabled conditions\' times',
              low=0.0, high=1.0),
    ParamSpec('input_conflict', MODES[0], '', MODE_DESCRIPTION, choices=MODES),
    ParamSpec('adapt', True, '', 'AFTC adaptive laws on (false: λ̂ frozen at λ0)'),
    ParamSpec('reference.mode', 'topic', '', 'torque reference: topic = load/torque_reference, '
              'gradient = reference.gradient · θd from actuator/command, scenario = played by '
              'this node from a loading/play request on its own ticks and published on '
              'load/torque_reference (0 N·m while none plays; ptss_aftc.loading.play)',
              choices=('topic', 'gradient', 'scenario')),
    ParamSpec('reference.gradient', K_TG, 'N·m/rad', 'gradient-loading coefficient of '
              'reference.mode gradient: xd = reference.gradient · θd', low=-1e5, high=1e5),
)


def controller_table() -> dict[str, ParamSpec]:
    """The controller node's parameter table, by name, for the controllers registered now
    (the first is the default ``controller``)."""
    specs = [ParamSpec('controller', controller_names()[0], '', 'the control law the node '
                       'runs (ptss_aftc.control.registry)', choices=controller_names()),
             *_NODE_PARAMS]
    for entry in controller_entries():
        if entry.preset_parameter:
            specs.append(ParamSpec(f'{entry.name}.preset', next(iter(entry.presets)), '',
                                   entry.preset_parameter, choices=tuple(sorted(entry.presets))))
        if entry.default_gains is not None:
            specs += group(entry.name, entry.default_gains)
    return table([*specs, *group('model', NominalModel()), *REALTIME_PARAMS])


# Parameter values that switch the loss_of_control trip off, for runs that drive the
# loop beyond what it can follow on purpose (the printed gains, a bandwidth sweep).
LOSS_OF_CONTROL_OFF: dict[str, float] = {'loss_of_control.saturation_time': 0.0,
                                         'loss_of_control.error_limit': 0.0}


def gain_values(controller: str, gains: Any) -> dict[str, Value]:
    """The ``<controller>.<field>`` parameter values of the gains object ``gains``."""
    return {parameter_name(controller, f): getattr(gains, f.name) for f in fields(gains)}


def preset_values(preset: str, controller: str = 'aftc') -> dict[str, Value]:
    """The ``<controller>.<field>`` parameter values of one of the controller's presets.

    Raises:
        ParameterError: unknown controller or preset.
    """
    try:
        entry = controller_entry(controller)
    except RegistryError as exc:
        raise ParameterError(str(exc)) from None
    if preset not in entry.presets:
        name = f'parameter {controller}.preset' if entry.preset_parameter else f'{controller} preset'
        raise ParameterError(f'{name} = {preset!r} rejected: allowed one of '
                             f'{", ".join(sorted(entry.presets)) or "none"}')
    return gain_values(controller, entry.presets[preset])


def with_preset(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with the gains of each ``<controller>.preset`` given filled in wherever a
    ``<controller>.<field>`` is not given explicitly.

    Raises:
        ParameterError: unknown preset.
    """
    out = dict(values)
    for entry in controller_entries():
        key = f'{entry.name}.preset'
        if entry.preset_parameter and key in out:
            for name, value in preset_values(out[key], entry.name).items():
                out.setdefault(name, value)
    return out


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller node builds its core controller from; ``gains`` holds
    every registered controller's gains by controller name (a law without gains has
    none)."""

    controller: str
    rate_hz: float
    voltage_limit: float
    sensor_timeout: float
    command_timeout: float
    reference_timeout: float
    torque_limit: float
    loss_of_control: LossOfControlLimits
    adapt: bool
    reference_mode: str
    reference_gradient: float
    gains: Mapping[str, Any]
    model: NominalModel
    input_conflict: str = MODES[0]
    latency: int = 0  # samples: what aftc.loop_delay auto is designed for (not a parameter)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> 'ControllerConfig':
        """From a full or partial parameter dict (missing names take the defaults).

        Raises:
            ParameterError: a bad name or value, or a nominal model / actuator model
                the controller cannot be built with.
        """
        v = checked(controller_table(), with_preset(values))
        model = from_group('model', NominalModel(), v)
        if v['sensor_timeout'] < 2.0 / v['rate_hz']:
            raise ParameterError(
                f"parameter sensor_timeout = {v['sensor_timeout']!r} rejected: allowed at least "
                f"2 control periods, {2.0 / v['rate_hz']:g} s at rate_hz {v['rate_hz']:g}")
        loss = LossOfControlLimits(
            v['voltage_limit'], v['loss_of_control.saturation_time'],
            v['loss_of_control.error_limit'], v['loss_of_control.error_time'],
            v['loss_of_control.gap_time'])
        for name, enabled, t in (('saturation_time', loss.saturation_time > 0.0,
                                  loss.saturation_time),
                                 ('error_time', loss.error_limit > 0.0, loss.error_time)):
            if enabled and loss.gap_time >= t:
                raise ParameterError(
                    f'parameter loss_of_control.gap_time = {loss.gap_time!r} rejected: allowed '
                    f'shorter than loss_of_control.{name} {t:g} s (or that condition disabled)')
        gains = {e.name: from_group(e.name, e.default_gains, v) for e in controller_entries()
                 if e.default_gains is not None}
        for name in ('aftc.lambda10', 'aftc.lambda20'):
            # D5 projects λ̂ onto [0, lambda_max]: a start and leakage target outside it
            # is not a state the law can hold.
            if name in v and v[name] > v['aftc.lambda_max']:
                raise ParameterError(
                    f"parameter {name} = {v[name]!r} rejected: allowed at most "
                    f"aftc.lambda_max {v['aftc.lambda_max']:g}, the projection bound of λ̂")
        cfg = cls(v['controller'], v['rate_hz'], v['voltage_limit'], v['sensor_timeout'],
                  v['command_timeout'], v['reference_timeout'], v['torque_limit'], loss,
                  v['adapt'], v['reference.mode'], v['reference.gradient'], gains, model,
                  input_conflict=v['input_conflict'])
        try:
            tf = TransferFunction.from_coefficients(model.actuator_num, model.actuator_den)
        except LtiError as exc:
            raise ParameterError(f'parameters actuator_model.num/den rejected: {exc}') from exc
        if not tf.is_stable():
            raise ParameterError(
                f'parameter actuator_model.den = {list(model.actuator_den)} rejected: the '
                f'model must be stable (it runs open loop in the controller), poles {tf.poles()}')
        cfg.build()  # anything else the core refuses fails here, not live
        return cfg

    @property
    def settings(self) -> LoopSettings:
        """Rate, voltage limit, nominal model, ``adapt`` and ``latency``, as every controller
        takes them."""
        return LoopSettings(self.rate_hz, self.voltage_limit, self.model, self.adapt,
                            self.latency)

    def build(self) -> Controller:
        """A fresh core controller (its registry entry's ``build``).

        Raises:
            ParameterError: the core refuses the configuration (the message says why).
        """
        try:
            return controller_entry(self.controller).build(self.gains.get(self.controller),
                                                           self.settings)
        except (ValueError, ArithmeticError) as exc:
            raise ParameterError(f'controller cannot be built: {exc}') from exc

    def keeps_state_of(self, old: 'ControllerConfig') -> bool:
        """Whether a controller built for ``old`` can take this config's gains and limits
        in place, keeping its state (λ̂, actuator-model state, PID integral): the same
        controller, rate and nominal model, and gains its registry entry keeps state for."""
        name = self.controller
        return (name == old.controller and self.rate_hz == old.rate_hz
                and self.model == old.model
                and controller_entry(name).keeps_state(old.gains.get(name), self.gains.get(name)))


def retune(controller: Controller, old: ControllerConfig, new: ControllerConfig) -> Controller:
    """``controller`` (built for ``old``) moved to ``new``.

    Gains, voltage limit and ``adapt`` are taken in place (``Controller.retune``) when
    :meth:`ControllerConfig.keeps_state_of` holds, so the controller's state carries
    over; otherwise a fresh controller is built (λ̂ = λ0, models at rest).
    """
    if not new.keeps_state_of(old):
        return new.build()
    controller.retune(new.gains.get(new.controller), new.settings)
    return controller


# The profile for a machine without a real-time kernel (config/aftc_controller_no_rt.yaml;
# docs/lab-setup.md, "Which parameter file"): stalls of tens of ms between two processes
# are normal there, and the sample-to-voltage latency's 99th percentile is about 3 samples, so the watchdog
# waits 50 ms (still 100 periods, well before a stalled loop could harm the rig: the
# output is 0 V from then on) and the AFTC gains are the latency_tolerant preset's
# (designed for a 6-sample delay).
NO_RT_PROFILE: dict[str, Value] = {'sensor_timeout': 0.05, 'aftc.preset': 'latency_tolerant'}


def profile_values(profile: Mapping[str, Value]) -> dict[str, Value]:
    """Every controller parameter of a profile: the table defaults, the gains of each
    ``<controller>.preset`` of the profile (or the default preset; a params file's
    explicit gains override a preset), then the profile's own values.

    Raises:
        ParameterError: a bad value or preset.
    """
    params = controller_table()
    values = defaults(params)
    for entry in controller_entries():
        key = f'{entry.name}.preset'
        if entry.preset_parameter:
            values.update(preset_values(str(profile.get(key, values[key])), entry.name))
    values.update(profile)
    return checked(params, values)
