"""Tests of ptss_sim.closed_loop.velocity_sync: μ2 (Eq. 28) on and off without a switch in the law.

Expected from the physics: in the extra-torque test (xd = 0) the extra torque is
Ks·(θm − θa), the shaft twisted by the actuator moving away from the motor. μ2 = ω̂a
makes the motor move with the actuator ahead of any torque error; without it only the
torque loop, acting on the error it must first see, moves the motor, so more extra torque is left, but less than in open loop.
With θd withheld but the D6 observer kept, ω̂a still follows the measured angle
θm − Tl/Ks, only later than a model driven by the command, so the result lies between.
"""
from __future__ import annotations

import numpy as np
import pytest

from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import simulate
from ptss_sim.closed_loop.velocity_sync import CASES, CommandWithheld, velocity_sync_runs


@pytest.fixture(scope='module')
def runs():
    sc = get_scenario('extra_torque').with_duration(1.0)
    out = velocity_sync_runs(sc)
    out['open_loop'] = simulate(make_controller('open_loop'), sc)
    return out


def test_cases_are_the_three_runs_in_order(runs):
    assert [c.key for c in CASES] == ['on', 'command_withheld', 'off']
    assert set(runs) == {'on', 'command_withheld', 'off', 'open_loop'}


def test_off_run_has_no_actuator_velocity_estimate_but_the_plant_still_moves(runs):
    off = runs['off']
    assert np.all(off.internals['omega_a_hat'] == 0.0)
    np.testing.assert_array_equal(off.theta_d, runs['on'].theta_d)
    assert np.max(np.abs(off.theta_a)) > 0.05  # the actuator moved (command 0.1 rad)


def test_withholding_the_command_alone_leaves_the_observer_estimating(runs):
    w = runs['command_withheld'].internals['omega_a_hat']
    # θd = 0.1 sin(8πt): |θa'| reaches about 0.1·8π ≈ 2.5 rad/s (5th-order actuator);
    # the observer on the measured angle must still see most of it.
    assert np.max(np.abs(w)) > 1.0


def test_synchronization_removes_extra_torque_and_its_absence_costs(runs):
    ef = {k: r.metrics.eF for k, r in runs.items()}
    # With μ2 the AFTC removes most of the open-loop extra torque; the observer alone
    # (θd withheld) keeps some synchronization; without any, the feedback alone (its
    # gains bounded for 3 samples of delay) does no better than leaving the motor free.
    assert ef['on'] < 0.1 * ef['open_loop']
    assert ef['on'] < ef['command_withheld'] < ef['off']
    assert ef['off'] > 0.5 * ef['open_loop']


def test_command_withheld_forwards_reset_internals_and_name():
    inner = make_controller('aftc')
    wrapped = CommandWithheld(inner)
    assert wrapped.name == 'aftc'
    wrapped.reset()
    assert wrapped.internals() == inner.internals()
