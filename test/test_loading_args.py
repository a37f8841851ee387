"""loading_test's command line: the scenario its arguments give, and who plays it."""
from __future__ import annotations

import pytest

from ptss_aftc.loading.scenarios import ScenarioError
from ptss_aftc.ros.loading_args import nodes_play, parser, scenario_of


def _args(*argv: str):
    return parser().parse_args(list(argv))


def test_a_built_in_scenario_with_its_duration_and_period():
    sc = scenario_of(_args('extra_torque', '--duration', '1.5', '--period', '0.5'))
    assert sc.duration == pytest.approx(1.5) and sc.period == pytest.approx(0.5)


@pytest.mark.parametrize('argv', [(), ('extra_torque', '--csv', 'x.csv'),
                                  ('extra_torque', '--period', '0'), ('--csv', 'x.csv')])
def test_bad_scenario_arguments_are_refused_with_a_reason(argv):
    with pytest.raises(ScenarioError):
        scenario_of(_args(*argv))


def test_the_nodes_play_in_real_time_against_a_scenario_controller_only():
    scenario_mode = {'reference.mode': 'scenario'}
    assert nodes_play(_args('extra_torque', '--mode', 'realtime'), scenario_mode)
    assert not nodes_play(_args('extra_torque', '--mode', 'realtime'), {'reference.mode': 'topic'})
    assert not nodes_play(_args('extra_torque', '--mode', 'lockstep'), scenario_mode)
    assert not nodes_play(_args('extra_torque', '--mode', 'realtime', '--player', 'driver'),
                          scenario_mode)
