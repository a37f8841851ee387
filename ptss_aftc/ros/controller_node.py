"""``aftc_controller``: the torque controller as a managed (lifecycle) ROS node over the core.

Each tick of a timer at ``rate_hz`` (node clock, so ``use_sim_time`` works; only while
active) takes the newest valid els/joint_states sample, θd from actuator/command and
xd from load/torque_reference (or reference.gradient · θd), calls ``controller.step``
and publishes els/motor_voltage (V, always finite and within ±voltage_limit) and
aftc/internal. The node never acts on input it cannot trust (README.md, "Safety under faults and bad input"):

* every message is validated on arrival (finite, arrays present and of the length of
  ``name``, the ``load_motor`` joint, stamps not going backwards nor ahead of the node
  clock by more than ``sensor_timeout``, references within ``torque_limit``); a bad one
  is counted by reason and dropped;
* trips latch the output at 0 V until ``~/reset`` (std_srvs/Trigger), which refuses
  while the cause persists and resets the controller state: no valid sample newer
  than ``sensor_timeout`` (by header stamp against the node clock), |Tl| above
  ``torque_limit``, actuator/command older than ``command_timeout`` once received
  (not after an orderly end: ``false`` on actuator/command_active disarms that
  watchdog, ``true`` or a command more than ``command_timeout`` later arms it),
  any exception, non-finite output or non-finite internal of the core, and loss of
  control (ptss_aftc.control.supervisor: |u| at the voltage limit or |e1| above
  ``loss_of_control.error_limit`` for longer than its ``loss_of_control.*`` time);
* a stale load/torque_reference (older than ``reference_timeout``) is replaced by
  xd = 0 (unload) without a trip; before any sample arrives the output is 0 V (waiting).

Lifecycle: unconfigured → (configure: publishers, subscriptions, /diagnostics) →
inactive (publishes nothing on els/motor_voltage) → (activate: controller reset, tick
timer) → active. Deactivate and shutdown from active publish 0 V once first.
``autostart`` (default true) configures and activates at start-up. ``main`` turns
Ctrl-C and SIGTERM into the shutdown transition, so 0 V goes out before the exit;
once finalized (a shutdown requested through ~/change_state too) the process exits.
While active, parameters that would stop the loop (LOOP_PARAMS: use_sim_time) are
refused with the reason; a whole number is taken for a double parameter.

Nothing is logged from the tick: counts and trips are logged (only when they change)
and published on /diagnostics from a 2 Hz timer of the node clock. Parameter updates
are checked as a whole set and swapped in at the start of the next tick
(parameters.retune). See docs/interface.md and README.md, "Safety under faults and bad input".
"""
from __future__ import annotations

from array import array
import math
import struct
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput
from ptss_aftc.interface import (ACTUATOR_COMMAND, AFTC_INTERNAL, COMMAND_ACTIVE, ELS_JOINT_STATES, LOAD_MOTOR_JOINT, MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.ros.qos import INPUT_QOS, LATCHED_QOS, PUBLISHER_QOS
from ptss_aftc.params.controller_params import (ControllerConfig, controller_table, preset_values, retune)
from ptss_aftc.params.spec import ParameterError
from ptss_aftc.ros.realtime import GcControl, RealtimeSettings, apply as apply_realtime
from ptss_aftc.ros.params import declare_table, integers_as_doubles
from ptss_aftc.ros.spinning import StopSignals, spin
from ptss_aftc.control.supervisor import LossOfControlMonitor

DIAGNOSTICS_PERIOD = 0.5  # s, node clock
LOOP_RATE_WARN = 0.95     # /diagnostics warns below this fraction of rate_hz
FINALIZED_LINGER = 0.3    # s of wall time spun after the shutdown transition, before exit

# Why an input message was dropped, by topic (counted, reported on /diagnostics).
REJECT_REASONS: tuple[str, ...] = (
    'joint_states.wrong_joint', 'joint_states.array_length', 'joint_states.non_finite',
    'joint_states.stamp_backwards', 'joint_states.stamp_future',
    'command.non_finite', 'reference.non_finite', 'reference.out_of_range')
# Parameters that would stop or break the running loop, refused while active (why).
LOOP_PARAMS: dict[str, str] = {
    'use_sim_time': 'the loop timer runs on the node clock, and switching clocks stops it '
                    '(no tick, no 0 V, no /diagnostics) until the other clock runs',
    'trigger': 'the loop is built for one trigger at activation (a timer or the sample '
               'callback)',
}
# What latches the output at 0 V until ~/reset.
TRIP_CAUSES: tuple[str, ...] = ('sensor_timeout', 'torque_limit', 'command_timeout',
                                'controller_fault', 'loss_of_control')


_pack_double = struct.Struct('<d').pack_into


class ControllerNode(LifecycleNode):
    """The controller node; ``**kwargs`` go to rclpy's LifecycleNode (e.g.
    parameter_overrides, context).

    Raises (at construction):
        rclpy.exceptions.ParameterException, ParameterError: a bad startup parameter.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('aftc_controller', **kwargs)
        table = controller_table()
        preset = declare_table(self, {'aftc.preset': table['aftc.preset']})['aftc.preset']
        rest = {k: s for k, s in table.items() if k != 'aftc.preset'}
        self._values = {'aftc.preset': preset,
                        **declare_table(self, rest, preset_values(preset))}
        self._config = ControllerConfig.from_values(self._values)
        self._controller = self._config.build()
        self._monitor = LossOfControlMonitor(self._config.loss_of_control)
        self._pending: ControllerConfig | None = None
        self.add_pre_set_parameters_callback(self._load_preset)
        self.add_on_set_parameters_callback(self._check_update)
        self._dt = 1.0 / self._config.rate_hz

        # Inputs: the newest valid sample (stamp ns, Tl, θm, ωm), θd, xd, arrival times.
        self._sample: tuple[int, float, float, float] | None = None
        self._last_stamp_ns: int | None = None
        self._theta_d = 0.0
        self._xd = 0.0
        self._command_ns: int | None = None
        self._reference_ns: int | None = None
        # The command watchdog: armed by a command, or by actuator/command_active true;
        # disarmed by actuator/command_active false (the source ended the test orderly).
        # A command arriving later than command_timeout after that re-arms it (a source
        # that does not speak actuator/command_active); one queued before does not.
        self._command_armed = True
        self._command_ended_ns: int | None = None
        # Counters (cumulative); the 2 Hz timer reports their changes.
        self.ticks = 0
        self.waiting_ticks = 0
        self.stale_ticks = 0
        self.tripped_ticks = 0
        self.saturated_ticks = 0
        self.reference_stale_ticks = 0
        self.core_errors = 0
        self.trips = 0
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.max_sample_age = 0.0
        self.trip: tuple[str, str] | None = None  # (cause in TRIP_CAUSES, detail)
        self._window: tuple[int, ...] = ()
        self._window_start_ns: int | None = None
        self._last_tick_ns: int | None = None
        # The age of the sample each tick used, in periods, this /diagnostics window
        # (preallocated: nothing is allocated per tick); reported as p50/p99/max.
        self._ages = array('d', bytes(8 * (int(self._config.rate_hz * DIAGNOSTICS_PERIOD) * 4 + 64)))
        self._n_ages = 0
        self._sample_triggered = False

        self._voltage_pub = self._internal_pub = self._diag_pub = None
        self._input_subs: list = []
        self._tick_timer = self._report_timer = None
        self._voltage = Float64()
        self._internal = Float64MultiArray()
        self._internal.layout.dim = [MultiArrayDimension(
            label=','.join(INTERNAL_LABELS), size=len(INTERNAL_LABELS),
            stride=len(INTERNAL_LABELS))]
        self._internal.data = [0.0] * len(INTERNAL_LABELS)
        # The tick publishes CDR bytes prepared here (rclpy's message conversion costs
        # more than the law): the doubles are written at fixed offsets each tick.
        self._voltage_cdr = bytearray(serialize_message(self._voltage))
        self._internal_cdr = bytearray(serialize_message(self._internal))
        self._internal_at = len(self._internal_cdr) - 8 * len(INTERNAL_LABELS)
        self._internal_pack = struct.Struct(f'<{len(INTERNAL_LABELS)}d').pack_into
        self._internals_now = list(self._internal.data)
        self._reported_trips = 0
        self.create_service(Trigger, '~/reset', self._on_reset)
        # An invalid transition requested through ~/change_state raises RCLError inside
        # the executor (and stops it): answer it with success = false instead.
        self._service_change_state.callback = self._guarded(self._service_change_state.callback)
        # The first log call of a process takes 20-90 ms: pay it now, not mid-run.
        self.get_logger().info(f'{self._config.controller} at {self._config.rate_hz:g} Hz')
        # Real-time settings (ptss_aftc.ros.realtime): what the OS refuses is logged once
        # here and kept on /diagnostics as a WARN.
        self.realtime_refused = apply_realtime(RealtimeSettings.from_values(self._values))
        if self.realtime_refused:
            self.get_logger().warning('real-time settings not applied: '
                                      + '; '.join(self.realtime_refused))
        self._gc = GcControl(self._values['realtime.gc'])
        if self.get_parameter('autostart').value:
            for trigger in (self.trigger_configure, self.trigger_activate):
                if trigger() != TransitionCallbackReturn.SUCCESS:
                    raise RuntimeError(f'aftc_controller: autostart {trigger.__name__} failed')
        self._gc.start()

    def destroy_node(self) -> None:
        self._gc.stop()
        super().destroy_node()

    def _guarded(self, callback):
        def change_state(request, response):
            try:
                return callback(request, response)
            except _rclpy.RCLError as exc:
                self.get_logger().warning(
                    f'refused lifecycle transition id={request.transition.id} '
                    f'label={request.transition.label!r} in state {self.lifecycle_state}: {exc}')
                response.success = False
                return response
        return change_state

    @property
    def lifecycle_state(self) -> str:
        """'unconfigured', 'inactive', 'active', 'finalized' (or a transition state)."""
        return self._state_machine.current_state[1]

    # Lifecycle ----------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the publishers, subscriptions and the /diagnostics timer."""
        self._voltage_pub = self.create_lifecycle_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        self._internal_pub = self.create_lifecycle_publisher(
            Float64MultiArray, AFTC_INTERNAL, PUBLISHER_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)
        self._input_subs = [
            self.create_subscription(JointState, ELS_JOINT_STATES, self._on_joint_states,
                                     INPUT_QOS),
            self.create_subscription(Float64, ACTUATOR_COMMAND, self._on_command, INPUT_QOS),
            self.create_subscription(Float64, TORQUE_REFERENCE, self._on_reference, INPUT_QOS),
            self.create_subscription(Bool, COMMAND_ACTIVE, self._on_command_active,
                                     LATCHED_QOS)]
        self._report_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._report)
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start from rest: controller reset, no trip, fresh inputs required; start the loop."""
        self._restart()
        self._sample = self._last_stamp_ns = self._command_ns = self._reference_ns = None
        self._xd = 0.0
        self._window_start_ns = self._last_tick_ns = None
        self._n_ages = 0
        if self._values['trigger'] == 'timer':
            self._tick_timer = self.create_timer(self._dt, self._tick)
        else:  # the sample callback ticks; this timer only ticks for a silent sensor
            self._sample_triggered = True
            self._tick_timer = self.create_timer(self._config.sensor_timeout / 4.0,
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
        self._voltage.data = 0.0
        self._voltage_pub.publish(self._voltage)
        if self._tick_timer is not None:
            self.destroy_timer(self._tick_timer)
            self._tick_timer = None

    def _destroy_entities(self) -> None:
        for pub in (self._voltage_pub, self._internal_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        if self._diag_pub is not None:
            self.destroy_publisher(self._diag_pub)
        for sub in self._input_subs:
            self.destroy_subscription(sub)
        if self._report_timer is not None:
            self.destroy_timer(self._report_timer)
        self._voltage_pub = self._internal_pub = self._diag_pub = self._report_timer = None
        self._input_subs = []

    # Parameters ---------------------------------------------------------------------------

    def _load_preset(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set: a whole number for a double becomes that double (then range-checked as
        any double); setting aftc.preset also sets every aftc gain not in the same call."""
        params = integers_as_doubles(self, params)
        names = {p.name for p in params}
        preset = next((p.value for p in params if p.name == 'aftc.preset'), None)
        if preset not in PRESETS:
            return params  # nothing to load; the check rejects an unknown preset
        extra = [Parameter(n, value=v) for n, v in preset_values(preset).items() if n not in names]
        return params + extra

    def _check_update(self, params: list[Parameter]) -> SetParametersResult:
        """On-set: check every value and the resulting whole set; keep it for the next tick."""
        if self.lifecycle_state == 'active':
            for p in params:
                if p.name in LOOP_PARAMS and p.value != self.get_parameter(p.name).value:
                    return SetParametersResult(successful=False, reason=(
                        f'parameter {p.name} cannot change while the controller is active: '
                        f'{LOOP_PARAMS[p.name]}; deactivate it first (ros2 lifecycle set '
                        f'{self.get_fully_qualified_name()} deactivate)'))
        proposed = dict(self._values)
        try:
            table = controller_table()
            for p in params:
                if p.name in table:
                    proposed[p.name] = table[p.name].check(p.value)
            config = ControllerConfig.from_values(proposed)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._values = proposed
        self._pending = config
        return SetParametersResult(successful=True)

    @property
    def config(self) -> ControllerConfig:
        """The configuration the loop runs with (a pending update counts from its tick)."""
        return self._config

    @property
    def core(self):
        """The core controller the loop runs (controllers.make_controller's object)."""
        return self._controller

    # Inputs: validated on arrival; a bad message is counted and dropped -------------------

    def _on_joint_states(self, msg: JointState) -> None:
        names = msg.name
        if LOAD_MOTOR_JOINT not in names:
            self.rejected['joint_states.wrong_joint'] += 1
            return
        n = len(names)
        if len(msg.position) != n or len(msg.velocity) != n or len(msg.effort) != n:
            self.rejected['joint_states.array_length'] += 1
            return
        i = names.index(LOAD_MOTOR_JOINT)
        tl, theta, omega = msg.effort[i], msg.position[i], msg.velocity[i]
        if not (math.isfinite(tl) and math.isfinite(theta) and math.isfinite(omega)):
            self.rejected['joint_states.non_finite'] += 1
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self._last_stamp_ns is not None and stamp < self._last_stamp_ns:
            self.rejected['joint_states.stamp_backwards'] += 1
            return
        if (stamp - self.get_clock().now().nanoseconds) * 1e-9 > self._config.sensor_timeout:
            # Ahead of the node clock: accepting it would make every true sample after it
            # "go backwards" until the clock caught up.
            self.rejected['joint_states.stamp_future'] += 1
            return
        self._last_stamp_ns = stamp
        self._sample = (stamp, tl, theta, omega)
        if self._sample_triggered:
            self._tick()

    def _on_command(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.rejected['command.non_finite'] += 1
            return
        self._theta_d = msg.data
        now_ns = self.get_clock().now().nanoseconds
        self._command_ns = now_ns
        if not self._command_armed and (now_ns - self._command_ended_ns) * 1e-9 > \
                self._config.command_timeout:
            self._command_armed = True

    def _on_command_active(self, msg: Bool) -> None:
        """actuator/command_active: true arms the command watchdog (from the first
        command of the new test on, as for any source), false disarms it."""
        now_ns = self.get_clock().now().nanoseconds
        self._command_armed = bool(msg.data)
        if msg.data:
            self._command_ns, self._command_ended_ns = None, None
        else:
            self._command_ended_ns = now_ns

    def _on_reference(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.rejected['reference.non_finite'] += 1
            return
        if abs(msg.data) > self._config.torque_limit:
            self.rejected['reference.out_of_range'] += 1
            return
        self._xd = msg.data
        self._reference_ns = self.get_clock().now().nanoseconds

    # Loop ---------------------------------------------------------------------------------

    def _watchdog(self) -> None:
        """trigger: sample: a tick (0 V, then the sensor_timeout trip) when there is no
        sample or the newest valid one is older than sensor_timeout."""
        sample = self._sample
        if sample is None or (self.get_clock().now().nanoseconds - sample[0]) * 1e-9 > \
                self._config.sensor_timeout:
            self._tick()

    def _tick(self) -> None:
        try:
            u = self._control()
        except Exception as exc:  # noqa: BLE001 - the loop must outlive any core failure
            self.core_errors += 1
            self._trip('controller_fault', f'{type(exc).__name__}: {exc}')
            u = 0.0
            self._internals_now[-1] = u
        _pack_double(self._voltage_cdr, 4, u)  # after the 4-byte CDR header
        self._voltage_pub.publish(bytes(self._voltage_cdr))
        if self.ticks % self._values['internal_decimation'] == 0:
            self._internal_pack(self._internal_cdr, self._internal_at, *self._internals_now)
            self._internal_pub.publish(bytes(self._internal_cdr))

    def _control(self) -> float:
        """This tick's voltage (V); fills the aftc/internal message."""
        if self._pending is not None:
            self._controller = retune(self._controller, self._config, self._pending)
            self._config, self._pending = self._pending, None
            self._monitor.limits = self._config.loss_of_control
        cfg = self._config
        now_ns = self.get_clock().now().nanoseconds
        self.ticks += 1
        if self._window_start_ns is None:  # the loop-rate window opens at the first tick
            self._window_start_ns, self._window = now_ns, self._counts()
        # The loop itself was held up (the executor, the machine): the samples that came
        # meanwhile may still be queued behind this tick. This tick gives 0 V on a stale
        # sample but does not trip; the next one does if the sample is still stale.
        stalled = self._last_tick_ns is not None and (
            now_ns - self._last_tick_ns) * 1e-9 > 0.5 * cfg.sensor_timeout
        self._last_tick_ns = now_ns
        u, internals = self._checked_step(cfg, now_ns, stalled)
        if internals is None:  # not stepped: the core's last internals, with this u
            internals = self._internals()
            internals[-1] = u
        self._internals_now = internals
        return u

    def _checked_step(self, cfg: ControllerConfig, now_ns: int,
                      stalled: bool) -> tuple[float, list[float] | None]:
        """The core's voltage and internals (in INTERNAL_LABELS order) when every input
        can be trusted; else 0 V and None (and a trip when the cause is a fault)."""
        if self.trip is not None:
            self.tripped_ticks += 1
            return 0.0, None
        sample = self._sample
        if sample is None:
            self.waiting_ticks += 1
            return 0.0, None
        age = (now_ns - sample[0]) * 1e-9
        if age > cfg.sensor_timeout:
            self.stale_ticks += 1
            if stalled:
                return 0.0, None
            self._trip('sensor_timeout', f'newest valid els/joint_states sample {age:.6f} s old '
                       f'> sensor_timeout {cfg.sensor_timeout:g} s')
            return 0.0, None
        self.max_sample_age = max(self.max_sample_age, age)
        if self._n_ages < len(self._ages):  # a stamp ahead of the clock counts as 0 periods
            self._ages[self._n_ages] = age * cfg.rate_hz if age > 0.0 else 0.0
            self._n_ages += 1
        if abs(sample[1]) > cfg.torque_limit:
            self._trip('torque_limit', f'|Tl| = {abs(sample[1]):.3f} N·m > torque_limit '
                       f'{cfg.torque_limit:g} N·m')
            return 0.0, None
        if (self._command_armed and self._command_ns is not None
                and (now_ns - self._command_ns) * 1e-9 > cfg.command_timeout):
            age = (now_ns - self._command_ns) * 1e-9
            self._trip('command_timeout', f'actuator/command {age:.6f} s old > command_timeout '
                       f'{cfg.command_timeout:g} s')
            return 0.0, None
        theta_d = self._theta_d
        if cfg.reference_mode == 'gradient':
            xd = cfg.reference_gradient * theta_d
        elif (self._reference_ns is not None
              and (now_ns - self._reference_ns) * 1e-9 > cfg.reference_timeout):
            if self._command_armed:  # after an orderly end xd = 0 is the plan, not a fault
                self.reference_stale_ticks += 1
            xd = 0.0
        else:
            xd = self._xd
        u = self._controller.step(ControlInput(sample[1], sample[2], sample[3], theta_d, xd),
                                  self._dt)
        internals = self._internals()
        if not (-cfg.voltage_limit <= u <= cfg.voltage_limit) or not math.isfinite(sum(internals)):
            self.core_errors += 1
            self._trip('controller_fault', f'core output u = {u!r} V or an internal not finite '
                       f'or beyond ±voltage_limit')
            return 0.0, None
        # Not among the causes a reset checks: after a reset the law starts from rest.
        trip = self._monitor.step(u, sample[1] - xd, self._dt)
        if trip is not None:
            self._trip(*trip)
            return 0.0, None
        if abs(u) >= cfg.voltage_limit:
            self.saturated_ticks += 1
        return u, internals

    def _internals(self) -> list[float]:
        values = self._controller.internals()
        return [float(values[k]) for k in INTERNAL_LABELS]

    def _trip(self, cause: str, detail: str) -> None:
        """Latch 0 V with ``cause`` (the first cause is kept until ~/reset)."""
        if self.trip is None:
            self.trip = (cause, detail)
            self.trips += 1

    # Reset service ------------------------------------------------------------------------

    def _persisting_causes(self) -> list[str]:
        """What would trip again at once; an empty list means a reset may go ahead."""
        cfg, now_ns = self._config, self.get_clock().now().nanoseconds
        causes = []
        sample = self._sample
        if sample is None or (now_ns - sample[0]) * 1e-9 > cfg.sensor_timeout:
            causes.append(f'sensor_timeout: no valid els/joint_states sample newer than '
                          f'{cfg.sensor_timeout:g} s')
        elif abs(sample[1]) > cfg.torque_limit:
            causes.append(f'torque_limit: |Tl| = {abs(sample[1]):.3f} N·m > '
                          f'{cfg.torque_limit:g} N·m')
        if (self._command_armed and self._command_ns is not None
                and (now_ns - self._command_ns) * 1e-9 > cfg.command_timeout):
            if self.count_publishers(ACTUATOR_COMMAND) > 0:
                causes.append(f'command_timeout: actuator/command has a publisher but nothing '
                              f'newer than {cfg.command_timeout:g} s')
        return causes

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/reset: clear a trip and reset the controller state, unless the cause persists."""
        if self.lifecycle_state != 'active':
            response.success = False
            response.message = f'refused: node is {self.lifecycle_state}, not active'
            return response
        causes = self._persisting_causes()
        if causes:
            response.success = False
            response.message = 'refused, cause persists: ' + '; '.join(causes)
        else:
            was = self.trip
            self._restart()
            response.success = True
            response.message = ('reset; was tripped by ' + ': '.join(was) if was
                                else 'reset (was not tripped)')
        self.get_logger().info(f'~/reset: {response.message}')
        return response

    def _restart(self) -> None:
        """Controller state back to rest, trip cleared; a command watchdog whose source
        is gone (stale, no publisher) is disarmed until the next command."""
        self._controller.reset()
        self._monitor.reset()
        self.trip = None
        now_ns = self.get_clock().now().nanoseconds
        if (self._command_ns is not None
                and (now_ns - self._command_ns) * 1e-9 > self._config.command_timeout):
            self._command_ns = None

    # Slow timer: log and /diagnostics -----------------------------------------------------

    def _counts(self) -> tuple[int, ...]:
        return (self.ticks, self.stale_ticks, self.saturated_ticks, self.reference_stale_ticks,
                self.core_errors, self.trips, *self.rejected.values())

    def _report(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        counts = self._counts()
        active = self._tick_timer is not None
        span = 0.0
        if active and self._window_start_ns is not None:
            span = (now_ns - self._window_start_ns) * 1e-9
        d = [c - w for c, w in zip(counts, self._window)] if self._window else [0] * len(counts)
        self._window, self._window_start_ns = counts, (now_ns if active else None)
        rejected_now = {k: v for k, v in zip(REJECT_REASONS, d[6:]) if v}
        rate = d[0] / span if span > 0.0 else math.nan
        cfg = self._config
        ages = sorted(self._ages[:self._n_ages])
        self._n_ages = 0
        age_p99 = ages[min(len(ages) - 1, int(0.99 * len(ages)))] if ages else math.nan

        problems = []
        if rejected_now:
            problems.append('rejected inputs '
                            + ', '.join(f'{k} {v}' for k, v in rejected_now.items()))
        if d[2]:
            problems.append(f'saturated {d[2]} of {d[0]} ticks')
        if d[3]:
            problems.append(f'load/torque_reference stale: xd = 0 for {d[3]} ticks')
        if rate < LOOP_RATE_WARN * cfg.rate_hz:
            problems.append(f'loop rate {rate:.1f} Hz < {LOOP_RATE_WARN:g} · rate_hz')
        if age_p99 > cfg.gains['aftc'].loop_delay:
            problems.append(f'sample age p99 {age_p99:.2f} periods > aftc.loop_delay '
                            f'{cfg.gains["aftc"].loop_delay} the loop gains are designed for')
        if self.realtime_refused:
            problems.append('real-time settings not applied: ' + '; '.join(self.realtime_refused))
        if not active:
            level, message = DiagnosticStatus.OK, f'{self.lifecycle_state}: not publishing'
        elif self.trip is not None:
            level = DiagnosticStatus.ERROR
            message = f'TRIPPED at 0 V by {self.trip[0]}: {self.trip[1]}; call ~/reset'
        elif self._sample is None:
            level, message = DiagnosticStatus.WARN, 'waiting for els/joint_states (0 V)'
        elif problems:
            level, message = DiagnosticStatus.WARN, 'running'
        else:
            level, message = DiagnosticStatus.OK, 'running'
        if problems:
            message += '; ' + '; '.join(problems)
        if rejected_now or d[3] or self.trips != self._reported_trips:
            self.get_logger().warning(f'last {span:.2f} s: {message}')
        self._reported_trips = self.trips

        sample_age = (now_ns - self._sample[0]) * 1e-9 if self._sample else math.inf
        internals = self._controller.internals()
        values = {
            'state': self.lifecycle_state,
            'controller': cfg.controller,
            'trip_cause': self.trip[0] if self.trip else 'none',
            'trip_detail': self.trip[1] if self.trip else '',
            'trips': str(self.trips),
            'loop_rate_hz': f'{rate:.1f}' if span > 0.0 else 'n/a',
            'joint_states_age_s': f'{sample_age:.6f}',
            'max_joint_states_age_s': f'{self.max_sample_age:.6f}',
            'trigger': self._values['trigger'],
            'sample_age_count': str(len(ages)),
            'sample_age_p50_periods': f'{ages[len(ages) // 2]:.3f}' if ages else 'n/a',
            'sample_age_p99_periods': f'{age_p99:.3f}' if ages else 'n/a',
            'sample_age_max_periods': f'{ages[-1]:.3f}' if ages else 'n/a',
            'realtime': '; '.join(self.realtime_refused) or 'applied',
            'command_age_s': self._age(self._command_ns, now_ns),
            'command_watchdog': 'armed' if self._command_armed else 'disarmed (test ended)',
            'reference_age_s': self._age(self._reference_ns, now_ns),
            'ticks': str(self.ticks), 'waiting_ticks': str(self.waiting_ticks),
            'stale_ticks': str(self.stale_ticks), 'tripped_ticks': str(self.tripped_ticks),
            'saturated_ticks': str(self.saturated_ticks),
            'reference_stale_ticks': str(self.reference_stale_ticks),
            'core_errors': str(self.core_errors),
            **{f'rejected.{k}': str(v) for k, v in self.rejected.items()},
            'lambda1_hat': f'{internals["lambda1_hat"]:.6g}',
            'lambda2_hat': f'{internals["lambda2_hat"]:.6g}',
        }
        status = DiagnosticStatus(level=level, name=f'{self.get_name()}: torque loop',
                                  hardware_id='els', message=message,
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)
        self._gc.collect()  # realtime.gc manual: here, between ticks, never inside one

    @staticmethod
    def _age(stamp_ns: int | None, now_ns: int) -> str:
        return 'never' if stamp_ns is None else f'{(now_ns - stamp_ns) * 1e-9:.6f}'


def main(args: list[str] | None = None) -> int:
    """Entry point of ``aftc_controller``; exit code 1 on a bad startup parameter.

    SIGINT and SIGTERM stop the spin loop; the node then takes the shutdown transition
    (0 V once, if active) before the context shuts down.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    with StopSignals() as stop:
        try:
            node = ControllerNode()
        except (ParameterException, ParameterError) as exc:
            print(f'aftc_controller: bad parameter: {exc}', file=sys.stderr)
            rclpy.try_shutdown()
            return 1
        try:
            # ros2 lifecycle set ... shutdown: the process ends once finalized (0 V went
            # out in on_shutdown); spin a little longer so the answer reaches the caller.
            spin(node, stop, until=lambda: node.lifecycle_state == 'finalized')
            if node.lifecycle_state == 'finalized':
                deadline = time.monotonic() + FINALIZED_LINGER
                spin(node, stop, until=lambda: time.monotonic() > deadline)
        finally:
            if node.lifecycle_state in ('unconfigured', 'inactive', 'active'):
                node.trigger_shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
