"""``aftc_controller``: the torque controller as a managed (lifecycle) ROS node over the core.

The node only adapts messages: ptss_aftc.control.supervisor checks every input, holds
the trips and calls the core (docs/safety.md). Each
tick of a timer at ``rate_hz`` (node clock, so ``use_sim_time`` works), or each valid
sample with ``trigger: sample``, publishes the supervisor's voltage on
els/motor_voltage, the core's internals on aftc/internal and, every
``loop_record.BLOCK_TICKS`` ticks, a block of the ticks' rows on aftc/loop_record (what
a real-time loading test records); ``~/reset``
(std_srvs/Trigger) asks the supervisor to clear a trip, ``~/reset_adaptation`` to restart
the core's adaptive state (a trip stays latched; loading_test --fresh); /diagnostics
(ptss_aftc.ros.diagnostics) and the log lines come from a 2 Hz timer, never the tick.
A second publisher on an input is counted at each arrival and named from the graph
(ptss_aftc.ros.input_watch); ``input_conflict`` says whether the loop trips or holds.
Parameter updates (ptss_aftc.ros.param_updates) run from the next tick.

Lifecycle: unconfigured → (configure: publishers, subscriptions, /diagnostics) →
inactive (publishes nothing on els/motor_voltage) → (activate: supervisor started from
rest, tick timer) → active. Deactivate and shutdown from active publish 0 V once first.
``autostart`` (default true) configures and activates at start-up. ``main`` turns
Ctrl-C and SIGTERM into the shutdown transition, so 0 V goes out before the exit;
once finalized (a shutdown requested through ~/change_state too) the process exits.
"""
from __future__ import annotations

import sys
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from ptss_aftc.cli import node_parser
from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.control.delay_design import AutoLoopDelay
from ptss_aftc.control.supervisor import Supervisor
from ptss_aftc.interface import (ACTUATOR_COMMAND, AFTC_INTERNAL, AFTC_LOOP_RECORD,
                                 COMMAND_ACTIVE, ELS_JOINT_STATES, MOTOR_VOLTAGE,
                                 TORQUE_REFERENCE)
from ptss_aftc.params.controller_params import (ControllerConfig, controller_table,
                                                preset_values, retune)
from ptss_aftc.params.spec import ParameterError
from ptss_aftc.ros.cdr import CdrError, PreparedDoubles, parse_float64, parse_joint_state
from ptss_aftc.ros.diagnostics import LoopReport, publish, realtime_problems
from ptss_aftc.loading.loop_record import BlockPacker
from ptss_aftc.loading.play import ROLE_XD, xd_problem
from ptss_aftc.ros.input_watch import InputWatch
from ptss_aftc.ros.param_updates import (add_preset_gains, checked_update,
                                        refused_while_active)
from ptss_aftc.ros.params import declare_table, integers_as_doubles
from ptss_aftc.ros.player_endpoint import PlayEndpoint
from ptss_aftc.ros.qos import INPUT_QOS, LATCHED_QOS, LOOP_RECORD_QOS, PUBLISHER_QOS
from ptss_aftc.ros.rclpy_shim import clock_reader, lifecycle_state, refuse_invalid_transitions
from ptss_aftc.ros.realtime import GcControl, RealtimeSettings, apply as apply_realtime
from ptss_aftc.ros.spinning import StopSignals, run_node, spin

DIAGNOSTICS_PERIOD = 0.5  # s, node clock
FINALIZED_LINGER = 0.3    # s of wall time spun after the shutdown transition, before exit
STOP_ACK_WAIT = 0.2      # s of wall time at most for the 0 V of a stop to be acknowledged


class ControllerNode(LifecycleNode):
    """The controller node; ``**kwargs`` go to rclpy's LifecycleNode (e.g.
    parameter_overrides, context). :attr:`supervisor` holds the loop's state.

    Raises (at construction):
        rclpy.exceptions.ParameterException, ParameterError: a bad startup parameter.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('aftc_controller', **kwargs)
        table = controller_table()
        preset = declare_table(self, {'aftc.preset': table['aftc.preset']})
        rest = {k: s for k, s in table.items() if k != 'aftc.preset'}
        self._values = {**preset, **declare_table(self, rest, preset_values(preset['aftc.preset']))}
        # aftc.loop_delay auto: chosen for the clock and the measured latency, designed
        # off the tick path (ptss_aftc.control.delay_design); a number wins.
        config = ControllerConfig.from_values(self._values)
        self.loop_delay = AutoLoopDelay(config, self._sim_time(), self.get_logger().info)
        config = self.loop_delay.configured(config)
        self.supervisor = Supervisor(config, config.build(), DIAGNOSTICS_PERIOD)
        self.add_pre_set_parameters_callback(self._load_preset)
        self.add_on_set_parameters_callback(self._check_update)
        self._sample_triggered = False
        self._now = clock_reader(self.get_clock())  # the node clock's time, ns
        self.tick_hook: Callable[[], None] | None = None
        """Called after every tick (spinning.spin_until_ticked); None: nothing."""
        self._voltage_pub = self._internal_pub = self._record_pub = self._diag_pub = None
        # aftc/loop_record: each tick's row, published in blocks (ptss_aftc.loading.loop_record)
        self._record = BlockPacker()
        self._samples_in = 0  # els/joint_states messages received, a column of the record
        self._input_subs: list = []
        self._matched: list[Callable[[], int]] = []  # publishers matched, per input
        self._input_watch: InputWatch | None = None
        self._tick_timer = self._report_timer = None
        self._report = LoopReport(f'{self.get_name()}: torque loop')
        internal = Float64MultiArray(data=[0.0] * len(INTERNAL_LABELS))
        internal.layout.dim = [MultiArrayDimension(
            label=','.join(INTERNAL_LABELS), size=len(INTERNAL_LABELS),
            stride=len(INTERNAL_LABELS))]
        self._voltage_cdr = PreparedDoubles(Float64(), 1)
        self._internal_cdr = PreparedDoubles(internal, len(INTERNAL_LABELS))
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/reset_adaptation', self._on_reset_adaptation)
        # reference.mode scenario: xd played here from a loading/play request, on the
        # ticks (ptss_aftc.ros.player_endpoint).
        self.player = PlayEndpoint(self, ROLE_XD, TORQUE_REFERENCE, self._play_problem)
        self._period_ns = int(1e9 / config.rate_hz)  # rate_hz is read-only
        refuse_invalid_transitions(self, self._log_refused_transition)
        # The first log call of a process takes 20-90 ms: pay it now, not mid-run.
        self.get_logger().info(f'{config.controller} at {config.rate_hz:g} Hz, law '
                               f"{getattr(self.supervisor.core, 'backend', 'python')}")
        # Real-time settings (ptss_aftc.ros.realtime): what the OS refuses is logged once
        # here and kept on /diagnostics as a WARN.
        self.realtime_refused = apply_realtime(RealtimeSettings.from_values(self._values))
        for problem in realtime_problems(self.realtime_refused):
            self.get_logger().warning(problem)
        self._gc = GcControl(self._values['realtime.gc'])
        if self.get_parameter('autostart').value:
            for trigger in (self.trigger_configure, self.trigger_activate):
                if trigger() != TransitionCallbackReturn.SUCCESS:
                    raise RuntimeError(f'aftc_controller: autostart {trigger.__name__} failed')
        self._gc.start()

    def destroy_node(self) -> None:
        self._gc.stop()
        self.loop_delay.cancel()
        super().destroy_node()

    def _sim_time(self) -> bool:
        return bool(self.get_parameter('use_sim_time').value)

    @property
    def lifecycle_state(self) -> str:
        """'unconfigured', 'inactive', 'active', 'finalized' (or a transition state)."""
        return lifecycle_state(self)

    def _log_refused_transition(self, request: ChangeState.Request, exc: Exception) -> None:
        self.get_logger().warning(
            f'refused lifecycle transition id={request.transition.id} '
            f'label={request.transition.label!r} in state {self.lifecycle_state}: {exc}')

    # Lifecycle ----------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the publishers, subscriptions and the /diagnostics timer."""
        self._voltage_pub = self.create_lifecycle_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        self._internal_pub = self.create_lifecycle_publisher(
            Float64MultiArray, AFTC_INTERNAL, PUBLISHER_QOS)
        self._record_pub = self.create_lifecycle_publisher(
            Float64MultiArray, AFTC_LOOP_RECORD, LOOP_RECORD_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)
        sup = self.supervisor
        # raw=True: the callbacks get the CDR bytes and parse what they need (ros/cdr.py).
        self._input_subs = [
            self.create_subscription(JointState, ELS_JOINT_STATES, self._on_joint_states,
                                     INPUT_QOS, raw=True),
            self.create_subscription(Float64, ACTUATOR_COMMAND, lambda cdr: self._on_double(
                cdr, 'command', sup.command, 1), INPUT_QOS, raw=True),
            self.create_subscription(Float64, TORQUE_REFERENCE, lambda cdr: self._on_double(
                cdr, 'reference', sup.reference, 2), INPUT_QOS, raw=True),
            self.create_subscription(Bool, COMMAND_ACTIVE, lambda m: sup.command_active(
                bool(m.data), self._now()), LATCHED_QOS)]
        self._report_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_report)
        # A second publisher on an input (ptss_aftc.ros.input_watch): counted at each
        # arrival (a cheap call), named from the graph on a steady timer.
        self._matched = [sub.get_publisher_count for sub in self._input_subs[:3]]
        self._input_watch = InputWatch(self, sup, self._diag_pub, self._report.name,
                                       lambda: self.lifecycle_state,
                                       dict(zip(('joint_states', 'command', 'reference'),
                                                self._matched, strict=True)))
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start from rest: controller reset, no trip, fresh inputs required; start the loop."""
        self._input_watch.check()  # the graph and the clock as they are now, for the first tick
        self.loop_delay.activate(self.supervisor, self._sim_time())
        self.supervisor.start(self._now())
        if self._values['trigger'] == 'timer':
            self._tick_timer = self.create_timer(1.0 / self.supervisor.config.rate_hz, self._tick)
        else:  # the sample callback ticks; this timer only ticks for a silent sensor
            self._sample_triggered = True
            self._tick_timer = self.create_timer(self.supervisor.config.sensor_timeout / 4.0,
                                                 self._watchdog)
        return super().on_activate(state)  # enables the lifecycle publishers

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """0 V once (the rig holds the last voltage), then stop the loop."""
        self._stop_loop()
        return super().on_deactivate(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From active: 0 V once, then stop (from inactive 0 V went out at deactivate)."""
        if state.label == 'active':
            self._stop_loop()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition callback raised: 0 V if the loop ran, stop it, back to unconfigured."""
        if self._voltage_pub is not None:
            self._stop_loop()
        self._destroy_entities()
        return super().on_error(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created."""
        self._destroy_entities()
        return super().on_cleanup(state)

    def _stop_loop(self) -> None:
        self._sample_triggered = False
        self.supervisor.stop()
        self._voltage_pub.publish(self._voltage_cdr.pack(0.0))
        # Delivered before the publisher goes (shutdown destroys it next): otherwise a
        # SIGTERM'd controller's 0 V may never reach a reliable reader.
        self._voltage_pub.wait_for_all_acked(Duration(seconds=STOP_ACK_WAIT))
        if self._tick_timer is not None:
            self.destroy_timer(self._tick_timer)
            self._tick_timer = None

    def _destroy_entities(self) -> None:
        for pub in (self._voltage_pub, self._internal_pub, self._record_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        if self._diag_pub is not None:
            self.destroy_publisher(self._diag_pub)
        for sub in self._input_subs:
            self.destroy_subscription(sub)
        if self._report_timer is not None:
            self.destroy_timer(self._report_timer)
        if self._input_watch is not None:
            self._input_watch.destroy()
        self._voltage_pub = self._internal_pub = self._record_pub = None
        self._diag_pub = self._report_timer = None
        self._input_subs, self._matched, self._input_watch = [], [], None

    # Parameters ---------------------------------------------------------------------------

    def _load_preset(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set: a whole number for a double becomes that double (then range-checked as
        any double); setting aftc.preset also sets every aftc gain not in the same call."""
        return integers_as_doubles(self, add_preset_gains(params))

    def _check_update(self, params: list[Parameter]) -> SetParametersResult:
        """On-set: check every value and the resulting whole set; it runs from the next tick."""
        reason = None
        if self.lifecycle_state == 'active':
            reason = refused_while_active(params, lambda n: self.get_parameter(n).value,
                                          self.get_fully_qualified_name())
        if reason is None:
            try:
                self._values, config = checked_update(self._values, params)
                self.supervisor.retune(self.loop_delay.configured(config), retune)
            except ParameterError as exc:
                reason = str(exc)
        return SetParametersResult(successful=reason is None, reason=reason or '')

    # Inputs and the loop ------------------------------------------------------------------

    def _on_joint_states(self, cdr: bytes) -> None:
        self._samples_in += 1
        try:
            stamp, names, position, velocity, effort = parse_joint_state(cdr)
        except CdrError:
            self.supervisor.malformed('joint_states')
            return
        if self.supervisor.joint_states(names, position, velocity, effort, stamp, self._now(),
                                        self._matched[0]()) and self._sample_triggered:
            self._tick()

    def _on_double(self, cdr: bytes, topic: str, take: Callable[[float, int, int], bool],
                   index: int) -> None:
        try:
            value = parse_float64(cdr)
        except CdrError:
            self.supervisor.malformed(topic)
            return
        take(value, self._now(), self._matched[index]())

    def _watchdog(self) -> None:
        """trigger: sample: a tick (0 V, then the sensor_timeout trip) when there is no
        sample or the newest valid one is older than sensor_timeout."""
        if self.supervisor.sample_stale(self._now()):
            self._tick()

    def _play_problem(self, scenario) -> str | None:
        cfg = self.supervisor.config
        if self.lifecycle_state != 'active':
            return f'controller is {self.lifecycle_state}, not active'
        if cfg.reference_mode != 'scenario':
            return f'reference.mode is {cfg.reference_mode}, not scenario'
        return xd_problem(scenario, cfg.torque_limit)

    def _tick(self) -> None:
        sup = self.supervisor
        sup.apply_retune()
        now = self._now()
        played = self.player.tick(now, self._period_ns)
        sup.played_xd = 0.0 if played is None else played[1]
        u = sup.tick(now)
        self._voltage_pub.publish(self._voltage_cdr.pack(u))
        if sup.ticks % self._values['internal_decimation'] == 0:
            self._internal_pub.publish(self._internal_cdr.pack(*sup.internals))
        block = self._record.add(sup.ticks, now, sup.sample, sup.theta_d, sup.used_xd, u,
                                 self._samples_in)
        if block is not None:
            self._record_pub.publish(block)
        if self.tick_hook is not None:
            self.tick_hook()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/reset: clear a trip and reset the controller state, unless the cause persists."""
        if self.lifecycle_state != 'active':
            response.success = False
            response.message = f'refused: node is {self.lifecycle_state}, not active'
        else:
            response.success, response.message = self.supervisor.reset(
                self._now(), self.count_publishers(ACTUATOR_COMMAND) > 0)
            self.get_logger().info(f'~/reset: {response.message}')
        return response

    def _on_reset_adaptation(self, request: Trigger.Request,
                             response: Trigger.Response) -> Trigger.Response:
        """~/reset_adaptation: the core's estimates back to their initial values, between
        ticks (a trip stays latched); refused unless active. The answer lists the
        estimates after and before (ptss_aftc.control.adaptive_state.format_state)."""
        response.success = self.lifecycle_state == 'active'
        if not response.success:
            response.message = f'refused: node is {self.lifecycle_state}, not active'
        else:
            response.message = self.supervisor.reset_adaptation()
            self.get_logger().info(f'~/reset_adaptation: {response.message}')
        return response

    def _publish_report(self) -> None:
        sup = self.supervisor
        status, log = self._report.build(sup, self._now(), self.lifecycle_state,
                                         self._values['trigger'], self.realtime_refused,
                                         self.loop_delay.values(sup))
        if log is not None:
            self.get_logger().warning(log)
        publish(self._diag_pub, self.get_clock(), status)
        w = self._report.window
        self.loop_delay.report(sup, w.age_p99, len(w.ages))
        self._gc.collect()  # realtime.gc manual: here, between ticks, never inside one


def _run(node: ControllerNode, stop: StopSignals) -> None:
    # ros2 lifecycle set ... shutdown: the process ends once finalized (0 V went out in
    # on_shutdown); spin a little longer so the answer reaches the caller.
    spin(node, stop, until=lambda: node.lifecycle_state == 'finalized')
    if node.lifecycle_state == 'finalized':
        deadline = time.monotonic() + FINALIZED_LINGER
        spin(node, stop, until=lambda: time.monotonic() > deadline)


def _shut_down(node: ControllerNode) -> None:
    if node.lifecycle_state in ('unconfigured', 'inactive', 'active'):
        node.trigger_shutdown()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``aftc_controller``; exit code 1 on a bad startup parameter.

    SIGINT and SIGTERM stop the spin loop; the node then takes the shutdown transition
    (0 V once, if active) before the context shuts down. ``--help`` prints the
    parameters and starts nothing; an argument before ``--ros-args`` other than that is
    refused (exit code 2).
    """
    parser = node_parser('aftc_controller', 'The adaptive fuzzy torque controller of the '
                         'ELS, a lifecycle ROS node: els/joint_states, actuator/command and '
                         'load/torque_reference in, els/motor_voltage out at rate_hz; active '
                         'at start-up (autostart).', controller_table(), {
                             'aftc_controller.yaml': 'the defaults below, for a real-time '
                             'machine (PREEMPT_RT kernel)',
                             'aftc_controller_no_rt.yaml': 'no real-time kernel: '
                             'sensor_timeout 50 ms, latency_tolerant gains'})
    return run_node('aftc_controller', ControllerNode, _run, args, before_destroy=_shut_down,
                    parser=parser)


if __name__ == '__main__':
    sys.exit(main())
