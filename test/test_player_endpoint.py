"""A node's PlayEndpoint on real DDS, in one process: the answers on loading/progress,
actuator/command_active around the play, and the
player's /diagnostics status."""
from __future__ import annotations

import json
import os
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_msgs.msg import Bool, Float64, String  # noqa: E402

from ptss_aftc.interface import ACTUATOR_COMMAND, COMMAND_ACTIVE  # noqa: E402
from ptss_aftc.loading.play import (PLAY_TOPIC, PROGRESS_TOPIC, ROLE_THETA_D, EndPhase,  # noqa: E402
                                    play_document, scenario_description)
from ptss_aftc.loading.scenarios import get_scenario  # noqa: E402
from ptss_aftc.ros.player_endpoint import PLAY_QOS, PROGRESS_QOS, PlayEndpoint  # noqa: E402
from ptss_aftc.ros.qos import LATCHED_QOS, SUBSCRIBER_QOS  # noqa: E402

pytestmark = pytest.mark.ros

PERIOD_NS = 4_000_000  # a 250 Hz tick


@pytest.fixture
def graph():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    player_node = Node('player_node', context=ctx)
    probe = Node('probe', context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(player_node)
    ex.add_node(probe)
    endpoint = PlayEndpoint(player_node, ROLE_THETA_D, ACTUATOR_COMMAND,
                            lambda sc: 'shaft fixed' if sc.fixed_shaft else None, announce=True)
    got = {'progress': [], 'cmd': [], 'active': [], 'diag': []}
    probe.create_subscription(String, PROGRESS_TOPIC,
                              lambda m: got['progress'].append(json.loads(m.data)), PROGRESS_QOS)
    probe.create_subscription(Float64, ACTUATOR_COMMAND, lambda m: got['cmd'].append(m.data),
                              SUBSCRIBER_QOS)
    probe.create_subscription(Bool, COMMAND_ACTIVE, lambda m: got['active'].append(m.data),
                              LATCHED_QOS)
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: got['diag'].extend(
        s for s in m.status if s.name == 'player_node: scenario player'), 10)
    pub = probe.create_publisher(String, PLAY_TOPIC, PLAY_QOS)
    # The node's control tick, as the simulator's timer calls it.
    player_node.create_timer(PERIOD_NS * 1e-9, lambda: endpoint.tick(
        player_node.get_clock().now().nanoseconds, PERIOD_NS))

    def spin(done, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        return done()
    assert spin(lambda: pub.get_subscription_count() > 0
                and len(probe.get_publishers_info_by_topic('/' + PROGRESS_TOPIC)) > 0)
    yield spin, pub, got, player_node
    for n in (player_node, probe):
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _request(node, name='extra_torque', duration=0.5, lead=0.3, test_id='a') -> String:
    start = node.get_clock().now().nanoseconds + int(lead * 1e9)
    sc = scenario_description(get_scenario(name).with_duration(duration))
    return String(data=play_document(test_id, sc, start, EndPhase(0.05, 0.05)))


def test_a_play_is_armed_played_and_done_with_command_active_around_it(graph):
    spin, pub, got, node = graph
    pub.publish(_request(node))
    assert spin(lambda: any(p['state'] == 'done' for p in got['progress']), 15.0), got['progress']
    states = [p['state'] for p in got['progress']]
    assert states[0] == 'armed' and 'playing' in states and states[-1] == 'done'
    done = got['progress'][-1]
    assert done['role'] == 'theta_d' and done['node'] == '/player_node' and done['ticks'] > 10
    assert spin(lambda: got['active'][-1:] == [False], 2.0) and True in got['active']
    sc = get_scenario('extra_torque')
    assert max(abs(v) for v in got['cmd']) == pytest.approx(0.1, abs=0.02)
    assert all(abs(v) <= 0.1 for v in got['cmd']) and got['cmd'][-1] == 0.0
    assert sc.moves_actuator
    assert spin(lambda: any(s.message.startswith('done') for s in got['diag']), 3.0)


def test_a_refusal_names_its_reason_and_keeps_the_node_idle(graph):
    spin, pub, got, node = graph
    pub.publish(String(data='{"test_id": "b", "start_ns": 5}'))
    assert spin(lambda: got['progress'], 5.0)
    (answer,) = got['progress']
    assert answer['state'] == 'refused' and answer['test_id'] == 'b'
    assert 'scenario' in answer['reason'] or 'past' in answer['reason']
    pub.publish(_request(node, 'static_1hz', 2.0, test_id='c'))  # the node's own check
    assert spin(lambda: len(got['progress']) == 2, 5.0)
    assert got['progress'][1]['reason'] == 'shaft fixed'
    assert spin(lambda: any('refused: shaft fixed' in s.message for s in got['diag']), 3.0)
    assert got['cmd'] == [] and got['active'] == []
