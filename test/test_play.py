"""Play requests and the player a node runs (ptss_aftc.loading.play), ROS-free."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ptss_aftc.loading.play import (MAX_START_AHEAD, EndPhase, PlayError, ScenarioPlayer,
                                    abort_document, parse_request, play_document,
                                    scenario_description, xd_problem)
from ptss_aftc.loading.scenarios import get_scenario

NOW = 1_000_000_000_000
MS = 1_000_000


def _play(scenario=None, start=NOW + 500 * MS, end=EndPhase(0.1, 0.1), test_id='t1') -> str:
    sc = scenario or scenario_description(get_scenario('extra_torque').with_duration(1.0))
    return play_document(test_id, sc, start, end)


def test_a_builtin_request_round_trips_with_its_duration_and_end_phase():
    req = parse_request(_play(), NOW)
    assert req.test_id == 't1' and not req.abort
    assert req.scenario.name == 'extra_torque' and req.scenario.duration == 1.0
    assert req.scenario.period == 0.25 and req.start_ns == NOW + 500 * MS
    assert req.end == EndPhase(0.1, 0.1)


def test_an_inline_table_plays_as_the_csv_would():
    sc = {'name': 'csv:steps.csv', 'period': 1.0,
          'table': {'t': [0.0, 1.0, 2.0], 'theta_d': [0, 0, 0], 'xd': [0.0, 10.0, 0.0]}}
    req = parse_request(_play(sc), NOW)
    assert req.scenario.fixed_shaft and req.scenario.duration == 2.0
    assert req.scenario.xd(0.25) == pytest.approx(2.5)


@pytest.mark.parametrize('text, reason', [
    ('not json', 'not JSON'),
    ('[1]', 'test_id'),
    (json.dumps({'test_id': 'x', 'start_ns': NOW + MS,
                 'scenario': {'name': 'nope'}}), 'unknown scenario'),
    (json.dumps({'test_id': 'x', 'start_ns': NOW - MS,
                 'scenario': {'name': 'extra_torque'}}), 'in the past'),
    (json.dumps({'test_id': 'x', 'start_ns': NOW + int((MAX_START_AHEAD + 1) * 1e9),
                 'scenario': {'name': 'extra_torque'}}), 'ahead'),
    (json.dumps({'test_id': 'x', 'start_ns': 1.5, 'scenario': {'name': 'extra_torque'}}),
     'start_ns must be an integer'),
    (json.dumps({'test_id': 'x', 'start_ns': NOW + MS,
                 'scenario': {'name': 'extra_torque', 'duration': 0.1}}), 'two periods'),
    (json.dumps({'test_id': 'x', 'start_ns': NOW + MS, 'scenario': {'name': 't', 'period': 1,
                 'table': {'t': [0, 'a'], 'theta_d': [0, 0], 'xd': [0, 0]}}}), 'numbers'),
    (json.dumps({'test_id': 'x', 'start_ns': NOW + MS, 'scenario': {'name': 'extra_torque'},
                 'end': {'ramp': -1}}), 'end.ramp'),
])
def test_a_bad_request_is_refused_with_its_reason(text, reason):
    with pytest.raises(PlayError, match=reason):
        parse_request(text, NOW)


def test_the_player_follows_the_scenario_then_ramps_to_zero_and_reports_done():
    sc = get_scenario('gradient').with_duration(1.1)
    player = ScenarioPlayer()
    state, fields = player.request(_play(scenario_description(sc)), NOW)
    assert state == 'armed' and fields['start_ns'] == NOW + 500 * MS
    start = NOW + 500 * MS
    assert player.sample(start - MS) is None and player.state == 'armed'
    for s in (0.0, 0.1234, 0.9):
        theta, xd = player.sample(start + int(s * 1e9))
        assert theta == pytest.approx(float(sc.theta_d(s))) and xd == pytest.approx(100 * theta)
    # Half-way down the 0.1 s ramp from the values at the scenario end, then held at 0.
    th_end, xd_end = float(sc.theta_d(1.1)), float(sc.xd(1.1))
    assert abs(th_end) > 0.1
    theta, xd = player.sample(start + int(1.15e9))
    assert theta == pytest.approx(0.5 * th_end) and xd == pytest.approx(0.5 * xd_end)
    assert player.sample(start + int(1.25e9)) == (0.0, 0.0)
    assert player.sample(start + int(1.31e9)) is None and player.state == 'done'
    states = [e[0] for e in player.events]
    assert states == ['playing', 'done']
    assert player.events[-1][1]['ticks'] == 5 and not player.events[-1][1]['aborted']


def test_a_second_play_is_refused_while_one_runs_and_an_abort_ends_it_orderly():
    player = ScenarioPlayer()
    assert player.request(_play(), NOW)[0] == 'armed'
    state, fields = player.request(_play(test_id='t2'), NOW)
    assert state == 'refused' and "'t1' is running" in fields['reason']
    start = NOW + 500 * MS
    theta, _ = player.sample(start + int(0.3e9))
    assert player.request(abort_document('other'), start)[0] == 'refused'
    assert player.request(abort_document('t1'), start + int(0.3e9))[0] == 'aborted'
    # The ramp starts from where the abort found the set-points.
    assert player.sample(start + int(0.35e9))[0] == pytest.approx(0.5 * theta)
    assert player.sample(start + int(0.51e9)) is None and player.state == 'done'
    assert player.events[-1][1]['aborted']
    assert player.request(_play(test_id='t3', start=start + int(1e9)), start + int(0.6e9))[0] \
        == 'armed'


def test_a_refused_request_leaves_the_player_idle_and_a_node_check_can_refuse():
    player = ScenarioPlayer(check=lambda sc: 'not here')
    state, fields = player.request(_play(), NOW)
    assert (state, fields['reason'], fields['test_id']) == ('refused', 'not here', 't1')
    assert not player.busy and player.sample(NOW + 600 * MS) is None
    assert ScenarioPlayer().request('{"test_id": "z"', NOW)[0] == 'refused'


def test_xd_beyond_the_torque_limit_is_a_problem():
    assert xd_problem(get_scenario('static_1hz'), 250.0) is None
    assert 'torque_limit 50' in xd_problem(get_scenario('static_1hz'), 50.0)
    assert np.isfinite(float(get_scenario('extra_torque').xd(0.3)))
