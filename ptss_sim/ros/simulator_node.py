"""``els_simulator``: the ELS plant and its actuator (ptss_sim.plant.ElsPlant) as a ROS node.

Subscribes els/motor_voltage (held, zero-order, until the next one; NaN or inf is
taken as 0 V, and so is an absent voltage: none for ``voltage_timeout`` in real time,
none in a lockstep step that timed out; both counted and logged) and actuator/command
(θd, held; a non-finite one is ignored). With ``plant.voltage_delay`` = d > 0 the
voltage of step k is applied d periods later, through a FIFO of d voltages that
starts at 0 V (a loop's sample-to-voltage latency, as ``ptss_sim.batch.simulate``'s
``delay_samples``; in real time a period is one tick of the wall timer). Publishes
els/joint_states (the rig's sensors) and actuator/joint_states (ground truth) each
sample, stamped with the sample's time.

Real time (``lockstep: false``): a wall timer at ``rate_hz`` advances the plant one
period and publishes the new sample stamped with the node clock. It also plays θd of
a loading test from a ``loading/play`` request on that clock, as the rig's
flight-control stand-in (ptss_aftc.ros.player_endpoint): the plant holds θd(s + T)
over [s, s + T] and the node publishes it on actuator/command.

Lockstep (``lockstep: true``): the node owns /clock. Sample k is valid at clock time
τk = (k + 1)·T, T the period (the first /clock must be a forward jump from the 0
a node reads before any /clock, or no timer fires). For each k it publishes the
sample stamped τk, then /clock = τk, then waits for one els/motor_voltage and, if a
node publishes actuator/command, one command; then advances the plant by T with
that voltage and command. After ``lockstep_timeout`` s of wall time it advances
anyway (counted, logged), at 0 V if no voltage came in that step. Clock steps equal
the controller period, as they must. It waits for commands once the ROS graph shows
a publisher of actuator/command, or at once when a command comes in (discovery may
bring the first command before the graph shows its publisher), and stops waiting
when neither holds: no publisher, and no command for :data:`COMMAND_HOLD` s.
"""
from __future__ import annotations

from collections import deque
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ptss_aftc.cli import node_parser
from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT, ACTUATOR_JOINT_STATES, CLOCK,
                                 ELS_JOINT_STATES, LOAD_MOTOR_JOINT, MOTOR_VOLTAGE)
from ptss_aftc.ros.cdr import CdrError, PreparedJointState, PreparedTime, parse_float64
from ptss_aftc.ros.diagnostics import publish, realtime_problems, realtime_value, status
from ptss_aftc.ros.qos import CLOCK_QOS, PUBLISHER_QOS, SUBSCRIBER_QOS
from ptss_aftc.ros.rclpy_shim import clock_reader
from ptss_aftc.ros.realtime import GcControl, RealtimeSettings, apply as apply_realtime
from ptss_aftc.ros.params import checked_set, declare_table, integers_as_doubles
from ptss_aftc.ros.player_endpoint import PlayEndpoint
from ptss_aftc.loading.play import ROLE_THETA_D
from ptss_aftc.ros.spinning import run_node, spin
from ptss_sim.plant import Measurement

from ptss_sim.parameters import SIMULATOR_PARAMS, plant_from_values

REPORT_PERIOD = 0.5  # s, wall clock
COMMAND_HOLD = 0.1
"""Lockstep: wall time (s) a received actuator/command keeps the simulator waiting for
commands while the ROS graph shows no publisher of them."""


class SimulatorNode(Node):
    """The simulator node. ``autostart=False`` (lockstep only) waits for :meth:`start`
    instead of starting once /clock has a subscriber and els/motor_voltage a
    publisher; ``**kwargs`` go to rclpy's Node.

    Raises (at construction):
        rclpy.exceptions.ParameterException, ParameterError: a bad startup parameter.
    """

    def __init__(self, *, autostart: bool = True, **kwargs) -> None:
        super().__init__('els_simulator', **kwargs)
        v = declare_table(self, SIMULATOR_PARAMS)
        # A whole number for a double (ros2 param set ... lockstep_timeout 3), the table's
        # check, then the one parameter that is not read-only applied live.
        self.add_pre_set_parameters_callback(lambda params: integers_as_doubles(self, params))
        self.add_on_set_parameters_callback(lambda params: checked_set(SIMULATOR_PARAMS, params))
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.plant = plant_from_values(v)
        self.lockstep: bool = v['lockstep']
        self._timeout = v['lockstep_timeout']
        self._voltage_timeout_ns = int(v['voltage_timeout'] * 1e9)
        self._voltage_ns: int | None = None  # node-clock time of the newest voltage
        self._now = clock_reader(self.get_clock())  # the node clock's time, ns
        self._dt = 1.0 / v['rate_hz']
        self.period_ns = int(self._dt * 1e9)  # as rclpy rounds a timer period
        self._u = 0.0
        # Voltages received but not applied yet, oldest first (plant.voltage_delay).
        self._delayed: deque[float] = deque([0.0] * v['plant.voltage_delay'])
        self._theta_d = 0.0
        self.steps = 0
        self.nan_voltages = 0
        self.absent_voltages = 0  # held voltages dropped to 0 V for want of a newer one
        self.timeouts = 0
        self._reported = (0, 0, 0)
        self.running = False
        self._voltage_fresh = self._command_fresh = False
        self._wait_for_command = False
        self._command_at = -math.inf  # monotonic time of the newest command
        self._waiting_since = 0.0

        self._els_pub = self.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        self._act_pub = self.create_publisher(JointState, ACTUATOR_JOINT_STATES, PUBLISHER_QOS)
        # The hot path without message objects (ptss_aftc/ros/cdr.py): raw inputs, and the
        # samples and /clock packed into bytes serialized once.
        self.create_subscription(Float64, MOTOR_VOLTAGE, self._on_voltage, SUBSCRIBER_QOS,
                                 raw=True)
        self.create_subscription(Float64, ACTUATOR_COMMAND, self._on_command, SUBSCRIBER_QOS,
                                 raw=True)
        self._els = PreparedJointState(LOAD_MOTOR_JOINT)
        self._act = PreparedJointState(ACTUATOR_JOINT)
        self._clock_cdr = PreparedTime(Clock())
        if self.lockstep:
            self._clock_pub = self.create_publisher(Clock, CLOCK, CLOCK_QOS)
            self._autostart = autostart
            self._watch_timer = self.create_timer(min(0.05, self._timeout / 4.0), self._watch)
        else:
            self.create_timer(self._dt, self._tick_real_time)
        # Real time: plays θd of a loading test itself, on its own clock, as the rig's
        # flight-control stand-in (ptss_aftc.ros.player_endpoint). Not in lockstep: a
        # publisher of actuator/command there would hold every step for its commands.
        self.player = None if self.lockstep else PlayEndpoint(
            self, ROLE_THETA_D, ACTUATOR_COMMAND, lambda scenario: None, announce=True)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)
        self.create_timer(REPORT_PERIOD, self._report)
        # The first log call of a process takes 20-90 ms: pay it now, not mid-run.
        self.get_logger().info(f'{"lockstep" if self.lockstep else "real time"} at '
                               f'{v["rate_hz"]:g} Hz')
        # Real-time settings (ptss_aftc.ros.realtime): a refusal is logged once and kept on
        # /diagnostics as a WARN.
        self.realtime_refused = apply_realtime(RealtimeSettings.from_values(v))
        for problem in realtime_problems(self.realtime_refused):
            self.get_logger().warning(problem)
        self._gc = GcControl(v['realtime.gc'])
        self._gc.start()

    def destroy_node(self) -> None:
        self._gc.stop()
        super().destroy_node()

    def _apply_parameters(self, params: list) -> None:
        """Post-set: a new ``lockstep_timeout`` counts from now on (the watch timer at a
        quarter of it, at most 50 ms)."""
        for p in params:
            if p.name == 'lockstep_timeout':
                self._timeout = float(p.value)
                if self.lockstep:
                    self.destroy_timer(self._watch_timer)
                    self._watch_timer = self.create_timer(min(0.05, self._timeout / 4.0),
                                                          self._watch)

    @property
    def clock_ns(self) -> int:
        """Lockstep: the /clock time of the newest sample, τk = (k + 1)·T (ns)."""
        return (self.steps + 1) * self.period_ns

    # Inputs -------------------------------------------------------------------------------

    def _on_voltage(self, cdr: bytes) -> None:
        try:
            u = parse_float64(cdr)
        except CdrError:  # not a Float64: as a non-finite one
            u = math.nan
        if not math.isfinite(u):
            self.nan_voltages += 1
            u = 0.0
        self._u = u
        self._voltage_ns = self._now()
        if self.running:
            self._voltage_fresh = True
            self._try_advance()

    def _on_command(self, cdr: bytes) -> None:
        try:
            theta_d = parse_float64(cdr)
        except CdrError:  # not a Float64: ignored, as a non-finite one
            theta_d = math.nan
        if math.isfinite(theta_d):
            self._theta_d = theta_d
        self._command_at = time.monotonic()
        if self.running:
            self._command_fresh = True
            self._wait_for_command = True
            self._try_advance()

    # Real time ----------------------------------------------------------------------------

    def _tick_real_time(self) -> None:
        if self._u != 0.0 and (self._now() - self._voltage_ns
                               > self._voltage_timeout_ns):
            self._u = 0.0
            self.absent_voltages += 1
        self.player.tick(self._now(), self.period_ns)
        if self.player.ahead is not None:  # θd(s + T), held over [s, s + T], as published
            self._theta_d = self.player.ahead[0]
        m = self.plant.step(self._applied(), self._theta_d, self._dt)
        self.steps += 1
        self._publish(m, self._now())

    # Lockstep -----------------------------------------------------------------------------

    def start(self) -> None:
        """Lockstep: publish sample 0 and the first /clock; the loop then runs itself."""
        self._wait_for_command = self._commands_awaited(time.monotonic())
        self.running = True
        self._publish_step()

    def _watch(self) -> None:
        if not self.running:
            if (self._autostart and self._clock_pub.get_subscription_count() > 0
                    and self.count_publishers(MOTOR_VOLTAGE) > 0):
                self.start()
            return
        # A scenario player may come (or go) after the start: from then on each step
        # waits for its command too, so a separate loading_test stays in lockstep.
        now = time.monotonic()
        self._wait_for_command = self._commands_awaited(now)
        if now - self._waiting_since > self._timeout:
            self.timeouts += 1
            if not self._voltage_fresh and self._u != 0.0:
                self._u = 0.0
                self.absent_voltages += 1
            self._advance()
        else:
            self._try_advance()  # a step held for a player that is gone goes on now

    def _commands_awaited(self, now: float) -> bool:
        return (self.count_publishers(ACTUATOR_COMMAND) > 0
                or now - self._command_at < COMMAND_HOLD)

    def _try_advance(self) -> None:
        if self._voltage_fresh and (self._command_fresh or not self._wait_for_command):
            self._advance()

    def _advance(self) -> None:
        self.plant.step(self._applied(), self._theta_d, self._dt)
        self.steps += 1
        self._publish_step()

    def _publish_step(self) -> None:
        self._voltage_fresh = self._command_fresh = False
        ns = self.clock_ns
        self._publish(self.plant.measurement, ns)
        self._clock_pub.publish(self._clock_cdr.pack(ns))
        self._waiting_since = time.monotonic()

    def _applied(self) -> float:
        """The voltage the plant gets this step: the held one, or with a delay the
        one received ``plant.voltage_delay`` steps ago."""
        if not self._delayed:
            return self._u
        self._delayed.append(self._u)
        return self._delayed.popleft()

    # Output -------------------------------------------------------------------------------

    def _publish(self, m: Measurement, stamp_ns: int) -> None:
        self._els_pub.publish(self._els.pack(stamp_ns, m.theta_m, m.omega_m, m.torque))
        # effort: the true shaft torque Ks (θm - θa) acting on the actuator (N·m).
        self._act_pub.publish(self._act.pack(stamp_ns, m.theta_a, m.omega_a, m.torque_true))

    def _report(self) -> None:
        counts = (self.nan_voltages, self.absent_voltages, self.timeouts)
        if counts != self._reported:
            d = [c - r for c, r in zip(counts, self._reported)]
            self.get_logger().warning(
                f'in the last {REPORT_PERIOD} s: {d[0]} non-finite voltages taken as 0 V, '
                f'{d[1]} held voltages dropped to 0 V for want of a newer one, {d[2]} lockstep '
                f'timeouts (no voltage or command within {self._timeout} s); totals {counts}')
            self._reported = counts
        problems = realtime_problems(self.realtime_refused)
        message = '; '.join(['running' if self.running or not self.lockstep
                             else 'waiting to start', *problems])
        values = {'steps': self.steps, 'nan_voltages': self.nan_voltages,
                  'absent_voltages': self.absent_voltages, 'lockstep_timeouts': self.timeouts,
                  'realtime': realtime_value(self.realtime_refused)}
        publish(self._diag_pub, self.get_clock(), status(
            DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
            f'{self.get_name()}: simulated rig', 'els_sim', message, values))
        self._gc.collect()  # realtime.gc manual: between samples, never inside one


def main(args: list[str] | None = None) -> int:
    """Entry point of ``els_simulator``; exit code 1 on a bad startup parameter; SIGINT
    and SIGTERM end it cleanly. ``--help`` prints the parameters and starts nothing; an
    argument before ``--ros-args`` other than that is refused (exit code 2)."""
    parser = node_parser('els_simulator', 'The simulated ELS (plant and actuator), a ROS '
                         'node: els/motor_voltage and actuator/command in, els/joint_states '
                         'and actuator/joint_states out at rate_hz (in lockstep it owns '
                         '/clock).', SIMULATOR_PARAMS,
                         {'els_simulator.yaml': 'the defaults below'})
    return run_node('els_simulator', SimulatorNode, lambda node, stop: spin(node, stop), args,
                    parser=parser)


if __name__ == '__main__':
    sys.exit(main())
