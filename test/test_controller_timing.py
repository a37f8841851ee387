"""Timing behaviour of the controller node on real rclpy nodes: no valid sample masked
by a bad one, its own sample-age figures on /diagnostics, sample-triggered control.

Rig tests run on a test-owned /clock (test_faults.Rig); the real-time ones run the
controller as a process, as its entry point runs it, fed from this process.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from node_procs import ROOT, clean_env, stop  # noqa: E402
from ptss_aftc.interface import ELS_JOINT_STATES, MOTOR_VOLTAGE, PUBLISHER_QOS  # noqa: E402
from test_faults import Rig, _close, _sample, _stamp  # noqa: E402


def _diag_values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_a_valid_sample_followed_at_once_by_a_bad_one_is_the_one_the_tick_uses():
    r = Rig()
    try:
        used = 0
        for _ in range(100):
            r.k += 1
            r.joint_pub.publish(_sample(r.now_ns, 10.0))               # valid
            r.joint_pub.publish(_sample(r.now_ns, 10.0, velocity=[-math.inf]))  # bad, same wake-up
            n = len(r.volts)
            r.clock_pub.publish(Clock(clock=_stamp(r.now_ns)))
            assert r.spin_until(lambda: len(r.volts) > n)
            used += r.ctl._sample is not None and r.ctl._sample[0] == r.now_ns
        assert used == 100
        assert r.ctl.rejected['joint_states.non_finite'] == 100
        assert r.ctl.trip is None and r.ctl.waiting_ticks == 0
    finally:
        r.close()


def _feed_controller(params: list[str], seconds: float, bad_after_each: bool):
    """Run a real-time controller process fed a valid sample (Tl = 0, at rest) every
    millisecond, each followed at once by one with -Inf velocity when ``bad_after_each``;
    returns (voltages received, /diagnostics statuses, process output)."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ptss_aftc.controller_node', '--ros-args', *params],
        env=clean_env(), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    executor = EventsExecutor(context=ctx)
    try:
        node = Node('bad_feeder', context=ctx)
        volts: list[float] = []
        diags = []
        node.create_subscription(Float64, MOTOR_VOLTAGE, lambda m: volts.append(m.data),
                                 PUBLISHER_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: diags.extend(m.status), PUBLISHER_QOS)
        joint = node.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)

        def feed():
            ns = node.get_clock().now().nanoseconds
            joint.publish(_sample(ns, 0.0))
            if bad_after_each:
                joint.publish(_sample(ns, 0.0, velocity=[-math.inf]))

        executor.add_node(node)

        def spin_for(done, timeout):
            deadline = time.monotonic() + timeout
            while not done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
            return done()

        assert spin_for(lambda: joint.get_subscription_count() >= 1
                        and node.count_publishers(MOTOR_VOLTAGE) >= 1, 30.0), proc.poll()
        node.create_timer(0.001, feed)
        spin_for(lambda: False, seconds)
        return volts, diags, proc
    finally:
        _close(ctx, executor)
        stop([proc])


def test_interleaved_inf_velocity_samples_in_real_time_never_trip_sensor_timeout():
    # sensor_timeout 50 ms: what is tested is masking (with it every valid sample was
    # lost, and the trip came within 50 ms), not this shared machine's stalls.
    volts, diags, proc = _feed_controller(['-p', 'sensor_timeout:=0.05'], 4.0, True)
    out = proc.stdout.read()
    running = [d for d in diags if _diag_values(d).get('state') == 'active']
    assert len(running) >= 4, out
    assert all(_diag_values(d)['trip_cause'] == 'none' for d in running), \
        [d.message for d in running if _diag_values(d)['trip_cause'] != 'none']
    last = _diag_values(running[-1])
    assert int(last['rejected.joint_states.non_finite']) > 1000
    assert int(last['waiting_ticks']) < int(last['ticks']) // 2
    assert len(volts) > 2000 and all(math.isfinite(u) for u in volts)
