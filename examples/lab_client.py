"""A lab program written against the ROS interface only (docs/interface.md; no ptss_aftc
import).

It plays the extra-torque command θd = 0.1 sin(8πt) rad with xd = 0 on
`actuator/command` and `load/torque_reference`, changes a gain of the running
controller through its parameter service, reads `els/joint_states` and the labelled
`aftc/internal`, and prints one JSON line: samples heard, the parameter round trip,
the last adaptive estimates and the RMS torque error.

    python examples/lab_client.py --duration 2 [--ros-args -p use_sim_time:=true]

With the simulator in lockstep (it owns /clock) run it with use_sim_time:=true: its
timer then ticks on simulated time and the simulator waits for its commands.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import rclpy
import rclpy.executors
import rclpy.utilities
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray


class LabClient(Node):
    def __init__(self) -> None:
        super().__init__('lab_client')
        sensor_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.cmd = self.create_publisher(Float64, 'actuator/command', 10)
        self.ref = self.create_publisher(Float64, 'load/torque_reference', 10)
        self.create_subscription(JointState, 'els/joint_states', self._on_sample, sensor_qos)
        self.create_subscription(Float64MultiArray, 'aftc/internal', self._on_internal, sensor_qos)
        self.torques: list[float] = []
        self.internal: dict[str, float] = {}
        self.start_ns: int | None = None
        self.create_timer(0.0005, self._tick)

    def _on_sample(self, msg: JointState) -> None:
        if msg.name == ['load_motor'] and msg.effort:
            self.torques.append(msg.effort[0])

    def _on_internal(self, msg: Float64MultiArray) -> None:
        labels = msg.layout.dim[0].label.split(',')
        self.internal = dict(zip(labels, msg.data))

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            self.start_ns = now
        t = (now - self.start_ns) * 1e-9
        self.cmd.publish(Float64(data=0.1 * math.sin(8 * math.pi * t)))
        self.ref.publish(Float64(data=0.0))

    def elapsed(self) -> float:
        return 0.0 if self.start_ns is None else (self.get_clock().now().nanoseconds - self.start_ns) * 1e-9


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    rclpy.init(args=argv)
    parser = argparse.ArgumentParser()
    parser.add_argument('--duration', type=float, default=2.0)
    parser.add_argument('--controller', default='/aftc_controller')
    opts = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    node = LabClient()
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)

    def spin_for(future=None, until=None, timeout=30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
            if future is not None and future.done():
                return future.result()
            if until is not None and until():
                return True
        raise TimeoutError('no answer from the controller or the simulator')

    try:
        client = AsyncParameterClient(node, opts.controller)
        if not client.wait_for_services(timeout_sec=20.0):
            print(json.dumps({'error': f'no parameter service at {opts.controller}'}))
            return 1
        accepted = spin_for(client.set_parameters([Parameter('aftc.k2', value=0.4)]))
        refused = spin_for(client.set_parameters([Parameter('aftc.k2', value=-1.0)]))
        read = spin_for(client.get_parameters(['aftc.k2'])).values[0]
        assert read.type == ParameterType.PARAMETER_DOUBLE
        spin_for(until=lambda: node.elapsed() >= opts.duration, timeout=120.0)
        tail = node.torques[len(node.torques) // 2:]
        rms = math.sqrt(sum(x * x for x in tail) / len(tail)) if tail else float('nan')
        print(json.dumps({
            'samples': len(node.torques),
            'k2_set': accepted.results[0].successful,
            'k2_read': read.double_value,
            'k2_refused_reason': refused.results[0].reason,
            'lambda1_hat': node.internal.get('lambda1_hat'),
            'lambda2_hat': node.internal.get('lambda2_hat'),
            'rms_torque_error': rms,
        }))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
