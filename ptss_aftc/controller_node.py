"""``aftc_controller``: the torque controller as a thin ROS node over the core.

Each timer tick (``rate_hz``, on the node clock, so ``use_sim_time`` works) takes the
newest els/joint_states sample, θd from actuator/command and xd from
load/torque_reference (or reference.gradient · θd), calls ``controller.step`` and
publishes els/motor_voltage (V) and aftc/internal. A sample older than
``sample_timeout`` by its header stamp, none at all, or one the core refuses (NaN)
gives 0 V and is counted; counts are logged and published on /diagnostics from a
2 Hz timer, never from the tick. Parameter updates are checked as a whole set and
swapped in at the start of the next tick (parameters.retune). See docs/interface.md.
"""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from .aftc import PRESETS
from .control_input import ControlInput, ControllerInputError
from .controllers import INTERNAL_LABELS
from .interface import (ACTUATOR_COMMAND, AFTC_INTERNAL, ELS_JOINT_STATES, LOAD_MOTOR_JOINT,
                        MOTOR_VOLTAGE, PUBLISHER_QOS, SUBSCRIBER_QOS, TORQUE_REFERENCE)
from .parameters import (CONTROLLER_PARAMS, ControllerConfig, ParameterError, preset_values,
                         retune)
from .ros_params import declare_table
from .spinning import spin

DIAGNOSTICS_PERIOD = 0.5  # s, node clock


class ControllerNode(Node):
    """The controller node; ``**kwargs`` go to rclpy's Node (e.g. parameter_overrides).

    Raises (at construction):
        rclpy.exceptions.ParameterException, ParameterError: a bad startup parameter.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('aftc_controller', **kwargs)
        preset_spec = {'aftc.preset': CONTROLLER_PARAMS['aftc.preset']}
        preset = declare_table(self, preset_spec)['aftc.preset']
        rest = {k: s for k, s in CONTROLLER_PARAMS.items() if k != 'aftc.preset'}
        self._values = {'aftc.preset': preset,
                        **declare_table(self, rest, preset_values(preset))}
        self._config = ControllerConfig.from_values(self._values)
        self._controller = self._config.build()
        self._pending: ControllerConfig | None = None
        self.add_pre_set_parameters_callback(self._load_preset)
        self.add_on_set_parameters_callback(self._check_update)

        self._dt = 1.0 / self._config.rate_hz
        self._sample: tuple[int, float, float, float] | None = None  # stamp ns, Tl, θm, ωm
        self._theta_d = 0.0
        self._xd = 0.0
        self._command_ns: int | None = None
        self._reference_ns: int | None = None
        self.ticks = 0
        self.stale_ticks = 0
        self.rejected_ticks = 0
        self.saturated_ticks = 0
        self.bad_messages = 0
        self.max_sample_age = 0.0
        self._window = (0, 0, 0, 0, 0)
        self._window_start_ns: int | None = None

        self._voltage_pub = self.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        self._internal_pub = self.create_publisher(Float64MultiArray, AFTC_INTERNAL, PUBLISHER_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)
        self.create_subscription(JointState, ELS_JOINT_STATES, self._on_joint_states, SUBSCRIBER_QOS)
        self.create_subscription(Float64, ACTUATOR_COMMAND, self._on_command, SUBSCRIBER_QOS)
        self.create_subscription(Float64, TORQUE_REFERENCE, self._on_reference, SUBSCRIBER_QOS)
        self._voltage = Float64()
        self._internal = Float64MultiArray()
        self._internal.layout.dim = [MultiArrayDimension(
            label=','.join(INTERNAL_LABELS), size=len(INTERNAL_LABELS), stride=len(INTERNAL_LABELS))]
        self.create_timer(self._dt, self._tick)
        self.create_timer(DIAGNOSTICS_PERIOD, self._report)

    # Parameters ---------------------------------------------------------------------------

    def _load_preset(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set: setting aftc.preset also sets every aftc gain not in the same call."""
        names = {p.name for p in params}
        preset = next((p.value for p in params if p.name == 'aftc.preset'), None)
        if preset not in PRESETS:
            return params  # nothing to load; the check rejects an unknown preset
        extra = [Parameter(n, value=v) for n, v in preset_values(preset).items() if n not in names]
        return params + extra

    def _check_update(self, params: list[Parameter]) -> SetParametersResult:
        """On-set: check every value and the resulting whole set; keep it for the next tick."""
        proposed = dict(self._values)
        try:
            for p in params:
                if p.name in CONTROLLER_PARAMS:
                    proposed[p.name] = CONTROLLER_PARAMS[p.name].check(p.value)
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

    # Inputs -------------------------------------------------------------------------------

    def _on_joint_states(self, msg: JointState) -> None:
        try:
            i = msg.name.index(LOAD_MOTOR_JOINT) if msg.name else 0
            self._sample = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                            msg.effort[i], msg.position[i], msg.velocity[i])
        except (ValueError, IndexError):
            self.bad_messages += 1

    def _on_command(self, msg: Float64) -> None:
        self._theta_d = msg.data
        self._command_ns = self.get_clock().now().nanoseconds

    def _on_reference(self, msg: Float64) -> None:
        self._xd = msg.data
        self._reference_ns = self.get_clock().now().nanoseconds

    # Loop ---------------------------------------------------------------------------------

    def _tick(self) -> None:
        if self._pending is not None:
            self._controller = retune(self._controller, self._config, self._pending)
            self._config, self._pending = self._pending, None
        cfg = self._config
        now_ns = self.get_clock().now().nanoseconds
        self.ticks += 1
        if self._window_start_ns is None:  # the loop-rate window opens at the first tick
            self._window_start_ns, self._window = now_ns, (1, 0, 0, 0, 0)
        sample = self._sample
        u = 0.0
        age = math.inf if sample is None else (now_ns - sample[0]) * 1e-9
        if abs(age) > cfg.sample_timeout:
            self.stale_ticks += 1
        else:
            self.max_sample_age = max(self.max_sample_age, age)
            theta_d = self._theta_d
            xd = cfg.reference_gradient * theta_d if cfg.reference_mode == 'gradient' else self._xd
            try:
                u = self._controller.step(
                    ControlInput(sample[1], sample[2], sample[3], theta_d, xd), self._dt)
            except ControllerInputError:
                self.rejected_ticks += 1
                u = 0.0
            if abs(u) >= cfg.voltage_limit:
                self.saturated_ticks += 1
        self._voltage.data = u
        self._voltage_pub.publish(self._voltage)
        internals = self._controller.internals()
        self._internal.data = [float(internals[k]) for k in INTERNAL_LABELS]
        self._internal_pub.publish(self._internal)

    # Slow timer: log and /diagnostics -----------------------------------------------------

    def _report(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        counts = (self.ticks, self.stale_ticks, self.rejected_ticks, self.saturated_ticks,
                  self.bad_messages)
        d = [c - w for c, w in zip(counts, self._window)]
        span = (now_ns - self._window_start_ns) * 1e-9 if self._window_start_ns is not None else 0.0
        self._window, self._window_start_ns = counts, now_ns
        if d[1] or d[2] or d[4]:
            self.get_logger().warning(
                f'last {span:.2f} s: {d[1]} ticks without a fresh sample (0 V), {d[2]} '
                f'samples refused by the controller (0 V), {d[4]} malformed joint_states')
        sample_age = ((now_ns - self._sample[0]) * 1e-9 if self._sample else math.inf)
        level, state = DiagnosticStatus.OK, 'running'
        if self._sample is None:
            level, state = DiagnosticStatus.WARN, 'waiting for els/joint_states'
        elif d[1] or d[2]:
            level, state = DiagnosticStatus.WARN, 'stale or refused samples'
        internals = self._controller.internals()
        values = {
            'controller': self._config.controller,
            'loop_rate_hz': f'{d[0] / span:.1f}' if span > 0.0 else 'n/a',
            'joint_states_age_s': f'{sample_age:.6f}',
            'command_age_s': self._age(self._command_ns, now_ns),
            'reference_age_s': self._age(self._reference_ns, now_ns),
            'ticks': str(self.ticks), 'stale_ticks': str(self.stale_ticks),
            'refused_samples': str(self.rejected_ticks),
            'saturated_ticks': str(self.saturated_ticks),
            'lambda1_hat': f'{internals["lambda1_hat"]:.6g}',
            'lambda2_hat': f'{internals["lambda2_hat"]:.6g}',
        }
        status = DiagnosticStatus(level=level, name=f'{self.get_name()}: torque loop',
                                  hardware_id='els', message=state,
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    @staticmethod
    def _age(stamp_ns: int | None, now_ns: int) -> str:
        return 'never' if stamp_ns is None else f'{(now_ns - stamp_ns) * 1e-9:.6f}'


def main(args: list[str] | None = None) -> int:
    """Entry point of ``aftc_controller``; exit code 1 on a bad startup parameter."""
    rclpy.init(args=args)
    try:
        node = ControllerNode()
    except (ParameterException, ParameterError) as exc:
        print(f'aftc_controller: bad parameter: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    try:
        spin(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
