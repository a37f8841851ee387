"""``loading_test --player nodes`` against a real-time simulator and controller in their
own processes: the nodes play θd and xd from one play request, the test process
publishes no set-point, and what was recorded follows the scenario.

A stand-in rig at REALTIME_RATE (as test_loading_test.py: three Python processes at
2 kHz starve each other on a 2-core machine; the rate is not what is tested here).
"""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import threading
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from node_procs import clean_env, stop  # noqa: E402
from ptss_aftc.interface import ACTUATOR_COMMAND, TORQUE_REFERENCE  # noqa: E402
from ptss_aftc.loading.bag_reader import read_bag  # noqa: E402
from ptss_aftc.loading.play import PROGRESS_TOPIC  # noqa: E402
from ptss_aftc.loading.loop_record import unpack_blocks  # noqa: E402
from ptss_aftc.loading.record_checks import block_problems  # noqa: E402
from ptss_aftc.loading.scenarios import get_scenario  # noqa: E402
from ptss_aftc.ros.loading_play import PlayClient  # noqa: E402
from ptss_aftc.ros.player_endpoint import PROGRESS_QOS  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
REALTIME_RATE = 250.0
DURATION = 1.5  # three periods of the gradient scenario: its eF needs two
END = 0.2, 0.2  # loading_test's default end phase: ramp, hold (s)


@pytest.fixture(scope='module')
def play_loop():
    """Controller (no-real-time profile, reference.mode scenario) and simulator in real
    time, REALTIME_RATE (loop_delay 1 sample, as test_loading_test.py)."""
    rate = ['-p', f'rate_hz:={REALTIME_RATE}']
    cmds = [[sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args',
             '--params-file', str(ROOT / 'config' / 'aftc_controller_no_rt.yaml'), *rate,
             '-p', 'aftc.loop_delay:=1', '-p', 'reference.mode:=scenario'],
            [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args', *rate]]
    procs = [subprocess.Popen(c, env=clean_env(), cwd=ROOT, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for c in cmds]
    yield os.environ['ROS_DOMAIN_ID']
    stop(procs)


class GraphWatch:
    """A node in this process that lists, while it runs, every node that publishes
    actuator/command or load/torque_reference, and keeps the progress reports."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('graph_watch', context=self.context)
        # topic → endpoint GID → its node's name, the newest seen (an endpoint discovered
        # before its node is named _NODE_NAME_UNKNOWN_ for a moment).
        self._seen: dict[str, dict[bytes, str]] = {ACTUATOR_COMMAND: {}, TORQUE_REFERENCE: {}}
        self.progress: list[str] = []
        self.node.create_subscription(String, PROGRESS_TOPIC,
                                      lambda m: self.progress.append(m.data), PROGRESS_QOS)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run)
        self._thread.start()

    def _run(self) -> None:
        ex = SingleThreadedExecutor(context=self.context)
        ex.add_node(self.node)
        last = 0.0
        while not self._stop.is_set():
            ex.spin_once(timeout_sec=0.01)
            if time.monotonic() - last > 0.02:
                last = time.monotonic()
                for topic, seen in self._seen.items():
                    for info in self.node.get_publishers_info_by_topic('/' + topic):
                        gid = bytes(info.endpoint_gid)
                        if info.node_name != '_NODE_NAME_UNKNOWN_' or gid not in seen:
                            seen[gid] = info.node_name

    @property
    def publishers(self) -> dict[str, set[str]]:
        """topic → the names of the nodes of every publisher seen on it."""
        return {topic: set(seen.values()) for topic, seen in self._seen.items()}

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _follows(values: np.ndarray, f, duration: float, tol: float) -> int:
    """How many of ``values`` (in the order recorded) lie, in that order, on the
    played signal: ``f`` up to ``duration``, then ramped to 0 over END[0] s and held
    (scenario times on a 10 µs grid); the first value off it stops the count. Receive
    times are not used: a loaded recorder takes the messages seconds late."""
    ramp, hold = END
    g = np.arange(0.0, duration + ramp + hold + 1e-3, 1e-5)
    expected = np.where(g <= duration, np.asarray(f(np.minimum(g, duration)), dtype=float),
                        float(f(duration)) * np.clip(1.0 - (g - duration) / ramp, 0.0, 1.0))
    i = 0
    for n, v in enumerate(values):
        hits = np.flatnonzero(np.abs(expected[i:] - v) <= tol)
        if hits.size == 0:
            return n
        i += int(hits[0])
    return len(values)


def test_the_nodes_play_the_scenario_and_loading_test_publishes_no_set_point(play_loop,
                                                                             tmp_path):
    watch = GraphWatch()
    bag_path = tmp_path / 'nodes'
    try:
        proc = subprocess.run(
            [sys.executable, '-m', 'ptss_aftc.ros.loading_test', 'gradient', '--duration',
             str(DURATION), '--reset', '--wait', '30', '--bag', str(bag_path)],
            env=clean_env(play_loop), cwd=ROOT, capture_output=True, text=True, timeout=120.0)
    finally:
        watch.close()
    assert proc.returncode in (0, 3), proc.stdout + proc.stderr
    assert 'played by the nodes' in proc.stdout
    # Only the nodes published set-points, never the test's process (loading_test).
    assert watch.publishers[ACTUATOR_COMMAND] == {'els_simulator'}, watch.publishers
    assert watch.publishers[TORQUE_REFERENCE] == {'aftc_controller'}, watch.publishers
    states = {(d['role'], d['state']) for d in map(__import__('json').loads, watch.progress)}
    assert {('theta_d', 'armed'), ('xd', 'armed'), ('theta_d', 'done'), ('xd', 'done')} <= states
    bag = read_bag(bag_path)
    window = bag.metadata['test_window']
    sc = get_scenario('gradient').with_duration(DURATION)
    # The test recorded the loop's own record: every tick's θd (as the simulator played
    # it on actuator/command) and xd (as the controller played it), not the 2 kHz topics.
    assert ACTUATOR_COMMAND not in bag.series and TORQUE_REFERENCE not in bag.series
    record = unpack_blocks(bag.topic('aftc/loop_record').fields['blocks'])
    # Every set-point of a tick is the played signal's value, in scenario order, from its
    # start through the end phase, and the test's whole range of it was played.
    for values, f in ((record.theta_d, sc.theta_d), (record.xd, sc.xd)):
        values = values[np.r_[True, np.diff(values) != 0]]  # each value once
        scale = float(np.max(np.abs(f(np.linspace(0, DURATION, 1000)))))
        assert values.size > 0.5 * (DURATION + sum(END)) * REALTIME_RATE
        assert _follows(values, f, DURATION, 1e-4 * scale) == values.size
        assert float(np.max(np.abs(values))) > 0.9 * scale
        assert values[-1] == 0.0  # ramped down and held
        # A signal that is not the scenario's does not pass (the check can fail).
        assert _follows(values + 0.01 * scale, f, DURATION, 1e-4 * scale) < values.size
    # The bag's verdict agrees with the loop checks recomputed from what it holds.
    problems = block_problems(record, window['start_ns'], window['end_ns'], REALTIME_RATE)
    validity = bag.metadata['validity']
    assert validity['valid'] == (proc.returncode == 0) and validity['warnings'] == []
    if problems:
        assert not validity['valid'], problems


def test_a_second_play_while_one_runs_and_a_bad_request_are_refused_with_a_reason(play_loop):
    from ptss_aftc.loading.play import EndPhase
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    client = PlayClient(ctx, name='play_probe')
    try:
        assert client.wait(client.matched, 30.0)
        desc = {'name': 'extra_torque', 'duration': 2.0}
        client.arm(desc, EndPhase(0.1, 0.1))
        first = client.test_id
        time.sleep(1.1)  # ids carry the second
        with pytest.raises(Exception, match="refused.*'" + first + "' is running"):
            client.arm(desc, EndPhase(0.1, 0.1))
        # The refused request left the first play running: abort it, then a bad one.
        client.test_id = first
        client.abort()
        client.latest = {}
        assert client.wait(client.done, 10.0), client.progress()
        with pytest.raises(Exception, match='unknown scenario'):
            client.arm({'name': 'no_such'}, EndPhase())
    finally:
        client.destroy()
        rclpy.try_shutdown(context=ctx)


def test_player_nodes_is_refused_in_lockstep_as_a_bad_argument(capsys):
    from ptss_aftc.ros.loading_test import main
    assert main(['extra_torque', '--player', 'nodes', '--mode', 'lockstep']) == 2
    assert 'real time only' in capsys.readouterr().err
