"""The paper's experiments in batch: what the default AFTC must reach.

The bounds come from the paper and the requirements, not from this code's output: Table 2
reports 82 % of the open-loop extra torque removed; we require 85 %, with the
5th-order actuator, with and without a one-sample delay and with 0.2 N·m noise.
Static loading: eF <= 2 % of 80 N·m at 1 Hz and <= 5 % of 40 N·m at 6 Hz; gradient
loading: eF <= 15 % of the 20 N·m command amplitude.
"""
from dataclasses import replace

import numpy as np
import pytest

from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.metrics import extra_torque_removed
from ptss_aftc.loading.scenarios import get_scenario
from ptss_aftc.params.spec import ParameterError
from ptss_sim.batch import run, simulate


@pytest.fixture(scope='module')
def open_loop_ef():
    return run('open_loop', 'extra_torque').metrics.eF


@pytest.mark.slow
@pytest.mark.parametrize('delay, noise', [(0, 0.0), (3, 0.0), (0, 0.2), (3, 0.2)])
def test_default_aftc_removes_at_least_85_percent_of_extra_torque(open_loop_ef, delay, noise):
    r = run('aftc', 'extra_torque', delay_samples=delay, noise=noise)
    assert extra_torque_removed(open_loop_ef, r.metrics.eF) >= 85.0
    assert np.all(np.abs(r.voltage) <= 10.0)


@pytest.mark.slow
@pytest.mark.parametrize('scenario, amplitude, share', [
    ('static_1hz', 80.0, 0.02), ('static_6hz', 40.0, 0.05), ('gradient', 20.0, 0.15)])
def test_default_aftc_static_and_gradient_loading(scenario, amplitude, share):
    assert run('aftc', scenario).metrics.eF <= share * amplitude


def test_paper_preset_runs_to_the_end_with_bounded_voltage():
    # As printed, in SI units at 2 kHz, the law saturates the ±10 V card (reported in
    # docs/deviations.md); the implementation must still never leave the limits.
    r = run({'controller': 'aftc', 'aftc.preset': 'paper'}, 'extra_torque', duration=2.0)
    assert np.all(np.isfinite(r.voltage)) and np.all(np.abs(r.voltage) <= 10.0)


def test_bad_run_arguments_are_rejected():
    from ptss_aftc.loading.scenarios import ScenarioError
    with pytest.raises(ScenarioError):
        run('aftc', 'no_such_scenario')
    with pytest.raises(ValueError):
        run('aftc', 'extra_torque', delay_samples=-1)
    with pytest.raises(ParameterError, match='aftc.k1'):
        run({'controller': 'aftc', 'aftc.k1': -1.0}, 'extra_torque')


def test_default_aftc_with_a_higher_order_actuator_model_stays_stable(open_loop_ef):
    # The observer (D6) must not slow a model's fast poles: with the 5th-order model
    # itself as the identified actuator (poles down to -45688 rad/s) the loop must
    # work at least as well as with Ga.
    from ptss_sim.actuator import G5_DEN, G5_NUM
    r = run({'controller': 'aftc', 'actuator_model.num': G5_NUM, 'actuator_model.den': G5_DEN},
            'extra_torque')
    assert extra_torque_removed(open_loop_ef, r.metrics.eF) >= 85.0


def test_run_records_every_internal_the_controller_reports():
    from ptss_aftc.control.control_input import INTERNAL_LABELS
    r = run('aftc', 'extra_torque', duration=0.6)
    assert set(INTERNAL_LABELS) | {'K1', 'K2', 'psi1', 'psi2', 'Tc_hat'} <= set(r.internals)
    tc = r.internals['Tc_hat']
    # D7's estimate starts at 0 and is projected onto [0, friction_max = 10 N·m]; with the
    # actuator moving, the motor slides against friction, so it must leave 0.
    assert tc.shape == r.t.shape and np.all((tc >= 0.0) & (tc <= 10.0)) and tc[-1] > 0.0
    assert set(run('pid', 'extra_torque', duration=0.6).internals) == set(INTERNAL_LABELS)


def test_command_line_preset_selects_the_pid_gains(capsys):
    from ptss_sim.batch import main
    assert main(['--controller', 'pid', '--preset', 'paper', '--scenario', 'static_6hz',
                 '--duration', '0.5']) == 0
    out = capsys.readouterr().out
    m = run({'controller': 'pid', 'pid.kp': 0.7, 'pid.ki': 0.1, 'pid.kd': 0.0001,
             'pid.derivative_cutoff_hz': 200.0}, 'static_6hz', duration=0.5).metrics
    assert f'| pid (paper) | static_6hz | {m.eM:.3f} | {m.eF:.3f} |' in out
    assert main(['--controller', 'fuzzy', '--preset', 'paper']) == 2
    assert "fuzzy preset = 'paper' rejected: allowed one of default" in capsys.readouterr().err


@pytest.mark.parametrize('delay', [0, 2])
def test_an_aftc_on_auto_is_designed_for_the_delay_the_batch_runner_simulates(delay):
    # As the node's measurement would find the latency of that loop.
    sc = get_scenario('extra_torque').with_duration(0.5)
    auto = make_controller('aftc', latency=5)
    fixed = make_controller('aftc', replace(PRESETS['default'], loop_delay=delay))
    a, b = (simulate(c, sc, delay_samples=delay) for c in (auto, fixed))
    assert auto.loop_delay == delay and np.array_equal(a.voltage, b.voltage)
