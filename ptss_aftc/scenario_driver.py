"""A node that plays a ``scenarios.Scenario``: θd on actuator/command, xd on
load/torque_reference, once per tick of a timer on the node clock.

Scenario time starts at the first tick. Each tick at scenario time s publishes the
set-points for s + ``lead`` (default one period): they are then in place before the
controller and the plant use them at the next tick, whatever order the nodes'
callbacks for one clock step run in, which is what makes a lockstep run
deterministic. The controller therefore uses xd(s) and θd(s) at tick s (xd = θd = 0
before the first set-point), and the plant holds θd(s + T) over [s, s + T].
"""
from __future__ import annotations

from rclpy.node import Node
from std_msgs.msg import Float64

from .interface import ACTUATOR_COMMAND, PUBLISHER_QOS, TORQUE_REFERENCE
from .scenarios import Scenario


class ScenarioDriver(Node):
    """Publishes one scenario's set-points; ``done`` once scenario time reaches its
    duration (it keeps publishing the signals' values after that)."""

    def __init__(self, scenario: Scenario, rate_hz: float = 2000.0, lead: float | None = None,
                 **kwargs) -> None:
        super().__init__('scenario_driver', **kwargs)
        self.scenario = scenario
        self.period = 1.0 / rate_hz
        self.lead = self.period if lead is None else lead
        self.start_ns: int | None = None
        self.ticks = 0
        self._cmd_pub = self.create_publisher(Float64, ACTUATOR_COMMAND, PUBLISHER_QOS)
        self._ref_pub = self.create_publisher(Float64, TORQUE_REFERENCE, PUBLISHER_QOS)
        self._cmd, self._ref = Float64(), Float64()
        self.create_timer(self.period, self._tick)

    @property
    def scenario_time(self) -> float:
        """Scenario time of the last tick (s); -inf before the first."""
        if self.start_ns is None:
            return float('-inf')
        return (self.get_clock().now().nanoseconds - self.start_ns) * 1e-9

    @property
    def done(self) -> bool:
        return self.scenario_time >= self.scenario.duration

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            self.start_ns = now
        s = (now - self.start_ns) * 1e-9 + self.lead
        self._cmd.data = float(self.scenario.theta_d(s))
        self._ref.data = float(self.scenario.xd(s))
        self._cmd_pub.publish(self._cmd)
        self._ref_pub.publish(self._ref)
        self.ticks += 1
