"""A loading test through the lockstep graph in one process (the demo's and
``bandwidth_test --mode lockstep``'s runs), recorded once, into a bag, and measured
once, from it.

The recorder is the loading test's own :class:`~ptss_aftc.ros.bag_tap.BagTap`; the
graph runs without its in-memory recorder; the numbers are ``analysis.analyze_bag``'s.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import os
from pathlib import Path
import time
from typing import Any

from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT_STATES, AFTC_INTERNAL,
                                 ELS_JOINT_STATES, MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.loading.analysis import BagAnalysis, analyze_bag
from ptss_aftc.loading.scenarios import Scenario
from ptss_aftc.ros.bag_tap import RECORDED_TOPICS, BagTap, fetch_parameters
from ptss_aftc.ros.spinning import spin_until_ticked
from ptss_sim.ros.graph import GraphError, LockstepGraph


@dataclass(frozen=True)
class LockstepRecording:
    """A loading test through the lockstep graph: the bag and its analysis; per
    interface topic the messages the nodes published (from their counters) and the bag
    holds; the controller's parameters; ``ticks`` controller ticks of ``period`` s; the
    simulator's lockstep timeouts and the controller's stale ticks over the run."""

    bag: Path
    analysis: BagAnalysis
    published: Mapping[str, int]
    recorded: Mapping[str, int]
    parameters: Mapping[str, Any]
    ticks: int
    period: float
    timeouts: int
    stale_ticks: int
    wall_time: float
    """Wall time of the run from the clock's start to the last message recorded (s)."""

    @property
    def sim_per_wall(self) -> float:
        """Simulated seconds per wall-clock second while running."""
        return self.ticks * self.period / self.wall_time if self.ticks > 1 else 0.0


def record_lockstep(scenario: Scenario, bag: str | os.PathLike[str],
                    controller_params: Mapping[str, Any] | None = None,
                    sim_params: Mapping[str, Any] | None = None, *, storage: str = 'mcap',
                    domain_id: int | None = None, open_loop: str | os.PathLike[str] | None = None,
                    timeout: float = 10.0) -> LockstepRecording:
    """Run ``scenario`` through controller + simulator + driver in one process in
    lockstep and record it into the new bag ``bag``.

    The run is exactly the scenario's n = duration·rate ticks: the driver is stopped
    after its (n − 1)-th tick, which published the set-points of the last tick, so the
    simulator then waits (for its ``lockstep_timeout``) and the bag holds samples
    0 … n − 1, n voltages and internals and n − 1 set-points, as many as were
    published. ``open_loop`` is the bag of the open-loop run of the same test, for the
    analysis' extra torque removed. Parameters as :func:`ptss_sim.ros.graph.run_lockstep`.

    Raises:
        ValueError: bad parameters. GraphError: the graph did not connect, stalled or
            the recorder missed messages. BagError: the bag exists or cannot be
            written. LoadingTestError: the controller's parameters could not be fetched.
    """
    with LockstepGraph(scenario, controller_params, sim_params, domain_id=domain_id,
                       record=False) as graph:
        tap = graph.add_node(BagTap(context=graph.context))
        parameters = fetch_parameters(tap, graph.executor, graph.controller.get_name(),
                                      timeout)
        if not graph.spin_until(lambda: not tap.unmatched(list(RECORDED_TOPICS)), timeout):
            raise GraphError(f'recorder not connected after {timeout} s: '
                             f'{tap.unmatched(list(RECORDED_TOPICS))}')
        n = int(round(scenario.duration / graph.period))
        driver, sim, ctl = graph.driver, graph.simulator, graph.controller
        with BagRecorder(bag, storage=storage, scenario=scenario, parameters=parameters) as rec:
            tap.attach(rec)
            graph.start(timeout)
            t0 = time.monotonic()
            # The check runs from the driver's tick hook, right after its tick n - 2: its
            # next tick needs a /clock that needs this tick's command.
            limit = 10.0 + 0.005 * n
            if not spin_until_ticked(graph.executor, driver, lambda: driver.ticks >= n - 1,
                                     limit):
                raise GraphError(f'lockstep run stalled: driver at tick {driver.ticks} of '
                                 f'{n - 1} after {limit:.1f} s')
            for timer in driver.timers:
                timer.cancel()
            graph.run(n - graph.ticks)
            published = {ELS_JOINT_STATES: sim.steps + 1, ACTUATOR_JOINT_STATES: sim.steps + 1,
                         MOTOR_VOLTAGE: ctl.supervisor.ticks, AFTC_INTERNAL: ctl.supervisor.ticks,
                         ACTUATOR_COMMAND: driver.ticks, TORQUE_REFERENCE: driver.ticks}
            got_all = graph.spin_until(
                lambda: all(tap.counts[t] >= k for t, k in published.items()), 0.5)
            graph.spin_until(tap.quiet, 0.5)
            tap.detach()
            wall = time.monotonic() - t0
            if not got_all or any(tap.counts[t] != k for t, k in published.items()):
                raise GraphError('the bag does not hold what was published: ' + ', '.join(
                    f'{t} {tap.counts[t]} of {k}' for t, k in published.items()
                    if tap.counts[t] != k))
        timeouts, stale_ticks = sim.timeouts, ctl.supervisor.stale_ticks
    analysis = analyze_bag(bag, open_loop=open_loop)
    return LockstepRecording(Path(bag), analysis, published, dict(tap.counts), parameters, n,
                             graph.period, timeouts, stale_ticks, wall)
