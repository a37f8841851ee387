"""The QoS profiles on real DDS: who matches whom, and what a reader's depth keeps."""
from __future__ import annotations


import pytest
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

from fake_rig import Probe
from ptss_aftc.ros.qos import (INPUT_DEPTH, INPUT_QOS, LATCHED_QOS, PUBLISHER_QOS,
                               SUBSCRIBER_QOS)

pytestmark = pytest.mark.ros

RELIABLE_SUBSCRIBER = PUBLISHER_QOS  # a bag recorder asking for reliable


@pytest.fixture
def probe():
    with Probe('qos_probe', '/qos') as p:
        yield p


def _received(probe: Probe, topic: str, pub_qos, sub_qos) -> list[float]:
    got: list[float] = []
    probe.node.create_subscription(Float64, topic, lambda m: got.append(m.data), sub_qos)
    pub = probe.node.create_publisher(Float64, topic, pub_qos)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 1), 'no match'
    pub.publish(Float64(data=1.0))
    probe.spin_until(lambda: got, 2.0)
    return got


# (publisher, subscriber): the loop's readers take a rig driver's sensor-data (best-effort)
# writer as well as ours; our writers serve a best-effort or a reliable reader (a bag
# recorder may ask for either).
PAIRS = {'reliable_to_subscriber': (PUBLISHER_QOS, SUBSCRIBER_QOS),
         'best_effort_to_subscriber': (qos_profile_sensor_data, SUBSCRIBER_QOS),
         'reliable_to_input': (PUBLISHER_QOS, INPUT_QOS),
         'best_effort_to_input': (qos_profile_sensor_data, INPUT_QOS),
         'reliable_to_reliable_reader': (PUBLISHER_QOS, RELIABLE_SUBSCRIBER)}


@pytest.mark.parametrize('pair', sorted(PAIRS))
def test_publishers_and_subscribers_match_across_reliability(probe, pair):
    pub_qos, sub_qos = PAIRS[pair]
    assert _received(probe, pair, pub_qos, sub_qos) == [1.0]


def test_a_burst_in_one_wake_up_reaches_an_input_reader_whole_and_a_depth_1_reader_newest(
        probe):
    deep: list[float] = []
    shallow: list[float] = []
    node = probe.node
    node.create_subscription(Float64, 'burst', lambda m: deep.append(m.data), INPUT_QOS)
    node.create_subscription(Float64, 'burst', lambda m: shallow.append(m.data), SUBSCRIBER_QOS)
    pub = node.create_publisher(Float64, 'burst', PUBLISHER_QOS)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 2)
    burst = [float(i) for i in range(INPUT_DEPTH)]
    for v in burst:
        pub.publish(Float64(data=v))
    probe.spin_until(lambda: len(deep) >= INPUT_DEPTH, 2.0)
    probe.spin_until(lambda: False, 0.1)
    assert deep == burst
    assert shallow[-1] == burst[-1] and len(shallow) < INPUT_DEPTH


def test_a_latched_state_reaches_a_subscriber_that_comes_later(probe):
    node = probe.node
    pub = node.create_publisher(Float64, 'latched', LATCHED_QOS)
    pub.publish(Float64(data=0.0))
    pub.publish(Float64(data=1.0))
    got: list[float] = []
    node.create_subscription(Float64, 'latched', lambda m: got.append(m.data), LATCHED_QOS)
    assert probe.spin_until(lambda: got, 5.0) and got == [1.0]
