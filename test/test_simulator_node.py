"""The simulator node's own behaviour on real DDS: in lockstep it steps once per voltage
(and per command while actuator/command has a publisher), publishing the sample stamped
with its /clock time; its plant parameters are read-only; /diagnostics says how it runs."""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from fake_rig import Probe
from ptss_aftc.interface import (ACTUATOR_COMMAND, CLOCK, ELS_JOINT_STATES,
                                 MOTOR_VOLTAGE)
from ptss_aftc.ros.qos import PUBLISHER_QOS
from ptss_sim.ros.simulator_node import COMMAND_HOLD, SimulatorNode
from rclpy.serialization import serialize_message

pytestmark = pytest.mark.ros

NS = '/sim_node'
PERIOD_NS = 500_000


@pytest.fixture
def probe():
    with Probe('sim_probe', NS) as p:
        yield p


def _simulator(probe: Probe, **params) -> SimulatorNode:
    over = [Parameter(k, value=v) for k, v in params.items()]
    return probe.add(SimulatorNode(autostart=False, context=probe.context, namespace=NS,
                                   parameter_overrides=over))


def _lockstep_with_inputs(probe: Probe):
    """A lockstep simulator (not started) and the probe's voltage and command publishers."""
    sim = _simulator(probe, lockstep=True, lockstep_timeout=30.0)
    voltage = probe.node.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
    command = probe.node.create_publisher(Float64, ACTUATOR_COMMAND, PUBLISHER_QOS)
    return sim, voltage, command


def _started_with_voltage_only(probe: Probe):
    """A started lockstep simulator with no actuator/command publisher, and the probe's
    voltage publisher, matched."""
    sim = _simulator(probe, lockstep=True, lockstep_timeout=30.0)
    voltage = probe.node.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
    assert probe.spin_until(lambda: voltage.get_subscription_count() >= 1)
    sim.start()
    return sim, voltage


def _start_when_matched(probe: Probe, sim: SimulatorNode, voltage, command) -> None:
    assert probe.spin_until(lambda: voltage.get_subscription_count() >= 1
                            and command.get_subscription_count() >= 1
                            and sim.count_publishers(ACTUATOR_COMMAND) >= 1)
    sim.start()


def test_lockstep_steps_once_per_voltage_and_command_with_stamps_on_its_clock(probe):
    sim, voltage, command = _lockstep_with_inputs(probe)
    clocks = probe.record(CLOCK, Clock, 'clock')
    stamps = probe.record(ELS_JOINT_STATES, JointState, 'header')
    _start_when_matched(probe, sim, voltage, command)
    assert probe.spin_until(lambda: clocks and stamps)
    for k in range(1, 4):
        voltage.publish(Float64(data=2.0))
        probe.spin_until(lambda: False, 0.05)
        assert sim.steps == k - 1  # a voltage alone does not step while a command source is up
        command.publish(Float64(data=0.01))
        assert probe.spin_until(lambda: sim.steps == k)
        assert probe.spin_until(lambda: len(clocks) == k + 1 and len(stamps) == k + 1)
        ns = (k + 1) * PERIOD_NS  # sample k is valid at (k + 1)·T
        assert clocks[-1].sec * 10 ** 9 + clocks[-1].nanosec == ns
        assert stamps[-1].stamp.sec * 10 ** 9 + stamps[-1].stamp.nanosec == ns
    assert sim.timeouts == 0 and sim.plant.theta_m != 0.0


def test_a_step_held_for_a_command_source_that_is_gone_goes_on_without_a_timeout(probe):
    # loading_test destroys its driver after the test: the simulator runs on at once,
    # not after lockstep_timeout (30 s here) counted as a timeout.
    sim, voltage, command = _lockstep_with_inputs(probe)
    _start_when_matched(probe, sim, voltage, command)
    voltage.publish(Float64(data=1.0))
    command.publish(Float64(data=0.01))
    assert probe.spin_until(lambda: sim.steps == 1)
    voltage.publish(Float64(data=1.0))
    probe.spin_until(lambda: False, 0.05)
    assert sim.steps == 1  # held for the command
    probe.node.destroy_publisher(command)
    assert probe.spin_until(lambda: sim.steps == 2, 5.0)
    assert sim.timeouts == 0


def test_a_command_holds_the_next_step_before_the_graph_shows_its_publisher(probe):
    # Discovery may bring a player's first command before count_publishers sees it.
    sim, voltage = _started_with_voltage_only(probe)
    voltage.publish(Float64(data=1.0))
    assert probe.spin_until(lambda: sim.steps == 1)
    received = time.monotonic()
    sim._on_command(serialize_message(Float64(data=0.01)))  # as from the wire, no publisher
    voltage.publish(Float64(data=1.0))
    assert probe.spin_until(lambda: sim.steps == 2)  # the step's voltage and command
    voltage.publish(Float64(data=1.0))
    probe.spin_until(lambda: sim.steps == 3, 0.03)
    if time.monotonic() - received < COMMAND_HOLD:  # not yet released by the hold's end
        assert sim.steps == 2  # a voltage alone no longer steps: it waits for a command
    # No further command: released COMMAND_HOLD s later, not at the 30 s timeout.
    assert probe.spin_until(lambda: sim.steps == 3, 5.0)
    assert sim.timeouts == 0


def test_without_a_command_source_a_voltage_alone_steps(probe):
    sim, voltage = _started_with_voltage_only(probe)
    for k in range(1, 4):
        voltage.publish(Float64(data=1.0))
        assert probe.spin_until(lambda: sim.steps == k)


@pytest.mark.parametrize('name, value', [('rate_hz', 1000.0), ('plant.Ks', 1.0),
                                         ('lockstep', True), ('plant.voltage_delay', 2)])
def test_the_rig_parameters_are_read_only(probe, name, value):
    sim = _simulator(probe)
    (result,) = sim.set_parameters([Parameter(name, value=value)])
    assert not result.successful and 'read-only' in result.reason


def test_diagnostics_say_waiting_then_running_with_the_counts(probe):
    sim = _simulator(probe, lockstep=True, lockstep_timeout=30.0)
    statuses = probe.record('/diagnostics', DiagnosticArray)
    voltage = probe.node.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
    assert probe.spin_until(lambda: statuses, 5.0)
    first = statuses[-1]
    assert first.name == f'{sim.get_name()}: simulated rig' and first.hardware_id == 'els_sim'
    assert first.level == DiagnosticStatus.OK and first.message == 'waiting to start'
    assert probe.spin_until(lambda: voltage.get_subscription_count() >= 1)
    sim.start()
    voltage.publish(Float64(data=float('nan')))
    assert probe.spin_until(lambda: sim.steps == 1)
    n = len(statuses)
    assert probe.spin_until(lambda: len(statuses) > n, 5.0)
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert statuses[-1].message == 'running'
    assert values['steps'] == '1' and values['nan_voltages'] == '1'
    assert values['lockstep_timeouts'] == '0' and values['realtime'] == 'applied'


def test_bytes_that_are_not_a_float64_are_taken_as_a_nan_voltage_and_an_ignored_command(probe):
    sim, voltage, command = _lockstep_with_inputs(probe)
    names = probe.record(ELS_JOINT_STATES, JointState, 'name')
    positions = probe.record(ELS_JOINT_STATES, JointState, 'position')
    _start_when_matched(probe, sim, voltage, command)
    command.publish(Float64(data=0.02))
    voltage.publish(Float64(data=3.0))
    assert probe.spin_until(lambda: sim.steps == 1)
    command.publish(b'\x00\x01\x00\x00\x7f')  # 5 bytes: no Float64
    voltage.publish(b'\x00\x01\x00\x00')
    assert probe.spin_until(lambda: sim.steps == 2)
    assert sim.nan_voltages == 1 and sim._u == 0.0 and sim._theta_d == 0.02
    # The samples it publishes from prepared bytes are whole JointState messages.
    assert probe.spin_until(lambda: len(names) >= 3 and len(positions) >= 3)
    assert names[-1] == ['load_motor'] and list(positions[-1]) == [sim.plant.measurement.theta_m]
