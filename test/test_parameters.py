"""The simulator node's parameters (ptss_sim.parameters): the table from the plant's
field metadata, its config file and docs/parameters.md generated from the tables, bad
values refused naming parameter, value and range, and values reaching the plant."""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest
import yaml

from ptss_aftc.params.spec import ParameterError, checked, defaults, flatten_ros_yaml
from ptss_sim.parameters import SIMULATOR_PARAMS, parameters_markdown, plant_from_values

ROOT = Path(__file__).resolve().parent.parent


def test_config_yaml_holds_exactly_the_table_defaults():
    text = (ROOT / 'config' / 'els_simulator.yaml').read_text()
    assert list(yaml.safe_load(text)) == ['/**/els_simulator']
    values = flatten_ros_yaml(text, 'els_simulator')
    assert values == defaults(SIMULATOR_PARAMS), 'regenerate: python -m ptss_sim.parameters'
    assert all(type(values[n]) is s.kind for n, s in SIMULATOR_PARAMS.items())


def test_parameters_doc_equals_the_tables():
    doc = (ROOT / 'docs' / 'parameters.md').read_text()
    assert doc == parameters_markdown(), 'regenerate: python -m ptss_sim.parameters'


def test_plant_parameters_reach_the_plant_and_its_friction():
    plant = plant_from_values({'plant.Jm': 0.05, 'friction.Tc': 1.0, 'plant.torque_bits': 0,
                               'seed': 3})
    assert plant.p.Jm == 0.05 and plant.p.friction.Tc == 1.0 and plant.p.torque_bits == 0
    assert plant.p.friction.Ts == SIMULATOR_PARAMS['friction.Ts'].default


@pytest.mark.parametrize('name, value, words', [
    ('plant.Jm', 0.0, ['plant.Jm', '0.0', '(0, 1000]', 'kg·m²']),
    ('friction.omega_s', -0.1, ['friction.omega_s', '-0.1', 'rad/s']),
    ('plant.encoder_counts', 1.5, ['plant.encoder_counts', 'int']),
])
def test_bad_plant_values_are_refused_naming_parameter_value_and_range(name, value, words):
    with pytest.raises(ParameterError) as exc:
        plant_from_values({name: value})
    for w in words:
        assert w in str(exc.value)


def test_plant_parameters_are_read_only():
    assert all(s.read_only for n, s in SIMULATOR_PARAMS.items()
               if n.startswith(('plant.', 'friction.', 'actuator.')))


def test_unstable_actuator_model_is_refused():
    with pytest.raises(ParameterError, match='actuator model'):
        plant_from_values({'actuator.den': (1.0, -1.0)})


@pytest.mark.parametrize('value', [-1, 21, 2.0, True])
def test_simulator_voltage_delay_is_an_integer_in_0_to_20(value):
    with pytest.raises(ParameterError, match='plant.voltage_delay'):
        checked(SIMULATOR_PARAMS, {'plant.voltage_delay': value})
    assert checked(SIMULATOR_PARAMS, {'plant.voltage_delay': 20})['plant.voltage_delay'] == 20


def test_the_simulator_table_imports_no_rclpy():
    code = 'import sys, ptss_sim.parameters; sys.exit(1 if "rclpy" in sys.modules else 0)'
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
