"""A second publisher on the loop's inputs, without ROS: InputConflict's bookkeeping and
what the supervisor does with it (trip or hold, the withheld messages, the reset),
fed the counts a node would pass. The ROS run with real nodes: test_input_watch.py.
Times are node-clock nanoseconds at 2 kHz, the limits the table defaults.
"""
from __future__ import annotations

import pytest

from ptss_aftc.control.input_conflict import MODES, TOPICS, InputConflict
from ptss_aftc.params.controller_params import ControllerConfig, controller_table
from ptss_aftc.params.spec import ParameterError

from test_supervisor import T_NS, ScriptedCore, feed, make


def test_one_publisher_is_no_conflict_and_two_at_an_arrival_is_one():
    c = InputConflict()
    assert c.arrival('joint_states', 1) and not c.active and c.describe() == 'none'
    assert c.arrival('command', 0)  # a count not known yet: not a conflict
    assert not c.arrival('joint_states', 2)
    assert c.active and c.episodes == 1 and c.topics() == ['joint_states']
    assert '2 publishers on els/joint_states: not yet named' in c.describe()
    assert not c.arrival('joint_states', 3) and c.episodes == 1  # the same episode
    # Back at one: the other's queued messages may follow; only the graph check ends it.
    assert not c.arrival('joint_states', 1) and not c.arrival('command', 1) and c.active
    c.graph('joint_states', '/els/joint_states', ['/sim (gid 01)'])
    assert not c.active and c.arrival('joint_states', 1) and c.matched['joint_states'] == 0


def test_the_graph_names_the_publishers_and_one_left_clears_the_arrivals():
    c = InputConflict()
    c.arrival('reference', 2)
    c.graph('reference', '/rig/load/torque_reference', ['/a (gid 01)', '/b (gid 02)'])
    assert c.active and '2 publishers on /rig/load/torque_reference: /a (gid 01), /b (gid 02)' \
        in c.describe()
    c.graph('reference', '/rig/load/torque_reference', [])
    assert not c.active and c.matched['reference'] == 0
    # A publisher that sends nothing is seen by the graph alone.
    c.graph('command', '/actuator/command', ['/x (gid 03)', '/y (gid 04)'])
    assert c.active and c.topics() == ['command'] and c.episodes == 2


def test_the_parameter_defaults_to_trip_names_its_choices_and_refuses_others():
    spec = controller_table()['input_conflict']
    assert spec.default == 'trip' and spec.choices == MODES == ('trip', 'hold')
    assert 'default' in spec.description and 'hold' in spec.description
    assert ControllerConfig.from_values({}).input_conflict == 'trip'
    assert ControllerConfig.from_values({'input_conflict': 'hold'}).input_conflict == 'hold'
    with pytest.raises(ParameterError, match='input_conflict.*ignore.*one of trip, hold'):
        ControllerConfig.from_values({'input_conflict': 'ignore'})


@pytest.mark.parametrize('topic', TOPICS)
def test_a_message_with_two_publishers_matched_never_reaches_the_law(topic):
    sup, core = make()
    sup.command(0.01, 0)
    sup.reference(20.0, 0)
    feed(sup, 1)
    assert sup.tick(T_NS) == 1.0 and len(core.inputs) == 1
    take = {'joint_states': lambda: sup.joint_states(['load_motor'], [123.0], [45.0],
                                                      [200.0], 2 * T_NS, 2 * T_NS, 2),
            'command': lambda: sup.command(9.0, 2 * T_NS, 2),
            'reference': lambda: sup.reference(200.0, 2 * T_NS, 2)}[topic]
    assert not take()
    assert sup.rejected[f'{topic}.conflict'] == 1
    assert sup.sample[1] == 10.0 and sup.theta_d == 0.01 and sup.xd == 20.0
    assert sup.tick(2 * T_NS) == 0.0 and len(core.inputs) == 1
    assert sup.trip[0] == 'input_conflict' and topic.split('_')[0] in sup.trip[1]


def test_trip_latches_and_reset_is_refused_while_the_conflict_persists():
    sup, core = make()
    feed(sup, 1)
    sup.tick(T_NS)
    sup.input_publishers('joint_states', '/els/joint_states',
                         ['/els_simulator (gid 0a)', '/rogue (gid 0b)'])
    assert sup.tick(2 * T_NS) == 0.0
    assert sup.trip == ('input_conflict', sup.conflict.describe())
    assert '/rogue (gid 0b)' in sup.trip[1]
    feed(sup, 3)  # the simulator's samples go on (one publisher matched to them)
    done, message = sup.reset(3 * T_NS, False)
    assert not done and 'input_conflict: 2 publishers on /els/joint_states' in message
    sup.input_publishers('joint_states', '/els/joint_states', ['/els_simulator (gid 0a)'])
    feed(sup, 4)
    done, message = sup.reset(4 * T_NS, False)
    assert done and 'was tripped by input_conflict' in message
    assert sup.tick(5 * T_NS) == 1.0


def test_hold_gives_0_V_while_two_publish_then_resumes_from_rest_on_new_samples():
    sup, core = make(input_conflict='hold')
    run_ok = [feed(sup, k) and sup.tick(k * T_NS) for k in range(1, 4)]
    assert run_ok == [1.0] * 3
    sup.input_publishers('command', '/actuator/command', ['/a (gid 01)', '/b (gid 02)'])
    volts = []
    for k in range(4, 104):  # 50 ms of a conflict: no trip, no sensor_timeout trip
        feed(sup, k)
        volts.append(sup.tick(k * T_NS))
    assert volts == [0.0] * 100 and sup.trip is None and sup.conflict_ticks == 100
    assert len(core.inputs) == 3 and core.resets == 1  # the start's reset only
    sup.input_publishers('command', '/actuator/command', ['/a (gid 01)'])
    assert sup.tick(104 * T_NS) == 0.0 and core.resets == 2  # from rest, on a new sample
    assert sup.sample is None
    feed(sup, 105)
    assert sup.tick(105 * T_NS) == 1.0 and len(core.inputs) == 4


def test_a_stamp_out_of_order_withholds_the_newest_sample_until_one_in_order():
    # Two streams interleaved with one publisher counted (the moment before the count
    # shows the second): the kept sample may be the other stream's.
    sup, core = make()
    rogue = lambda stamp_ns, now_ns: sup.joint_states(  # noqa: E731
        ['load_motor'], [123.0], [45.0], [200.0], stamp_ns, now_ns)
    feed(sup, 10)
    assert sup.tick(10 * T_NS) == 1.0
    assert not rogue(10 * T_NS, 10 * T_NS + 200)  # lockstep: the same stamp, other values
    assert sup.rejected['joint_states.stamp_repeated'] == 1
    assert sup.tick(10 * T_NS + 300) == 0.0 and sup.conflict_ticks == 1
    feed(sup, 11)
    assert sup.tick(11 * T_NS) == 1.0
    assert rogue(11 * T_NS + 100, 11 * T_NS + 200)  # real time: in order, kept ...
    assert not sup.joint_states(['load_motor'], [0.1], [0.2], [10.0], 11 * T_NS + 50,
                                11 * T_NS + 300)  # ... and the true one after it is not
    assert sup.rejected['joint_states.stamp_backwards'] == 1
    assert sup.tick(11 * T_NS + 400) == 0.0 and sup.conflict_ticks == 2
    assert len(core.inputs) == 2 and sup.trip is None
    feed(sup, 12)
    assert sup.tick(12 * T_NS) == 1.0 and core.inputs[-1][0].torque == 10.0


def test_the_same_sample_again_is_dropped_and_does_not_stop_the_law():
    sup, core = make()
    feed(sup, 10)
    assert not feed(sup, 11, stamp_k=10)
    assert sup.rejected['joint_states.stamp_repeated'] == 1
    assert sup.tick(11 * T_NS) == 1.0 and sup.conflict_ticks == 0


def test_a_stale_sample_still_trips_sensor_timeout_behind_stamps_out_of_order():
    sup, _ = make()
    feed(sup, 10)
    feed(sup, 11, stamp_k=9)
    volts = [sup.tick(k * T_NS) for k in range(11, 30)]
    assert volts == [0.0] * 19 and sup.trip[0] == 'sensor_timeout'


def test_a_core_retuned_keeps_the_conflict_mode_of_the_new_config():
    sup, _ = make()
    sup.retune(ControllerConfig.from_values({'input_conflict': 'hold'}), lambda c, o, n: c)
    sup.apply_retune()
    sup.input_publishers('reference', '/r', ['/a (gid 01)', '/b (gid 02)'])
    feed(sup, 1)
    assert sup.tick(T_NS) == 0.0 and sup.trip is None
    assert isinstance(sup.core, ScriptedCore)


def test_a_graph_check_naming_one_publisher_while_two_are_counted_ends_nothing():
    # The subscription counts the second writer before the graph lists it.
    c = InputConflict()
    c.arrival('joint_states', 2)
    c.graph('joint_states', '/els/joint_states', ['/sim (gid 01)'], count=2)
    assert c.active and c.matched['joint_states'] == 2
    c.graph('joint_states', '/els/joint_states', [], count=1)
    assert not c.active
