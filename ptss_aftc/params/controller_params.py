"""The ROS parameters of the controller node: one table, built from the core dataclasses.

Each :class:`ParamSpec` holds a parameter's name, default, unit, allowed range or
choices, description and whether it is read-only. The node declares its ROS
parameters from :data:`CONTROLLER_PARAMS` and validates updates with
:meth:`ParamSpec.check`; ``config/aftc_controller.yaml`` holds the same defaults (a
test keeps them equal). Defaults are read from the core at import time (``PRESETS
['default']``, ``PID_PRESETS['retuned']``, ``FuzzyGains()``, ``NominalModel()``), so a
gain retuned in ``aftc.py`` changes the table; regenerate the YAML files with
``python -m ptss_aftc.params.controller_params``. The ``loss_of_control.*`` defaults come from
``LossOfControlLimits()`` (ptss_aftc/control/supervisor.py).

This module imports no rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math
from pathlib import Path
from typing import Any, Mapping, Sequence


from ptss_aftc.control.aftc import PRESETS, AftcGains, NominalModel
from ptss_aftc.control.baselines import PID_PRESETS, FuzzyGains, PidGains
from ptss_aftc.control.registry import CONTROLLERS, make_controller
from ptss_aftc.control.lti import LtiError, TransferFunction
from ptss_aftc.loading.scenarios import K_TG
from ptss_aftc.control.supervisor import LossOfControlLimits
from ptss_aftc.params.spec import (NON_NEGATIVE, POSITIVE, REALTIME_PARAMS, ParameterError,
                                   ParamSpec, Value, checked, defaults, group, table)

# Unit, range and description of each core field; a field added to a core dataclass
# without an entry here still becomes a parameter, with the generic description.
AFTC_FIELDS: dict[str, tuple[str, dict, str]] = {
    'k1': ('rad/(s·N·m)', NON_NEGATIVE, 'torque-loop gain k1, Eq. (36)'),
    'k2': ('V/(rad/s)', NON_NEGATIVE, 'velocity-loop gain k2, Eq. (55)'),
    'Gamma1': ('1/s', NON_NEGATIVE, 'adaptation rate Γ1 of λ̂1, Eq. (37)'),
    'Gamma2': ('1/s', NON_NEGATIVE, 'adaptation rate Γ2 of λ̂2, Eq. (56)'),
    'sigma1': ('', NON_NEGATIVE, 'leakage σ1 of λ̂1, Eq. (37)'),
    'sigma2': ('', NON_NEGATIVE, 'leakage σ2 of λ̂2, Eq. (56)'),
    'gamma1': ('', POSITIVE, 'robust-term weight γ1 of ψ1 (divides)'),
    'gamma2': ('', POSITIVE, 'robust-term weight γ2 of ψ2 (divides)'),
    'rho1': ('', POSITIVE, 'robust-term weight ρ1 of ψ1 (divides)'),
    'rho2': ('', POSITIVE, 'robust-term weight ρ2 of ψ2 (divides)'),
    'lambda10': ('', NON_NEGATIVE, 'initial value and leakage target λ10 of λ̂1'),
    'lambda20': ('', NON_NEGATIVE, 'initial value and leakage target λ20 of λ̂2'),
    'phi1': ('', NON_NEGATIVE, 'constant bound φ1 of Eq. (24)'),
    'phi2': ('', NON_NEGATIVE, 'constant bound φ2 of Eq. (24)'),
    'bound_gains': ('', {}, 'keep K1 = k1 + λ̂1ψ1 and K2 = k2 + λ̂2ψ2 in the box derived from '
                    'the sampled-data margins at loop_delay (D2); false: unbounded (paper)'),
    'loop_delay': ('samples', dict(low=0, high=20), 'sample-to-voltage delay the loop gains are '
                   'designed for (D2) and the reference feed-forward leads by (D9); set it to '
                   'the p99 latency of the loop (make bench)'),
    'gain_margin_db': ('dB', dict(low=0.0, high=20.0), 'gain margin every corner of the '
                       'loop-gain box keeps at loop_delay (D2)'),
    'phase_margin_deg': ('deg', dict(low=0.0, high=80.0), 'phase margin every corner of the '
                         'loop-gain box keeps at loop_delay (D2)'),
    'lambda_max': ('', NON_NEGATIVE, 'projection bound of λ̂1, λ̂2 (D5)'),
    'dead_zone_e1': ('N·m', NON_NEGATIVE, '|e1| below this does not drive λ̂1 (D5; about 3σ '
                     'of the torque-sensor noise)'),
    'dead_zone_e2': ('rad/s', NON_NEGATIVE, '|e2| below this drives neither λ̂2 nor the '
                     'adapted model (D5, D8)'),
    'adapt_rate_Jm': ('', NON_NEGATIVE, 'adaptation rate of the motor inertia estimate Ĵm (D8)'),
    'adapt_rate_Bm': ('', NON_NEGATIVE, 'adaptation rate of the motor damping estimate B̂m (D8)'),
    'adapt_rate_Km': ('', NON_NEGATIVE, 'adaptation rate of κ̂, the scale of u2 = κ̂·x1/Km_hat '
                      '(a torque-constant error) (D8)'),
    'model_bound': ('', dict(low=0.0, high=0.95), 'Ĵm, B̂m, κ̂ projected onto nominal·[1 - b, '
                    '1 + b] (D8)'),
    'model_leakage': ('1/s', NON_NEGATIVE, 'leakage of Ĵm, B̂m, κ̂ back to nominal (D8)'),
    'velocity_sync': ('', {}, 'velocity synchronization μ2, Eq. (28) (off: ablation only)'),
    'fuzzy_basis': ('', {}, '||ξi||² of Eq. (8) computed (off: held at 1, ablation only)'),
    'align_samples': ('samples', dict(low=0.0, high=10.0), 'the velocity error e2 compares x2 '
                      'with μ this many samples behind the one-ahead ω̂a (D10; 1.5: the '
                      'encoder difference is half a sample old)'),
    'reference_lead': ('', {}, 'reference feed-forward predicted over the derivative filter '
                       'lag and loop_delay samples (D9)'),
    'torque_scale': ('N·m', POSITIVE, 'torque normalization of the robust terms (D3)'),
    'rate_scale': ('N·m/s', POSITIVE, 'torque-rate normalization of q1 (D3)'),
    'w2_scale': ('rad/s²', POSITIVE, 'w2 normalization of q2 (D3)'),
    'e1_scale': ('N·m', POSITIVE, 'e1 normalization in Eq. (37) (D3)'),
    'e2_scale': ('rad/s', POSITIVE, 'e2 normalization in Eq. (56) (D3)'),
    'feedforward': ('', {}, 'certainty-equivalence feed-forward terms (D4)'),
    'observer_bandwidth': ('rad/s', NON_NEGATIVE,
                           'actuator-model observer bandwidth (D6); 0 = open-loop model'),
    'span_x1': ('N·m', POSITIVE, 'fuzzy universe of x1 mapped onto [-3, 3]'),
    'span_e1': ('N·m', POSITIVE, 'fuzzy universe of e1 mapped onto [-3, 3]'),
    'span_x2': ('rad/s', POSITIVE, 'fuzzy universe of x2 mapped onto [-3, 3]'),
    'span_dmu': ('rad/(s·N·m)', POSITIVE, 'fuzzy universe of ∂μ/∂x1 mapped onto [-3, 3]'),
    'span_xd': ('N·m', POSITIVE, 'fuzzy universe of xd mapped onto [-3, 3]'),
    'span_w2': ('rad/s²', POSITIVE, 'fuzzy universe of w2 mapped onto [-3, 3]'),
}
PID_FIELDS: dict[str, tuple[str, dict, str]] = {
    'kp': ('V/(N·m)', NON_NEGATIVE, 'PID proportional gain on xd - Tl'),
    'ki': ('V/(N·m·s)', NON_NEGATIVE, 'PID integral gain'),
    'kd': ('V·s/(N·m)', NON_NEGATIVE, 'PID derivative gain'),
    'derivative_cutoff_hz': ('Hz', POSITIVE, 'PID derivative low-pass cut-off'),
}
FUZZY_FIELDS: dict[str, tuple[str, dict, str]] = {
    'e_span': ('N·m', POSITIVE, 'fuzzy PD: error universe mapped onto [-3, 3]'),
    'de_span': ('N·m/s', POSITIVE, 'fuzzy PD: error-rate universe mapped onto [-3, 3]'),
    'u_scale': ('V', NON_NEGATIVE, 'fuzzy PD: output scale'),
    'derivative_cutoff_hz': ('Hz', POSITIVE, 'fuzzy PD: derivative low-pass cut-off'),
}
MODEL_FIELDS: dict[str, tuple[str, dict, str]] = {
    'Km': ('N·m/V', POSITIVE, 'nominal motor torque constant Km (Table 1)'),
    'Ks': ('N·m/rad', POSITIVE, 'nominal shaft stiffness Ks (Table 1)'),
    'Jm': ('kg·m²', POSITIVE, 'nominal motor inertia Jm (Table 1)'),
    'Bm': ('N·m·s/rad', NON_NEGATIVE, 'nominal motor damping Bm (Table 1)'),
    'g1_min': ('N·m/rad', POSITIVE, 'lower bound g1min of g1 = Ks, Eq. (28)'),
    'g2_min': ('rad/(V·s²)', POSITIVE, 'lower bound g2min of g2 = Km/Jm, Eq. (44)'),
}
ARRAY_FIELDS = {'actuator_num': 'num', 'actuator_den': 'den'}


_MODEL = NominalModel()
_LOSS = LossOfControlLimits()
CONTROLLER_PARAMS: dict[str, ParamSpec] = table([
    ParamSpec('controller', 'aftc', '', 'control law', choices=CONTROLLERS),
    ParamSpec('rate_hz', 2000.0, 'Hz', 'control rate (timer); read-only: the discretization '
              'and the timer are built for it', low=10.0, high=20000.0, read_only=True),
    ParamSpec('voltage_limit', 10.0, 'V', 'output voltage clamp', low=0.0, low_open=True,
              high=100.0),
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
    ParamSpec('loss_of_control.error_time', _LOSS.error_time, 's', 'see '
              'loss_of_control.error_limit', **POSITIVE, high=10.0),
    ParamSpec('loss_of_control.gap_time', _LOSS.gap_time, 's', 'longest lapse that does not '
              'end a saturation or large-error episode (a ±limit limit cycle swings rail to '
              'rail in 0.5-3.5 ms at 2 kHz); shorter than the enabled conditions\' times',
              low=0.0, high=1.0),
    ParamSpec('adapt', True, '', 'AFTC adaptive laws on (false: λ̂ frozen at λ0)'),
    ParamSpec('reference.mode', 'topic', '', 'torque reference: topic = load/torque_reference, '
              'gradient = reference.gradient · θd from actuator/command',
              choices=('topic', 'gradient')),
    ParamSpec('reference.gradient', K_TG, 'N·m/rad', 'gradient-loading coefficient',
              low=-1e5, high=1e5),
    ParamSpec('aftc.preset', 'default', '', 'AFTC gain preset; setting it loads the preset '
              'into every aftc.* gain not set in the same call', choices=tuple(sorted(PRESETS))),
    *group('aftc', PRESETS['default'], AFTC_FIELDS, skip=ARRAY_FIELDS),
    *group('pid', PID_PRESETS['retuned'], PID_FIELDS, skip=ARRAY_FIELDS),
    *group('fuzzy', FuzzyGains(), FUZZY_FIELDS, skip=ARRAY_FIELDS),
    *group('model', _MODEL, MODEL_FIELDS, skip=ARRAY_FIELDS),
    ParamSpec('actuator_model.num', tuple(_MODEL.actuator_num), '',
              'identified actuator model numerator, highest power of s first, Eq. (71)'),
    ParamSpec('actuator_model.den', tuple(_MODEL.actuator_den), '',
              'identified actuator model denominator, highest power of s first; must be '
              'stable, of higher degree than num'),
    *REALTIME_PARAMS,
])

# Parameter values that switch the loss_of_control trip off, for runs that drive the
# loop beyond what it can follow on purpose (the printed gains, a bandwidth sweep).
LOSS_OF_CONTROL_OFF: dict[str, float] = {'loss_of_control.saturation_time': 0.0,
                                         'loss_of_control.error_limit': 0.0}

AFTC_GAIN_NAMES: tuple[str, ...] = tuple(f.name for f in fields(AftcGains))


def preset_values(preset: str) -> dict[str, Value]:
    """The ``aftc.<field>`` parameter values of an AFTC preset.

    Raises:
        ParameterError: unknown preset.
    """
    if preset not in PRESETS:
        raise ParameterError(f'parameter aftc.preset = {preset!r} rejected: allowed one of '
                             f'{", ".join(sorted(PRESETS))}')
    gains = PRESETS[preset]
    return {f'aftc.{n}': getattr(gains, n) for n in AFTC_GAIN_NAMES}


def with_preset(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with the gains of ``aftc.preset`` (if given) filled in wherever an
    ``aftc.<field>`` is not given explicitly."""
    out = dict(values)
    if 'aftc.preset' in out:
        for name, value in preset_values(out['aftc.preset']).items():
            out.setdefault(name, value)
    return out


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller node builds its core controller from."""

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
    aftc_gains: AftcGains
    pid_gains: PidGains
    fuzzy_gains: FuzzyGains
    model: NominalModel

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> 'ControllerConfig':
        """From a full or partial parameter dict (missing names take the defaults).

        Raises:
            ParameterError: a bad name or value, or a nominal model / actuator model
                the controller cannot be built with.
        """
        v = checked(CONTROLLER_PARAMS, with_preset(values))

        def part(prefix: str, obj: Any) -> Any:
            return replace(obj, **{f.name: v[f'{prefix}.{f.name}'] for f in fields(obj)
                                   if f'{prefix}.{f.name}' in v})

        model = replace(part('model', _MODEL), actuator_num=v['actuator_model.num'],
                        actuator_den=v['actuator_model.den'])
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
        cfg = cls(v['controller'], v['rate_hz'], v['voltage_limit'], v['sensor_timeout'],
                  v['command_timeout'], v['reference_timeout'], v['torque_limit'], loss,
                  v['adapt'],
                  v['reference.mode'], v['reference.gradient'],
                  part('aftc', PRESETS['default']), part('pid', PID_PRESETS['retuned']),
                  part('fuzzy', FuzzyGains()), model)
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

    def build(self):
        """A fresh core controller (see controllers.make_controller).

        Raises:
            ParameterError: the core refuses the configuration (the message says why).
        """
        try:
            return make_controller(self.controller, voltage_limit=self.voltage_limit,
                                   rate_hz=self.rate_hz, aftc_gains=self.aftc_gains,
                                   model=self.model, adapt=self.adapt,
                                   pid_gains=self.pid_gains, fuzzy_gains=self.fuzzy_gains)
        except (ValueError, ZeroDivisionError, ArithmeticError) as exc:
            raise ParameterError(f'controller cannot be built: {exc}') from exc

    def keeps_state_of(self, old: 'ControllerConfig') -> bool:
        """Whether a controller built for ``old`` can take this config's gains and limits
        in place, keeping its state (λ̂, actuator-model state, PID integral)."""
        return (self.controller == old.controller and self.rate_hz == old.rate_hz
                and self.model == old.model
                and self.aftc_gains.observer_bandwidth == old.aftc_gains.observer_bandwidth)


def retune(controller: Any, old: ControllerConfig, new: ControllerConfig) -> Any:
    """``controller`` (built for ``old``) moved to ``new``.

    Gains, voltage limit and ``adapt`` are swapped in place when
    :meth:`ControllerConfig.keeps_state_of` holds, so λ̂ and the actuator-model state
    carry over (a changed λ0 moves only the leakage target); otherwise a fresh
    controller is built (λ̂ = λ0, models at rest).
    """
    if not new.keeps_state_of(old):
        return new.build()
    controller.voltage_limit = new.voltage_limit
    if new.controller == 'aftc':
        controller.gains = new.aftc_gains
        controller.adapt = new.adapt
    elif new.controller == 'pid':
        controller.gains = new.pid_gains
    elif new.controller == 'fuzzy':
        controller.gains = new.fuzzy_gains
    return controller


# The profile for a machine without a real-time kernel (config/aftc_controller_no_rt.yaml;
# README, "In the lab"): stalls of 6-50 ms between two processes are normal there, and
# the sample-to-voltage latency reaches 1.4-1.7 ms (p99), so the watchdog waits 50 ms
# (still 100 periods, well before a stalled loop could harm the rig: the output is 0 V
# from then on) and the AFTC gains are the latency_tolerant preset's (designed for a
# 6-sample delay).
NO_RT_PROFILE: dict[str, Value] = {'sensor_timeout': 0.05, 'aftc.preset': 'latency_tolerant'}


def profile_values(profile: Mapping[str, Value]) -> dict[str, Value]:
    """Every controller parameter of a profile: the table defaults, the gains of the
    profile's ``aftc.preset`` (a params file's explicit gains override a preset), then
    the profile's own values.

    Raises:
        ParameterError: a bad value or preset.
    """
    values = defaults(CONTROLLER_PARAMS)
    values.update(preset_values(str(profile.get('aftc.preset', values['aftc.preset']))))
    values.update(profile)
    return checked(CONTROLLER_PARAMS, values)
