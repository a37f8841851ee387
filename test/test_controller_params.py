"""The controller node's parameters (ptss_aftc.params.controller_params): the table from
the registry, the config files generated from it, bad values refused with a reason that
names parameter, value and range, presets, loss-of-control limits, and retuning."""
from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys

import pytest
import yaml

from ptss_aftc.control.aftc_gains import PRESETS, loop_delay_value
from ptss_aftc.control.baselines import PID_PRESETS
from ptss_aftc.control.loss_of_control import LossOfControlLimits
from ptss_aftc.params.controller_params import (NO_RT_PROFILE, ControllerConfig, controller_table,
                                                gain_values, preset_values, profile_values,
                                                retune)
from ptss_aftc.params.spec import ParameterError, defaults, flatten_ros_yaml

CONFIG = Path(__file__).resolve().parent.parent / 'config'


def test_config_yaml_holds_exactly_the_table_defaults():
    values = flatten_ros_yaml((CONFIG / 'aftc_controller.yaml').read_text(), 'aftc_controller')
    assert values == defaults(controller_table()), 'regenerate: python -m ptss_sim.parameters'
    assert all(type(values[n]) is s.kind for n, s in controller_table().items())


def test_every_parameter_has_a_description_and_the_rate_is_read_only():
    table = controller_table()
    assert all(s.description and 'allowed' in s.full_description() for s in table.values())
    assert table['rate_hz'].read_only


def test_the_default_config_builds_the_default_aftc_on_the_nominal_model():
    cfg = ControllerConfig.from_values({})
    ctl = cfg.build()
    assert ctl.name == 'aftc' and ctl.gains == PRESETS['default'] and ctl.adapt
    assert (ctl.voltage_limit, ctl.rate_hz) == (10.0, 2000.0)


@pytest.mark.parametrize('name, value, words', [
    ('aftc.gamma1', 0.0, ['aftc.gamma1', '0.0', '[0.001, 1000]']),
    ('voltage_limit', 500.0, ['voltage_limit', '500.0', '100', 'V']),
    ('controller', 'lqr', ['controller', 'lqr', 'aftc', 'open_loop']),
    ('reference.mode', 'ramp', ['reference.mode', 'topic, gradient']),
    ('model.Jm', math.nan, ['model.Jm', 'nan']),
    ('pid.kp', 'high', ['pid.kp', 'float']),
    ('aftc.preset', 'fast', ['aftc.preset', 'fast', 'default, latency_tolerant, paper']),
    ('sensor_timeout', 5e-4, ['sensor_timeout', '0.0005', '2 control periods']),
])
def test_bad_values_are_refused_naming_parameter_value_and_range(name, value, words):
    with pytest.raises(ParameterError) as exc:
        ControllerConfig.from_values({name: value})
    for w in words:
        assert w in str(exc.value)


def test_unstable_or_improper_actuator_model_is_refused():
    with pytest.raises(ParameterError, match='stable'):
        ControllerConfig.from_values({'actuator_model.den': (1.0, -2.0, 5.0)})
    with pytest.raises(ParameterError, match='actuator_model'):
        ControllerConfig.from_values({'actuator_model.num': (1.0, 2.0, 3.0, 4.0)})


def test_model_and_actuator_model_parameters_reach_the_controller():
    ctl = ControllerConfig.from_values({'model.Ks': 1800.0, 'actuator_model.num': (7000.0,),
                                        'actuator_model.den': (1.0, 100.0, 7000.0)}).build()
    assert ctl.model.Ks == 1800.0 and ctl.model.actuator_den == (1.0, 100.0, 7000.0)


def test_preset_fills_gains_not_given_explicitly():
    cfg = ControllerConfig.from_values({'aftc.preset': 'paper', 'aftc.k2': 0.3})
    assert cfg.gains['aftc'].k1 == PRESETS['paper'].k1 and cfg.gains['aftc'].k2 == 0.3
    assert preset_values('paper')['aftc.bound_gains'] is PRESETS['paper'].bound_gains
    with pytest.raises(ParameterError, match='aftc.preset'):
        preset_values('fast')


def test_gain_values_set_the_same_gains_through_the_parameters():
    cfg = ControllerConfig.from_values({'controller': 'pid', **preset_values('paper', 'pid')})
    assert cfg.build().gains == PID_PRESETS['paper']
    assert gain_values('pid', PID_PRESETS['paper'])['pid.kp'] == 0.7
    with pytest.raises(ParameterError, match='lqr'):
        preset_values('paper', 'lqr')


def test_retune_keeps_state_for_gain_changes_and_rebuilds_otherwise():
    old = ControllerConfig.from_values({})
    ctl = old.build()
    ctl.state.lambda1_hat = 0.7
    new = ControllerConfig.from_values({'aftc.k1': 0.04, 'voltage_limit': 5.0, 'adapt': False})
    assert retune(ctl, old, new) is ctl
    assert ctl.gains.k1 == 0.04 and ctl.voltage_limit == 5.0 and not ctl.adapt
    assert ctl.state.lambda1_hat == 0.7
    fresh = retune(ctl, old, ControllerConfig.from_values({'model.Ks': 1800.0}))
    assert fresh is not ctl and fresh.state.lambda1_hat == fresh.gains.lambda10
    assert retune(ctl, old, ControllerConfig.from_values({'controller': 'pid'})).name == 'pid'
    observer_off = ControllerConfig.from_values({'aftc.observer_bandwidth': 0.0})
    assert not observer_off.keeps_state_of(old)


def test_loss_of_control_parameters_reach_the_monitor_limits():
    cfg = ControllerConfig.from_values({'voltage_limit': 5.0,
                                        'loss_of_control.saturation_time': 0.2,
                                        'loss_of_control.error_limit': 0.0})
    lim = cfg.loss_of_control
    assert (lim.voltage_limit, lim.saturation_time, lim.error_limit) == (5.0, 0.2, 0.0)
    assert ControllerConfig.from_values({}).loss_of_control == LossOfControlLimits()


@pytest.mark.parametrize('values, words', [
    ({'loss_of_control.gap_time': 0.05}, ['loss_of_control.gap_time', '0.05',
                                         'loss_of_control.saturation_time']),
    ({'loss_of_control.saturation_time': 0.0, 'loss_of_control.error_time': 0.005},
     ['loss_of_control.gap_time', 'loss_of_control.error_time']),
    ({'loss_of_control.error_limit': -1.0}, ['loss_of_control.error_limit', '-1.0', '[0, 300]']),
])
def test_loss_of_control_gap_must_be_shorter_than_the_enabled_times(values, words):
    with pytest.raises(ParameterError) as exc:
        ControllerConfig.from_values(values)
    for w in words:
        assert w in str(exc.value)
    # Both conditions disabled: any gap is fine.
    ControllerConfig.from_values({'loss_of_control.saturation_time': 0.0,
                                  'loss_of_control.error_limit': 0.0,
                                  'loss_of_control.gap_time': 1.0})


def test_params_files_are_keyed_for_the_node_in_any_namespace():
    for name in ('aftc_controller.yaml', 'aftc_controller_no_rt.yaml'):
        assert list(yaml.safe_load((CONFIG / name).read_text())) == ['/**/aftc_controller']


def test_no_rt_profile_file_holds_the_table_with_the_profile_and_its_preset_gains():
    values = flatten_ros_yaml((CONFIG / 'aftc_controller_no_rt.yaml').read_text(),
                              'aftc_controller')
    assert values == profile_values(NO_RT_PROFILE), 'regenerate: python -m ptss_sim.parameters'
    # The watchdog waits 50 ms: 100 periods, above the 6-50 ms stalls of a shared
    # machine; the gains are the latency_tolerant preset's, not the default's.
    assert values['sensor_timeout'] == 0.05 and values['aftc.preset'] == 'latency_tolerant'
    assert loop_delay_value(values['aftc.loop_delay']) == PRESETS['latency_tolerant'].loop_delay == 6
    ControllerConfig.from_values(values)  # a valid whole set


def test_the_parameter_table_imports_no_rclpy():
    code = ('import sys, ptss_aftc.params.controller_params; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
