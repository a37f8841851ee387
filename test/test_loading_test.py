"""The ``loading_test`` executable as a separate process against separate controller and
simulator processes: real time (as against a rig) and lockstep (following the
simulator's /clock); clean stops on SIGINT/SIGTERM, a readable bag after SIGKILL; bad
input.

Every process here runs on a test-unique ROS_DOMAIN_ID with localhost-only discovery.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import pytest  # noqa: E402

from ptss_aftc import __version__  # noqa: E402
from ptss_aftc.bagio import read_bag  # noqa: E402
from ptss_aftc.loading_test import RECORDED_TOPICS, main  # noqa: E402

from ros_domains import next_domain  # noqa: E402
from node_procs import clean_env, stop  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LOOP_TOPICS = [t for t in RECORDED_TOPICS if t != '/diagnostics']


def _start_loop(domain: str, lockstep: bool) -> list[subprocess.Popen]:
    """Controller and simulator processes, as their entry points run them."""
    sim_time = ['-p', 'use_sim_time:=true'] if lockstep else []
    cmds = [[sys.executable, '-m', 'ptss_aftc.controller_node', '--ros-args', *sim_time],
            [sys.executable, '-m', 'ptss_sim.simulator_node', '--ros-args',
             '-p', f'lockstep:={"true" if lockstep else "false"}']]
    return [subprocess.Popen(c, env=clean_env(domain), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL) for c in cmds]


@pytest.fixture(scope='module')
def realtime_loop():
    """Controller and simulator in real time on the module's domain (a stand-in rig)."""
    procs = _start_loop(os.environ['ROS_DOMAIN_ID'], lockstep=False)
    yield os.environ['ROS_DOMAIN_ID']
    stop(procs)


def _loading_test(domain: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'ptss_aftc.loading_test', *args],
                            env=clean_env(domain), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_recording(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """Block until the test prints that it records (its controller and sensors are up)."""
    deadline = time.monotonic() + timeout
    line = proc.stdout.readline()
    while 'recording' not in line:
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        line = proc.stdout.readline()


def _check_topics_and_description(bag) -> None:
    for topic in RECORDED_TOPICS:
        assert len(bag.topic(topic)) > 0, topic
    assert bag.metadata['package_version'] == __version__
    assert bag.metadata['scenario']['name'] == 'extra_torque'
    assert bag.metadata['controller_parameters']['controller'] == 'aftc'
    assert bag.metadata['controller_parameters']['aftc.preset'] == 'default'


def test_realtime_run_records_every_topic_stores_its_description_and_prints_metrics(
        realtime_loop, tmp_path):
    bag_path = tmp_path / 'rt'
    proc = _loading_test(realtime_loop, 'extra_torque', '--duration', '1.0', '--bag',
                         str(bag_path), '--wait', '30')
    out, err = proc.communicate(timeout=60.0)
    assert proc.returncode == 0, err
    (last,) = [line for line in out.splitlines() if 'eM =' in line]
    bag = read_bag(bag_path)
    assert bag.warnings == ()
    _check_topics_and_description(bag)
    # Every set-point the test published is in the bag (its own publications, over DDS).
    ticks = int(last.split(' set-points published')[0].rsplit(' ', 1)[1])
    assert len(bag.topic('actuator/command')) == ticks
    assert len(bag.topic('load/torque_reference')) == ticks
    # 1 s of wall time at up to 2 kHz (a loaded machine runs Python timers slower).
    assert 100 <= ticks <= 2001
    assert len(bag.topic('els/joint_states')) > 1000


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_publishing_and_closes_the_bag_cleanly(realtime_loop, tmp_path, sig):
    bag_path = tmp_path / 'sig'
    proc = _loading_test(realtime_loop, 'extra_torque', '--duration', '60', '--bag',
                         str(bag_path), '--storage', 'sqlite3', '--wait', '30')
    _wait_recording(proc)
    time.sleep(1.0)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=20.0)
    assert proc.returncode == 128 + sig, err
    assert 'Traceback' not in err and f'stopped by {sig.name}' in err
    assert (bag_path / 'metadata.yaml').exists() and not (bag_path / '.recording').exists()
    assert any(bag_path.glob('*.db3'))
    bag = read_bag(bag_path)
    assert bag.warnings == ()
    _check_topics_and_description(bag)


def test_sigkill_leaves_a_bag_that_opens_with_all_but_the_last_second(realtime_loop, tmp_path):
    bag_path = tmp_path / 'kill'
    proc = _loading_test(realtime_loop, 'extra_torque', '--duration', '60', '--bag',
                         str(bag_path), '--wait', '30')
    _wait_recording(proc)
    time.sleep(2.0)
    killed_ns = time.time_ns()  # receive times are wall clock, ns since the epoch
    proc.kill()
    proc.communicate(timeout=10.0)
    bag = read_bag(bag_path)
    assert any('did not close cleanly' in w for w in bag.warnings)
    for topic in LOOP_TOPICS:
        newest = int(bag.topic(topic).receive_ns[-1])
        assert killed_ns - newest < 1_000_000_000, (topic, (killed_ns - newest) * 1e-9)


def test_lockstep_against_separate_processes_follows_the_simulator_clock(tmp_path):
    domain = str(next_domain())
    procs = _start_loop(domain, lockstep=True)
    try:
        bag_path = tmp_path / 'ls'
        proc = _loading_test(domain, 'static_6hz', '--duration', '0.5', '--bag', str(bag_path),
                             '--mode', 'lockstep', '--wait', '30')
        out, err = proc.communicate(timeout=60.0)
    finally:
        stop(procs)
    assert proc.returncode == 0, err
    bag = read_bag(bag_path)
    js = bag.topic('els/joint_states')
    # Samples are stamped on the simulator's clock, one control period apart.
    steps = set((js.stamp_ns[1:] - js.stamp_ns[:-1]).tolist())
    assert steps == {500_000}
    # Scenario time is /clock time: the test ran 0.5 s of it, whatever the wall time.
    # (The simulator started before the test existed, so it does not wait for its
    # commands and the clock may step several periods between two driver ticks: the
    # driver then ticks once, hence no count of set-points here.)
    assert (js.stamp_ns[-1] - js.stamp_ns[0]) * 1e-9 >= 0.5
    assert len(bag.topic('actuator/command')) > 0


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
    _, err = proc.communicate(timeout=30.0)
    assert proc.returncode == 1 and "controller node 'nobody' not found" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'b').exists()
