"""ptss_aftc.ros.bag_tap: the loading test's one recorder. Messages on the wire reach the
bag byte for byte while a bag is attached (and only then), the voltage on its way to
the bag feeds the saturation counter, and the controller's parameters are fetched
as JSON data for the bag. Real nodes on real DDS in one executor (the module's domain).
"""
from __future__ import annotations

import numpy as np
import pytest
import rclpy
from rosbags.highlevel import AnyReader
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ptss_aftc.interface import ELS_JOINT_STATES, MOTOR_VOLTAGE, TORQUE_REFERENCE
from ptss_aftc.loading.bag_messages import jazzy_typestore
from ptss_aftc.loading.bag_reader import read_bag
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.ros.bag_tap import RECORDED_TOPICS, BagTap, LoadingTestError, fetch_parameters
from ptss_aftc.ros.qos import PUBLISHER_QOS
from ptss_aftc.ros.spinning import spin_until
from ptss_aftc.ros.watch import SaturationCounter

pytestmark = pytest.mark.ros


@pytest.fixture
def graph():
    """A tap and a talker node on one EventsExecutor and a private context."""
    ctx = Context()
    rclpy.init(context=ctx)
    executor = EventsExecutor(context=ctx)
    tap, talker = BagTap(context=ctx), Node('talker', context=ctx)
    for node in (tap, talker):
        executor.add_node(node)
    yield executor, tap, talker
    for node in (tap, talker):
        node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _sample(k: int) -> JointState:
    msg = JointState(name=['els'], position=[0.001 * k], velocity=[0.0], effort=[0.5 * k])
    msg.header.stamp.nanosec = 500_000 * k
    return msg


def _matched(graph, float_topic: str):
    """The talker's els/joint_states and ``float_topic`` (Float64) publishers, once the
    tap and they are matched both ways."""
    executor, tap, talker = graph
    samples = talker.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
    other = talker.create_publisher(Float64, float_topic, PUBLISHER_QOS)
    assert spin_until(executor, lambda: not tap.unmatched([ELS_JOINT_STATES, float_topic])
                      and samples.get_subscription_count() and other.get_subscription_count(),
                      timeout=10.0)
    return samples, other


def test_the_tap_records_while_attached_only_and_the_bag_holds_the_messages(graph, tmp_path):
    executor, tap, _ = graph
    samples, volts = _matched(graph, MOTOR_VOLTAGE)
    assert set(tap.unmatched(list(RECORDED_TOPICS))) == set(RECORDED_TOPICS) - {
        ELS_JOINT_STATES, MOTOR_VOLTAGE}
    samples.publish(_sample(0))
    assert spin_until(executor, lambda: tap.ignored == 1, timeout=5.0)
    tap.saturation = SaturationCounter(10.0)
    with BagRecorder(tmp_path / 'bag') as bag:
        tap.attach(bag)
        for k in range(1, 6):
            samples.publish(_sample(k))
            volts.publish(Float64(data=10.0 if k < 4 else 1.0))
        assert spin_until(executor, lambda: tap.counts[MOTOR_VOLTAGE] == 5
                          and tap.counts[ELS_JOINT_STATES] == 5, timeout=5.0)
        tap.detach()
        samples.publish(_sample(6))
        assert spin_until(executor, lambda: tap.ignored == 2, timeout=5.0)
    assert (tap.saturation.ticks, tap.saturation.longest) == (5, 3)
    data = read_bag(tmp_path / 'bag')
    js = data.topic(ELS_JOINT_STATES)
    assert np.array_equal(js.stamp_ns, 500_000 * np.arange(1, 6))
    assert np.array_equal(js.fields['effort'], 0.5 * np.arange(1, 6))
    assert np.array_equal(data.topic(MOTOR_VOLTAGE).fields['data'], [10.0, 10.0, 10.0, 1.0, 1.0])
    # Every recorded topic is declared in the bag, with or without messages.
    with AnyReader([tmp_path / 'bag'], default_typestore=jazzy_typestore()) as reader:
        declared = {c.topic: c.msgtype for c in reader.connections}
    assert {tap.names[t]: m for t, m in RECORDED_TOPICS.items()}.items() <= declared.items()


def test_record_only_keeps_the_other_topics_out_of_the_bag_until_the_next_attach(
        graph, tmp_path):
    # loading_test in lockstep: once the loop is released after the test, only
    # /diagnostics goes on into the bag.
    executor, tap, _ = graph
    samples, volts = _matched(graph, MOTOR_VOLTAGE)
    with BagRecorder(tmp_path / 'bag') as bag:
        tap.attach(bag)
        samples.publish(_sample(1))
        volts.publish(Float64(data=1.0))
        assert spin_until(executor, lambda: tap.counts[MOTOR_VOLTAGE] == 1
                          and tap.counts[ELS_JOINT_STATES] == 1, timeout=5.0)
        tap.record_only([MOTOR_VOLTAGE])
        samples.publish(_sample(2))
        volts.publish(Float64(data=2.0))
        assert spin_until(executor, lambda: tap.counts[MOTOR_VOLTAGE] == 2
                          and tap.ignored == 1, timeout=5.0)
        tap.detach()
    data = read_bag(tmp_path / 'bag')
    assert np.array_equal(data.topic(ELS_JOINT_STATES).stamp_ns, [500_000])
    assert np.array_equal(data.topic(MOTOR_VOLTAGE).fields['data'], [1.0, 2.0])
    with BagRecorder(tmp_path / 'bag2') as bag:
        tap.attach(bag)  # records every topic again
        samples.publish(_sample(3))
        assert spin_until(executor, lambda: tap.counts[ELS_JOINT_STATES] == 2, timeout=5.0)
        tap.detach()


def test_the_tap_keeps_the_stamps_of_the_samples_recorded_after_the_first_reference(
        graph, tmp_path):
    # loading_test checks with them that the test window was recorded (record_checks).
    executor, tap, _ = graph
    samples, refs = _matched(graph, TORQUE_REFERENCE)
    with BagRecorder(tmp_path / 'bag') as bag:
        tap.attach(bag)
        for k in range(1, 7):
            if k == 4:
                refs.publish(Float64(data=1.0))
                assert spin_until(executor, lambda: tap.counts[TORQUE_REFERENCE] == 1,
                                  timeout=5.0)
            samples.publish(_sample(k))
            assert spin_until(executor, lambda: tap.counts[ELS_JOINT_STATES] == k, timeout=5.0)
        tap.detach()
    assert list(tap.referenced_stamps) == [500_000 * k for k in (4, 5, 6)]


def test_parameters_are_fetched_as_finite_json_data(graph):
    executor, tap, talker = graph
    talker.declare_parameter('voltage_limit', 10.0)
    talker.declare_parameter('sensor_timeout', float('inf'))
    talker.declare_parameter('actuator_model.den', [1.0, -0.5])
    talker.declare_parameter('controller', 'aftc')
    params = fetch_parameters(tap, executor, 'talker', 10.0)
    assert params['voltage_limit'] == 10.0 and params['controller'] == 'aftc'
    assert params['sensor_timeout'] == 'inf' and params['actuator_model.den'] == [1.0, -0.5]
    assert params['use_sim_time'] is False


def test_a_missing_controller_node_is_a_one_line_error(graph):
    executor, tap, _ = graph
    with pytest.raises(LoadingTestError, match="controller node 'nobody' not found in "
                       r"namespace / .*; no node named nobody on ROS domain \d+") as exc:
        fetch_parameters(tap, executor, 'nobody', 0.5)
    assert '\n' not in str(exc.value)


def test_a_controller_in_another_namespace_is_named_in_the_not_found_error():
    # The rig's controller in the root namespace, the test in /rig1 (and a second
    # controller in /rig2): the error names the namespace searched and both others.
    ctx = Context()
    rclpy.init(context=ctx)
    executor = EventsExecutor(context=ctx)
    nodes = [BagTap(context=ctx, namespace='/rig1'), Node('aftc_controller', context=ctx),
             Node('aftc_controller', namespace='/rig2', context=ctx)]
    try:
        for node in nodes:
            executor.add_node(node)
        with pytest.raises(LoadingTestError) as exc:
            fetch_parameters(nodes[0], executor, 'aftc_controller', 0.5)
        assert str(exc.value).startswith("controller node 'aftc_controller' not found in "
                                         'namespace /rig1 (no parameter services of '
                                         '/rig1/aftc_controller within 0.5 s); aftc_controller '
                                         'seen in other namespaces: /aftc_controller, '
                                         '/rig2/aftc_controller; pass --ros-args -r __ns:=')
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
