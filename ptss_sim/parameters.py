"""The ROS parameters of the simulator node: one table, built from the core dataclasses.

Defaults, units, ranges and descriptions come from the fields of ``PlantParams()`` and
``FrictionParams()`` (their metadata) and the 5th-order actuator model;
``config/els_simulator.yaml`` holds the same values (a test keeps them equal).
Every parameter but ``lockstep_timeout`` (which the node applies live) is read-only:
the simulated rig is rebuilt by restarting the node, as a real one would be. Beyond
each entry's range, :func:`plant_from_values` refuses a plant whose shaft mode the RK4
sub-step cannot integrate. This module imports no rclpy.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

from ptss_aftc.params.controller_params import NO_RT_PROFILE, controller_table, profile_values
from ptss_aftc.params.spec import (POSITIVE, REALTIME_PARAMS, UNIT_CONVENTION, ParameterError,
                                   ParamSpec, checked, from_group, group, markdown_table,
                                   ros_yaml)

from ptss_sim.actuator import G5_DEN, G5_NUM, Actuator
from ptss_sim.plant import ElsPlant, FrictionParams, PlantParams

__all__ = ['SIMULATOR_PARAMS', 'rk4_growth', 'plant_from_values', 'parameters_markdown',
           'main']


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
    ParamSpec('seed', 0, '1', 'seed of the random generator of the torque-sensor noise',
              low=0, high=2 ** 31 - 1, read_only=True),
    ParamSpec('fixed_shaft', False, '', 'actuator held at θa = 0 (static loading tests)',
              read_only=True),
    ParamSpec('actuator.num', tuple(G5_NUM), 's^k', 'true actuator θa/θd numerator, '
              'coefficient of s^k in s^k units, highest power of s first', length=(1, 11),
              read_only=True),
    ParamSpec('actuator.den', tuple(G5_DEN), 's^k', 'true actuator θa/θd denominator, highest '
              'power of s first; must be stable, of higher degree than num', length=(2, 11),
              read_only=True),
    *group('plant', PlantParams(), skip=('friction',), read_only=True),
    ParamSpec('plant.voltage_delay', 0, 'periods', 'sample-to-voltage latency of the loop '
              'under test: the voltage received for step k is applied d periods later (FIFO '
              'of d voltages, initially 0 V), as ptss_sim.batch.simulate(delay_samples=d)',
              low=0, high=20, read_only=True),
    *group('friction', FrictionParams(), read_only=True),
    *REALTIME_PARAMS,
]}


def rk4_growth(params: PlantParams, dt: float) -> float:
    """|R(hλ)| of the faster mode of the motor on its shaft with viscous damping,
    Jm θm'' = -Bm θm' - Ks θm, for the sub-step h RK4 takes over a period of dt s; above
    1 the integration diverges (to NaN within a few hundred steps). R(z) = 1 + z + z²/2
    + z³/6 + z⁴/24 is RK4's stability function. The friction's steep slope near zero
    velocity is left out: tanh saturates, so a sub-step too long for it gives a bounded
    chatter within ±ε, not a divergence."""
    h = dt / params.substeps(dt)
    damping = params.Bm / params.Jm
    disc = complex(damping * damping - 4.0 * params.Ks / params.Jm) ** 0.5
    growth = 0.0
    for lam in ((-damping + disc) / 2.0, (-damping - disc) / 2.0):
        z = h * lam
        growth = max(growth, abs(1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0))
    return growth


def plant_from_values(values: Mapping[str, Any]) -> ElsPlant:
    """An ElsPlant (with its actuator) from a full or partial parameter dict.

    Raises:
        ParameterError: a bad name or value, an actuator model that cannot be built, or
            a plant the RK4 sub-step cannot integrate (:func:`rk4_growth` above 1).
    """
    v = checked(SIMULATOR_PARAMS, values)
    params = replace(from_group('plant', PlantParams(), v),
                     friction=from_group('friction', FrictionParams(), v))
    dt = 1.0 / v['rate_hz']
    growth = rk4_growth(params, dt)
    if not growth <= 1.0:
        raise ParameterError(
            f"parameter plant.substep = {v['plant.substep']!r} rejected: RK4 sub-steps of "
            f"{dt / params.substeps(dt):.3g} s diverge (growth {growth:.3g} a step) on the "
            f"shaft mode of plant.Ks/plant.Jm = {params.Ks / params.Jm:.4g} 1/s² and "
            f"plant.Bm/plant.Jm = {params.Bm / params.Jm:.4g} 1/s; allowed a sub-step that "
            f"resolves it (shorter, or a softer shaft or heavier motor)")
    try:
        actuator = Actuator(v['actuator.num'], v['actuator.den'], fixed_shaft=v['fixed_shaft'])
    except ValueError as exc:
        raise ParameterError(f'actuator model rejected: {exc}') from exc
    return ElsPlant(params, actuator=actuator, seed=v['seed'])


def parameters_markdown() -> str:
    """docs/parameters.md: both nodes' parameter tables."""
    return ('# Parameters\n\nGenerated from the tables in code by `python -m ptss_sim.parameters` '
            '(which also writes `config/*.yaml`); a test holds all three equal. '
            + UNIT_CONVENTION + '\n\n'
            '## aftc_controller\n\n' + markdown_table(controller_table()) +
            '\n## els_simulator\n\n' + markdown_table(SIMULATOR_PARAMS))


def main() -> None:
    """Write config/aftc_controller.yaml, config/aftc_controller_no_rt.yaml,
    config/els_simulator.yaml and docs/parameters.md from the tables."""
    root = Path(__file__).resolve().parent.parent
    params = controller_table()
    (root / 'config' / 'aftc_controller.yaml').write_text(ros_yaml('aftc_controller', params))
    (root / 'config' / 'aftc_controller_no_rt.yaml').write_text(ros_yaml(
        'aftc_controller', params, profile_values(NO_RT_PROFILE),
        '# aftc_controller on a machine without a real-time kernel (docs/lab-setup.md, "Which parameter file"):\n'
        + ''.join(f'# {k}: {v}\n' for k, v in NO_RT_PROFILE.items())
        + '# Generated by python -m ptss_sim.parameters (NO_RT_PROFILE); do not edit.\n'))
    (root / 'config' / 'els_simulator.yaml').write_text(ros_yaml('els_simulator', SIMULATOR_PARAMS))
    (root / 'docs' / 'parameters.md').write_text(parameters_markdown())


if __name__ == '__main__':
    main()
