"""The nodes on real DDS, launch-free: one process in lockstep, and two processes in
real time.

Every test here runs on a test-unique ROS_DOMAIN_ID with localhost-only discovery.

Why the ROS run and the batch loop must agree to one torque LSB: the graph runs the
same core objects (controller from ControllerConfig, plant from plant_from_values)
on the same inputs in the same order; the messages carry float64 exactly. The only
difference is the scenario time each side feeds the signal generators: the driver
computes it from integer clock nanoseconds, the loop as k·T, which can differ by
float rounding (~1e-16 relative). That can flip at most the 16-bit torque
quantization (2·300/2^16 = 0.0092 N·m) of one sample, never more.
"""
from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from ptss_aftc.control.control_input import ControlInput
from ptss_sim.ros.graph import LockstepGraph, run_lockstep
from ptss_aftc.interface import ELS_JOINT_STATES, MOTOR_VOLTAGE
from ptss_aftc.ros.cdr import parse_float64, parse_joint_state
from ptss_aftc.ros.qos import SUBSCRIBER_QOS
from ptss_aftc.loading.metrics import tracking_metrics
from ptss_aftc.params.controller_params import ControllerConfig
from ptss_aftc.ros.scenario_driver import ScenarioDriver
from ptss_aftc.loading.scenarios import K_TG, Sine, get_scenario
from ptss_aftc.control.registry import make_controller
from ptss_sim.batch import simulate
from ptss_sim.parameters import plant_from_values
from ptss_sim.plant import PlantParams
from node_procs import clean_env, stop

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
TORQUE_LSB = 2.0 * 300.0 / 2 ** 16  # N·m, the simulated sensor's quantization
T = 1.0 / 2000.0


def batch_loop(scenario, controller_params, sim_params, n):
    """The lockstep graph's sample order as a plain loop: tick k at s = kT reads the
    sample at s with xd(s), θd(s) (zero at k = 0, before the driver's first set-point,
    which is one period ahead); the plant then holds u_(k-d) (0 V for k < d, d =
    plant.voltage_delay) and θd(s + T) for T."""
    plant = plant_from_values({'fixed_shaft': scenario.fixed_shaft, **sim_params})
    delay = sim_params.get('plant.voltage_delay', 0)
    controller = ControllerConfig.from_values(controller_params).build()
    m = plant.measurement
    e1, u = np.zeros(n), np.zeros(n)
    for k in range(n):
        s = k * T
        theta_d = float(scenario.theta_d(s)) if k else 0.0
        xd = float(scenario.xd(s)) if k else 0.0
        u[k] = controller.step(ControlInput(m.torque, m.theta_m, m.omega_m, theta_d, xd), T)
        e1[k] = m.torque - xd
        m = plant.step(u[k - delay] if k >= delay else 0.0, float(scenario.theta_d(s + T)), T)
    return e1, u


@pytest.mark.parametrize('delay', [0, 2])
def test_lockstep_extra_torque_equals_the_batch_loop_to_one_torque_lsb(delay):
    # delay: the simulator's plant.voltage_delay, the batch runner's delay_samples (the
    # default preset is stable with two samples of delay: test_batch.py). A node on sim
    # time takes aftc.loop_delay auto as 0 (it cannot see the simulator's FIFO), the batch
    # runner as the delay it simulates: both are told the delay.
    scenario = get_scenario('extra_torque').with_duration(2.0)
    sim = {'plant.torque_noise_std': 0.2, 'seed': 7, 'plant.voltage_delay': delay}
    params = {'aftc.loop_delay': delay}
    run = run_lockstep(scenario, params, sim)
    e1, u = batch_loop(scenario, params, sim, len(run.t))
    assert run.timeouts == 0 and run.stale_ticks == 0
    assert len(run.t) == 4000 and len(run.sample_t) == 4000
    assert np.max(np.abs(run.internals['e1'] - e1)) <= TORQUE_LSB
    ref = tracking_metrics(run.t, e1, scenario.period)
    assert abs(run.metrics.eF - ref.eF) <= TORQUE_LSB
    assert abs(run.metrics.eM - ref.eM) <= TORQUE_LSB
    # The samples on els/joint_states are the ones the controller acted on.
    assert np.array_equal(run.torque, run.internals['x1'])
    # The core's batch runner models the same sample timing (ptss_sim.batch.simulate).
    core = simulate(make_controller('aftc'), scenario, seed=7,  # auto: delay_samples
                    plant_params=PlantParams(torque_noise_std=0.2), delay_samples=delay)
    assert np.max(np.abs(core.error - run.internals['e1'])) <= TORQUE_LSB
    assert abs(run.metrics.eF - core.metrics.eF) <= TORQUE_LSB
    if delay:  # the delay reaches the plant: another loop than without it
        undelayed = simulate(make_controller('aftc'), scenario, seed=7,
                             plant_params=PlantParams(torque_noise_std=0.2))
        assert np.max(np.abs(undelayed.error - run.internals['e1'])) > 10 * TORQUE_LSB
    print(f'lockstep, voltage_delay {delay}: {run.sim_per_wall:.2f} sim-s per wall-s; eF ROS '
          f'{run.metrics.eF:.4f}, batch loop {ref.eF:.4f}, core batch {core.metrics.eF:.4f} N·m')


def test_lockstep_gradient_mode_tracks_ktg_times_theta_d():
    # The driver publishes xd = 0; the controller must build xd = K_TG·θd itself.
    scenario = replace(get_scenario('gradient'), gradient=None).with_duration(1.5)
    run = run_lockstep(scenario, {'reference.mode': 'gradient', 'reference.gradient': K_TG})
    expected = K_TG * scenario.theta_d(run.t[1:])
    assert np.allclose(run.internals['xd'][1:], expected, rtol=0.0, atol=1e-9)
    amplitude = K_TG * 0.2
    # The gradient-loading bound of test_batch: eF <= 15 % of the 20 N·m amplitude.
    assert run.metrics.eF <= 0.15 * amplitude


def _set(graph, client, params):
    future = client.set_parameters(params)
    assert graph.spin_until(future.done, 5.0)
    return future.result().results


def _get(graph, client, names):
    future = client.get_parameters(names)
    assert graph.spin_until(future.done, 5.0)
    return [v for v in future.result().values]


def test_parameters_set_from_another_node_take_effect_or_are_refused_with_a_reason():
    scenario = get_scenario('extra_torque').with_duration(1.0)
    with LockstepGraph(scenario) as graph:
        tuner = graph.add_node(Node('tuner', context=graph.context))
        diagnostics = []
        tuner.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        client = AsyncParameterClient(tuner, 'aftc_controller')
        assert client.wait_for_services(5.0)
        graph.start()
        graph.run(1100)
        # /diagnostics at 2 Hz of node (here simulated) time, loop rate in that time.
        # The simulator publishes its own status on /diagnostics too: take the controller's.
        def controller_status():
            return [st for msg in diagnostics for st in msg.status
                    if st.name == 'aftc_controller: torque loop']
        assert graph.spin_until(controller_status, 2.0)
        values = {kv.key: kv.value for kv in controller_status()[-1].values}
        assert abs(float(values['loop_rate_hz']) - 2000.0) <= 2.0
        assert values['stale_ticks'] == '0' and 'lambda1_hat' in values
        lam_before = graph.controller.supervisor.core.internals()['lambda1_hat']

        # A gains-only change is swapped in at the next tick and keeps λ̂.
        (r,) = _set(graph, client, [Parameter('aftc.k1', value=0.12)])
        assert r.successful
        graph.run(1)
        assert graph.controller.supervisor.config.gains['aftc'].k1 == 0.12
        assert abs(graph.controller.supervisor.core.internals()['lambda1_hat'] - lam_before) < 0.01

        # Selecting a preset loads its values.
        (r,) = _set(graph, client, [Parameter('aftc.preset', value='paper')])
        assert r.successful
        (k1,) = _get(graph, client, ['aftc.k1'])
        assert k1.double_value == 1.1
        _set(graph, client, [Parameter('aftc.preset', value='default')])

        refused = {
            'aftc.gamma1': 0.0,                    # divides: must be > 0
            'aftc.k1': -1.0,                       # out of the descriptor's range
            'actuator_model.den': [1.0, -1.0],     # unstable model
            'controller': 'bang_bang',
            'rate_hz': 1000.0,                     # read-only
        }
        for name, value in refused.items():
            (r,) = _set(graph, client, [Parameter(name, value=value)])
            assert not r.successful, name
            assert name in r.reason or 'read-only' in r.reason.lower() or 'read only' in r.reason.lower(), r.reason
        (r,) = _set(graph, client, [Parameter('aftc.gamma1', value=0.0)])
        assert '0.0' in r.reason and 'Min: 0.001' in r.reason  # the descriptor's range

        # Switching the law takes effect at the next tick: open loop gives 0 V.
        (r,) = _set(graph, client, [Parameter('controller', value='open_loop')])
        assert r.successful
        graph.run(200)
        assert np.all(np.asarray(graph.recorder.internals[-199:])[:, -1] == 0.0)
        assert graph.simulator.timeouts == 0


def test_params_file_loads_at_startup_and_bad_value_is_reported(tmp_path):
    from ptss_aftc.ros.controller_node import ControllerNode
    from ptss_aftc.params.spec import ParameterError
    from rclpy.context import Context
    from rclpy.exceptions import ParameterException
    from ptss_sim.ros.simulator_node import SimulatorNode

    good = tmp_path / 'c.yaml'
    good.write_text((ROOT / 'config' / 'aftc_controller.yaml').read_text()
                    .replace('k1: ', 'k1: 0.2 #', 1))
    for path, k1 in ((ROOT / 'config' / 'aftc_controller.yaml', None), (good, 0.2)):
        ctx = Context()
        rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(path), '--params-file',
                                      str(ROOT / 'config' / 'els_simulator.yaml')])
        try:
            node = ControllerNode(context=ctx)
            sim = SimulatorNode(context=ctx)
            expected = ControllerConfig.from_values({}).gains['aftc'].k1 if k1 is None else k1
            assert node.supervisor.config.gains['aftc'].k1 == expected
            assert sim.plant.p.Ks == 1964.7
            node.destroy_node()
            sim.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
    for args in (['-p', 'aftc.gamma2:=0.0'], ['-p', 'voltage_limit:=-1.0']):
        ctx = Context()
        rclpy.init(context=ctx, args=['--ros-args', *args])
        try:
            with pytest.raises((ParameterError, ParameterException)):
                ControllerNode(context=ctx)
        finally:
            rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('namespace', ['/', '/rig1', '/lab/rig2'])
def test_a_namespaced_node_takes_its_params_file_and_whole_numbers_for_doubles(tmp_path,
                                                                              namespace):
    from ptss_aftc.ros.controller_node import ControllerNode
    from rclpy.context import Context
    from ptss_sim.ros.simulator_node import SimulatorNode

    edited = tmp_path / 'c.yaml'
    edited.write_text((ROOT / 'config' / 'aftc_controller.yaml').read_text()
                      .replace('k1: ', 'k1: 0.2 #', 1).replace('ki: ', 'ki: 7 #', 1))
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '-r', f'__ns:={namespace}', '--params-file',
                                  str(edited), '--params-file',
                                  str(ROOT / 'config' / 'els_simulator.yaml'),
                                  '-p', 'aftc.k2:=1'])
    try:
        node = ControllerNode(context=ctx)
        sim = SimulatorNode(context=ctx)
        assert node.get_namespace() == namespace
        assert node.supervisor.config.gains['aftc'].k1 == 0.2  # from the file, under the namespace
        assert node.get_parameter('pid.ki').value == 7.0  # a whole number in the file
        assert node.supervisor.config.gains['aftc'].k2 == 1.0  # and on the command line
        assert sim.plant.p.Ks == 1964.7  # each node takes its own key only
        node.destroy_node()
        sim.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_the_no_real_time_profile_starts_a_controller_with_its_values():
    from ptss_aftc.ros.controller_node import ControllerNode
    from ptss_aftc.params.controller_params import preset_values
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file',
                                  str(ROOT / 'config' / 'aftc_controller_no_rt.yaml')])
    node = None
    try:
        node = ControllerNode(context=ctx)
        assert node.supervisor.config.sensor_timeout == 0.05
        assert node.get_parameter('aftc.preset').value == 'latency_tolerant'
        # A string parameter ('auto' or a number of samples), the preset's number as text.
        assert node.get_parameter('aftc.loop_delay').value == \
            str(preset_values('latency_tolerant')['aftc.loop_delay'])
    finally:
        if node is not None:
            node.destroy_node()  # also the manual collector's stop: gc on again
        rclpy.try_shutdown(context=ctx)


TWO_PROCESS_RATE = 1000.0
"""Hz of the two-process loop below: the function over DDS, not the 2 kHz, which bench
measures. On the slow 2-core VM of 2026-12-17, 2 kHz in three Python processes (the
controller, the simulator, this one's driver and listener) ran at 300-400 Hz and lost
track (RMS 20 N·m) at the old commit as at the new. At 1 kHz the latency_tolerant
preset's 6-sample loop_delay is 6 ms, within its margins (at 500 Hz it is refused)."""


def _stamp_and_torque(sample) -> tuple[int, float]:
    stamp_ns, _names, _position, _velocity, effort = sample
    return stamp_ns, effort[0]


@pytest.mark.realtime
def test_two_processes_in_real_time_voltages_flow_and_torque_tracks():
    """Controller and simulator as separate processes (as the entry points run them),
    a driver and a listener here: static loading xd = 20 sin(2π t) N·m on the fixed
    shaft, measured over windows of 1.5 s of wall time.

    Real time on this shared 2-core machine is not a real-time OS: the simulator's loop
    was measured to stall for 0.33 s in about one run in four (its own sample stamps
    show the gap), and sample-to-voltage latency over DDS reaches 1.7 ms (p99, make
    bench), beyond the two samples the default preset tolerates (test_batch.py). So the
    controller runs the latency_tolerant preset with the rig's 50 ms-class sensor
    timeout; a stall then trips it to 0 V, as designed (test_faults.py): sensor_timeout,
    or command_timeout when this process's driver is the one starved. Such a trip must
    be reported and cleared by ~/reset, and a window without one must track.
    """
    env = clean_env()
    cmds = [
        [sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args', '--params-file',
         str(ROOT / 'config' / 'aftc_controller.yaml'), '-p', 'sensor_timeout:=0.05',
         '-p', 'aftc.preset:=latency_tolerant', '-p', f'rate_hz:={TWO_PROCESS_RATE}'],
        [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args', '--params-file',
         str(ROOT / 'config' / 'els_simulator.yaml'), '-p', 'fixed_shaft:=true',
         '-p', f'rate_hz:={TWO_PROCESS_RATE}'],
    ]
    procs = [subprocess.Popen(c, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for c in cmds]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        scenario = replace(get_scenario('static_1hz'), reference=Sine(20.0, 1.0))
        listener = Node('listener', context=ctx)
        samples, volts = [], []
        # Raw, parsed here (ptss_aftc.ros.cdr): this process also drives the set-points at
        # 2 kHz, and message objects at 4 kHz starved that driver on a slow machine.
        listener.create_subscription(
            JointState, ELS_JOINT_STATES,
            lambda cdr: samples.append(_stamp_and_torque(parse_joint_state(cdr))),
            SUBSCRIBER_QOS, raw=True)
        listener.create_subscription(Float64, MOTOR_VOLTAGE,
                                     lambda cdr: volts.append(parse_float64(cdr)),
                                     SUBSCRIBER_QOS, raw=True)
        reset = listener.create_client(Trigger, 'aftc_controller/reset')
        executor = EventsExecutor(context=ctx)
        executor.add_node(listener)

        def spin_until(done, timeout):
            deadline = time.monotonic() + timeout
            while not done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
                assert all(p.poll() is None for p in procs), 'a node died'
            return done()

        # Start-up of two Python processes takes seconds on a loaded machine.
        assert spin_until(lambda: samples and volts and reset.service_is_ready(), 30.0), \
            'nodes did not come up'
        driver = ScenarioDriver(scenario, TWO_PROCESS_RATE, context=ctx)
        executor.add_node(driver)
        assert spin_until(lambda: driver.start_ns is not None, 10.0)
        windows = []
        for _ in range(4):
            t0 = listener.get_clock().now().nanoseconds
            assert spin_until(lambda: listener.get_clock().now().nanoseconds - t0 > 2.5e9, 10.0)
            # Settle 1 s (a reset restarts the law from λ̂ = λ0), then judge 1.5 s.
            heard = [x for x in samples if x[0] >= t0 + 1_000_000_000]
            t = (np.array([x[0] for x in heard]) - driver.start_ns) * 1e-9
            err = np.array([x[1] for x in heard]) - scenario.xd(t)
            # Judged at each sample's own stamp (the simulator's clock, the same system
            # clock as the driver's here), so a starved listener adds no lag of its own.
            rms = float(np.sqrt(np.mean(err ** 2))) if len(heard) > 100 else math.inf
            future = reset.call_async(Trigger.Request())
            assert spin_until(future.done, 5.0)
            answer = future.result()
            assert answer.success, answer.message
            tripped = 'was tripped' in answer.message
            if tripped:  # a stall, of the simulator or of this process's driver: the only
                # trips this loop may see (not torque_limit or loss_of_control)
                assert ('sensor_timeout' in answer.message
                        or 'command_timeout' in answer.message), answer.message
            windows.append((len(heard), round(rms, 3), tripped))
            if not tripped and len(heard) > 0.3 * 1.5 * TWO_PROCESS_RATE and rms < 0.15 * 20.0:
                break  # a window that tracks; a busy spell of this VM may spoil one
        print(f'two processes: windows (samples heard, RMS error N·m, tripped): {windows}')
        assert volts and all(math.isfinite(v) and abs(v) <= 10.0 for v in volts)
        n, rms, tripped = windows[-1]
        assert not tripped, f'every window tripped: {windows}'
        # A window of 4 tracks: 15 % of the 20 N·m amplitude (1.6-2.1 N·m measured at 1 kHz
        # on the slow VM), 30 % of the samples heard; without the loop the torque would not
        # follow (RMS 20/√2 = 14 N·m).
        assert n > 0.3 * 1.5 * TWO_PROCESS_RATE and rms < 0.15 * 20.0, windows
    finally:
        rclpy.try_shutdown(context=ctx)
        stop(procs)
