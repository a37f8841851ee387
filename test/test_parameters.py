"""The parameter tables: built from the core dataclasses, equal to the config YAMLs,
and refusing bad values with a reason that names parameter, value and range."""
from __future__ import annotations

from dataclasses import fields
import math
from pathlib import Path
import subprocess
import sys

import pytest

from ptss_aftc.control.aftc_gains import PRESETS, AftcGains, NominalModel
from ptss_aftc.params.controller_params import (CONTROLLER_PARAMS, ControllerConfig, preset_values, retune)
from ptss_aftc.params.spec import ParameterError, checked, defaults, flatten_ros_yaml
from ptss_aftc.control.supervisor import LossOfControlLimits
from ptss_sim.parameters import SIMULATOR_PARAMS, plant_from_values
from ptss_sim.plant import PlantParams

CONFIG = Path(__file__).resolve().parent.parent / 'config'


@pytest.mark.parametrize('node, table', [('aftc_controller', CONTROLLER_PARAMS),
                                         ('els_simulator', SIMULATOR_PARAMS)])
def test_config_yaml_holds_exactly_the_table_defaults(node, table):
    values = flatten_ros_yaml((CONFIG / f'{node}.yaml').read_text(), node)
    assert values.keys() == table.keys(), 'regenerate with python -m ptss_aftc.params.controller_params'
    for name, spec in table.items():
        assert type(values[name]) is spec.kind, name
        assert values[name] == spec.default, f'{name}: regenerate with python -m ptss_aftc.params.controller_params'


def test_every_aftc_gain_and_model_field_is_a_parameter_with_the_core_default():
    for f in fields(AftcGains):
        assert CONTROLLER_PARAMS[f'aftc.{f.name}'].default == getattr(PRESETS['default'], f.name)
    model = NominalModel()
    for name in ('Km', 'Ks', 'Jm', 'Bm', 'g1_min', 'g2_min'):
        assert CONTROLLER_PARAMS[f'model.{name}'].default == getattr(model, name)
    assert CONTROLLER_PARAMS['actuator_model.den'].default == model.actuator_den
    assert ControllerConfig.from_values({}).aftc_gains == PRESETS['default']
    assert plant_from_values({}).p == PlantParams()


def test_every_parameter_has_a_description_and_read_only_rate():
    for table in (CONTROLLER_PARAMS, SIMULATOR_PARAMS):
        for spec in table.values():
            assert spec.description and 'allowed' in spec.full_description()
        assert table['rate_hz'].read_only


@pytest.mark.parametrize('name, value, words', [
    ('aftc.gamma1', 0.0, ['aftc.gamma1', '0.0', '(0, inf]']),
    ('voltage_limit', 500.0, ['voltage_limit', '500.0', '100', 'V']),
    ('controller', 'lqr', ['controller', 'lqr', 'aftc', 'open_loop']),
    ('reference.mode', 'ramp', ['reference.mode', 'topic, gradient']),
    ('model.Jm', math.nan, ['model.Jm', 'nan']),
    ('pid.kp', 'high', ['pid.kp', 'float']),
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
    with pytest.raises(ParameterError, match='actuator model'):
        plant_from_values({'actuator.den': (1.0, -1.0)})


def test_preset_fills_gains_not_given_explicitly():
    cfg = ControllerConfig.from_values({'aftc.preset': 'paper', 'aftc.k2': 0.3})
    assert cfg.aftc_gains.k1 == PRESETS['paper'].k1 and cfg.aftc_gains.k2 == 0.3
    assert preset_values('paper')['aftc.bound_gains'] is PRESETS['paper'].bound_gains
    with pytest.raises(ParameterError, match='aftc.preset'):
        preset_values('fast')


def test_retune_keeps_state_for_gain_changes_and_rebuilds_otherwise():
    old = ControllerConfig.from_values({})
    ctl = old.build()
    ctl.state.lambda1_hat = 0.7
    same = retune(ctl, old, ControllerConfig.from_values({'aftc.k1': 0.05, 'voltage_limit': 5.0}))
    assert same is ctl and ctl.gains.k1 == 0.05 and ctl.voltage_limit == 5.0
    assert ctl.state.lambda1_hat == 0.7
    fresh = retune(ctl, old, ControllerConfig.from_values({'model.Ks': 1800.0}))
    assert fresh is not ctl and fresh.state.lambda1_hat == fresh.gains.lambda10
    assert retune(ctl, old, ControllerConfig.from_values({'controller': 'pid'})).name == 'pid'


def test_defaults_are_valid_values_of_their_own_entries():
    for table in (CONTROLLER_PARAMS, SIMULATOR_PARAMS):
        for name, value in defaults(table).items():
            assert table[name].check(value) == value


def test_parameter_tables_import_no_rclpy():
    code = ('import sys, ptss_aftc.params.controller_params, ptss_sim.parameters; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


def test_parameters_doc_equals_the_tables():
    from pathlib import Path
    from ptss_aftc.params.controller_params import parameters_markdown
    doc = Path(__file__).resolve().parent.parent / 'docs' / 'parameters.md'
    assert doc.read_text() == parameters_markdown(), 'run python -m ptss_aftc.params.controller_params'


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


@pytest.mark.parametrize('value', [-1, 21, 2.0, True])
def test_simulator_voltage_delay_is_an_integer_in_0_to_20(value):
    with pytest.raises(ParameterError, match='plant.voltage_delay'):
        checked(SIMULATOR_PARAMS, {'plant.voltage_delay': value})
    assert SIMULATOR_PARAMS['plant.voltage_delay'].read_only
    assert checked(SIMULATOR_PARAMS, {'plant.voltage_delay': 20})['plant.voltage_delay'] == 20


def test_params_files_are_keyed_for_the_node_in_any_namespace():
    import yaml
    for node in ('aftc_controller', 'els_simulator'):
        doc = yaml.safe_load((CONFIG / f'{node}.yaml').read_text())
        assert list(doc) == [f'/**/{node}']
    doc = yaml.safe_load((CONFIG / 'aftc_controller_no_rt.yaml').read_text())
    assert list(doc) == ['/**/aftc_controller']


def test_no_rt_profile_file_holds_the_table_with_the_profile_and_its_preset_gains():
    from ptss_aftc.params.controller_params import NO_RT_PROFILE, profile_values
    values = flatten_ros_yaml((CONFIG / 'aftc_controller_no_rt.yaml').read_text(),
                              'aftc_controller')
    assert values.keys() == CONTROLLER_PARAMS.keys()
    assert values == {k: v for k, v in profile_values(NO_RT_PROFILE).items()}
    # The watchdog waits 50 ms: 100 periods, above the 6-50 ms stalls of a shared
    # machine; the gains are the latency_tolerant preset's, not the default's.
    assert values['sensor_timeout'] == 0.05 and values['aftc.preset'] == 'latency_tolerant'
    for name, v in preset_values('latency_tolerant').items():
        assert values[name] == v, name
    assert values['aftc.loop_delay'] != CONTROLLER_PARAMS['aftc.loop_delay'].default
    ControllerConfig.from_values(values)  # a valid whole set
