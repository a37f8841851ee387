"""The demo's runs: what it runs (:func:`plan`) and one run (:func:`run_one`), a lockstep
loading test recorded into its own bag beside the batch runner.

Each run is :func:`ptss_sim.ros.lockstep_test.record_lockstep` (controller node,
simulator node, scenario driver and bag recorder on one executor) into
``<out>/bags/<scenario>_<controller>``, measured from the bag (``analysis.analyze_bag``),
its figures (``figures.write_plots``) in ``<out>/figures/<scenario>_<controller>/``; and
``ptss_sim.batch.run``, no ROS, the reference the graph is checked against.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import time
from typing import Any

from ptss_aftc.loading.metrics import TrackingMetrics
from ptss_aftc.loading.figures import write_plots
from ptss_aftc.loading.scenarios import Scenario
from ptss_aftc.params.controller_params import LOSS_OF_CONTROL_OFF
from ptss_sim.batch import run as batch_run
from ptss_sim.ros.lockstep_test import LockstepRecording, record_lockstep


@dataclass(frozen=True)
class Controller:
    """A controller as the demo runs it: the controller node's parameters, from which the
    batch runner builds the same controller."""

    key: str
    label: str
    params: dict[str, Any]


# The paper preset's row shows what the printed law does, unsupervised, as the batch
# runner computes it: with the node's loss_of_control trip on, the run would stop at
# 0 V 50 ms in (docs/safety.md).
CONTROLLERS: dict[str, Controller] = {c.key: c for c in (
    Controller('open_loop', 'open loop', {'controller': 'open_loop'}),
    Controller('pid', 'PID (retuned)', {'controller': 'pid'}),
    Controller('fuzzy', 'fuzzy', {'controller': 'fuzzy'}),
    Controller('aftc', 'AFTC (default preset)', {'controller': 'aftc'}),
    Controller('aftc_paper', 'AFTC (paper preset)',
               {'controller': 'aftc', 'aftc.preset': 'paper', **LOSS_OF_CONTROL_OFF}),
)}
TABLE2 = ('open_loop', 'pid', 'fuzzy', 'aftc', 'aftc_paper')
LOADING = ('static_1hz', 'static_6hz', 'gradient')
LOADING_CONTROLLERS = ('pid', 'fuzzy', 'aftc')
DEFAULT_DURATION = 5.0
"""Length of every run (s). The scenarios' own 10 s would take about 5 min on a
2-core machine, where the recorded graph runs at about one simulated s per wall s
(``make bench``, row 3)."""


def plan() -> list[tuple[str, str]]:
    """(scenario, controller key) of every run, open loop first (the others' overlay)."""
    return ([('extra_torque', c) for c in TABLE2]
            + [(s, c) for s in LOADING for c in LOADING_CONTROLLERS])


@dataclass(frozen=True)
class DemoRun:
    """One run: the ROS recording, the batch runner's metrics and timings (s)."""

    scenario: Scenario
    controller: Controller
    recording: LockstepRecording
    batch: TrackingMetrics
    wall_ros: float
    wall_batch: float
    plots: tuple[Path, ...]

    @property
    def key(self) -> str:
        return f'{self.scenario.name}_{self.controller.key}'

    @property
    def metrics(self) -> TrackingMetrics:
        """The bag's metrics (report.analyze_bag)."""
        return self.recording.analysis.metrics


def run_one(scenario: Scenario, controller: Controller, out: Path, *,
            open_loop: Path | None = None) -> DemoRun:
    """Record one run through the ROS graph, analyse and plot it, and run the batch
    runner on the same scenario, controller and duration.

    Raises:
        GraphError, BagError, LoadingTestError, ReportError, MetricsError: as
            record_lockstep and the report.
    """
    key = f'{scenario.name}_{controller.key}'
    t0 = time.perf_counter()
    rec = record_lockstep(scenario, out / 'bags' / key, controller.params,
                          open_loop=open_loop)
    wall_ros = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch = batch_run(controller.params, scenario.name, duration=scenario.duration).metrics
    wall_batch = time.perf_counter() - t0
    fig_dir = out / 'figures' / key
    fig_dir.mkdir(parents=True)
    plots = tuple(write_plots(rec.analysis, fig_dir))
    return DemoRun(scenario, controller, rec, batch, wall_ros, wall_batch, plots)
