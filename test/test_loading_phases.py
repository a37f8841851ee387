"""ptss_aftc.ros.loading_phases on real DDS, in one executor (the module's domain):
a lockstep simulator that runs free, as fast as its stand-in controller answers, is
held for the first command of a driver before loading_test records, and goes on in
step with it once it starts; a second publisher of els/joint_states refuses a test.
(preflight's refusals and --reset run against the controller in test_loading_test.)
"""
from __future__ import annotations


import time

from rclpy.node import Node
from rclpy.parameter import Parameter
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from fake_rig import Probe
from ptss_aftc.interface import ELS_JOINT_STATES, MOTOR_VOLTAGE
from ptss_aftc.loading.scenarios import get_scenario
from ptss_aftc.ros.bag_tap import BagTap, LoadingTestError
from ptss_aftc.ros.loading_phases import hold_simulator, refuse_a_second_rig
from ptss_aftc.ros.qos import PUBLISHER_QOS
from ptss_aftc.ros.scenario_driver import EndPhase, ScenarioDriver
from ptss_sim.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

SIM_TIME = [Parameter('use_sim_time', value=True)]


def _steps_over(probe: Probe, sim: SimulatorNode, seconds: float) -> int:
    before = sim.steps
    probe.spin_until(lambda: False, seconds)
    return sim.steps - before


@pytest.mark.realtime
def test_a_free_running_simulator_is_held_for_the_first_command_then_steps_with_the_driver():
    with Probe('phases_probe', '/held') as probe:
        sim = probe.add(SimulatorNode(autostart=False, context=probe.context, namespace='/held',
                                      parameter_overrides=[Parameter('lockstep', value=True)]))
        # The controller's stand-in: a voltage for every sample, at once.
        volts = probe.node.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        probe.node.create_subscription(JointState, ELS_JOINT_STATES,
                                       lambda _: volts.publish(Float64(data=0.5)), PUBLISHER_QOS)
        tap = probe.add(BagTap(context=probe.context, namespace='/held',
                               parameter_overrides=SIM_TIME))
        assert probe.spin_until(lambda: volts.get_subscription_count() >= 1, 10.0)
        sim.start()
        assert _steps_over(probe, sim, 0.3) > 50  # free: no scenario player yet
        driver = probe.add(ScenarioDriver(get_scenario('static_1hz'), end=EndPhase(),
                                          autostart=False, context=probe.context,
                                          namespace='/held', parameter_overrides=SIM_TIME))
        began = time.monotonic()
        assert hold_simulator(driver, tap, probe.spin_until, 10.0)
        assert time.monotonic() - began < 3.0  # held well before HOLD_WAIT
        assert _steps_over(probe, sim, 0.3) == 0 and sim.timeouts == 0
        clock = driver.get_clock().now().nanoseconds
        driver.start(tick_now=True)
        assert driver.start_ns == clock
        assert probe.spin_until(lambda: driver.ticks >= 200, 10.0)
        # In step: one simulator step per set-point (the newest may be on its way).
        assert driver.ticks - 1 <= sim.steps - (clock // sim.period_ns - 1) <= driver.ticks
        assert sim.timeouts == 0


@pytest.mark.realtime
def test_without_a_clock_the_hold_says_so_within_the_wait():
    with Probe('phases_noclock', '/noclock') as probe:
        tap = probe.add(BagTap(context=probe.context, namespace='/noclock',
                               parameter_overrides=SIM_TIME))
        driver = probe.add(ScenarioDriver(get_scenario('static_1hz'), autostart=False,
                                          context=probe.context, namespace='/noclock',
                                          parameter_overrides=SIM_TIME))
        began = time.monotonic()
        assert not hold_simulator(driver, tap, probe.spin_until, 0.5)
        assert 0.5 <= time.monotonic() - began < 2.0 and driver.ticks == 0


def test_two_publishers_of_the_samples_refuse_the_test_and_one_does_not():
    with Probe('phases_rigs', '/rigs') as probe:
        tap = probe.add(BagTap(context=probe.context, namespace='/rigs'))
        rig_a = probe.add(Node('rig_a', context=probe.context, namespace='/rigs'))
        rig_a.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        joined = time.monotonic() - 10.0  # on the domain long enough
        assert probe.spin_until(lambda: not tap.unmatched([ELS_JOINT_STATES]), 10.0)
        refuse_a_second_rig(tap, probe.spin_until, joined)
        rig_b = probe.add(Node('rig_b', context=probe.context, namespace='/rigs'))
        rig_b.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        with pytest.raises(LoadingTestError, match='refused: 2 publishers on '
                           '/rigs/els/joint_states') as err:
            refuse_a_second_rig(tap, probe.spin_until, joined)
        assert '/rigs/rig_a' in str(err.value) and '/rigs/rig_b' in str(err.value)
