"""ptss_aftc.ros.watch: what makes a loading test INVALID besides its bag — the voltage
at its limit, a second publisher of els/joint_states, the controller's /diagnostics.

The ROS parts run real nodes on real DDS in one executor (the module's test domain).
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ptss_aftc.interface import ELS_JOINT_STATES
from ptss_aftc.ros.qos import PUBLISHER_QOS
from ptss_aftc.ros.spinning import spin_until
from ptss_aftc.ros.watch import (SATURATION_FRACTION, ControllerStatus, ControllerWatch,
                                 PublisherWatch, SaturationCounter, controller_problems, named,
                                 publishers_of)

pytestmark = pytest.mark.ros

LIMIT = 10.0  # V, the controller's default voltage_limit


def test_saturation_counts_the_longest_unbroken_run_at_the_limit():
    sat = SaturationCounter(LIMIT)
    for u in [10.0, -10.0, 9.999, 0.0, 10.0, float('nan'), 10.0, 10.0, 10.0, 1.0]:
        sat.update(u)
    # 9.999 V is at the limit (>= 0.999 · 10 V); NaN breaks a run (the controller trips).
    assert (sat.ticks, sat.saturated, sat.longest) == (10, 7, 3)


def test_saturation_longer_than_allowed_is_a_problem_that_names_the_limit():
    sat = SaturationCounter(LIMIT)
    for _ in range(101):  # 101 periods at 2 kHz: 50.5 ms
        sat.update(-LIMIT)
    assert sat.problem(2000.0, 0.0505) is None
    problem = sat.problem(2000.0, 0.05)
    assert problem is not None and '0.051 s' in problem and '101 ticks' in problem
    assert f'{SATURATION_FRACTION:g}' in problem and '10 V' in problem


@pytest.mark.parametrize('u', [10.0, -9.995, 3.0])
def test_a_voltage_read_from_its_cdr_bytes_counts_as_the_value(u):
    raw, direct = SaturationCounter(LIMIT), SaturationCounter(LIMIT)
    raw.update_raw(serialize_message(Float64(data=u)))
    direct.update(u)
    assert (raw.ticks, raw.saturated) == (direct.ticks, direct.saturated) == (1, int(abs(u) > 9.99))


def _status(state='active', cause='none', trips=0, stamp_ns=0):
    return ControllerStatus(stamp_ns, state, cause, 'detail' if cause != 'none' else '', trips,
                            'msg')


def test_controller_status_names_why_a_result_cannot_be_trusted():
    assert _status().problem() is None and not _status().tripped
    assert 'inactive, not active' in _status(state='inactive').problem()
    tripped = _status(cause='torque_limit')
    assert tripped.tripped and 'tripped by torque_limit: detail' in tripped.problem()


def test_controller_problems_from_the_statuses_before_during_and_after_a_test():
    before = _status(trips=2)
    assert controller_problems(before, [_status(), _status()], _status(trips=2)) == []
    during = controller_problems(before, [_status(cause='loss_of_control', stamp_ns=1_500_000_000)],
                                 _status(trips=3))
    assert len(during) == 2 and 'loss_of_control' in during[0] and '1.500 s' in during[0]
    assert 'tripped 1 time(s)' in during[1]
    assert 'cannot tell' in controller_problems(before, [], None)[0]


def test_names_of_publishers_discovered_before_their_node_are_not_named():
    assert named(['/ns/els_simulator'])
    assert not named(['/els_simulator', '/_NODE_NAME_UNKNOWN_'])


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_a_second_publisher_of_joint_states_is_seen_with_both_names(context):
    executor = EventsExecutor(context=context)
    watcher = Node('watcher', context=context)
    sim = Node('els_simulator', context=context)
    executor.add_node(watcher)
    executor.add_node(sim)
    sim.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
    topic = watcher.resolve_topic_name(ELS_JOINT_STATES)
    assert spin_until(executor, lambda: publishers_of(watcher, topic) == ['/els_simulator'],
                      timeout=10.0)
    watch = PublisherWatch(watcher, topic)
    watch.poll(force=True)
    assert watch.extra is None and watch.problem() is None
    rogue = Node('rogue_rig', context=context)
    executor.add_node(rogue)
    rogue.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)

    def both_named() -> bool:
        watch.poll(force=True)
        return watch.extra is not None and named(watch.extra[1])
    assert spin_until(executor, both_named, timeout=10.0)
    assert watch.extra[1] == ['/els_simulator', '/rogue_rig']
    assert '2 publishers' in watch.problem() and '/rogue_rig' in watch.problem()
    for node in (watcher, sim, rogue):
        node.destroy_node()


def test_controller_watch_keeps_the_controllers_status_and_ignores_others(context):
    executor = EventsExecutor(context=context)
    listener = Node('listener', context=context)
    talker = Node('talker', context=context)
    executor.add_node(listener)
    executor.add_node(talker)
    watch = ControllerWatch(listener, '/some/ns/aftc_controller')
    pub = talker.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)

    def publish(trips: str) -> None:
        msg = DiagnosticArray(status=[
            DiagnosticStatus(name='els_simulator: plant', message='other'),
            DiagnosticStatus(name='aftc_controller: torque loop', message='ok', values=[
                KeyValue(key='state', value='active'), KeyValue(key='trip_cause', value='none'),
                KeyValue(key='trips', value=trips)])])
        msg.header.stamp.sec = 2
        pub.publish(msg)

    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, timeout=10.0)
    publish('1')
    assert spin_until(executor, lambda: watch.latest is not None, timeout=10.0)
    assert watch.latest == ControllerStatus(2_000_000_000, 'active', 'none', '', 1, 'ok')
    assert watch.seen == []  # not watching yet
    watch.watching = True
    publish('not a number')
    assert spin_until(executor, lambda: len(watch.seen) == 1, timeout=10.0)
    assert watch.seen[0].trips == 0
    for node in (listener, talker):
        node.destroy_node()
