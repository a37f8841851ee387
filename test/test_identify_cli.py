"""Tests of the identify_actuator command on bags of simulated known actuators.

One bag is recorded through the ROS graph in lockstep (lockstep_test.record_lockstep),
the others are batch runs written with ptss_sim.run_bag in the graph's message order.
The expected coefficients are those of the simulated actuators, never the code's own
output; the simulated θa carries no noise, so an order-n fit of an order-n system is
limited only by aliasing (|G| < 1e-4 above 1 kHz), far inside the 2 % asked for.
"""
from __future__ import annotations


import numpy as np
import pytest
import yaml

from ptss_aftc.control.registry import make_controller
from ptss_aftc.lab.identify_cli import main, read_io
from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.loading.scenarios import Chirp, Scenario, get_scenario
from ptss_sim.actuator import G5_DEN, G5_NUM, Actuator
from ptss_sim.batch import RunResult, simulate
from ptss_sim.run_bag import write_run_bag

# A known order-2 actuator unlike the paper's Ga (wn 95 rad/s, zeta 0.63, DC gain 0.975).
G2_NUM, G2_DEN = (8800.0,), (1.0, 120.0, 9025.0)
# Order 3 with a zero: poles -60, -60 +- 134j, zero -120, unit DC gain.
G3_NUM, G3_DEN = (11250.0, 1.35e6), (1.0, 180.0, 29700.0, 1.35e6)


def batch_bag(path, num, den, scenario):
    """A batch run of ``scenario`` with actuator num/den, written as a bag."""
    run = simulate(make_controller('open_loop'), scenario, actuator=Actuator(num, den))
    write_run_bag(run, path)
    return path


def fitted(yaml_path):
    model = yaml.safe_load(open(yaml_path))['aftc_controller']['ros__parameters']['actuator_model']
    return np.asarray(model['num']), np.asarray(model['den'])


@pytest.fixture(scope='module')
def graph_bag(tmp_path_factory):
    """4.5 s of the multi-sine scenario (period 2 s) through the ROS graph, actuator G2
    (record_lockstep's own report needs more than two periods)."""
    from ptss_sim.ros.lockstep_test import record_lockstep
    path = tmp_path_factory.mktemp('graph') / 'multisine'
    record_lockstep(get_scenario('multisine').with_duration(4.5), path,
                    {'controller': 'open_loop'},
                    {'actuator.num': G2_NUM, 'actuator.den': G2_DEN})
    return path


@pytest.fixture(scope='module')
def g5_bag(tmp_path_factory):
    return batch_bag(tmp_path_factory.mktemp('g5') / 'multisine', G5_NUM, G5_DEN,
                     get_scenario('multisine').with_duration(6.0))


@pytest.mark.ros
@pytest.mark.slow
def test_order2_fit_of_a_graph_recorded_bag_recovers_the_order2_actuator_within_2_percent(
        graph_bag, tmp_path, capsys):
    out = tmp_path / 'model.yaml'
    assert main([str(graph_bag), '--yaml', str(out), '--plot', str(tmp_path / 'bode.png')]) == 0
    num, den = fitted(out)
    np.testing.assert_allclose(num, G2_NUM, rtol=0.02)
    np.testing.assert_allclose(den, G2_DEN, rtol=0.02)
    text = capsys.readouterr().out
    assert 'tones: 30 harmonics of 0.5 Hz' in text and 'paper Ga(s)' in text
    assert (tmp_path / 'bode.png').stat().st_size > 10_000


@pytest.mark.ros
@pytest.mark.slow
def test_graph_bag_and_batch_bag_give_the_same_record(graph_bag, tmp_path):
    # The batch loop has the graph's timing and run_bag its message order: the aligned
    # (u, y) records agree to float rounding of the scenario time.
    batch = read_io(batch_bag(tmp_path / 'b', G2_NUM, G2_DEN,
                              get_scenario('multisine').with_duration(4.5)))
    graph = read_io(graph_bag)
    assert graph.t.size == batch.t.size
    np.testing.assert_allclose(graph.u, batch.u, atol=1e-12)
    np.testing.assert_allclose(graph.y, batch.y, atol=1e-12)


def test_order3_fit_with_a_zero_recovers_an_order3_actuator_within_2_percent(tmp_path):
    bag = batch_bag(tmp_path / 'g3', G3_NUM, G3_DEN, get_scenario('multisine').with_duration(4.0))
    out = tmp_path / 'g3.yaml'
    assert main([str(bag), '--order', '3', '--num-order', '1', '--band', '0', '100',
                 '--yaml', str(out)]) == 0
    num, den = fitted(out)
    np.testing.assert_allclose(num, G3_NUM, rtol=0.02)
    np.testing.assert_allclose(den, G3_DEN, rtol=0.02)


def test_chirp_bag_is_analysed_with_welch_and_recovers_the_order2_actuator(tmp_path, capsys):
    scenario = Scenario('chirp8', 'actuator chirp 0.05 rad, 0.2-15 Hz in 8 s', 8.5, 1.0,
                        theta_d_signal=Chirp(0.05, 0.2, 15.0, 8.0))
    out = tmp_path / 'c.yaml'
    assert main([str(batch_bag(tmp_path / 'c', G2_NUM, G2_DEN, scenario)),
                 '--yaml', str(out)]) == 0
    assert 'Welch H1' in capsys.readouterr().out
    num, den = fitted(out)
    np.testing.assert_allclose(num, G2_NUM, rtol=0.02)
    np.testing.assert_allclose(den, G2_DEN, rtol=0.02)


def test_order2_fit_of_the_fifth_order_actuator_is_reported_with_its_band_error(
        g5_bag, tmp_path, capsys):
    out = tmp_path / 'g5.yaml'
    assert main([str(g5_bag), '--yaml', str(out)]) == 0
    text = capsys.readouterr().out
    line = next(x for x in text.splitlines() if x.strip().startswith('band 3.14159-78.5398'))
    max_err = float(line.split('relative error max ')[1].split(' %')[0])
    # G5 is nearly first order below 80 rad/s (pole -43.55, the rest beyond 2000 rad/s):
    # an order-2 model matches it to a small fraction of a percent.
    assert max_err < 0.5
    num, den = fitted(out)
    g5 = TransferFunction.from_coefficients(G5_NUM, G5_DEN)
    fit = TransferFunction.from_coefficients(num, den)
    w = np.linspace(1.0, 80.0, 200)
    assert np.max(np.abs(fit.freqresp(w) / g5.freqresp(w) - 1.0)) < 0.005
    assert abs(fit.dc_gain() - 7.0 / 6.0) < 0.005 * 7.0 / 6.0


# --- bad input: one line on stderr, exit status 1 (2 for usage), nothing written --------

def error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    return err


def test_missing_topic_is_a_one_line_error(g5_bag, capsys):
    assert main([str(g5_bag), '--output-topic', 'rig/encoder']) == 1
    err = error_line(capsys)
    assert 'no topic rig/encoder' in err and '/actuator/joint_states' in err


def test_not_a_bag_is_a_one_line_error(tmp_path, capsys):
    assert main([str(tmp_path)]) == 1
    assert 'not a rosbag2 bag' in error_line(capsys)
    assert main([str(tmp_path / 'none')]) == 1
    assert 'no bag at' in error_line(capsys)


@pytest.mark.parametrize('band', [['80', '0'], ['-1', '80'], ['0', 'nan']])
def test_bad_band_is_a_one_line_error(g5_bag, band, capsys):
    assert main([str(g5_bag), '--band', *band]) == 1
    assert '--band must satisfy' in error_line(capsys)


def test_band_without_data_is_a_one_line_error(g5_bag, capsys):
    assert main([str(g5_bag), '--band', '200', '300']) == 1
    assert 'no frequency-response sample in the band' in error_line(capsys)


def test_bad_order_is_a_one_line_error(g5_bag, capsys):
    assert main([str(g5_bag), '--order', '2', '--num-order', '3']) == 1
    assert 'num_order' in error_line(capsys)
    with pytest.raises(SystemExit) as exc:
        main([str(g5_bag), '--order', 'two'])
    assert exc.value.code == 2
    assert 'invalid int value' in error_line(capsys)


def test_existing_output_is_refused_without_force(g5_bag, tmp_path, capsys):
    out = tmp_path / 'model.yaml'
    out.write_text('keep me')
    assert main([str(g5_bag), '--yaml', str(out)]) == 1
    assert 'exists already; use --force' in error_line(capsys)
    assert out.read_text() == 'keep me'
    assert main([str(g5_bag), '--yaml', str(out), '--force']) == 0
    assert 'actuator_model' in out.read_text()


def test_unstable_fit_is_an_error_and_writes_nothing(tmp_path, capsys):
    # θa = θd delayed by 0.1 s: an order-3 all-pole model can only mimic the delay's
    # phase with poles in the right half plane.
    scenario = get_scenario('multisine').with_duration(4.0)
    t = np.arange(8000) / 2000.0
    run = RunResult(scenario, 'open_loop', t, np.zeros_like(t), np.zeros_like(t),
                    np.zeros_like(t), np.zeros_like(t), scenario.theta_d(t),
                    scenario.theta_d(t - 0.1))
    write_run_bag(run, tmp_path / 'delay')
    out = tmp_path / 'model.yaml'
    assert main([str(tmp_path / 'delay'), '--order', '3', '--yaml', str(out)]) == 1
    assert 'unstable' in error_line(capsys)
    assert not out.exists()
