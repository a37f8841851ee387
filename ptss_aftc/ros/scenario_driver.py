"""A node that plays a ``scenarios.Scenario``: θd on actuator/command, xd on
load/torque_reference, once per tick of a timer on the node clock.

Scenario time starts at the first tick. Each tick at scenario time s publishes the
set-points for s + ``lead`` (default one period): they are then in place before the
controller and the plant use them at the next tick, whatever order the nodes'
callbacks for one clock step run in, which is what makes a lockstep run
deterministic. The controller therefore uses xd(s) and θd(s) at tick s (xd = θd = 0
before the first set-point), and the plant holds θd(s + T) over [s, s + T].

With an :class:`EndPhase` the test ends orderly: past the scenario's duration the
set-points ramp linearly from their last values to 0 over ``ramp`` s, are held at 0
for ``hold`` s, and then the driver publishes ``false`` on actuator/command_active
(latched; ``true`` went out before the first set-point) and stops publishing, so
the controller disarms its command watchdog instead of tripping on the pause.
Without one (the lockstep graph) it keeps publishing the signals' values.

The set-points go out as bytes packed into a Float64 serialized once (``ros/cdr.py``).
A tick that falls exactly on the grid of periods from the first one (every tick in
lockstep, where the clock steps by T) takes them from a table of the next
:data:`GRID_BLOCK` grid ticks evaluated in one numpy call; any other tick (real time)
evaluates the scenario at its own time.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool, Float64

from ptss_aftc.interface import ACTUATOR_COMMAND, COMMAND_ACTIVE, TORQUE_REFERENCE
from ptss_aftc.ros.cdr import PreparedDoubles
from ptss_aftc.ros.qos import LATCHED_QOS, PUBLISHER_QOS
from ptss_aftc.ros.rclpy_shim import clock_reader
from ptss_aftc.loading.play import EndPhase
from ptss_aftc.loading.scenarios import Scenario

__all__ = ['EndPhase', 'GRID_BLOCK', 'ScenarioDriver']  # EndPhase: ptss_aftc.loading.play

GRID_BLOCK = 2000  # grid ticks of set-points evaluated at once (1 s at 2 kHz)


class ScenarioDriver(Node):
    """Publishes one scenario's set-points; ``done`` once scenario time reaches its
    duration; with ``end`` (an :class:`EndPhase`), ``finished`` once the end phase is
    over and actuator/command_active is false. With ``autostart=False`` nothing is
    published until :meth:`start` (its publishers can be discovered first)."""

    def __init__(self, scenario: Scenario, rate_hz: float = 2000.0, lead: float | None = None,
                 end: EndPhase | None = None, autostart: bool = True, **kwargs) -> None:
        super().__init__('scenario_driver', **kwargs)
        self.scenario = scenario
        self.period = 1.0 / rate_hz
        self.lead = self.period if lead is None else lead
        self.end = end
        self.start_ns: int | None = None
        self.ticks = 0
        self.finished = False
        self.tick_hook: Callable[[], None] | None = None
        """Called after every tick that published (spinning.spin_until_ticked)."""
        self._cmd_pub = self.create_publisher(Float64, ACTUATOR_COMMAND, PUBLISHER_QOS)
        self._ref_pub = self.create_publisher(Float64, TORQUE_REFERENCE, PUBLISHER_QOS)
        self._active_pub = None
        if end is not None:
            self._active_pub = self.create_publisher(Bool, COMMAND_ACTIVE, LATCHED_QOS)
        self._now = clock_reader(self.get_clock())  # the node clock's time, ns
        self._period_ns = int(self.period * 1e9)  # as rclpy rounds a timer period
        self._value = PreparedDoubles(Float64(), 1)
        self._last = (0.0, 0.0)  # θd, xd published last
        # Set-points of grid ticks _grid_first ... _grid_first + GRID_BLOCK - 1.
        self._grid_first = -GRID_BLOCK
        self._grid: tuple[list[float], list[float]] = ([], [])
        # The end phase once begun: (scenario time it began, θd and xd it ramps from).
        self._ending: tuple[float, float, float] | None = None
        self._timer = None
        if autostart:
            self.start()

    def start(self, tick_now: bool = False) -> None:
        """Begin: actuator/command_active true (with an end phase), then the set-points,
        one per tick; scenario time starts at the first tick, with ``tick_now`` this
        call (a lockstep simulator held waiting for a command moves its clock, and so
        fires the timer, only once it has one). Once only."""
        if self._timer is not None:
            return
        if self._active_pub is not None:
            self._active_pub.publish(Bool(data=True))
        self._timer = self.create_timer(self.period, self._tick)
        if tick_now:
            self._tick()

    def subscribers(self) -> int:
        """Subscriptions matched to the set-point publishers (the fewer of the two)."""
        return min(self._cmd_pub.get_subscription_count(),
                   self._ref_pub.get_subscription_count())

    @property
    def scenario_time(self) -> float:
        """Scenario time of the last tick (s); -inf before the first."""
        if self.start_ns is None:
            return float('-inf')
        return (self._now() - self.start_ns) * 1e-9

    @property
    def done(self) -> bool:
        return self.scenario_time >= self.scenario.duration

    @property
    def end_ns(self) -> int | None:
        """Node-clock time (ns) at which the scenario proper ends, the end of the
        metrics window; None before the first tick."""
        if self.start_ns is None:
            return None
        return self.start_ns + int(round(self.scenario.duration * 1e9))

    def wait_for_ended(self, timeout: float) -> bool:
        """Whether every subscriber acknowledged actuator/command_active (false, once
        ``finished``) within ``timeout`` s; True without an end phase."""
        if self._active_pub is None:
            return True
        return self._active_pub.wait_for_all_acked(Duration(seconds=timeout))

    def end_now(self) -> None:
        """Begin the end phase now (a test stopped early, Ctrl-C): ramp from the last
        set-points published, hold, then actuator/command_active false."""
        if self.end is not None and self._ending is None:
            s = max(0.0, self.scenario_time) + self.lead
            self._ending = (s, *self._last)

    def stop(self) -> None:
        """Stop publishing set-points (actuator/command_active is left as it is)."""
        if self._timer is not None:
            self._timer.cancel()

    def _setpoints(self, elapsed_ns: int) -> tuple[float, float]:
        """θd and xd for the tick ``elapsed_ns`` after the first: at scenario time
        elapsed + lead, from the grid table when the tick is on the grid."""
        k, off = divmod(elapsed_ns, self._period_ns)
        sc = self.scenario
        if off:
            s = elapsed_ns * 1e-9 + self.lead
            return float(sc.theta_d(s)), float(sc.xd(s))
        i = k - self._grid_first
        if not 0 <= i < GRID_BLOCK:
            # The same arithmetic as the scalar path, an array of ticks at once.
            s = np.arange(k, k + GRID_BLOCK) * self._period_ns * 1e-9 + self.lead
            self._grid = (np.asarray(sc.theta_d(s), float).tolist(),
                          np.asarray(sc.xd(s), float).tolist())
            self._grid_first, i = k, 0
        return self._grid[0][i], self._grid[1][i]

    def _tick(self) -> None:
        now = self._now()
        if self.start_ns is None:
            self.start_ns = now
        s = (now - self.start_ns) * 1e-9 + self.lead
        sc, end = self.scenario, self.end
        if end is not None and self._ending is None and s > sc.duration:
            self._ending = (sc.duration, float(sc.theta_d(sc.duration)),
                            float(sc.xd(sc.duration)))
        if self._ending is None:
            theta_d, xd = self._setpoints(now - self.start_ns)
        else:
            began, theta_from, xd_from = self._ending
            past = s - began
            if past > end.ramp + end.hold:
                self._timer.cancel()
                self._active_pub.publish(Bool(data=False))
                self.finished = True
                return
            scale = max(0.0, 1.0 - past / end.ramp) if end.ramp > 0.0 else 0.0
            theta_d, xd = scale * theta_from, scale * xd_from
        self._last = (theta_d, xd)
        self._cmd_pub.publish(self._value.pack(theta_d))
        self._ref_pub.publish(self._value.pack(xd))
        self.ticks += 1
        if self.tick_hook is not None:
            self.tick_hook()
