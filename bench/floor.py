"""The floor of the real-time benchmark: what rclpy alone costs at 2 kHz here.

A bare rclpy node with the controller's interface (the same subscriptions with the
same QoS, the same publishers and messages, a 2 Hz /diagnostics timer, the same
EventsExecutor ``spin_once`` loop, the same ``trigger`` choice) and a trivial law:
u = 0 V, and aftc/internal carries the sample's torque as x1 so the benchmark's
observer can tell which sample each tick used. The controller's CPU per tick and
period p99 are reported as ratios to this node's, measured in the same run
(``python -m bench.floor --ros-args -p trigger:=sample -p realtime.priority:=50``).
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.interface import (ACTUATOR_COMMAND, AFTC_INTERNAL, COMMAND_ACTIVE, ELS_JOINT_STATES,
                                 MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.params.spec import REALTIME_PARAMS, table
from ptss_aftc.ros import dds
from ptss_aftc.ros.params import declare_table
from ptss_aftc.ros.qos import INPUT_QOS, LATCHED_QOS, PUBLISHER_QOS
from ptss_aftc.ros.realtime import GcControl, RealtimeSettings, apply as apply_realtime
from ptss_aftc.ros.spinning import StopSignals, spin

IX1 = INTERNAL_LABELS.index('x1')
KP = 0.1  # V/(N·m): below the retuned PID's 0.15 with no integral, stable on the fixed shaft


class FloorNode(Node):
    """The controller's interface with u = 0 V (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('aftc_floor')
        trigger = self.declare_parameter('trigger', 'timer').value
        values = declare_table(self, table(REALTIME_PARAMS))
        self._tl = self._xd = 0.0
        self._voltage_pub = self.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        self._internal_pub = self.create_publisher(Float64MultiArray, AFTC_INTERNAL,
                                                   PUBLISHER_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)
        self._voltage = Float64()
        self._internal = Float64MultiArray()
        self._internal.layout.dim = [MultiArrayDimension(
            label=','.join(INTERNAL_LABELS), size=len(INTERNAL_LABELS),
            stride=len(INTERNAL_LABELS))]
        self._internal.data = [0.0] * len(INTERNAL_LABELS)
        self._sample_triggered = trigger == 'sample'
        self.create_subscription(JointState, ELS_JOINT_STATES, self._on_joint_states, INPUT_QOS)
        self.create_subscription(Float64, ACTUATOR_COMMAND, lambda m: None, INPUT_QOS)
        self.create_subscription(Float64, TORQUE_REFERENCE, self._on_reference, INPUT_QOS)
        self.create_subscription(Bool, COMMAND_ACTIVE, lambda m: None, LATCHED_QOS)
        if not self._sample_triggered:
            self.create_timer(5e-4, self._tick)
        self.create_timer(0.5, self._report)
        self.get_logger().info(f'floor, trigger {trigger}')
        self.refused = apply_realtime(RealtimeSettings.from_values(values))
        self._gc = GcControl(values['realtime.gc'])
        self._gc.start()

    def _on_joint_states(self, msg: JointState) -> None:
        self._tl = msg.effort[0]
        if self._sample_triggered:
            self._tick()

    def _on_reference(self, msg: Float64) -> None:
        self._xd = msg.data

    def _tick(self) -> None:
        self._internal.data[IX1] = self._tl
        self._voltage.data = max(-10.0, min(10.0, KP * (self._xd - self._tl)))
        self._voltage_pub.publish(self._voltage)
        self._internal_pub.publish(self._internal)

    def _report(self) -> None:
        self._diag_pub.publish(DiagnosticArray(status=[DiagnosticStatus(
            name='aftc_floor', message='; '.join(self.refused) or 'floor')]))
        self._gc.collect()


def main(args: list[str] | None = None) -> int:
    dds.apply()  # an entry point of a child process, as the nodes' run_node does
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    with StopSignals() as stop:
        node = FloorNode()
        try:
            spin(node, stop)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
