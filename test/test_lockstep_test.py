"""ptss_sim.ros.lockstep_test: a loading test through the lockstep graph is recorded once,
into its bag, which holds exactly what the nodes published, and measured once, from
the bag, to the batch runner's numbers.

Why eM and eF must agree with the batch runner to one torque LSB (2·300/2^16 N·m):
the graph runs the same core objects on the same inputs in the same sample order
(ptss_sim.batch.simulate); only the scenario time fed to the signal generators differs
by float rounding, which can flip the 16-bit quantization of one sample at most. The
bag drops sample 0 (no torque reference received yet): one sample fewer.
"""
from __future__ import annotations


import pytest

from ptss_aftc.loading.bag_messages import BagError
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import run as batch_run
from ptss_sim.ros.lockstep_test import record_lockstep

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROS_AUTOMATIC_DISCOVERY_RANGE = 'OFF'  # in-process graph only (conftest.py's ros_domain)

TORQUE_LSB = 2.0 * 300.0 / 2 ** 16  # N·m


def test_the_bag_holds_what_was_published_and_gives_the_batch_runners_numbers(tmp_path):
    scenario = get_scenario('extra_torque').with_duration(0.75)
    rec = record_lockstep(scenario, tmp_path / 'bag', {'controller': 'pid'})
    n = 1500
    # n ticks: n samples, voltages and internals; the set-points of ticks 1 … n - 1.
    assert rec.published == {'els/joint_states': n, 'actuator/joint_states': n,
                             'els/motor_voltage': n, 'aftc/internal': n,
                             'actuator/command': n - 1, 'load/torque_reference': n - 1}
    assert {t: rec.recorded[t] for t in rec.published} == rec.published
    assert rec.recorded['/diagnostics'] >= 1
    assert rec.ticks == n and rec.timeouts == 0 and rec.stale_ticks == 0
    assert rec.parameters['controller'] == 'pid' and rec.sim_per_wall > 0.0
    batch = batch_run('pid', 'extra_torque', duration=scenario.duration).metrics
    m = rec.analysis.metrics
    assert abs(m.eM - batch.eM) <= TORQUE_LSB and abs(m.eF - batch.eF) <= TORQUE_LSB
    assert m.samples == batch.samples - 1


def test_an_existing_bag_is_refused_and_left_alone(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'mine').write_text('keep')
    with pytest.raises(BagError, match='exists already'):
        record_lockstep(get_scenario('extra_torque').with_duration(0.75), bag)
    assert (bag / 'mine').read_text() == 'keep'
