"""ptss_aftc.ros.scenario_driver: each tick publishes the scenario's set-points one lead
ahead of its scenario time; with an end phase the test ends orderly (ramp to 0, hold,
actuator/command_active false, no more set-points). The driver runs on a /clock this
test steps by one period at a time, so every tick's scenario time is known exactly:
real nodes on real DDS, one executor, the module's domain.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Float64

from ptss_aftc.interface import ACTUATOR_COMMAND, CLOCK, COMMAND_ACTIVE, TORQUE_REFERENCE
from ptss_aftc.loading.scenarios import get_scenario
from ptss_aftc.ros.qos import CLOCK_QOS, LATCHED_QOS, PUBLISHER_QOS
from ptss_aftc.ros import scenario_driver
from ptss_aftc.ros.scenario_driver import EndPhase, ScenarioDriver
from ptss_aftc.ros.spinning import spin_until

pytestmark = pytest.mark.ros

RATE = 2000.0
T = 1.0 / RATE
T0_NS = 1_000_000_000  # the clock's first time: 1 s (0 is "no time yet")


class Bench:
    """A driver on a /clock stepped from here, and what it published."""

    def __init__(self, scenario, end: EndPhase | None = None, autostart: bool = True,
                 namespace: str = '') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.probe = Node('probe', context=self.context, namespace=namespace)
        self.clock = self.probe.create_publisher(Clock, CLOCK, CLOCK_QOS)
        self.cmd: list[float] = []
        self.ref: list[float] = []
        self.active: list[bool] = []
        self.probe.create_subscription(Float64, ACTUATOR_COMMAND,
                                       lambda m: self.cmd.append(m.data), PUBLISHER_QOS)
        self.probe.create_subscription(Float64, TORQUE_REFERENCE,
                                       lambda m: self.ref.append(m.data), PUBLISHER_QOS)
        self.probe.create_subscription(Bool, COMMAND_ACTIVE,
                                       lambda m: self.active.append(m.data), LATCHED_QOS)
        self.driver = ScenarioDriver(scenario, RATE, end=end, autostart=autostart,
                                     context=self.context, namespace=namespace,
                                     parameter_overrides=[Parameter('use_sim_time', value=True)])
        for node in (self.probe, self.driver):
            self.executor.add_node(node)
        self.steps = 0
        assert spin_until(self.executor, lambda: self.clock.get_subscription_count() > 0
                          and not (autostart and end is not None and not self.active),
                          timeout=10.0)

    def step(self, offset_ns: int = 0) -> int:
        """One period of /clock (``offset_ns`` off the grid of periods), spun until the
        driver's tick for it ran; the clock's time (ns)."""
        ticks = self.driver.ticks
        ns = T0_NS + int(round(self.steps * T * 1e9)) + offset_ns
        self.clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=ns).to_msg()))
        self.steps += 1
        assert spin_until(self.executor, lambda: self.driver.ticks > ticks
                          or self.driver.finished, timeout=5.0)
        return ns

    def delivered(self) -> None:
        n = self.driver.ticks
        assert spin_until(self.executor, lambda: len(self.cmd) == len(self.ref) == n,
                          timeout=5.0)

    def close(self) -> None:
        for node in (self.probe, self.driver):
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def bench_of():
    made = []

    def make(scenario, end=None, autostart=True, namespace=''):
        made.append(Bench(scenario, end, autostart, namespace))
        return made[-1]
    yield make
    for b in made:
        b.close()


def test_each_tick_publishes_the_set_points_one_period_ahead(bench_of):
    scenario = get_scenario('gradient')  # θd and xd = K_TG·θd both non-zero
    b = bench_of(scenario)
    for _ in range(40):
        b.step()
    b.delivered()
    s = np.arange(40) * T + T  # tick k at scenario time kT publishes for kT + T
    assert b.driver.ticks == 40
    assert np.allclose(b.cmd, scenario.theta_d(s), rtol=0.0, atol=1e-12)
    assert np.allclose(b.ref, scenario.xd(s), rtol=0.0, atol=1e-9)
    assert not b.driver.done and b.active == []  # no end phase: no command_active


def test_set_points_on_and_off_the_grid_and_across_table_blocks_are_the_scenario_s(
        bench_of, monkeypatch):
    # Grid ticks come from a table of GRID_BLOCK ticks evaluated at once: with 8, the
    # 40 ticks cross four blocks; ticks off the grid are evaluated one by one.
    monkeypatch.setattr(scenario_driver, 'GRID_BLOCK', 8)
    scenario = get_scenario('extra_torque')
    b = bench_of(scenario)
    offsets = [0] * 12 + [137_000] * 5 + [0] * 23
    stamps = np.array([b.step(off) for off in offsets])
    b.delivered()
    s = (stamps - stamps[0]) * 1e-9 + T
    assert b.driver.ticks == 40
    assert np.abs(np.diff(b.cmd)).min() > 0.0  # θd moves every tick
    assert np.allclose(b.cmd, scenario.theta_d(s), rtol=0.0, atol=1e-15)
    assert np.allclose(b.ref, scenario.xd(s), rtol=0.0, atol=1e-12)


def test_the_end_phase_ramps_to_zero_holds_then_ends_the_command(bench_of):
    scenario = replace(get_scenario('static_1hz'), duration=0.01)  # 20 ticks
    end = EndPhase(ramp=0.005, hold=0.005)                     # 10 + 10 ticks
    b = bench_of(scenario, end)
    assert b.active == [True]  # latched before the first set-point
    while not b.driver.finished:
        b.step()
    b.delivered()
    ref = np.asarray(b.ref)
    s = np.arange(ref.size) * T + T
    last = float(scenario.xd(scenario.duration))
    scale = np.clip(1.0 - (s - scenario.duration) / end.ramp, 0.0, 1.0)
    expected = np.where(s <= scenario.duration, scenario.xd(s), scale * last)
    assert np.allclose(ref, expected, rtol=0.0, atol=1e-9)
    assert ref.size == round((scenario.duration + end.ramp + end.hold) * RATE)
    assert np.all(ref[-10:] == 0.0) and b.driver.done
    assert spin_until(b.executor, lambda: b.active == [True, False], timeout=5.0)
    ticks = b.driver.ticks
    b.clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=T0_NS + 10**9).to_msg()))
    spin_until(b.executor, lambda: False, timeout=0.2)
    assert b.driver.ticks == ticks  # finished: publishes nothing more


def test_ending_now_ramps_from_the_last_set_points(bench_of):
    scenario = get_scenario('static_1hz')  # 10 s: ended early
    b = bench_of(scenario, EndPhase(ramp=0.005, hold=0.0025))
    for _ in range(100):
        b.step()
    b.delivered()
    last = b.ref[-1]
    b.driver.end_now()
    while not b.driver.finished:
        b.step()
    b.delivered()
    ramp = np.asarray(b.ref[100:])  # from the next tick on: 0.9, 0.8, ... of the last
    assert np.allclose(ramp[:9], last * (1.0 - np.arange(1, 10) / 10.0), rtol=0.0, atol=1e-9)
    assert np.all(np.abs(ramp[9:]) <= 1e-9) and 5 <= ramp[9:].size <= 6  # 0 held 2.5 ms
    assert spin_until(b.executor, lambda: b.active == [True, False], timeout=5.0)


def test_without_autostart_nothing_is_published_until_start(bench_of):
    scenario = get_scenario('gradient')
    # Its own namespace: the latched command_active of the other tests' drivers, still
    # known to this process's DDS, stays out of the probe.
    b = bench_of(scenario, EndPhase(), autostart=False, namespace='/autostart')
    assert spin_until(b.executor, lambda: b.driver.subscribers() == 1, timeout=10.0)
    b.clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=T0_NS).to_msg()))
    spin_until(b.executor, lambda: False, timeout=0.3)
    assert b.driver.ticks == 0 and b.cmd == [] and b.active == []
    b.driver.start()
    b.driver.start()  # once only: a second call adds no second timer
    assert spin_until(b.executor, lambda: b.active == [True], timeout=5.0)
    b.steps = 1  # the clock's first time went out above
    for _ in range(10):
        b.step()
    b.delivered()
    s = np.arange(10) * T + T  # scenario time from the first tick after start()
    assert b.driver.ticks == 10
    assert np.allclose(b.cmd, scenario.theta_d(s), rtol=0.0, atol=1e-12)


def test_start_with_tick_now_publishes_the_first_set_points_at_once(bench_of):
    # loading_test in lockstep: the simulator holds its clock for the first command, so
    # the first tick cannot wait for the clock to move.
    scenario = get_scenario('gradient')
    b = bench_of(scenario, EndPhase(), autostart=False, namespace='/tick_now')
    assert spin_until(b.executor, lambda: b.driver.subscribers() == 1, timeout=10.0)
    b.clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=T0_NS).to_msg()))
    assert spin_until(b.executor, lambda: b.driver.get_clock().now().nanoseconds == T0_NS,
                      timeout=5.0)
    b.driver.start(tick_now=True)
    assert b.driver.ticks == 1 and b.driver.start_ns == T0_NS
    b.steps = 1
    for _ in range(9):
        b.step()
    b.delivered()
    s = np.arange(10) * T + T  # scenario time from the tick in start()
    assert np.allclose(b.cmd, scenario.theta_d(s), rtol=0.0, atol=1e-12)
    assert spin_until(b.executor, lambda: b.active == [True], timeout=5.0)


@pytest.mark.parametrize('ramp, hold', [(-0.1, 0.2), (0.2, -1.0), (float('nan'), 0.2)])
def test_a_negative_end_phase_is_refused(ramp, hold):
    with pytest.raises(ValueError, match='must be >= 0 s'):
        EndPhase(ramp, hold)
