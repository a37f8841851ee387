"""ptss_sim.ros.graph: the lockstep graph in one process — its in-memory recorder keeps
one entry per controller tick and the samples the controller used; without it the
graph still runs (counting the controller's ticks); bad parameters are refused before
anything starts. Real nodes on real DDS (the module's domain, localhost only).

The ROS run against the batch loop, to one torque LSB, is test_integration.py's.
"""
from __future__ import annotations

import numpy as np
import pytest

from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.ros.graph import GraphError, LockstepGraph, run_lockstep

pytestmark = pytest.mark.ros

T = 1.0 / 2000.0


def test_run_lockstep_records_every_tick_and_the_sample_it_used():
    scenario = get_scenario('extra_torque').with_duration(0.6)  # > two periods of 0.25 s
    run = run_lockstep(scenario)
    n = 1200
    assert run.t.size == n and np.allclose(np.diff(run.t), T, rtol=1e-12)
    assert set(run.internals) == set(INTERNAL_LABELS)
    assert all(v.size == n for v in run.internals.values())
    # Sample k is stamped k·T of scenario time, and it is what tick k acted on.
    assert np.allclose(run.sample_t, run.t, rtol=0.0, atol=1e-12)
    assert np.array_equal(run.torque, run.internals['x1'])
    assert np.array_equal(run.internals['e1'], run.internals['x1'] - run.internals['xd'])
    # The shaft's true torque differs from the measured one by the sensor only.
    assert np.max(np.abs(run.torque_true - run.torque)) < 0.01
    assert run.steps >= n - 1 and run.timeouts == 0 and run.stale_ticks == 0
    assert run.nan_voltages == 0 and run.sim_per_wall > 0.0
    assert run.metrics.samples == n and run.metrics.eF <= run.metrics.eM


def test_without_its_recorder_the_graph_counts_the_controllers_ticks():
    scenario = get_scenario('extra_torque')
    with LockstepGraph(scenario, record=False) as graph:
        assert graph.recorder is None
        graph.start()
        graph.run(200)
        assert graph.ticks == graph.controller.supervisor.ticks >= 200
        with pytest.raises(GraphError, match='without its recorder'):
            graph.result()


def test_a_run_that_cannot_finish_in_time_is_reported_as_stalled():
    with LockstepGraph(get_scenario('extra_torque')) as graph:
        graph.start()
        with pytest.raises(GraphError, match='stalled'):
            graph.run(10**6, timeout=0.2)


@pytest.mark.parametrize('controller, sim, message', [
    ({'aftc.k9': 1.0}, {}, "unknown parameter 'aftc.k9'"),
    ({}, {'plant.nope': 1.0}, "unknown parameter 'plant.nope'"),
    ({'rate_hz': 1000.0}, {'rate_hz': 2000.0}, 'must equal the controller rate_hz'),
])
def test_bad_parameters_are_refused_before_the_graph_starts(controller, sim, message):
    with pytest.raises(ValueError, match=message):
        LockstepGraph(get_scenario('extra_torque'), controller, sim)
