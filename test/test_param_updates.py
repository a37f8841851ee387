"""Live parameter updates, without a node: a preset's gains, loop parameters refused while
active with the reason, whole-set checks naming the parameter."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from ptss_aftc.params.controller_params import controller_table, preset_values
from ptss_aftc.params.spec import ParameterError, defaults
from ptss_aftc.ros.param_updates import add_preset_gains, checked_update, refused_while_active

VALUES = defaults(controller_table())


def test_a_preset_brings_every_gain_not_set_in_the_same_call():
    out = add_preset_gains([Parameter('aftc.preset', value='paper'),
                            Parameter('aftc.k1', value=0.3)])
    got = {p.name: p.value for p in out}
    paper = preset_values('paper')
    assert got['aftc.k1'] == 0.3 and got['aftc.k2'] == paper['aftc.k2']
    assert set(got) == {'aftc.preset', *paper}


@pytest.mark.parametrize('params', [[Parameter('aftc.k1', value=0.3)],
                                    [Parameter('aftc.preset', value='bogus')]])
def test_without_a_known_preset_the_parameters_are_left_alone(params):
    assert add_preset_gains(params) == params


def test_a_loop_parameter_change_is_refused_with_the_reason_and_the_way_out():
    current = {'use_sim_time': False, 'trigger': 'timer'}.get
    reason = refused_while_active([Parameter('use_sim_time', value=True)], current, '/ns/ctl')
    assert 'use_sim_time cannot change while the controller is active' in reason
    assert 'ros2 lifecycle set /ns/ctl deactivate' in reason
    assert 'trigger' in refused_while_active([Parameter('trigger', value='sample')], current, 'c')


def test_setting_a_loop_parameter_to_its_value_or_another_parameter_is_not_refused():
    current = {'use_sim_time': False}.get
    assert refused_while_active([Parameter('use_sim_time', value=False),
                                 Parameter('aftc.k1', value=0.1)], current, 'c') is None


def test_a_good_set_gives_the_new_values_and_configuration():
    values, config = checked_update(VALUES, [Parameter('aftc.k1', value=0.12),
                                             Parameter('torque_limit', value=200.0)])
    assert values['aftc.k1'] == 0.12 and config.gains['aftc'].k1 == 0.12
    assert config.torque_limit == 200.0 and VALUES['aftc.k1'] != 0.12  # input untouched


@pytest.mark.parametrize('params, name', [
    ([Parameter('aftc.k2', value=-1.0)], 'aftc.k2'),
    ([Parameter('actuator_model.den', value=[1.0, -1.0])], 'actuator_model'),
])
def test_a_bad_value_or_set_raises_naming_the_parameter(params, name):
    with pytest.raises(ParameterError, match=name):
        checked_update(VALUES, params)


def test_names_outside_the_table_are_ignored():
    values, _ = checked_update(VALUES, [Parameter('use_sim_time', value=True)])
    assert values == VALUES
