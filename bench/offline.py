"""Benchmarks without wall-clock pacing: the core step, the batch loop, the lockstep graph.

* :func:`step_costs`: each controller's ``step`` timed call by call over the same
  recorded closed-loop input trace (the default AFTC in the extra-torque experiment),
  so every controller sees realistic, identical inputs.
* :func:`batch_runs`: wall time of ``ptss_sim.batch.simulate`` for the 10 s
  extra-torque experiment with the default plant (RK4 sub-step 50 µs).
* :func:`lockstep_runs`: the ROS graph in lockstep (controller, simulator and driver
  on one EventsExecutor, ``ptss_sim.ros.graph.LockstepGraph``), simulated seconds per
  wall second of spinning, without and with the graph's recorder.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

import numpy as np

from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.contract import Controller
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import Scenario, get_scenario
from ptss_sim.batch import simulate

PERIOD = 1.0 / 2000.0  # s, the paper's sample period

STEP_CONTROLLERS: tuple[tuple[str, Callable[[], Controller]], ...] = (
    ('AFTC, default preset', lambda: make_controller('aftc')),
    ('AFTC, paper preset', lambda: make_controller('aftc', 'paper')),
    # The same law as Python: what the node runs without numba (the ablation of aftc_kernel).
    ('AFTC, default preset, law as Python', lambda: AftcController(backend='python')),
    ('PID (retuned)', lambda: make_controller('pid')),
    ('fuzzy PD', lambda: make_controller('fuzzy')),
)
"""(label, factory): the controllers timed; ``make_controller('aftc')`` is the compiled
law where numba is installed (AftcController's backend 'auto')."""


@dataclass(frozen=True)
class Stats:
    """Median, 99th percentile and maximum of a sample, and its size."""

    median: float
    p99: float
    max: float
    n: int

    @classmethod
    def of(cls, values) -> 'Stats':
        v = np.asarray(values, dtype=float)
        return cls(float(np.median(v)), float(np.percentile(v, 99)), float(v.max()), int(v.size))


class _Tap:
    """Wraps a controller and keeps every ControlInput it is given."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name = inner.name
        self.inputs: list[ControlInput] = []

    def reset(self) -> None:
        self.inner.reset()

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    def step(self, inp: ControlInput, dt: float) -> float:
        self.inputs.append(inp)
        return self.inner.step(inp, dt)


def input_trace(seconds: float = 1.0) -> list[ControlInput]:
    """The inputs the default AFTC receives in the first ``seconds`` of the batch
    extra-torque experiment."""
    tap = _Tap(make_controller('aftc'))
    simulate(tap, get_scenario('extra_torque').with_duration(seconds))
    return tap.inputs


def _timer_overhead_ns(n: int = 20000) -> float:
    """Median cost of an empty ``perf_counter_ns`` pair (subtracted from each call)."""
    clock = time.perf_counter_ns
    samples = []
    for _ in range(n):
        t0 = clock()
        samples.append(clock() - t0)
    return float(np.median(samples))


def step_costs(repeats: int = 5, trace_seconds: float = 1.0) -> dict[str, Stats]:
    """Per-call cost of ``step`` (µs) for each controller of STEP_CONTROLLERS: ``repeats``
    passes over the trace from reset, every call timed, the timer's own cost removed.
    The controllers take turns pass by pass, so a busy spell of a shared machine falls
    on all of them alike."""
    trace = input_trace(trace_seconds)
    overhead = _timer_overhead_ns()
    clock = time.perf_counter_ns
    controllers = {label: build() for label, build in STEP_CONTROLLERS}
    costs: dict[str, list[int]] = {label: [] for label in controllers}
    for _ in range(repeats):
        for label, controller in controllers.items():
            controller.reset()
            out = costs[label]
            for inp in trace:
                t0 = clock()
                controller.step(inp, PERIOD)
                out.append(clock() - t0)
    return {label: Stats.of((np.asarray(c) - overhead) * 1e-3) for label, c in costs.items()}


@dataclass(frozen=True)
class BatchResult:
    """Wall time (s) of the runs, the simulated time per run (s) and the run's eF (N·m)."""

    wall: Stats
    sim_seconds: float
    eF: float


def batch_runs(repeats: int = 5, duration: float | None = None) -> BatchResult:
    """``repeats`` batch runs of the default AFTC in the extra-torque experiment."""
    scenario = get_scenario('extra_torque')
    if duration is not None:
        scenario = scenario.with_duration(duration)
    walls, eF = [], float('nan')
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = simulate(make_controller('aftc'), scenario)
        walls.append(time.perf_counter() - t0)
        eF = r.metrics.eF
    return BatchResult(Stats.of(walls), scenario.duration, eF)


@dataclass(frozen=True)
class LockstepResult:
    """Wall seconds of spinning per simulated second, over the runs (the p99 is the slow
    tail): ``bare`` for the closed loop alone (controller, simulator, driver), ``recorded``
    for ``run_lockstep`` as tests and tools use it (plus the recorder of every message),
    ``floor`` for ``bench.lockstep_floor``'s bare nodes (the same messages, no work),
    run in turn with ``bare``. eF of the recorded ROS run and of the batch loop over the
    same duration (they should agree to a torque LSB)."""

    bare: Stats
    recorded: Stats
    floor: Stats
    sim_seconds: float
    eF_ros: float
    eF_batch: float


def _bare_lockstep(scenario: Scenario) -> float:
    """Wall s per simulated s of the lockstep loop without the graph's recorder."""
    from ptss_sim.ros.graph import LockstepGraph  # rclpy only when this runs

    with LockstepGraph(scenario, record=False) as graph:
        graph.start()
        t0 = time.monotonic()
        graph.run(int(round(scenario.duration / graph.period)))  # GraphError if it stalls
        wall = time.monotonic() - t0
    return wall / scenario.duration


def lockstep_runs(repeats: int = 5, duration: float = 2.0) -> LockstepResult:
    """``repeats`` lockstep runs of the default AFTC, extra-torque experiment, ``duration``
    simulated seconds each, bare and recorded (graph set-up not counted)."""
    from bench.lockstep_floor import floor_lockstep  # rclpy only when this benchmark runs
    from ptss_sim.ros.graph import run_lockstep

    scenario = get_scenario('extra_torque').with_duration(duration)
    bare, recorded, floor, eF = [], [], [], float('nan')
    for _ in range(repeats):
        floor.append(floor_lockstep(duration))
        bare.append(_bare_lockstep(scenario))
        run = run_lockstep(scenario)
        recorded.append(1.0 / run.sim_per_wall)
        eF = run.metrics.eF
    batch = simulate(make_controller('aftc'), scenario)
    return LockstepResult(Stats.of(bare), Stats.of(recorded), Stats.of(floor), duration, eF,
                          batch.metrics.eF)
