"""The controller registry and the contract every registered law keeps: the step
interface, bad inputs, the voltage limit, presets, in-place retuning; a controller added
by one registry entry runs in the batch runner and in the controller node on real DDS."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.baselines import PID_PRESETS
from ptss_aftc.control.contract import Controller, LoopSettings
from ptss_aftc.control.control_input import ControlInput, ControllerInputError
from ptss_aftc.control.registry import (ControllerEntry, RegistryError, controller_entry,
                                        controller_names, make_controller, register, unregister)
from ptss_aftc.loading.scenarios import get_scenario
from ptss_aftc.params.controller_params import ControllerConfig, controller_table, retune
from ptss_aftc.params.spec import ParameterError
from ptss_sim.batch import run, simulate

from example_controller import ENTRY, ExampleController, ExampleGains

GOOD = ControlInput(torque=1.0, theta_m=0.0, omega_m=0.0, theta_d=0.0, xd=0.0, xd_dot=0.0)
NAN = float('nan')
BUILT_IN = ('aftc', 'pid', 'fuzzy', 'open_loop', 'adrc', 'dob')
TORQUE_LSB = 2.0 * 300.0 / 2 ** 16  # N·m, the simulated sensor's 16 bits over ±300 N·m


@pytest.fixture
def example():
    """The example controller, registered for one test."""
    register(ENTRY)
    yield ENTRY
    unregister(ENTRY.name)


def test_the_paper_comparison_and_the_two_lab_baselines_are_registered_aftc_first():
    assert controller_names() == BUILT_IN


@pytest.mark.parametrize('name', BUILT_IN)
def test_every_registered_controller_implements_the_contract(name):
    assert isinstance(make_controller(name), Controller)


@pytest.mark.parametrize('name', BUILT_IN)
@pytest.mark.parametrize('dt', [0.0, -5e-4, NAN, math.inf])
def test_controller_rejects_bad_time_step(name, dt):
    with pytest.raises(ControllerInputError, match='dt'):
        make_controller(name).step(GOOD, dt)


@pytest.mark.parametrize('name', BUILT_IN)
@pytest.mark.parametrize('field', ['torque', 'theta_m', 'omega_m', 'theta_d', 'xd', 'xd_dot'])
def test_controller_rejects_non_finite_input(name, field):
    bad = ControlInput(**{**GOOD.__dict__, field: NAN})
    with pytest.raises(ControllerInputError, match=field):
        make_controller(name).step(bad, 5e-4)


@pytest.mark.parametrize('name', BUILT_IN)
def test_output_stays_within_voltage_limit_for_huge_errors(name):
    c = make_controller(name, voltage_limit=3.0)
    for torque in (1e6, -1e6, 250.0, -250.0):
        u = c.step(ControlInput(torque, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
        assert -3.0 <= u <= 3.0 and math.isfinite(u)


def test_gains_are_a_preset_name_a_gains_object_or_the_first_preset():
    assert make_controller('aftc').gains == PRESETS['default']
    assert make_controller('aftc', 'paper').gains == PRESETS['paper']
    assert make_controller('pid').gains == PID_PRESETS['retuned']
    assert make_controller('pid', PID_PRESETS['paper']).gains == PID_PRESETS['paper']


def test_unknown_names_are_rejected_naming_what_is_known():
    with pytest.raises(RegistryError, match="unknown controller 'lqr'.*aftc, pid"):
        make_controller('lqr')
    with pytest.raises(RegistryError, match="unknown aftc preset 'fast'.*paper"):
        make_controller('aftc', 'fast')
    with pytest.raises(RegistryError, match='unknown open_loop preset'):
        controller_entry('open_loop').gains('default')
    with pytest.raises(RegistryError, match='not registered|unknown controller'):
        unregister('lqr')


def test_a_name_cannot_be_registered_twice_or_be_no_parameter_name():
    with pytest.raises(RegistryError, match='registered already'):
        register(ControllerEntry('pid', lambda g, s: None))
    with pytest.raises(RegistryError, match='identifier'):
        register(ControllerEntry('p-i', lambda g, s: None))
    assert controller_names() == BUILT_IN


def test_retune_takes_gains_and_limit_in_place_keeping_the_integral():
    pid = make_controller('pid')
    for _ in range(100):
        pid.step(ControlInput(0.0, 0.0, 0.0, 0.0, 5.0, 0.0), 5e-4)
    u_before = pid.step(ControlInput(0.0, 0.0, 0.0, 0.0, 5.0, 0.0), 5e-4)
    pid.retune(PID_PRESETS['retuned'], LoopSettings(voltage_limit=0.5))
    # Same gains, a lower clamp: the wound-up output (> 0.5 V) is clamped, not reset.
    assert u_before > 0.5 and pid.step(ControlInput(0.0, 0.0, 0.0, 0.0, 5.0, 0.0), 5e-4) == 0.5


def test_aftc_keeps_its_state_unless_the_observer_bandwidth_changes():
    keeps = controller_entry('aftc').keeps_state
    g = PRESETS['default']
    assert keeps(g, PRESETS['latency_tolerant'])
    assert not keeps(g, PRESETS['paper'])  # observer off in the printed law


def test_registered_example_has_parameters_that_check_its_metadata(example):
    table = controller_table()
    assert 'example' in table['controller'].choices
    spec = table['example.kp']
    assert (spec.default, spec.unit, spec.low, spec.high) == (0.1, 'V/(N·m)', 0.0, 1.0)
    with pytest.raises(ParameterError) as exc:
        ControllerConfig.from_values({'controller': 'example', 'example.kp': 2.0})
    for word in ('example.kp', '2.0', '[0, 1]'):
        assert word in str(exc.value)


def test_parameters_of_an_unregistered_controller_are_gone(example):
    unregister('example')
    try:
        assert 'example.kp' not in controller_table()
        with pytest.raises(ParameterError, match='controller'):
            ControllerConfig.from_values({'controller': 'example'})
    finally:
        register(ENTRY)


def test_example_is_retuned_in_place_by_the_generic_retune(example):
    old = ControllerConfig.from_values({'controller': 'example'})
    ctl = old.build()
    new = ControllerConfig.from_values({'controller': 'example', 'example.kp': 0.3,
                                        'voltage_limit': 4.0})
    assert retune(ctl, old, new) is ctl and ctl.gains.kp == 0.3 and ctl.voltage_limit == 4.0


def test_example_runs_in_the_batch_runner_from_the_node_parameters(example):
    # Static loading, shaft fixed: Tl = Ks·θm, and at 6 Hz (far below the closed loop's
    # sqrt(Ks (1 + Km kp)/Jm) = 456 rad/s) the P loop leaves e = xd/(1 + Km kp), 21 % of
    # the 40 N·m amplitude at kp = 0.1 V/(N·m); friction adds a little.
    params = {'controller': 'example', 'example.kp': 0.1}
    r = run(params, 'static_6hz', duration=1.0)
    assert r.controller == 'example'
    share = r.metrics.eF / 40.0
    assert 0.8 * 0.21 < share < 0.3
    direct = simulate(ExampleController(ExampleGains(0.1), 10.0),
                      get_scenario('static_6hz').with_duration(1.0))
    assert (direct.voltage == r.voltage).all()


@pytest.mark.ros
def test_example_runs_in_the_controller_node_on_real_dds_as_in_the_batch_runner(example,
                                                                                monkeypatch):
    pytest.importorskip('rclpy')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # in-process graph only
    from ptss_sim.ros.graph import run_lockstep
    params = {'controller': 'example', 'example.kp': 0.1}
    scenario = get_scenario('static_6hz').with_duration(0.5)
    ros = run_lockstep(scenario, params)
    batch = run(params, 'static_6hz', duration=0.5)
    assert ros.timeouts == 0 and len(ros.t) == len(batch.t)
    # The same core object on the same samples: equal to the sensor's resolution.
    assert abs(ros.internals['e1'] - batch.error).max() <= TORQUE_LSB
    assert abs(ros.metrics.eF - batch.metrics.eF) <= TORQUE_LSB


@pytest.mark.ros
@pytest.mark.parametrize('name', ['adrc', 'dob'])
def test_the_observer_baselines_run_in_the_controller_node_as_in_the_batch_runner(
        name, monkeypatch):
    pytest.importorskip('rclpy')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # in-process graph only
    from ptss_sim.ros.graph import run_lockstep
    params = {'controller': name}
    scenario = get_scenario('extra_torque').with_duration(1.0)
    ros = run_lockstep(scenario, params)
    batch = run(params, 'extra_torque', duration=1.0)
    assert ros.timeouts == 0 and len(ros.t) == len(batch.t)
    assert abs(ros.internals['e1'] - batch.error).max() <= TORQUE_LSB
