"""The private rclpy internals behind ptss_aftc.ros.rclpy_shim, each on a real node: if an
rclpy upgrade moves one, this file says which."""
from __future__ import annotations


from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import pytest
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time

from fake_rig import Probe
from ptss_aftc.ros.rclpy_shim import (RCLError, clock_reader, lifecycle_state,
                                      parameter_overrides, refuse_invalid_transitions)

pytestmark = pytest.mark.ros


@pytest.fixture
def probe():
    with Probe('shim_probe', '/shim') as p:
        yield p


def test_lifecycle_state_follows_the_transitions(probe):
    node = probe.add(LifecycleNode('managed', context=probe.context, namespace='/shim'))
    assert lifecycle_state(node) == 'unconfigured'
    node.trigger_configure()
    assert lifecycle_state(node) == 'inactive'
    node.trigger_activate()
    assert lifecycle_state(node) == 'active'


def test_an_invalid_transition_raises_rclerror_in_process(probe):
    node = probe.add(LifecycleNode('managed', context=probe.context, namespace='/shim'))
    with pytest.raises(RCLError):
        node.trigger_deactivate()  # from unconfigured
    assert issubclass(RCLError, Exception)


def test_an_invalid_transition_over_the_service_is_refused_and_reported(probe):
    node = probe.add(LifecycleNode('managed', context=probe.context, namespace='/shim'))
    refused = []
    refuse_invalid_transitions(node, lambda request, exc: refused.append(
        (request.transition.id, type(exc))))
    client = probe.node.create_client(ChangeState, '/shim/managed/change_state')
    assert probe.spin_until(client.service_is_ready)

    def change(transition_id: int) -> bool:
        future = client.call_async(ChangeState.Request(transition=Transition(id=transition_id)))
        assert probe.spin_until(future.done)
        return future.result().success

    assert not change(Transition.TRANSITION_DEACTIVATE)
    assert refused == [(Transition.TRANSITION_DEACTIVATE, RCLError)]
    assert change(Transition.TRANSITION_CONFIGURE) and lifecycle_state(node) == 'inactive'
    assert len(refused) == 1  # a valid one goes through untouched


def test_parameter_overrides_are_the_dict_declare_parameter_takes_from(probe):
    node = probe.add(Node('overridden', context=probe.context, namespace='/shim',
                          parameter_overrides=[Parameter('k1', value=1)]))
    overrides = parameter_overrides(node)
    assert overrides['k1'].value == 1 and overrides['k1'].type_ == Parameter.Type.INTEGER
    overrides['k1'] = Parameter('k1', value=1.0)
    assert node.declare_parameter('k1', 0.5).value == 1.0


def test_clock_reader_reads_the_node_clock_simulated_time_included(probe):
    node = probe.add(Node('timed', context=probe.context, namespace='/shim'))
    clock = node.get_clock()
    now_ns = clock_reader(clock)
    before = clock.now().nanoseconds
    assert before <= now_ns() <= clock.now().nanoseconds  # the system time, by default
    clock._set_ros_time_is_active(True)  # what use_sim_time does, the /clock it gets:
    clock.set_ros_time_override(Time(nanoseconds=123_456_789))
    assert now_ns() == clock.now().nanoseconds == 123_456_789
    clock.set_ros_time_override(Time(nanoseconds=987_654_321))
    assert now_ns() == 987_654_321
