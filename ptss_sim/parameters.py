"""The ROS parameters of the simulator node: one table, built from the core dataclasses.

Defaults come from ``PlantParams()``, ``FrictionParams()`` and the 5th-order actuator
model; ``config/els_simulator.yaml`` holds the same values (a test keeps them equal).
The plant parameters are read-only: the simulated rig is rebuilt by restarting the
node, as a real one would be. This module imports no rclpy.
"""
from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Mapping

from ptss_aftc.params.controller_params import CONTROLLER_PARAMS, NO_RT_PROFILE, profile_values
from ptss_aftc.params.spec import (NON_NEGATIVE, POSITIVE, REALTIME_PARAMS, ParameterError,
                                   ParamSpec, checked, group, markdown_table, ros_yaml)

from ptss_sim.actuator import G5_DEN, G5_NUM, Actuator
from ptss_sim.plant import ElsPlant, FrictionParams, PlantParams

PLANT_FIELDS: dict[str, tuple[str, dict, str]] = {
    'Km': ('N·m/V', POSITIVE, 'motor torque constant Km, Eq. (14)'),
    'Ks': ('N·m/rad', POSITIVE, 'shaft stiffness Ks, Eq. (16)'),
    'Jm': ('kg·m²', POSITIVE, 'motor inertia Jm, Eq. (15)'),
    'Bm': ('N·m·s/rad', NON_NEGATIVE, 'motor damping Bm, Eq. (15)'),
    'voltage_limit': ('V', POSITIVE, 'DA card range: the applied voltage is clipped to it'),
    'substep': ('s', POSITIVE, 'RK4 integration step'),
    'torque_noise_std': ('N·m', NON_NEGATIVE, 'torque-sensor Gaussian noise dn (std)'),
    'torque_range': ('N·m', POSITIVE, 'torque-sensor full scale'),
    'torque_bits': ('', NON_NEGATIVE, 'torque AD resolution over ±range (0: none)'),
    'encoder_counts': ('counts/rev', NON_NEGATIVE, 'encoder resolution (0: ideal)'),
    'disturbance': ('N·m', {}, 'constant disturbance torque Td, Eq. (15)'),
}
FRICTION_FIELDS: dict[str, tuple[str, dict, str]] = {
    'Tc': ('N·m', NON_NEGATIVE, 'Coulomb friction Tc'),
    'Ts': ('N·m', NON_NEGATIVE, 'static friction Ts'),
    'omega_s': ('rad/s', POSITIVE, 'Stribeck velocity ωs'),
    'epsilon': ('rad/s', POSITIVE, 'smoothing velocity ε of tanh(ω/ε)'),
}


SIMULATOR_PARAMS: dict[str, ParamSpec] = {s.name: s for s in [
    ParamSpec('rate_hz', 2000.0, 'Hz', 'sample rate of els/joint_states; in lockstep also the '
              '/clock step, which must equal the controller period', low=10.0, high=20000.0,
              read_only=True),
    ParamSpec('lockstep', False, '', 'own /clock and advance one sample per controller '
              'command (deterministic, faster than real time); false: wall-clock timer',
              read_only=True),
    ParamSpec('lockstep_timeout', 1.0, 's', 'wall time to wait for the controller command '
              'before advancing anyway (counted and logged)', **POSITIVE, high=3600.0),
    ParamSpec('voltage_timeout', 0.01, 's', 'real time: a voltage older than this (no '
              'els/motor_voltage since) is taken as 0 V, counted and logged', **POSITIVE,
              high=10.0, read_only=True),
    ParamSpec('seed', 0, '', 'seed of the sensor noise', low=0, high=2 ** 31 - 1,
              read_only=True),
    ParamSpec('fixed_shaft', False, '', 'actuator held at θa = 0 (static loading tests)',
              read_only=True),
    ParamSpec('actuator.num', tuple(G5_NUM), '', 'true actuator θa/θd numerator, highest '
              'power of s first', read_only=True),
    ParamSpec('actuator.den', tuple(G5_DEN), '', 'true actuator θa/θd denominator, highest '
              'power of s first; must be stable', read_only=True),
    *group('plant', PlantParams(), PLANT_FIELDS, skip=('friction',), read_only=True),
    ParamSpec('plant.voltage_delay', 0, 'periods', 'sample-to-voltage latency of the loop '
              'under test: the voltage received for step k is applied d periods later (FIFO '
              'of d voltages, initially 0 V), as ptss_sim.batch.simulate(delay_samples=d)',
              low=0, high=20, read_only=True),
    *group('friction', FrictionParams(), FRICTION_FIELDS, skip=('friction',), read_only=True),
    *REALTIME_PARAMS,
]}


def plant_from_values(values: Mapping[str, Any]) -> ElsPlant:
    """An ElsPlant (with its actuator) from a full or partial parameter dict.

    Raises:
        ParameterError: a bad name or value, or an actuator model that cannot be built.
    """
    v = checked(SIMULATOR_PARAMS, values)
    friction = replace(FrictionParams(), **{f.name: v[f'friction.{f.name}']
                                            for f in fields(FrictionParams)})
    params = replace(PlantParams(), friction=friction,
                     **{f.name: v[f'plant.{f.name}'] for f in fields(PlantParams)
                        if f.name != 'friction'})
    try:
        actuator = Actuator(v['actuator.num'], v['actuator.den'], fixed_shaft=v['fixed_shaft'])
    except ValueError as exc:
        raise ParameterError(f'actuator model rejected: {exc}') from exc
    return ElsPlant(params, actuator=actuator, seed=v['seed'])


def parameters_markdown() -> str:
    """docs/parameters.md: both nodes' parameter tables."""
    return ('# Parameters\n\nGenerated from the tables in code by `python -m ptss_sim.parameters` '
            '(which also writes `config/*.yaml`); a test holds all three equal.\n\n'
            '## aftc_controller\n\n' + markdown_table(CONTROLLER_PARAMS) +
            '\n## els_simulator\n\n' + markdown_table(SIMULATOR_PARAMS))


def main() -> None:
    """Write config/aftc_controller.yaml, config/aftc_controller_no_rt.yaml,
    config/els_simulator.yaml and docs/parameters.md from the tables."""
    root = Path(__file__).resolve().parent.parent
    (root / 'config' / 'aftc_controller.yaml').write_text(ros_yaml('aftc_controller', CONTROLLER_PARAMS))
    (root / 'config' / 'aftc_controller_no_rt.yaml').write_text(ros_yaml(
        'aftc_controller', CONTROLLER_PARAMS, profile_values(NO_RT_PROFILE),
        '# aftc_controller on a machine without a real-time kernel (README, "In the lab"):\n'
        + ''.join(f'# {k}: {v}\n' for k, v in NO_RT_PROFILE.items())
        + '# Generated by python -m ptss_sim.parameters (NO_RT_PROFILE); do not edit.\n'))
    (root / 'config' / 'els_simulator.yaml').write_text(ros_yaml('els_simulator', SIMULATOR_PARAMS))
    (root / 'docs' / 'parameters.md').write_text(parameters_markdown())


if __name__ == '__main__':
    main()
