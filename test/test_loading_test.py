"""The ``loading_test`` executable as a separate process against separate controller and
simulator processes: real time (as against a rig) and lockstep (following the
simulator's /clock); clean stops on SIGINT/SIGTERM, a readable bag after SIGKILL; bad
input.

Every process here runs on a test-unique ROS_DOMAIN_ID with localhost-only discovery.
"""
from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from ptss_aftc import __version__
from ptss_aftc.loading.analysis import analyze_bag
from ptss_aftc.loading.bag_reader import read_bag
from ptss_aftc.loading.bag_writer import SEGMENT_DURATION
from ptss_aftc.loading.loop_record import BLOCK_TICKS, unpack_blocks
from ptss_aftc.ros.bag_tap import RECORDED_TOPICS
from ptss_aftc.ros.loading_test import main

from ros_domains import next_domain
from node_procs import clean_env, stop

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
LOOP_TOPICS = [t for t in RECORDED_TOPICS if t not in ('/diagnostics', 'aftc/loop_record')]
"""The loop's topics of one message per tick."""


REALTIME_RATE = 250.0
STAMP_LEAD = 0.02
"""s: how far ahead of its clock the injected faulty sample is stamped (_inject_torque)."""
"""Hz of the real-time stand-in rig here. These tests are about the loading_test process
(what it records, how it stops), not about holding 2 kHz, which bench measures: three
Python processes at 2 kHz on a slow 2-core machine starve each other (the loading test
then records half the samples and its set-points go silent for 0.1 s: command_timeout).
At 250 Hz the no-real-time profile's loop_delay of 6 samples is 24 ms, more than its
margins allow (the controller refuses it): 1 sample, 4 ms, as 6 are 3 ms at 2 kHz."""


FIFO = os.geteuid() == 0
"""Whether the real-time tests' processes run SCHED_FIFO (permitted to root): the nodes
with ``realtime.priority`` :data:`FIFO_PRIORITY`, loading_test under ``chrt``, so that
other work on the machine (the suite passes beside two CPU hogs) cannot starve the
loop. Without the permission they run on the default scheduler, and a run the machine
starved is not judged (test_a_realtime_run_nothing_trips_...)."""
FIFO_PRIORITY = 20
FIFO_NODES = ('-p', f'realtime.priority:={FIFO_PRIORITY}') if FIFO else ()


def _start_loop(domain: str, lockstep: bool,
                controller_args: tuple[str, ...] = ()) -> list[subprocess.Popen]:
    """Controller and simulator processes, as their entry points run them; in real
    time with the no-real-time profile (docs/lab-setup.md: this machine has no real-time kernel),
    at REALTIME_RATE. ``controller_args``: more ROS arguments for the controller
    (``-p name:=value``)."""
    rate = [] if lockstep else ['-p', f'rate_hz:={REALTIME_RATE}', *FIFO_NODES]
    delay = [] if lockstep else ['-p', 'aftc.loop_delay:=1']
    sim_time = (['-p', 'use_sim_time:=true'] if lockstep else
                ['--params-file', str(ROOT / 'config' / 'aftc_controller_no_rt.yaml')])
    cmds = [[sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args', *sim_time,
             *rate, *delay, *controller_args],
            [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args',
             '-p', f'lockstep:={"true" if lockstep else "false"}', *rate]]
    return [subprocess.Popen(c, env=clean_env(domain), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL) for c in cmds]


@pytest.fixture(scope='module')
def realtime_loop():
    """Controller and simulator in real time on the module's domain (a stand-in rig)."""
    procs = _start_loop(os.environ['ROS_DOMAIN_ID'], lockstep=False)
    yield os.environ['ROS_DOMAIN_ID']
    stop(procs)


def _loading_test(domain: str, *args: str) -> subprocess.Popen:
    """loading_test with ``args``; in real time (no ``--mode lockstep``) under SCHED_FIFO
    where permitted (:data:`FIFO`), one priority below the nodes."""
    chrt = (['chrt', '-f', str(FIFO_PRIORITY - 1)]
            if FIFO and 'lockstep' not in args else [])
    return subprocess.Popen([*chrt, sys.executable, '-m', 'ptss_aftc.ros.loading_test', *args],
                            env=clean_env(domain), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, timeout: float) -> tuple[str, str]:
    """``proc.communicate(timeout=timeout)``; past it, the process is killed and the test
    fails with what it had printed (where it was when it hung)."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'{proc.args[-1]!r}: no exit within {timeout:g} s; its output:\n{out}{err}')


def _wait_recording(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """Block until the test prints that it records (its controller and sensors are up)."""
    deadline = time.monotonic() + timeout
    line = proc.stdout.readline()
    while 'recording' not in line:
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        line = proc.stdout.readline()


def _check_topics_and_description(bag, sensor_timeout: float = 0.05) -> None:
    for topic in RECORDED_TOPICS:
        assert len(bag.topic(topic)) > 0, topic
    assert bag.metadata['package_version'] == __version__
    assert bag.metadata['scenario']['name'] == 'extra_torque'
    assert bag.metadata['controller_parameters']['controller'] == 'aftc'
    # The real-time loop runs the no-real-time profile (its preset: latency_tolerant).
    assert bag.metadata['controller_parameters']['aftc.preset'] == 'latency_tolerant'
    assert bag.metadata['controller_parameters']['sensor_timeout'] == sensor_timeout


UNTRIPPABLE = ('-p', 'sensor_timeout:=1.0', '-p', 'command_timeout:=10.0',
               '-p', 'loss_of_control.saturation_time:=0.0',
               '-p', 'loss_of_control.error_limit:=0.0')
"""Controller arguments: watchdogs at their longest and loss_of_control off, so that no
stall of a loaded machine trips the controller during a 1 s test (a trip during a test
makes it INVALID: test_a_trip_during_the_test_makes_it_invalid_... asserts that)."""


@pytest.fixture(scope='module')
def untrippable_realtime_loop():
    """Controller (UNTRIPPABLE, playing xd: ``reference.mode`` scenario) and simulator in
    real time, on their own domain: the nodes play the loading tests, as in the lab."""
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=False,
                        controller_args=(*UNTRIPPABLE, '-p', 'reference.mode:=scenario'))
    yield domain
    stop(procs)


@pytest.mark.realtime
def test_a_realtime_run_nothing_trips_is_valid_records_every_topic_and_prints_metrics(
        untrippable_realtime_loop, tmp_path):
    bag_path = tmp_path / 'rt'
    proc = _loading_test(untrippable_realtime_loop, 'extra_torque', '--duration', '1.0',
                         '--bag', str(bag_path), '--wait', '90', '--reset', '--player',
                         'nodes', '--record-all')
    out, err = _finish(proc, 240.0)
    bag = read_bag(bag_path)
    # Without SCHED_FIFO a machine that starves the loop makes the run INVALID for want of
    # samples or set-points (the loop was not held); then validity is not judged here
    # (test_record_checks does, on records of known coverage). With it, it is.
    validity = bag.metadata['validity']
    starved = [r for r in [*validity['warnings'], *validity.get('reasons', [])]
               if 'starved' in r or 'not held' in r]
    if starved and not FIFO:
        pytest.skip(f'this machine starved the real-time loop: {starved[0]}')
    assert proc.returncode == 0, out + err
    (last,) = [line for line in out.splitlines() if 'eM =' in line]
    assert 'INVALID' not in last
    assert bag.metadata['validity']['valid'] is True, bag.metadata['validity']
    assert bag.warnings == ()
    _check_topics_and_description(bag, sensor_timeout=1.0)
    # Every set-point the test published is in the bag (its own publications, over DDS).
    ticks = int(last.split(' set-points published')[0].rsplit(' ', 1)[1])
    assert len(bag.topic('actuator/command')) == ticks
    assert len(bag.topic('load/torque_reference')) == ticks
    # 1 s of wall time and the 0.4 s end phase at up to REALTIME_RATE (a loaded machine
    # runs Python timers slower).
    assert 100 <= ticks <= 1.4 * REALTIME_RATE + 1
    assert len(bag.topic('els/joint_states')) > 0.5 * REALTIME_RATE


@pytest.mark.realtime
def test_a_realtime_run_the_nodes_play_is_recorded_and_judged_from_the_loops_blocks(
        untrippable_realtime_loop, tmp_path):
    bag_path = tmp_path / 'blocks'
    proc = _loading_test(untrippable_realtime_loop, 'extra_torque', '--duration', '1.0',
                         '--bag', str(bag_path), '--wait', '90', '--reset', '--player',
                         'nodes')
    out, err = _finish(proc, 240.0)
    bag = read_bag(bag_path)
    validity = bag.metadata['validity']
    starved = [r for r in validity.get('reasons', []) if 'not held' in r]
    if starved and not FIFO:
        pytest.skip(f'this machine starved the real-time loop: {starved[0]}')
    assert proc.returncode == 0, out + err
    assert validity['valid'] is True, validity
    # The loop's own record, not its 2 kHz topics: one message per 40 ticks.
    assert 'els/joint_states' not in bag.series and 'els/motor_voltage' not in bag.series
    assert bag.metadata['signals'] == 'aftc/loop_record'
    record = unpack_blocks(bag.topic('aftc/loop_record').fields['blocks'])
    assert record.missing_blocks() == 0 and bag.metadata['loop_record']['missing_blocks'] == 0
    window = bag.metadata['test_window']
    inside = (record.tick_ns >= window['start_ns']) & (record.tick_ns <= window['end_ns'])
    assert np.sum(inside) >= 0.99 * REALTIME_RATE * 1.0
    analysis = analyze_bag(bag_path)
    assert analysis.signals == 'aftc/loop_record'
    assert analysis.metrics.samples >= 0.99 * REALTIME_RATE * 1.0
    (last,) = [line for line in out.splitlines() if 'eM =' in line]
    assert f'eF = {analysis.metrics.eF:.3f} N·m' in last


@pytest.mark.realtime
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_publishing_and_closes_the_bag_cleanly(realtime_loop, tmp_path, sig):
    bag_path = tmp_path / 'sig'
    proc = _loading_test(realtime_loop, 'extra_torque', '--duration', '60', '--bag',
                         str(bag_path), '--storage', 'sqlite3', '--wait', '90', '--reset')
    _wait_recording(proc)
    time.sleep(1.0)
    proc.send_signal(sig)
    out, err = _finish(proc, 20.0)
    assert proc.returncode == 128 + sig, err
    assert 'Traceback' not in err and f'stopped by {sig.name}' in err
    # Stopped early, the test still ended orderly: no command_timeout trip (a stall
    # of this shared machine may trip sensor_timeout, which is not the test's doing).
    bag = read_bag(bag_path)
    assert bag.topic('actuator/command').fields['data'][-1] == 0.0
    status = _status(realtime_loop)
    assert status['trip_cause'] != 'command_timeout', status
    assert status['command_watchdog'].startswith('disarmed')
    assert (bag_path / 'metadata.yaml').exists() and not (bag_path / '.recording').exists()
    assert any(bag_path.glob('*.db3'))
    bag = read_bag(bag_path)
    assert bag.warnings == ()
    _check_topics_and_description(bag)


CLOSE_ALLOWANCE = 0.1
"""s: how late past SEGMENT_DURATION a segment reaches the disk when the recorder keeps
up (its storage thread polls every 5 ms; closing a segment took 20-45 ms: bag_writer)."""


def _on_disk_newest_ns(bag_path: Path) -> int | None:
    """Receive time (ns) of the newest message in the bag's closed segments, by its
    metadata.yaml (what a reader opening the bag now gets); None before one closed."""
    try:
        text = (bag_path / 'metadata.yaml').read_text()  # replaced atomically
    except FileNotFoundError:
        return None
    files = yaml.safe_load(text)['rosbag2_bagfile_information']['files']
    return max((f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                for f in files if f['message_count']), default=None)


@pytest.mark.realtime
def test_sigkill_loses_only_what_had_not_reached_the_disk(realtime_loop, tmp_path):
    """SIGKILL loses the open segment and what was still queued. On a machine where the
    recorder keeps up, the bag on disk is at most SEGMENT_DURATION + CLOSE_ALLOWANCE
    (0.6 s) old; on a loaded one the recorder falls behind the messages it receives and
    the bag on disk is older, so the loss is judged against how old the bag on disk was
    seen to get in this run, over at least four segment closes: the kill must lose
    nothing that had reached the disk, and the bag must open."""
    bag_path = tmp_path / 'kill'
    # --wait 90: the loop's processes starting beside a loaded test run (as no_rt_loop).
    proc = _loading_test(realtime_loop, 'extra_torque', '--duration', '600', '--bag',
                         str(bag_path), '--wait', '90', '--reset')
    _wait_recording(proc, timeout=180.0)
    closes, staleness = set(), [SEGMENT_DURATION + CLOSE_ALLOWANCE]
    deadline = time.monotonic() + 120.0
    while len(closes) < 4 and time.monotonic() < deadline:
        newest = _on_disk_newest_ns(bag_path)
        if newest is not None:
            closes.add(newest)
            staleness.append((time.time_ns() - newest) * 1e-9)
        time.sleep(0.02)
    assert len(closes) >= 4, f'{len(closes)} segments closed in 120 s of recording'
    killed_ns = time.time_ns()  # receive times are wall clock, ns since the epoch
    proc.kill()
    _finish(proc, 10.0)
    bag = read_bag(bag_path)
    assert any('did not close cleanly' in w for w in bag.warnings)
    bound = max(staleness) + CLOSE_ALLOWANCE
    for topic in LOOP_TOPICS:
        newest = int(bag.topic(topic).receive_ns[-1])
        assert (killed_ns - newest) * 1e-9 < bound, (topic, (killed_ns - newest) * 1e-9, bound)


def test_lockstep_against_separate_processes_follows_the_simulator_clock(tmp_path):
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=True)
    try:
        bag_path = tmp_path / 'ls'
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag', str(bag_path),
                             '--mode', 'lockstep', '--wait', '90')
        out, err = _finish(proc, 180.0)
    finally:
        stop(procs)
    assert proc.returncode == 0, err
    bag = read_bag(bag_path)
    js = bag.topic('els/joint_states')
    # Samples are stamped on the simulator's clock, one control period apart, every one
    # recorded (the simulator ran free, as fast as the controller answered, until the
    # test's first command held it, and again after its last: neither stretch is in the
    # bag; a recording begun in it lost samples on CI).
    steps = set((js.stamp_ns[1:] - js.stamp_ns[:-1]).tolist())
    assert steps == {500_000}
    # Scenario time is /clock time: 0.5 s of scenario and the 0.4 s end phase, one
    # message of each loop topic per tick, whatever the wall time.
    ticks = round((0.5 + 0.2 + 0.2) * 2000)
    assert {t: len(bag.topic(t)) for t in LOOP_TOPICS} == dict.fromkeys(LOOP_TOPICS, ticks)
    # And one aftc/loop_record block per BLOCK_TICKS of them (aligned to the node's ticks).
    assert abs(len(bag.topic('aftc/loop_record')) - ticks / BLOCK_TICKS) <= 1
    # The first sample recorded is the one the first set-point was published for.
    assert int(js.stamp_ns[0]) == bag.metadata['test_window']['start_ns'] + 500_000


@pytest.mark.parametrize('args, message', [
    ([], 'exactly one of SCENARIO or --csv'),
    (['extra_torque', '--csv', 'x.csv', '--period', '1'], 'exactly one of'),
    (['nope'], "unknown scenario 'nope'"),
    (['--csv', 'missing.csv', '--period', '1'], 'no CSV file'),
    (['--csv', '__CSV__'], '--csv needs --period'),
    (['extra_torque', '--duration', '0.1'], 'duration must be at least two periods'),
    (['extra_torque', '--period', '-1'], '--period must be'),
    (['extra_torque', '--bag', '__EXISTING__'], 'exists already'),
    (['extra_torque', '--storage', 'zip'], 'invalid choice'),
    (['extra_torque', '--wait', 'nan'], '--wait must be'),
])
def test_bad_input_gives_one_line_and_exit_2(tmp_path, capsys, args, message):
    (tmp_path / 'a.csv').write_text('t,theta_d,xd\n0,0,0\n1,0,1\n2,0,0\n')
    (tmp_path / 'existing').mkdir()
    args = [a.replace('__CSV__', str(tmp_path / 'a.csv'))
            .replace('__EXISTING__', str(tmp_path / 'existing')) for a in args]
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's own errors (our parser prints one line)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1 and 'Traceback' not in err


def test_missing_controller_is_a_one_line_error_and_exit_1(tmp_path):
    proc = _loading_test(os.environ['ROS_DOMAIN_ID'], 'extra_torque', '--bag',
                         str(tmp_path / 'b'), '--controller-node', 'nobody', '--wait', '0.5')
    _, err = _finish(proc, 30.0)
    assert proc.returncode == 1 and "controller node 'nobody' not found" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'b').exists()


# --- loading tests that cannot lie --------------------------------------------------------

OPEN_LOOP_EF = 12.433  # N·m, Table 2's open-loop eF reproduced by the simulator (README, make demo)


@contextmanager
def _probe(domain: str, name: str):
    """A node of its own context on ``domain`` and an EventsExecutor spinning it."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(domain))
    try:
        node = rclpy.create_node(name, context=ctx)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        try:
            yield node, executor
        finally:
            executor.remove_node(node)
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _spin_while(executor, busy, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while busy() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def _status(domain: str, timeout: float = 20.0):
    """The newest aftc_controller /diagnostics status (values as a dict), via rclpy."""
    from diagnostic_msgs.msg import DiagnosticArray
    with _probe(domain, 'status_probe') as (node, executor):
        got = []
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: got.extend(
            {kv.key: kv.value for kv in s.values} for s in m.status
            if s.name == 'aftc_controller: torque loop'), 10)
        _spin_while(executor, lambda: not got, timeout)
        return got[-1] if got else None


def _reset(domain: str) -> None:
    """Call aftc_controller's ~/reset once (whatever it answers)."""
    from std_srvs.srv import Trigger
    with _probe(domain, 'reset_caller') as (node, executor):
        client = node.create_client(Trigger, 'aftc_controller/reset')
        _spin_while(executor, lambda: not client.service_is_ready(), 10.0)
        future = client.call_async(Trigger.Request())
        _spin_while(executor, lambda: not future.done(), 5.0)


def _inject_torque(domain: str, torque: float = 299.0, readers: int = 1) -> None:
    """els/joint_states samples of ``torque``, as a faulty sensor would send them, once
    ``readers`` subscriptions (the controller's, and a loading test's) are matched. The
    injector is a second publisher of els/joint_states: the controller trips
    input_conflict on it and none of its samples reaches the law."""
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState
    from ptss_aftc.interface import ELS_JOINT_STATES
    from ptss_aftc.ros.qos import PUBLISHER_QOS
    with _probe(domain, 'fault_injector') as (node, executor):
        pub = node.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        # During a test, matched to the recorder alone, the samples never reached the
        # controller and nothing tripped (a fresh-clone run, 2026-12-19).
        _spin_while(executor, lambda: pub.get_subscription_count() < readers, 10.0)
        for _ in range(20):  # the simulator's samples interleave: send a few
            msg = JointState(name=['load_motor'], position=[0.0], velocity=[0.0],
                             effort=[torque])
            # STAMP_LEAD ahead (within the no-real-time sensor_timeout, 50 ms), so that it
            # stays the newest sample until a tick sees it: stamped plain "now", on a
            # starved machine every one was superseded by (or refused against) a newer
            # simulator sample first, and nothing tripped in 2 of 3 fresh-clone runs.
            msg.header.stamp = (node.get_clock().now() + Duration(seconds=STAMP_LEAD)).to_msg()
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.002)
        pub.wait_for_all_acked()


def test_two_lockstep_tests_in_a_row_both_measure_the_closed_loop_without_a_trip(tmp_path):
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=True)
    try:
        results = []
        for i in range(2):
            bag_path = tmp_path / f'run{i}'
            proc = _loading_test(domain, 'extra_torque', '--duration', '1.0', '--bag',
                                 str(bag_path), '--mode', 'lockstep', '--wait', '90')
            out, err = _finish(proc, 240.0)
            assert proc.returncode == 0, err
            assert 'INVALID' not in out + err
            (line,) = [x for x in out.splitlines() if 'eF =' in x]
            results.append((float(line.split('eF = ')[1].split()[0]), read_bag(bag_path)))
        status = _status(domain)  # after the second test's end, and its pause
    finally:
        stop(procs)
    for ef, bag in results:
        # Closed loop: well below the open loop's extra torque.
        assert ef < 0.5 * OPEN_LOOP_EF, ef
        assert bag.metadata['validity'] == {'valid': True, 'reasons': [],
                                            'warnings': bag.metadata['validity']['warnings']}
    assert status is not None and status['trip_cause'] == 'none', status
    assert status['command_watchdog'].startswith('disarmed')


def test_metrics_window_ends_at_the_scenario_end_not_at_the_end_of_the_recording(tmp_path):
    from ptss_aftc.loading.analysis import analyze_bag
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=True)
    try:
        bag_path = tmp_path / 'w'
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag', str(bag_path),
                             '--mode', 'lockstep', '--wait', '90', '--end-hold', '0.3')
        _, err = _finish(proc, 240.0)
    finally:
        stop(procs)
    assert proc.returncode == 0, err
    bag = read_bag(bag_path)
    window = bag.metadata['test_window']
    assert window['clock'] == 'sim'
    assert window['end_ns'] - window['start_ns'] == 500_000_000  # the scenario's duration
    stamps = bag.topic('els/joint_states').stamp_ns
    # The recording goes on through the end phase (ramp 0.2 s + hold 0.3 s)...
    assert (stamps[-1] - window['end_ns']) * 1e-9 >= 0.4
    # ...but the analysis stops at the scenario end: its last sample is the one at end_ns.
    a = analyze_bag(bag_path)
    kept = stamps[(stamps >= window['start_ns']) & (stamps <= window['end_ns'])]
    # (the first sample or two of the window come before the first set-point arrives)
    assert kept.size - 3 <= a.t.size <= kept.size
    assert 0.5 - 2 * 0.0005 <= a.t[-1] <= 0.5
    assert (window['end_ns'] - kept[-1]) < 500_000  # within one period of the end
    assert not any('samples dropped' in w for w in a.warnings) or a.t.size < kept.size


@pytest.fixture(scope='module')
def no_rt_loop():
    """Controller (no-real-time profile) and simulator in real time, own domain."""
    domain = str(next_domain())
    cmds = [[sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args', '--params-file',
             str(ROOT / 'config' / 'aftc_controller_no_rt.yaml')],
            [sys.executable, '-m', 'ptss_sim.ros.simulator_node']]
    procs = [subprocess.Popen(c, env=clean_env(domain), cwd=ROOT, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for c in cmds]
    try:
        # Two Python processes starting beside a loaded test run can take longer than
        # one _status wait (CI, 2026-12-17: the first returned None).
        if _status(domain, timeout=90.0) is None:
            pytest.fail('the no-real-time controller published no status within 90 s')
        yield domain
    finally:
        stop(procs)


@pytest.mark.realtime
def test_a_tripped_controller_is_refused_with_the_cause_and_reset_clears_it(no_rt_loop,
                                                                              tmp_path):
    assert _status(no_rt_loop) is not None
    for _ in range(3):
        _inject_torque(no_rt_loop)
        deadline = time.monotonic() + 20.0
        status = _status(no_rt_loop)
        while status['trip_cause'] == 'none' and time.monotonic() < deadline:
            status = _status(no_rt_loop)
        if status['trip_cause'] != 'sensor_timeout':
            break
        _reset(no_rt_loop)  # a stall of this shared machine tripped it first: again
    assert status['trip_cause'] == 'input_conflict', status
    proc = _loading_test(no_rt_loop, 'extra_torque', '--duration', '0.5', '--bag',
                         str(tmp_path / 'refused'), '--wait', '90')
    out, err = _finish(proc, 180.0)
    assert proc.returncode == 1, out + err
    assert 'refused' in err and 'input_conflict' in err and '--reset' in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / 'refused').exists()
    proc = _loading_test(no_rt_loop, 'extra_torque', '--duration', '1.0', '--bag',
                         str(tmp_path / 'reset'), '--wait', '90', '--reset')
    out, err = _finish(proc, 180.0)
    assert 'reset; was tripped by input_conflict' in out, out + err
    # The test ran; on this shared machine a real-time stall may still trip it (3).
    assert proc.returncode in (0, 3), err
    assert read_bag(tmp_path / 'reset').metadata['validity']['valid'] == (proc.returncode == 0)


@pytest.mark.realtime
def test_a_trip_during_the_test_makes_it_invalid_in_output_exit_code_and_bag(no_rt_loop,
                                                                              tmp_path):
    from ptss_aftc.loading.report import main as bag_report
    bag_path = tmp_path / 'tripped'
    # 6 s: on a loaded machine the injector can take seconds to connect, and its fault
    # must land inside the test, not after it.
    proc = _loading_test(no_rt_loop, 'extra_torque', '--duration', '6.0', '--bag',
                         str(bag_path), '--wait', '90', '--reset')
    _wait_recording(proc)
    time.sleep(0.5)
    _inject_torque(no_rt_loop, readers=2)  # the controller and the test's recorder
    out, err = _finish(proc, 180.0)
    assert proc.returncode == 3, out + err
    assert 'INVALID' in out and 'INVALID result, do not use it' in err
    assert 'tripped' in err
    validity = read_bag(bag_path).metadata['validity']
    assert validity['valid'] is False and any('torque_limit' in r or 'tripped' in r
                                              for r in validity['reasons'])
    # bag_report gives no numbers for it unless asked to.
    assert bag_report([str(bag_path), '--out', str(tmp_path / 'rep')]) == 1
    assert not (tmp_path / 'rep').exists()
    assert bag_report([str(bag_path), '--out', str(tmp_path / 'rep'), '--allow-invalid']) == 0
    assert 'INVALID' in (tmp_path / 'rep' / 'report.md').read_text()


# --- a second publisher of els/joint_states; sustained saturation -------------------------

class _RoguePublisher:
    """A plain rclpy node on els/joint_states (another rig or simulator on the same
    domain), in this process, on ``domain``; nothing is sent (it need not be: its
    existence on the graph is what the test counts). Its participant joins the domain
    at once; its publisher comes with :meth:`publish` (a new writer of a known
    participant is announced at once, where a new participant may wait for discovery)."""

    def __init__(self, domain: str, name: str = 'rogue_rig') -> None:
        import rclpy
        from rclpy.context import Context
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(domain))
        self.node = rclpy.create_node(name, context=self.ctx)
        self.pub = None

    def publish(self) -> None:
        from sensor_msgs.msg import JointState
        from ptss_aftc.interface import ELS_JOINT_STATES
        from ptss_aftc.ros.qos import PUBLISHER_QOS
        self.pub = self.node.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)

    def close(self) -> None:
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def test_a_second_publisher_of_joint_states_invalidates_a_run_and_refuses_the_next(tmp_path):
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=True)
    # On the domain before the test starts, publishing only once it records: then the
    # publisher is seen within the run however fast the run goes, and the run can be short
    # (each lockstep step waits on three processes, so on a loaded machine every second
    # of scenario takes tens of seconds of wall time).
    rogue = _RoguePublisher(domain)
    try:
        # It appears during the run: the run is INVALID, with the publishers named.
        bag_path = tmp_path / 'during'
        # --wait 90: the loop's processes starting beside a loaded test run (as no_rt_loop).
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag',
                             str(bag_path), '--mode', 'lockstep', '--wait', '90')
        _wait_recording(proc, timeout=180.0)
        rogue.publish()
        # A lockstep run takes the wall time the machine needs; this only guards a hang.
        out, err = _finish(proc, 300.0)
        assert proc.returncode == 3, out + err
        assert 'INVALID' in out and 'INVALID result, do not use it' in err
        assert '2 publishers on /els/joint_states' in err
        assert '/els_simulator' in err and '/rogue_rig' in err
        validity = read_bag(bag_path).metadata['validity']
        assert validity['valid'] is False
        assert any('/rogue_rig' in r for r in validity['reasons']), validity
        # Still there before the next run: refused, one line naming both, no bag.
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag',
                             str(tmp_path / 'before'), '--mode', 'lockstep', '--wait', '90')
        out, err = _finish(proc, 180.0)
        assert proc.returncode == 1, out + err
        # The controller tripped input_conflict on the rogue; either refusal names both.
        assert ('refused: 2 publishers on /els/joint_states: /els_simulator, /rogue_rig' in err
                or 'refused: controller \'aftc_controller\' is tripped by input_conflict: 2 '
                'publishers on /els/joint_states: /els_simulator (gid ' in err
                and '/rogue_rig (gid ' in err), err
        assert len(err.strip().splitlines()) == 1 and not (tmp_path / 'before').exists()
    finally:
        rogue.close()
        stop(procs)


def test_sustained_saturation_makes_a_lockstep_run_invalid_in_bag_output_and_exit_code(
        tmp_path):
    # The paper preset saturates the ±10 V card on static_6hz; the controller's own
    # loss_of_control trips are switched off, so only loading_test can notice.
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=True, controller_args=(
        '-p', 'aftc.preset:=paper', '-p', 'loss_of_control.saturation_time:=0.0',
        '-p', 'loss_of_control.error_limit:=0.0'))
    try:
        bag_path = tmp_path / 'sat'
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag', str(bag_path),
                             '--mode', 'lockstep', '--wait', '90')
        out, err = _finish(proc, 240.0)
        assert proc.returncode == 3, out + err
        assert 'INVALID' in out and 'INVALID result, do not use it' in err
        assert 'voltage saturated' in err and '--max-saturation 0.05 s' in err
        bag = read_bag(bag_path)
        validity = bag.metadata['validity']
        assert validity['valid'] is False
        assert any('voltage saturated' in r for r in validity['reasons']), validity
        assert not any('tripped' in r for r in validity['reasons']), validity
        sat = bag.metadata['saturation']
        assert sat['voltage_limit'] == 10.0 and sat['longest_s'] > 0.05
        assert sat['ticks'] == len(bag.topic('els/motor_voltage'))
        # The same run with a threshold above its longest saturation is valid.
        longest = sat['longest_s']
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag',
                             str(tmp_path / 'lenient'), '--mode', 'lockstep', '--wait', '90',
                             '--max-saturation', str(longest + 10.0))
        out, err = _finish(proc, 240.0)
        assert proc.returncode == 0, out + err
        assert read_bag(tmp_path / 'lenient').metadata['validity']['valid'] is True
    finally:
        stop(procs)
