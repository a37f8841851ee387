"""Fault tests of the controller node (and the simulator's voltage input), launch-free.

Most tests run the controller on a /clock owned by the test (fake_rig.Rig), which
also plays the rig driver, so node time is exact and latencies are asserted in
control periods, not wall time. Each trip condition on its own, without DDS:
test_supervisor.py; here they are checked end to end, through messages.
"""
from __future__ import annotations

import math
import os
import signal

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import serialize_message
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from fake_rig import (T, T_NS, Probe, Rig, controller_process, feed, sample)
from node_procs import stop
from ptss_aftc.control.loss_of_control import LossOfControlLimits, first_trip
from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.control.registry import make_controller
from ptss_aftc.interface import ACTUATOR_COMMAND, CLOCK, COMMAND_ACTIVE, MOTOR_VOLTAGE
from ptss_aftc.loading.scenarios import get_scenario
from ptss_aftc.ros.controller_node import ControllerNode
from ptss_aftc.ros.qos import LATCHED_QOS, PUBLISHER_QOS
from ptss_sim.batch import simulate
from ptss_sim.ros.graph import LockstepGraph
from ptss_sim.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

LIMIT = 10.0  # V, the default voltage_limit
SENSOR_TIMEOUT = 0.005  # s, the default


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def _ok(u: float | None) -> bool:
    return u is not None and math.isfinite(u) and abs(u) <= LIMIT


# Bad messages: (reason counted, topic, message maker(now_ns)).
BAD = {
    'nan_torque': ('joint_states.non_finite', 'joint', lambda ns: sample(ns, math.nan)),
    'inf_position': ('joint_states.non_finite', 'joint',
                     lambda ns: sample(ns, position=[math.inf])),
    'neg_inf_velocity': ('joint_states.non_finite', 'joint',
                         lambda ns: sample(ns, velocity=[-math.inf])),
    'missing_effort': ('joint_states.array_length', 'joint', lambda ns: sample(ns, effort=[])),
    'long_position': ('joint_states.array_length', 'joint',
                      lambda ns: sample(ns, 99.0, position=[0.0, 0.0])),
    'wrong_joint': ('joint_states.wrong_joint', 'joint',
                    lambda ns: sample(ns, 99.0, name=['actuator'])),
    'no_name': ('joint_states.wrong_joint', 'joint', lambda ns: sample(ns, 99.0, name=[])),
    'stamp_backwards': ('joint_states.stamp_backwards', 'joint',
                        lambda ns: sample(ns - 2 * T_NS, 99.0)),
    'stamp_future': ('joint_states.stamp_future', 'joint',
                     lambda ns: sample(ns + 1_000_000_000, 99.0)),
    # Bytes that are not the topic's type (a raw publisher's bug): ros/cdr.py refuses them.
    'truncated_sample': ('joint_states.malformed', 'joint',
                         lambda ns: serialize_message(sample(ns, 99.0))[:40]),
    'short_command': ('command.malformed', 'command', lambda ns: b'\x00\x01\x00\x00\x01'),
    'short_reference': ('reference.malformed', 'reference',
                        lambda ns: serialize_message(Float64(data=1.0))[:8]),
    'nan_command': ('command.non_finite', 'command', lambda ns: Float64(data=math.nan)),
    'inf_reference': ('reference.non_finite', 'reference', lambda ns: Float64(data=math.inf)),
    'huge_reference': ('reference.out_of_range', 'reference', lambda ns: Float64(data=1e4)),
}


def _bad(rig: Rig, kind: str):
    reason, topic, make = BAD[kind]
    pub = {'joint': rig.joint_pub, 'command': rig.command_pub,
           'reference': rig.reference_pub}[topic]
    return reason, (pub, make(rig.now_ns + T_NS))


@pytest.mark.parametrize('kind', sorted(BAD))
def test_bad_message_is_rejected_counted_and_never_reaches_the_law(rig, kind):
    for _ in range(5):
        assert _ok(rig.step(10.0, command=0.01, reference=20.0))
    reason, bad = _bad(rig, kind)
    u = rig.step(10.0, bad=[bad])  # the bad message comes after the good sample
    assert _ok(u)
    assert rig.sup.rejected[reason] == 1
    assert sum(rig.sup.rejected.values()) == 1
    internals = rig.sup.core.internals()
    assert internals['x1'] == 10.0 and internals['xd'] == 20.0  # the law saw the good input
    assert rig.sup.theta_d == 0.01
    assert rig.sup.trip is None
    assert all(_ok(rig.step(10.0)) for _ in range(3))


def test_diagnostics_name_each_rejection_reason_and_say_warn(rig):
    rig.step(10.0, reference=20.0)  # the report window opens at the first tick
    for kind in sorted(BAD):
        rig.step(10.0, bad=[_bad(rig, kind)[1]], reference=20.0)
    while not rig.diagnostics and rig.k < 1100:  # 2 Hz of node time: 1000 steps
        rig.step(10.0, reference=20.0)
    status = rig.diagnostics[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.WARN, status.message
    for reason, _, _ in BAD.values():
        assert reason in status.message
        expected = sum(1 for r, _, _ in BAD.values() if r == reason)
        assert values[f'rejected.{reason}'] == str(expected)
    assert values['trip_cause'] == 'none'


def test_sensor_silence_gives_0_V_within_timeout_plus_one_period_then_latches(rig):
    for _ in range(50):
        assert _ok(rig.step(10.0, reference=20.0))
    assert rig.volts[-1] != 0.0
    last = rig.now_ns
    silent = []
    while rig.sup.trip is None and rig.k < 200:
        silent.append((rig.now_ns + T_NS - last, rig.step(None, reference=20.0)))
    latency = silent[-1][0] * 1e-9
    assert rig.sup.trip[0] == 'sensor_timeout'
    assert latency <= SENSOR_TIMEOUT + T + 1e-12
    assert silent[-1][1] == 0.0 and all(_ok(u) for _, u in silent)
    print(f'sensor silence: 0 V and trip {latency * 1e3:.2f} ms after the last sample '
          f'(sensor_timeout {SENSOR_TIMEOUT * 1e3:g} ms + one period {T * 1e3:g} ms)')
    refused = rig.reset()
    assert not refused.success and 'sensor_timeout' in refused.message
    # Samples come back: still latched at 0 V until ~/reset.
    assert all(rig.step(10.0, reference=20.0) == 0.0 for _ in range(20))
    # The adaptive state (λ̂, T̂c, Ĵm, B̂m, κ̂) moved while tracking; the reset restarts it.
    names = ('lambda1_hat', 'lambda2_hat', 'Tc_hat', 'Jm_hat', 'Bm_hat', 'kappa_hat')
    before = [getattr(rig.sup.core.state, n) for n in names]
    ok = rig.reset()
    assert ok.success and 'sensor_timeout' in ok.message
    g, m = rig.sup.config.gains['aftc'], rig.sup.config.model
    rest = [g.lambda10, g.lambda20, 0.0, m.Jm, m.Bm, 1.0]
    assert [getattr(rig.sup.core.state, n) for n in names] == rest != before
    assert all(_ok(rig.step(10.0, reference=20.0)) for _ in range(5))
    assert rig.volts[-1] != 0.0


def test_torque_above_limit_trips_and_latches_until_reset(rig):
    for _ in range(10):
        rig.step(10.0, reference=20.0)
    assert rig.step(260.0, reference=20.0) == 0.0
    assert rig.sup.trip[0] == 'torque_limit'
    assert not rig.reset().success  # the newest sample is still above the limit
    assert all(rig.step(10.0, reference=20.0) == 0.0 for _ in range(20))  # latched
    assert rig.reset().success
    assert rig.step(10.0, reference=20.0) != 0.0


def test_torque_driven_beyond_the_limit_by_the_simulator_trips_and_latches():
    # A 1000 N·m disturbance torque (simulator parameter) on the fixed shaft: more than
    # the motor can counter at 10 V (377 N·m), so |Tl| runs past torque_limit.
    scenario = get_scenario('static_1hz')
    with LockstepGraph(scenario, {}, {'plant.disturbance': 1000.0},
                       domain_id=int(os.environ['ROS_DOMAIN_ID'])) as graph:
        graph.start()
        graph.run(200)
        sup = graph.controller.supervisor
        assert sup.trip is not None and sup.trip[0] == 'torque_limit', sup.trip
        u = np.asarray(graph.recorder.internals)[:, -1]
        trip_tick = sup.ticks - sup.tripped_ticks - 1
        assert np.all(np.abs(u) <= LIMIT) and np.any(u[:trip_tick] != 0.0)
        assert np.all(u[trip_tick:] == 0.0)  # latched at 0 V from the trip on
        client = graph.add_node(Node('resetter', context=graph.context)).create_client(
            Trigger, '/aftc_controller/reset')
        assert graph.spin_until(client.service_is_ready, 5.0)
        future = client.call_async(Trigger.Request())
        assert graph.spin_until(future.done, 5.0)
        assert not future.result().success and 'torque_limit' in future.result().message


E1 = INTERNAL_LABELS.index('e1')
LOSS = LossOfControlLimits()  # the defaults of the loss_of_control.* parameters


def _at_limit(u: np.ndarray) -> np.ndarray:
    return np.abs(u) >= 0.999 * LIMIT


@pytest.mark.parametrize('name', ['static_1hz', 'static_6hz', 'extra_torque', 'gradient'])
def test_loss_of_control_defaults_never_trip_the_default_aftc_in_the_papers_experiments(name):
    # Whole 10 s runs. The margins (test_loss_of_control.py): these loops never reach the
    # voltage limit, and their largest |e1| is under half of error_limit.
    scenario = get_scenario(name)
    with LockstepGraph(scenario, {}, {}, domain_id=int(os.environ['ROS_DOMAIN_ID'])) as graph:
        graph.start()
        ticks = int(round(scenario.duration / graph.period))
        graph.run(ticks)
        sup = graph.controller.supervisor
        assert sup.trip is None, sup.trip
        assert sup.ticks >= ticks and sup.tripped_ticks == 0 and sup.stale_ticks == 0
        data = np.asarray(graph.recorder.internals[:ticks])
        assert not np.any(_at_limit(data[:, -1]))
        assert np.max(np.abs(data[:, E1])) < 0.5 * LOSS.error_limit
        print(f'{name}: {ticks} ticks, no trip; max |u| {np.max(np.abs(data[:, -1])):.2f} V, '
              f'max |e1| {np.max(np.abs(data[:, E1])):.2f} N·m')


def test_saturated_limit_cycle_trips_loss_of_control_within_a_tenth_of_a_second():
    """PID (retuned) on a rig with 1 ms of sample-to-voltage latency (simulator
    plant.voltage_delay = 2): the loop goes into a ±10 V limit cycle with |e1| near
    100 N·m, below torque_limit, so no other trip sees it."""
    scenario = get_scenario('extra_torque').with_duration(1.0)
    with LockstepGraph(scenario, {'controller': 'pid'}, {'plant.voltage_delay': 2},
                       domain_id=int(os.environ['ROS_DOMAIN_ID'])) as graph:
        probe = graph.add_node(Node('voltage_probe', context=graph.context))
        volts: list[float] = []
        probe.create_subscription(Float64, MOTOR_VOLTAGE, lambda m: volts.append(m.data),
                                  PUBLISHER_QOS)
        graph.start()
        graph.run(800)
        assert graph.spin_until(lambda: len(volts) >= 800, 5.0)
        sup = graph.controller.supervisor
        assert sup.trip is not None and sup.trip[0] == 'loss_of_control', sup.trip
        u = np.asarray(volts[:800])
        e1 = np.asarray(graph.recorder.internals[:800])[:, E1]
        k = sup.ticks - sup.tripped_ticks - 1  # the tick that tripped
        onset = int(np.flatnonzero(_at_limit(u))[0])
        assert 0.0 < (k - onset) * T <= 0.1, (onset, k)
        assert np.max(np.abs(e1[onset:k])) > LOSS.error_limit  # a large error, not a burst
        assert np.max(np.abs(e1)) < sup.config.torque_limit    # invisible to torque_limit
        assert np.all(u[k:] == 0.0) and np.count_nonzero(u[:k]) > 0.9 * k
        # The batch runner with the same latency, replayed through the same monitor,
        # trips on the same tick (the graph and the batch loop agree to a torque LSB).
        r = simulate(make_controller('pid'), scenario, delay_samples=2)
        batch_k, _ = first_trip(LOSS, r.internals['u'], r.error, T)
        assert abs(k - batch_k) <= 1, (k, batch_k)
        print(f'limit cycle from {onset * T:.4f} s, loss_of_control at {k * T:.4f} s '
              f'({(k - onset) * T * 1e3:.1f} ms later; batch tick {batch_k}): {sup.trip[1]}')


def test_paper_preset_trips_loss_of_control_on_diagnostics_and_reset_restarts_from_rest():
    # The printed gains saturate the card from the first ticks (docs/deviations.md): a
    # real loss of control, so the node stops it. A reset is not refused (the cause
    # does not persist at rest); the law restarts from rest and trips again.
    scenario = get_scenario('static_1hz')
    with LockstepGraph(scenario, {'aftc.preset': 'paper'}, {},
                       domain_id=int(os.environ['ROS_DOMAIN_ID'])) as graph:
        probe = graph.add_node(Node('diagnostics_probe', context=graph.context))
        statuses: list[DiagnosticStatus] = []
        probe.create_subscription(DiagnosticArray, '/diagnostics',
                                  lambda m: statuses.extend(m.status), PUBLISHER_QOS)
        reset = probe.create_client(Trigger, '/aftc_controller/reset')
        assert graph.spin_until(reset.service_is_ready, 5.0)
        graph.start()
        graph.run(1100)  # past the first /diagnostics (2 Hz of node time)
        sup = graph.controller.supervisor
        assert sup.trip is not None and sup.trip[0] == 'loss_of_control', sup.trip
        u = np.asarray(graph.recorder.internals)[:, -1]
        k = sup.ticks - sup.tripped_ticks - 1
        onset = int(np.flatnonzero(_at_limit(u))[0])
        assert 0.0 < (k - onset) * T <= 0.1 and np.all(u[k:] == 0.0)
        assert graph.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR
                                            for s in statuses), 5.0)
        error = next(s for s in statuses if s.level == DiagnosticStatus.ERROR)
        values = {kv.key: kv.value for kv in error.values}
        assert 'loss_of_control' in error.message
        assert values['trip_cause'] == 'loss_of_control'
        assert 'saturation_time' in values['trip_detail']

        future = reset.call_async(Trigger.Request())
        assert graph.spin_until(future.done, 5.0)
        answer = future.result()
        assert answer.success and 'loss_of_control' in answer.message, answer.message
        assert sup.trip is None
        start = len(graph.recorder.internals)
        graph.run(600)
        assert sup.trip is not None and sup.trip[0] == 'loss_of_control'
        u = np.asarray(graph.recorder.internals[start:])[:, -1]
        onset = int(np.flatnonzero(_at_limit(u))[0])
        k = int(np.flatnonzero(u != 0.0)[-1]) + 1  # 0 V from the second trip on
        assert 0.0 < (k - onset) * T <= 0.1 and np.all(u[k:] == 0.0)


def test_stale_reference_unloads_and_stale_command_trips():
    r = Rig({'reference_timeout': 0.01, 'command_timeout': 0.01})
    try:
        for _ in range(10):
            r.step(10.0, command=0.01, reference=20.0)
        # Reference stops: after 10 ms xd = 0 (unload), no trip; it resumes when it returns.
        for _ in range(25):
            assert _ok(r.step(10.0, command=0.01))
        assert r.sup.core.internals()['xd'] == 0.0 and r.sup.trip is None
        # Arrival is timed by the node clock at reception, the previous step's clock
        # (the sample of a step comes before its /clock): stale from step 10 + 20 on.
        assert r.sup.reference_stale_ticks == 25 - 19
        r.step(10.0, command=0.01, reference=20.0)
        assert r.sup.core.internals()['xd'] == 20.0
        # Command stops while its publisher is still there: trip, and reset refuses.
        steps = 0
        while r.sup.trip is None and steps < 40:
            r.step(10.0, reference=20.0)
            steps += 1
        assert r.sup.trip[0] == 'command_timeout' and r.volts[-1] == 0.0
        age = (r.now_ns - r.sup.command_ns) * 1e-9
        assert age - T <= 0.01 < age  # the first tick with the command older than 10 ms
        refused = r.reset()
        assert not refused.success and 'command_timeout' in refused.message
        # The command source is gone: the actuator is no longer expected to move.
        r.node.destroy_publisher(r.command_pub)
        assert r.spin_until(lambda: r.ctl.count_publishers(ACTUATOR_COMMAND) == 0, 5.0)
        assert r.reset().success
        assert r.step(10.0, reference=20.0) != 0.0 and r.sup.trip is None
    finally:
        r.close()


@pytest.mark.parametrize('fault', ['raises', 'nan', 'beyond_limit'])
def test_core_failure_trips_to_0_V_without_escaping_the_executor(rig, fault):
    for _ in range(5):
        rig.step(10.0, reference=20.0)
    core = rig.sup.core
    step = core.step

    def broken(inp, dt):
        if fault == 'raises':
            raise ZeroDivisionError('injected')
        return math.nan if fault == 'nan' else 50.0

    core.step = broken
    assert rig.step(10.0, reference=20.0) == 0.0  # spin_once raised nothing
    assert rig.sup.trip[0] == 'controller_fault' and rig.sup.core_errors == 1
    assert all(rig.step(10.0, reference=20.0) == 0.0 for _ in range(5))
    core.step = step
    assert rig.reset().success
    assert _ok(rig.step(10.0, reference=20.0)) and rig.volts[-1] != 0.0


def test_burst_of_parameter_updates_applies_whole_sets_and_refuses_bad_ones(rig):
    core = rig.sup.core
    step = core.step
    seen = []

    def spy(inp, dt):
        seen.append((core.gains.k1, core.gains.k2))
        return step(inp, dt)

    core.step = spy
    client = AsyncParameterClient(rig.node, f'{rig.namespace}/aftc_controller')
    assert client.wait_for_services(5.0)
    requests = []
    for i in range(24):
        k1 = 0.05 + 0.003 * i
        good = [Parameter('aftc.k1', value=k1), Parameter('aftc.k2', value=5.0 * k1)]
        bad = {0: [Parameter('aftc.k1', value=k1), Parameter('aftc.k2', value=-1.0)],
               1: [Parameter('aftc.k1', value=k1), Parameter('aftc.gamma1', value=0.0)],
               2: [Parameter('sensor_timeout', value=1e-4)],
               3: [Parameter('actuator_model.den', value=[1.0, -1.0])]}.get(i % 6)
        params = good if bad is None else bad
        requests.append((bad is None, params, client.set_parameters_atomically(params)))
        rig.step(10.0, reference=20.0)  # ticks run between the requests
    assert rig.spin_until(lambda: all(f.done() for _, _, f in requests), 10.0)
    for _ in range(3):
        rig.step(10.0, reference=20.0)
    for valid, params, future in requests:
        result = future.result().result
        assert result.successful == valid, (params, result.reason)
        if not valid:
            assert any(p.name in result.reason for p in params), result.reason
    # Every tick saw a whole set: the defaults, or a good set's k1 with its k2 = 5·k1.
    first = seen[0]
    assert len(seen) >= 24 and all(p == first or p[1] == 5.0 * p[0] for p in seen), seen
    assert any(p[1] == 5.0 * p[0] for p in seen)
    last_good = [p for valid, p, _ in requests if valid][-1]
    assert core.gains.k1 == last_good[0].value and rig.sup.trip is None


def test_lifecycle_autostart_false_inactive_silent_deactivate_and_shutdown_send_0_V():
    r = Rig({'autostart': False})
    try:
        assert r.ctl.lifecycle_state == 'unconfigured'
        assert r.step(None, voltage=False) is None and r.volts == []
        assert not r.reset().success
        assert r.transition(Transition.TRANSITION_CONFIGURE)
        assert r.ctl.lifecycle_state == 'inactive'
        r.wait_inputs_matched()
        r.wait_voltage_matched()
        for _ in range(5):
            r.step(10.0, voltage=False)
        assert r.volts == []  # inactive: publishes nothing
        # An invalid transition is refused, and the executor keeps running.
        assert not r.transition(Transition.TRANSITION_DEACTIVATE)
        assert not r.transition(99)
        assert r.transition(Transition.TRANSITION_ACTIVATE)
        assert r.step(10.0, reference=20.0) != 0.0
        assert r.transition(Transition.TRANSITION_DEACTIVATE)
        assert r.spin_until(lambda: r.volts[-1] == 0.0, 2.0)
        n = len(r.volts)
        for _ in range(5):
            r.step(10.0, voltage=False)
        assert len(r.volts) == n
        assert r.transition(Transition.TRANSITION_ACTIVATE)
        r.step(10.0, reference=20.0)
        assert r.step(10.0, reference=20.0) != 0.0
        assert r.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert r.spin_until(lambda: r.volts[-1] == 0.0, 2.0)
        assert r.ctl.lifecycle_state == 'finalized'
    finally:
        r.close()


def test_simulator_destroyed_mid_run_trips_and_reset_brings_back_tracking():
    """The real simulator node on the test's /clock (real-time mode on simulated time):
    destroyed mid-run, then a new one; xd = 20 N·m on the fixed shaft."""
    sim_params = [Parameter('use_sim_time', value=True), Parameter('fixed_shaft', value=True)]

    def simulator(ctx):
        return SimulatorNode(context=ctx, namespace=r.namespace, parameter_overrides=sim_params)

    r = Rig()
    try:
        # The simulator is the one publisher of els/joint_states (a second trips input_conflict).
        r.node.destroy_publisher(r.joint_pub)
        sim = simulator(r.context)
        r.executor.add_node(sim)
        r.wait_voltage_matched()
        for _ in range(600):
            u = r.step(None, reference=20.0)
            assert _ok(u)
        assert abs(r.sup.core.internals()['e1']) < 1.0
        r.executor.remove_node(sim)
        sim.destroy_node()
        while r.sup.trip is None and r.k < 800:
            r.step(None, reference=20.0)
        latency = (r.now_ns - r.sup.sample[0]) * 1e-9  # from the simulator's last sample
        assert r.sup.trip[0] == 'sensor_timeout' and r.volts[-1] == 0.0
        assert latency <= SENSOR_TIMEOUT + T + 1e-12
        print(f'simulator destroyed: 0 V and trip {latency * 1e3:.2f} ms after its last sample')
        while not any(s.level == DiagnosticStatus.ERROR for s in r.diagnostics) and r.k < 2000:
            r.step(None, reference=20.0)
        error = next(s for s in r.diagnostics if s.level == DiagnosticStatus.ERROR)
        assert 'sensor_timeout' in error.message
        assert not r.reset().success

        sim = simulator(r.context)
        r.executor.add_node(sim)
        assert r.spin_until(lambda: sim.count_subscribers(MOTOR_VOLTAGE) >= 0
                            and r.node.count_subscribers(CLOCK) >= 2, 5.0)
        for _ in range(20):
            assert r.step(None, reference=20.0) == 0.0  # samples again, still latched
        assert r.reset().success
        e1 = []
        for _ in range(600):
            assert _ok(r.step(None, reference=20.0))
            e1.append(r.sup.core.internals()['e1'])
        assert np.max(np.abs(e1[-100:])) < 1.0  # tracking 20 N·m again
    finally:
        r.close()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_makes_the_controller_process_publish_0_V_before_exit(sig):
    proc = controller_process('-p', 'sensor_timeout:=0.5')
    try:
        with Probe('signal_probe') as probe:
            volts = probe.record(MOTOR_VOLTAGE)
            # Tl = 0 against xd = 20 N·m: the controller drives a voltage (an error below
            # loss_of_control.error_limit, so it keeps driving it).
            feed(probe, 0.002, reference=20.0)
            assert probe.spin_until(lambda: volts and volts[-1] != 0.0, 30.0), proc.poll()
            proc.send_signal(sig)
            assert probe.spin_until(lambda: proc.poll() is not None, 10.0)
            probe.spin_until(lambda: False, 0.3)
            out = proc.stdout.read()
            assert proc.returncode == 0 and 'Traceback' not in out, out
            assert volts[-1] == 0.0
    finally:
        stop([proc])


def test_simulator_takes_nan_and_absent_voltage_as_0_V():
    with Probe('voltage_source', '/nan_voltage') as probe:
        params = [Parameter('lockstep', value=True), Parameter('lockstep_timeout', value=0.5),
                  Parameter('fixed_shaft', value=True)]
        sim = probe.add(SimulatorNode(autostart=False, context=probe.context,
                                      namespace='/nan_voltage', parameter_overrides=params))
        pub = probe.node.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        assert probe.spin_until(lambda: pub.get_subscription_count() >= 1)
        sim.start()
        pub.publish(Float64(data=math.nan))
        assert probe.spin_until(lambda: sim.steps == 1)
        assert sim.nan_voltages == 1 and sim.plant.theta_m == 0.0  # held at 0 V: at rest
        pub.publish(Float64(data=5.0))
        assert probe.spin_until(lambda: sim.steps == 2)
        assert sim.plant.theta_m != 0.0
        # No voltage in the next step: after lockstep_timeout it advances at 0 V.
        assert probe.spin_until(lambda: sim.steps == 3)
        assert sim.timeouts == 1 and sim.absent_voltages == 1 and sim._u == 0.0
        m = sim.plant.measurement
        assert all(math.isfinite(v) for v in (m.torque, m.theta_m, m.omega_m))


# --- an orderly end of a test, loop parameters, shutdown -------------------------------

def test_orderly_end_disarms_the_command_watchdog_and_a_silent_source_mid_test_trips():
    r = Rig({'command_timeout': 0.01})
    try:
        active = r.node.create_publisher(Bool, COMMAND_ACTIVE, LATCHED_QOS)
        assert r.spin_until(lambda: active.get_subscription_count() >= 1, 5.0)
        active.publish(Bool(data=True))
        for _ in range(10):
            r.step(10.0, command=0.0, reference=10.0)
        # The test ends orderly: set-points at 0, then actuator/command_active false.
        r.step(10.0, command=0.0, reference=0.0)
        active.publish(Bool(data=False))
        assert r.spin_until(lambda: not r.sup.command_armed, 5.0)
        # The pause after it, 10 times command_timeout: no trip, the loop keeps control.
        for _ in range(200):
            assert _ok(r.step(10.0))
        assert r.sup.trip is None and r.sup.reference_stale_ticks == 0
        # The next test starts without a reset; a command source silent during it trips.
        active.publish(Bool(data=True))
        assert r.spin_until(lambda: r.sup.command_armed, 5.0)
        for _ in range(5):
            r.step(10.0, command=0.0, reference=10.0)
        assert r.sup.trip is None
        steps = 0
        while r.sup.trip is None and steps < 40:
            r.step(10.0, reference=10.0)
            steps += 1
        assert r.sup.trip[0] == 'command_timeout' and r.volts[-1] == 0.0
        assert 0.01 / T <= steps <= 0.01 / T + 2
    finally:
        r.close()


def test_a_command_long_after_an_orderly_end_rearms_the_watchdog():
    """A source that does not speak actuator/command_active, after one that did."""
    r = Rig({'command_timeout': 0.01})
    try:
        active = r.node.create_publisher(Bool, COMMAND_ACTIVE, LATCHED_QOS)
        assert r.spin_until(lambda: active.get_subscription_count() >= 1, 5.0)
        r.step(10.0, command=0.0)
        active.publish(Bool(data=False))
        assert r.spin_until(lambda: not r.sup.command_armed, 5.0)
        for _ in range(40):
            r.step(10.0)
        r.step(10.0, command=0.01)  # 20 ms after the end > command_timeout: armed again
        assert r.sup.command_armed
        for _ in range(40):
            r.step(10.0)
        assert r.sup.trip is not None and r.sup.trip[0] == 'command_timeout'
    finally:
        r.close()


def test_use_sim_time_and_rate_hz_are_refused_while_active_with_the_reason(rig):
    rig.step(10.0, reference=20.0)
    (res,) = rig.set_parameters([Parameter('use_sim_time', value=False)])
    assert not res.successful and 'use_sim_time' in res.reason
    assert 'while the controller is active' in res.reason and 'deactivate' in res.reason
    assert rig.ctl.get_parameter('use_sim_time').value is True
    assert rig.ctl.get_clock().ros_time_is_active  # still on the rig's /clock
    assert _ok(rig.step(10.0, reference=20.0)) and rig.volts[-1] != 0.0
    (res,) = rig.set_parameters([Parameter('rate_hz', value=1000.0)])
    assert not res.successful and 'rate_hz' in res.reason
    # Inactive, the clock may change: the loop is stopped anyway.
    assert rig.transition(Transition.TRANSITION_DEACTIVATE)
    (res,) = rig.set_parameters([Parameter('use_sim_time', value=True)])
    assert res.successful, res.reason


def test_use_sim_time_refused_on_an_active_real_time_controller_which_keeps_ticking():
    with Probe('probe', '/rt_sim_time') as probe:
        sup = probe.add(ControllerNode(context=probe.context, namespace='/rt_sim_time')).supervisor
        client = AsyncParameterClient(probe.node, '/rt_sim_time/aftc_controller')
        assert client.wait_for_services(5.0)
        future = client.set_parameters([Parameter('use_sim_time', value=True)])
        probe.spin_until(future.done)
        (res,) = future.result().results
        assert not res.successful and 'use_sim_time' in res.reason
        ticks = sup.ticks
        probe.spin_until(lambda: sup.ticks >= ticks + 50)
        assert sup.ticks >= ticks + 50  # on the wall clock, as before


@pytest.mark.parametrize('name, value, stored', [
    ('pid.ki', 10, 10.0), ('aftc.k1', 0, 0.0), ('voltage_limit', 5, 5.0),
    ('actuator_model.num', [7328], [7328.0])])
def test_a_whole_number_is_accepted_for_a_double_parameter(rig, name, value, stored):
    (res,) = rig.set_parameters([Parameter(name, value=value)])
    assert res.successful, res.reason
    got = rig.ctl.get_parameter(name)
    assert got.type_ in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY)
    assert list(got.value) == stored if isinstance(stored, list) else got.value == stored


def test_a_whole_number_out_of_range_gets_the_range_message_not_a_type_error(rig):
    (res,) = rig.set_parameters([Parameter('aftc.k1', value=-1)])
    assert not res.successful
    assert 'Wrong parameter type' not in res.reason and 'aftc.k1' in res.reason
    assert 'range' in res.reason, res.reason
    (res,) = rig.set_parameters([Parameter('rate_hz', value=2000)])  # read-only stays read-only
    assert not res.successful and 'read-only' in res.reason


def test_lifecycle_shutdown_sends_0_V_and_the_process_exits():
    proc = controller_process('-p', 'sensor_timeout:=0.5')
    try:
        with Probe('shutdown_probe') as probe:
            volts = probe.record(MOTOR_VOLTAGE)
            change = probe.node.create_client(ChangeState, 'aftc_controller/change_state')
            feed(probe, 0.002, reference=20.0)  # Tl = 0 against xd = 20 N·m, as above
            assert probe.spin_until(lambda: volts and volts[-1] != 0.0, 30.0), proc.poll()
            future = change.call_async(ChangeState.Request(
                transition=Transition(id=Transition.TRANSITION_ACTIVE_SHUTDOWN)))
            assert probe.spin_until(future.done, 10.0) and future.result().success
            assert probe.spin_until(lambda: proc.poll() is not None, 10.0), 'still running'
            probe.spin_until(lambda: False, 0.3)
            out = proc.stdout.read()
            assert proc.returncode == 0 and 'Traceback' not in out, out
            assert volts[-1] == 0.0
    finally:
        stop([proc])
