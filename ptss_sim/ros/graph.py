"""A whole loading test through the ROS graph, in one process, in lockstep.

:class:`LockstepGraph` builds the controller node, the simulator node (``lockstep:
true``, owning /clock) and a :class:`~ptss_aftc.ros.scenario_driver.ScenarioDriver` in
one EventsExecutor on a fresh rclpy context, with the steps exposed, for tests that
act on the graph mid-run. Its in-memory :class:`TickRecorder` keeps what the topics
carried, tick by tick, while the graph runs: what :func:`run_lockstep` returns and
what tests read between steps. A loading test recorded into a bag
(``ptss_sim.ros.lockstep_test``) runs the graph without it: the bag is its one record.

Timing (see the simulator and driver modules): tick k of the controller runs at
scenario time sk = k·T on the sample taken at sk, with xd(sk) and θd(sk) (zero at
k = 0, before the first set-point); the plant then holds that tick's voltage and
θd(sk + T) over [sk, sk + T]. There is no extra sample of delay.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Any, Callable, Mapping

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ptss_aftc.errors import PtssError
from ptss_aftc.ros.controller_node import ControllerNode
from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT_STATES, AFTC_INTERNAL, CLOCK, ELS_JOINT_STATES, MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.ros.cdr import parse_float64_array, parse_joint_state
from ptss_aftc.ros.qos import PUBLISHER_QOS
from ptss_aftc.loading.metrics import TrackingMetrics, tracking_metrics
from ptss_aftc.params.controller_params import controller_table
from ptss_aftc.params.spec import ParamSpec
from ptss_aftc.ros.params import ros_value
from ptss_aftc.ros import spinning
from ptss_aftc.ros.scenario_driver import ScenarioDriver
from ptss_aftc.loading.scenarios import Scenario


class GraphError(PtssError, RuntimeError):
    """The graph did not come up or did not finish in time."""


@dataclass(frozen=True)
class GraphRun:
    """What a lockstep run recorded, SI units; times are scenario time (s).

    ``t`` and ``internals[label]`` (labels of INTERNAL_LABELS) hold one entry per
    controller tick, from aftc/internal; ``e1 = internals['e1'] = x1 - xd`` is the
    torque error the metrics use. ``sample_*`` hold els/joint_states and
    actuator/joint_states by their stamps. Counters come from the nodes.
    """

    t: np.ndarray
    internals: dict[str, np.ndarray]
    sample_t: np.ndarray
    torque: np.ndarray
    theta_m: np.ndarray
    omega_m: np.ndarray
    theta_a: np.ndarray
    omega_a: np.ndarray
    torque_true: np.ndarray  # the simulator's noise-free shaft torque Ks (θm - θa), N·m
    metrics: TrackingMetrics
    steps: int
    timeouts: int
    stale_ticks: int
    nan_voltages: int
    wall_time: float

    @property
    def sim_per_wall(self) -> float:
        """Simulated seconds per wall-clock second."""
        return float(self.t[-1] + (self.t[1] - self.t[0])) / self.wall_time


class TickRecorder(Node):
    """Keeps every aftc/internal (``internals``: one tuple of INTERNAL_LABELS values per
    controller tick), els/joint_states (``els``: stamp ns, torque N·m, θm rad, ωm rad/s)
    and actuator/joint_states (``act``: stamp ns, θa rad, ωa rad/s, noise-free shaft
    torque N·m) message, in memory."""

    def __init__(self, **kwargs) -> None:
        super().__init__('graph_recorder', **kwargs)
        self.internals: list[tuple[float, ...]] = []
        self.els: list[tuple[int, float, float, float]] = []
        self.act: list[tuple[int, float, float, float]] = []
        # Taken raw and parsed (ros/cdr.py): a message object per message cost more
        # than the loop it records.
        self.create_subscription(Float64MultiArray, AFTC_INTERNAL, self._on_internal,
                                 PUBLISHER_QOS, raw=True)
        self.create_subscription(JointState, ELS_JOINT_STATES, self._on_els, PUBLISHER_QOS,
                                 raw=True)
        self.create_subscription(JointState, ACTUATOR_JOINT_STATES, self._on_act, PUBLISHER_QOS,
                                 raw=True)

    def _on_internal(self, cdr: bytes) -> None:
        self.internals.append(parse_float64_array(cdr))

    def _on_els(self, cdr: bytes) -> None:
        stamp, _, position, velocity, effort = parse_joint_state(cdr)
        self.els.append((stamp, effort[0], position[0], velocity[0]))

    def _on_act(self, cdr: bytes) -> None:
        stamp, _, position, velocity, effort = parse_joint_state(cdr)
        self.act.append((stamp, position[0], velocity[0], effort[0]))


def _overrides(table: Mapping[str, ParamSpec], values: Mapping[str, Any]) -> list[Parameter]:
    out = []
    for name, value in values.items():
        spec = table.get(name)
        if spec is None:
            raise ValueError(f'unknown parameter {name!r}')
        out.append(Parameter(name, value=ros_value(spec, spec.check(value))))
    return out


class LockstepGraph:
    """Controller, simulator and driver on one executor and a private context, and with
    ``record`` a :class:`TickRecorder` (:attr:`recorder`, else None).

    Use as a context manager; :meth:`start`, then :meth:`run` (repeatedly, if a test
    acts in between), then :meth:`result`. ``domain_id`` defaults to ROS_DOMAIN_ID.

    Raises:
        ValueError: unknown or invalid parameters, or differing controller and
            simulator rates.
    """

    _closed = False

    def __init__(self, scenario: Scenario, controller_params: Mapping[str, Any] | None = None,
                 sim_params: Mapping[str, Any] | None = None, *,
                 domain_id: int | None = None, record: bool = True) -> None:
        from ptss_sim.parameters import SIMULATOR_PARAMS  # ptss_sim imports this package
        from ptss_sim.ros.simulator_node import SimulatorNode
        cparams = dict(controller_params or {})
        sparams = dict(sim_params or {})
        ctable = controller_table()
        rate = ctable['rate_hz'].check(cparams.get('rate_hz', 2000.0))
        if SIMULATOR_PARAMS['rate_hz'].check(sparams.setdefault('rate_hz', rate)) != rate:
            raise ValueError(f'simulator rate_hz {sparams["rate_hz"]} must equal the '
                             f'controller rate_hz {rate} in lockstep')
        sparams['lockstep'] = True
        sparams.setdefault('fixed_shaft', scenario.fixed_shaft)
        c_over = _overrides(ctable, cparams)
        s_over = _overrides(SIMULATOR_PARAMS, sparams)
        sim_time = [Parameter('use_sim_time', value=True)]

        self.scenario = scenario
        self.period = 1.0 / rate
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = EventsExecutor(context=self.context)
        self._nodes: list[Node] = []
        try:
            self.simulator = self.add_node(SimulatorNode(
                autostart=False, context=self.context, parameter_overrides=s_over))
            self.controller = self.add_node(ControllerNode(
                context=self.context, parameter_overrides=c_over + sim_time))
            self.driver = self.add_node(ScenarioDriver(
                scenario, rate, context=self.context, parameter_overrides=sim_time))
            self.recorder: TickRecorder | None = (
                self.add_node(TickRecorder(context=self.context)) if record else None)
        except Exception:
            self.close()
            raise
        self._wall = 0.0

    def add_node(self, node: Node) -> Any:
        """Spin ``node`` (made on :attr:`context`) with the graph; returns it."""
        self.executor.add_node(node)
        self._nodes.append(node)
        return node

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``done()`` or ``timeout`` wall seconds; whether it got done."""
        return spinning.spin_until(self.executor, done, timeout=timeout)

    @property
    def ticks(self) -> int:
        """Controller ticks so far: as recorded (their aftc/internal delivered) with the
        recorder, else as the controller counts them."""
        if self.recorder is not None:
            return len(self.recorder.internals)
        return self.controller.supervisor.ticks

    def _matched(self, node: Node, topic: str) -> int:
        name = node.resolve_topic_name(topic)
        return sum(p.get_subscription_count() for p in node.publishers if p.topic_name == name)

    def start(self, timeout: float = 10.0) -> None:
        """Wait until every connection of the loop is matched, then start the clock.

        Raises:
            GraphError: not matched within ``timeout`` s.
        """
        sim, ctl, drv = self.simulator, self.controller, self.driver
        rec = 0 if self.recorder is None else 1  # its subscriptions, where it runs
        needed = [(sim, CLOCK, 2), (sim, ELS_JOINT_STATES, 1 + rec),
                  (sim, ACTUATOR_JOINT_STATES, rec), (ctl, MOTOR_VOLTAGE, 1),
                  (ctl, AFTC_INTERNAL, rec), (drv, ACTUATOR_COMMAND, 2), (drv, TORQUE_REFERENCE, 1)]
        if not self.spin_until(lambda: all(self._matched(n, t) >= k for n, t, k in needed),
                               timeout):
            missing = [(n.get_name(), t) for n, t, k in needed if self._matched(n, t) < k]
            raise GraphError(f'ROS graph not connected after {timeout} s: {missing}')
        sim.start()

    def run(self, ticks: int, timeout: float | None = None) -> None:
        """Spin until the controller has made ``ticks`` more ticks.

        Raises:
            GraphError: not done within ``timeout`` wall seconds (default: 10 s plus
                5 ms per tick).
        """
        target = self.ticks + ticks
        limit = 10.0 + 0.005 * ticks if timeout is None else timeout
        t0 = time.monotonic()
        # First up to the controller's tick number ``target`` (it leads the recorder),
        # inside one spin, then callback by callback until the recorder has it too.
        sup = self.controller.supervisor
        ok = (spinning.spin_until_ticked(self.executor, self.controller,
                                         lambda: sup.ticks >= target, limit)
              and self.spin_until(lambda: self.ticks >= target,
                                  max(0.0, limit - (time.monotonic() - t0))))
        self._wall += time.monotonic() - t0
        if not ok:
            raise GraphError(f'lockstep run stalled: {self.ticks} of {target} ticks after '
                             f'{limit:.1f} s')

    def result(self, ticks: int | None = None) -> GraphRun:
        """The first ``ticks`` ticks recorded (default all), with their samples and metrics
        over the scenario's last two periods.

        Raises:
            GraphError: the graph runs without its recorder.
            ptss_aftc.loading.metrics.MetricsError: a record shorter than two periods.
        """
        rec = self.recorder
        if rec is None:
            raise GraphError('this lockstep graph runs without its recorder (record=False)')
        n = len(rec.internals) if ticks is None else ticks
        data = np.asarray(rec.internals[:n], dtype=float)
        t = np.arange(n) * self.period
        internals = {k: data[:, i] for i, k in enumerate(INTERNAL_LABELS)}
        origin = self.simulator.period_ns  # clock time of sample 0 = the first tick
        els = np.asarray([r for r in rec.els if r[0] < origin + n * self.simulator.period_ns])
        act = np.asarray([r for r in rec.act if r[0] < origin + n * self.simulator.period_ns])
        return GraphRun(
            t=t, internals=internals, sample_t=(els[:, 0] - origin) * 1e-9,
            torque=els[:, 1], theta_m=els[:, 2], omega_m=els[:, 3],
            theta_a=act[:, 1], omega_a=act[:, 2], torque_true=act[:, 3],
            metrics=tracking_metrics(t, internals['e1'], self.scenario.period),
            steps=self.simulator.steps, timeouts=self.simulator.timeouts,
            stale_ticks=self.controller.supervisor.stale_ticks, nan_voltages=self.simulator.nan_voltages,
            wall_time=self._wall)

    def close(self) -> None:
        """Destroy the nodes, the executor and the context."""
        for node in self._nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self._nodes.clear()
        # Until the executor and the context are destroyed, the nodes' publishers stay on
        # the domain (the executor holds them); a graph kept by a failed test's traceback
        # was then a second els/joint_states publisher for the tests after it.
        if not self._closed:
            self._closed = True
            self.executor.shutdown()
            rclpy.try_shutdown(context=self.context)
            self.context.destroy()

    def __enter__(self) -> 'LockstepGraph':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_lockstep(scenario: Scenario, controller_params: Mapping[str, Any] | None = None,
                 sim_params: Mapping[str, Any] | None = None, *, duration: float | None = None,
                 domain_id: int | None = None) -> GraphRun:
    """Run ``scenario`` (for ``duration`` s, default its own) through the ROS graph in
    lockstep and return the recording.

    ``controller_params`` and ``sim_params`` are ROS parameter values by name (the
    tables in ptss_aftc.params.controller_params and ptss_sim.parameters); ``lockstep`` is forced
    on, ``fixed_shaft`` defaults to the scenario's, the rates must agree.

    Raises:
        ValueError: bad parameters. GraphError: the graph did not connect or stalled.
    """
    if duration is not None:
        scenario = scenario.with_duration(duration)
    with LockstepGraph(scenario, controller_params, sim_params, domain_id=domain_id) as graph:
        graph.start()
        ticks = int(round(scenario.duration / graph.period))
        graph.run(ticks)
        return graph.result(ticks)
