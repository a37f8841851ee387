"""Timing behaviour of the controller node on real rclpy nodes: no valid sample masked
by a bad one, its own sample-age figures on /diagnostics, sample-triggered control.

Rig tests run on a test-owned /clock (fake_rig.Rig); the real-time ones run the
controller as a process, as its entry point runs it, fed from this process.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from fake_rig import (T_NS, Probe, Rig, controller_process, feed, sample,
                      stamp)
from node_procs import stop
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.interface import ELS_JOINT_STATES, MOTOR_VOLTAGE
from ptss_aftc.params.controller_params import ControllerConfig

pytestmark = pytest.mark.ros


def _diag_values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_a_valid_sample_followed_at_once_by_a_bad_one_is_the_one_the_tick_uses():
    r = Rig()
    try:
        used = 0
        for _ in range(100):
            r.k += 1
            r.joint_pub.publish(sample(r.now_ns, 10.0))                         # valid
            r.joint_pub.publish(sample(r.now_ns, 10.0, velocity=[-math.inf]))  # bad, same wake-up
            r.tick_at(r.now_ns)
            used += r.sup.sample is not None and r.sup.sample[0] == r.now_ns
        assert used == 100
        assert r.sup.rejected['joint_states.non_finite'] == 100
        assert r.sup.trip is None and r.sup.waiting_ticks == 0
    finally:
        r.close()


def _feed_controller(params: list[str], seconds: float, bad_after_each: bool):
    """Run a real-time controller process fed a valid sample (Tl = 0, at rest) every
    millisecond, each followed at once by one with -Inf velocity when ``bad_after_each``;
    returns (voltages received, /diagnostics statuses, process output)."""
    proc = controller_process(*params)
    try:
        with Probe('bad_feeder') as probe:
            volts = probe.record(MOTOR_VOLTAGE)
            diags = probe.record('/diagnostics', DiagnosticArray)
            assert probe.spin_until(lambda: probe.node.count_subscribers(ELS_JOINT_STATES) >= 1
                                    and probe.node.count_publishers(MOTOR_VOLTAGE) >= 1,
                                    30.0), proc.poll()
            feed(probe, 0.001, bad_after_each=bad_after_each)
            probe.spin_until(lambda: False, seconds)
    finally:
        stop([proc])
    return volts, diags, proc.stdout.read()


@pytest.mark.realtime
def test_interleaved_inf_velocity_samples_in_real_time_never_trip_sensor_timeout():
    # sensor_timeout 50 ms: what is tested is masking (with it every valid sample was
    # lost, and the trip came within 50 ms), not this shared machine's stalls.
    volts, diags, out = _feed_controller(['-p', 'sensor_timeout:=0.05'], 4.0, True)
    running = [d for d in diags if _diag_values(d).get('state') == 'active']
    assert len(running) >= 4, out
    assert all(_diag_values(d)['trip_cause'] == 'none' for d in running), \
        [d.message for d in running if _diag_values(d)['trip_cause'] != 'none']
    last = _diag_values(running[-1])
    assert int(last['rejected.joint_states.non_finite']) > 1000
    assert int(last['waiting_ticks']) < int(last['ticks']) // 2
    assert len(volts) > 2000 and all(math.isfinite(u) for u in volts)


def _publish_and_wait(r: Rig, msg, until) -> None:
    r.joint_pub.publish(msg)
    assert r.spin_until(until)


def _clock_step(r: Rig, sample_age_periods: int) -> None:
    """One period on the rig's /clock with a sample ``sample_age_periods`` old at the tick."""
    r.k += 1
    ns = r.now_ns - sample_age_periods * T_NS
    _publish_and_wait(r, sample(ns, 10.0),
                      lambda: r.sup.sample is not None and r.sup.sample[0] == ns)
    r.tick_at(r.now_ns)


def test_diagnostics_give_the_sample_age_in_periods_and_warn_above_loop_delay():
    r = Rig({'aftc.loop_delay': 3})  # on sim time auto would be 0: the ages warn from 0
    try:
        assert r.sup.core.loop_delay == 3
        r.k = 10  # stamps 2 and 5 periods back stay positive
        while not r.diagnostics and r.k < 1100:  # 2 Hz of node time: 1000 steps
            _clock_step(r, 2)
        first = r.diagnostics[-1]
        v = _diag_values(first)
        assert first.level == DiagnosticStatus.OK, first.message  # OK: 2 periods <= loop_delay 3
        assert (v['sample_age_p50_periods'], v['sample_age_p99_periods'],
                v['sample_age_max_periods']) == ('2.000', '2.000', '2.000')
        assert 900 <= int(v['sample_age_count']) <= 1001
        seen = len(r.diagnostics)
        r.k += 3  # 5 periods old from now on, and no stamp goes backwards
        while len(r.diagnostics) == seen and r.k < 2200:
            _clock_step(r, 5)
        second = r.diagnostics[-1]
        v = _diag_values(second)
        assert second.level == DiagnosticStatus.WARN, second.message
        assert 'sample age p99 5.00 periods > aftc.loop_delay 3' in second.message
        assert v['sample_age_p99_periods'] == '5.000' and v['trip_cause'] == 'none'
    finally:
        r.close()


def test_trigger_sample_publishes_the_laws_voltage_in_the_sample_callback():
    r = Rig({'trigger': 'sample'})
    try:
        core = ControllerConfig.from_values({}).build()
        for k in range(1, 201):  # /clock only keeps the stamps from being ahead of it
            r.clock_pub.publish(Clock(clock=stamp(k * 500_000)))
            assert r.spin_until(lambda: r.ctl.get_clock().now().nanoseconds == k * 500_000)
            n = len(r.volts)
            torque = 10.0 + 0.01 * k
            _publish_and_wait(r, sample(k * 500_000, torque), lambda: len(r.volts) > n)
            assert len(r.volts) == n + 1
            assert r.volts[-1] == core.step(ControlInput(torque, 0.0, 0.0, 0.0, 0.0), 5e-4)
            if k % 20 == 0:  # a bad sample gives no tick
                r.joint_pub.publish(sample((k + 1) * 500_000, 1.0, velocity=[math.inf]))
                r.spin_until(lambda: False, 0.02)
                assert len(r.volts) == n + 1
        assert r.sup.trip is None and r.sup.ticks == 200
    finally:
        r.close()


@pytest.mark.realtime
def test_trigger_sample_trips_a_silent_sensor_within_sensor_timeout_and_a_half():
    r = Rig({'trigger': 'sample'})
    try:
        for k in range(1, 11):
            r.k = k
            r.clock_pub.publish(Clock(clock=stamp(r.now_ns)))
            n = len(r.volts)
            _publish_and_wait(r, sample(r.now_ns, 10.0), lambda: len(r.volts) > n)
        last_sample = r.k
        while r.sup.trip is None and r.k < last_sample + 40:
            r.k += 1
            r.clock_pub.publish(Clock(clock=stamp(r.now_ns)))
            r.spin_until(lambda: False, 0.005)
        assert r.sup.trip is not None and r.sup.trip[0] == 'sensor_timeout'
        assert (r.k - last_sample) * 5e-4 <= 1.5 * 0.005 + 1e-3  # timeout, watchdog, a period
        assert r.volts[-1] == 0.0
    finally:
        r.close()


def test_trigger_is_refused_while_active_and_taken_at_the_next_activation():
    r = Rig()
    try:
        (res,) = r.set_parameters([Parameter('trigger', value='sample')])
        assert not res.successful and 'trigger' in res.reason and 'active' in res.reason
        assert r.transition(Transition.TRANSITION_DEACTIVATE)
        (res,) = r.set_parameters([Parameter('trigger', value='sample')])
        assert res.successful, res.reason
        assert r.transition(Transition.TRANSITION_ACTIVATE)
        r.wait_inputs_matched()
        n = len(r.volts)
        _publish_and_wait(r, sample(500_000, 10.0), lambda: len(r.volts) > n)
        (res,) = r.set_parameters([Parameter('trigger', value='bogus')])
        assert not res.successful
    finally:
        r.close()
