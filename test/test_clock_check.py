"""The cause a far-off sample stamp names, without ROS (the real nodes:
test_input_watch.py)."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.clock_check import CLOCK_MISMATCH, ClockSource

WALL_MINUS_SIM = 1.797922080848711e9  # s: a sim-time stamp by a wall clock (the issue's)


@pytest.mark.parametrize('age', [0.0, 0.33, -0.004, 999.0, -999.0])
def test_a_delay_or_a_small_lead_names_no_clock(age):
    assert ClockSource(False, 1).hint(age) == ''
    assert ClockSource(True, 1).hint(age) == ''


def test_sim_time_stamps_on_a_wall_clock_controller_with_a_clock_publisher_say_use_sim_time():
    hint = ClockSource(sim_time=False, clock_publishers=1).hint(WALL_MINUS_SIM)
    assert hint.startswith('; ')
    assert ('the simulator publishes /clock (lockstep); start the controller with '
            'use_sim_time:=true') in hint
    assert '/clock has 1 publisher(s)' in hint and 'use_sim_time is false' in hint


def test_without_a_clock_publisher_it_still_suggests_use_sim_time_as_a_question():
    hint = ClockSource(sim_time=False, clock_publishers=0).hint(WALL_MINUS_SIM)
    assert 'use_sim_time:=true' in hint and 'if the rig is a lockstep simulator' in hint
    assert '1797922081 s behind wall time' in hint


def test_wall_time_stamps_on_a_sim_time_controller_say_use_sim_time_false():
    hint = ClockSource(sim_time=True, clock_publishers=1).hint(-WALL_MINUS_SIM)
    assert 'use_sim_time is true' in hint and 'use_sim_time:=false' in hint
    assert 'ahead of /clock' in hint


@pytest.mark.parametrize('sim_time, age', [(True, 2 * CLOCK_MISMATCH),
                                           (False, -2 * CLOCK_MISMATCH)])
def test_other_far_offsets_say_the_clocks_differ(sim_time, age):
    hint = ClockSource(sim_time, -1).hint(age)
    assert 'different clocks' in hint and '/clock not counted yet' in hint


def test_a_nan_age_names_nothing():
    assert ClockSource().hint(math.nan) == ''


def test_the_sensor_timeout_detail_names_the_cause():
    from test_supervisor import make
    sup, _ = make()
    sup.clock = ClockSource(sim_time=False, clock_publishers=1)
    sim_ns = 1_500_000_000
    wall_ns = sim_ns + int(WALL_MINUS_SIM * 1e9)
    assert sup.joint_states(['load_motor'], [0.0], [0.0], [0.0], sim_ns, wall_ns)
    assert sup.tick(wall_ns) == 0.0
    cause, detail = sup.trip
    assert cause == 'sensor_timeout' and 's old > sensor_timeout' in detail
    assert 'start the controller with use_sim_time:=true' in detail
    done, message = sup.reset(wall_ns + 1, False)
    assert not done and 'use_sim_time:=true' in message
