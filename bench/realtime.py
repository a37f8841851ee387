"""Real-time benchmark: controller and simulator at 2 kHz on wall-clock timers.

Two configurations, both started as child processes with the venv's python and a
clean environment (so the ROS wheels' start-up re-exec sets LD_LIBRARY_PATH itself):

* ``two_processes``: the real executables, ``python -m ptss_aftc.controller_node`` and
  ``python -m ptss_sim.simulator_node``, with config/*.yaml, talking over DDS;
* ``one_process``: both nodes in one executor in one process (``python -m
  bench.realtime host``, below), with the executor chosen on the command line.

The scenario, :data:`SCENARIO`, is static loading at a quarter of the paper's
amplitude (shaft fixed, xd = 20 sin(2π t) N·m, as in test_integration: the paper's
80 N·m leaves little margin to the 250 N·m trip when a loaded machine stretches the
loop), played by a :class:`~ptss_aftc.scenario_driver.ScenarioDriver` in a third
child process (``python -m bench.realtime drive``). The torque then changes by
several sensor LSBs per sample, which lets the observer tell which sample each
controller tick used (below).

What is measured, and from where (the nodes are not instrumented):

* controller period: differences of the DDS *source timestamps* of consecutive
  aftc/internal messages (one per tick, published right after els/motor_voltage),
  i.e. stamped in the controller process at publication, free of the observer's own
  delivery jitter; publication sequence numbers make lost messages visible;
* rate: ticks (by sequence number) per second of source time;
* command latency, sample to voltage: the tick's publication time minus the header
  stamp of the els/joint_states sample it used. That sample is the one, among those
  stamped in the 5 ms before the tick, whose torque equals the tick's x1 (from
  aftc/internal); ticks whose x1 matches no or several samples are left out (the
  share kept is reported);
* CPU per process: utime + stime from /proc/<pid>/stat over the window.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from ptss_aftc.scenarios import Sine, get_scenario

from .offline import PERIOD, Stats

ROOT = Path(__file__).resolve().parent.parent
CONTROLLER_YAML = ROOT / 'config' / 'aftc_controller.yaml'
SIMULATOR_YAML = ROOT / 'config' / 'els_simulator.yaml'
LATE_FACTOR = 1.5       # a period longer than 1.5 T counts as late
MATCH_WINDOW_NS = 5_000_000
EXECUTORS: tuple[str, ...] = ('events', 'single_threaded', 'multi_threaded')
SCENARIO = replace(get_scenario('static_1hz'), reference=Sine(20.0, 1.0))


def clean_env() -> dict[str, str]:
    """The environment for a child node: no inherited ROS-wheel bootstrap variables,
    this process's ROS_DOMAIN_ID, localhost-only discovery."""
    keep = ('PATH', 'HOME', 'LANG', 'TMPDIR')
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env.update(ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '0'),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=str(ROOT),
               PYTHONUNBUFFERED='1')
    return env


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (s), from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def commands(mode: str, executor: str = 'events') -> list[list[str]]:
    """The child command lines of a configuration."""
    sim_args = ['--ros-args', '--params-file', str(SIMULATOR_YAML), '-p', 'fixed_shaft:=true']
    ctl_args = ['--ros-args', '--params-file', str(CONTROLLER_YAML)]
    if mode == 'two_processes':
        return [[sys.executable, '-m', 'ptss_aftc.controller_node', *ctl_args],
                [sys.executable, '-m', 'ptss_sim.simulator_node', *sim_args]]
    if mode == 'one_process':
        return [[sys.executable, '-m', 'bench.realtime', 'host', '--executor', executor]]
    raise ValueError(f'unknown mode {mode!r}; known: two_processes, one_process')


@dataclass(frozen=True)
class RealtimeResult:
    """One real-time run. Periods and latencies in µs; CPU as a fraction of one core
    per child process (controller first in two_processes)."""

    mode: str
    executor: str
    seconds: float
    rate_hz: float
    period: Stats
    late_share: float
    latency: Stats | None
    latency_kept: float
    cpu: tuple[float, ...]
    lost_messages: int


def _analyse(mode: str, executor: str, seconds: float, internals: list, samples: list,
             cpu: tuple[float, ...]) -> RealtimeResult:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ptss_aftc.controllers import INTERNAL_LABELS

    ix1 = INTERNAL_LABELS.index('x1')
    src = np.array([s for s, _, _ in internals], dtype=np.int64)
    seq = np.array([q for _, q, _ in internals], dtype=np.int64)
    x1 = np.array([deserialize_message(b, Float64MultiArray).data[ix1] for _, _, b in internals])
    consecutive = np.diff(seq) == 1
    periods = np.diff(src)[consecutive] * 1e-3
    rate = (seq[-1] - seq[0]) / ((src[-1] - src[0]) * 1e-9)

    msgs = [deserialize_message(b, JointState) for _, _, b in samples]
    stamp = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs],
                     dtype=np.int64)
    torque = np.array([m.effort[0] for m in msgs])
    order = np.argsort(stamp)
    stamp, torque = stamp[order], torque[order]
    lo = np.searchsorted(stamp, src - MATCH_WINDOW_NS)
    hi = np.searchsorted(stamp, src, side='right')
    latencies = []
    for t, x, a, b in zip(src, x1, lo, hi):
        hits = np.flatnonzero(torque[a:b] == x)
        if hits.size == 1:
            latencies.append((t - stamp[a + hits[0]]) * 1e-3)
    return RealtimeResult(
        mode, executor, seconds, float(rate), Stats.of(periods),
        float(np.mean(periods > LATE_FACTOR * PERIOD * 1e6)),
        Stats.of(latencies) if latencies else None, len(latencies) / len(src), cpu,
        int(np.sum(np.diff(seq) - 1)))


def _poll(subscriptions, stores, heard: dict, record: bool) -> None:
    """Take every queued message of each subscription (raw bytes and DDS MessageInfo)."""
    for sub, store in zip(subscriptions, stores):
        with sub.handle:
            while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                raw, info = taken
                heard[sub.topic_name] += 1
                if record:
                    store.append((info['source_timestamp'],
                                  info['publication_sequence_number'], raw))


def run_realtime(mode: str, seconds: float = 30.0, executor: str = 'events',
                 warmup: float = 2.0, startup_timeout: float = 60.0) -> RealtimeResult:
    """Start the children and the driver, record ``seconds`` after ``warmup`` s of the
    scenario, stop them all (SIGINT).

    The observer polls its subscriptions (reliable, depth 1000) every millisecond
    instead of spinning an executor: it needs the DDS MessageInfo, which the
    EventsExecutor of these wheels cannot pass, and a polling loop costs the machine a
    few per cent of a core where a SingleThreadedExecutor at 4 kHz of messages
    would take half of one from the processes being measured.

    Raises:
        RuntimeError: a child died, or the loop did not come up in ``startup_timeout`` s.
    """
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ptss_aftc.interface import AFTC_INTERNAL, ELS_JOINT_STATES

    cmds = commands(mode, executor)
    cmds.append([sys.executable, '-m', 'bench.realtime', 'drive'])
    logs = [tempfile.TemporaryFile('w+') for _ in cmds]
    procs = [subprocess.Popen(c, env=clean_env(), cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                              text=True) for c, log in zip(cmds, logs)]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    internals: list = []
    samples: list = []
    try:
        observer = Node('bench_observer', context=ctx)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        subs = [observer.create_subscription(Float64MultiArray, AFTC_INTERNAL, lambda _m: None,
                                             qos, raw=True),
                observer.create_subscription(JointState, ELS_JOINT_STATES, lambda _m: None,
                                             qos, raw=True)]
        heard = {s.topic_name: 0 for s in subs}

        def observe(duration: float, record: bool, done=lambda: False) -> bool:
            deadline = time.monotonic() + duration
            while time.monotonic() < deadline and not done():
                _poll(subs, (internals, samples), heard, record)
                for p, log in zip(procs, logs):
                    if p.poll() is not None:
                        log.seek(0)
                        raise RuntimeError(f'{" ".join(p.args[1:4])} exited with {p.returncode}: '
                                           f'{log.read()[-2000:]}')
                time.sleep(0.001)
            return done()

        if not observe(startup_timeout, False, lambda: min(heard.values()) > 100):
            raise RuntimeError(f'{mode}: loop not heard within {startup_timeout} s: {heard}')
        observe(warmup, False)
        cpu0 = [cpu_seconds(p.pid) for p in procs]
        t0 = time.monotonic()
        observe(seconds, True)
        wall = time.monotonic() - t0
        cpu = tuple((cpu_seconds(p.pid) - c) / wall for p, c in zip(procs, cpu0))
    finally:
        rclpy.try_shutdown(context=ctx)
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for log in logs:
            log.close()
    return _analyse(mode, executor, seconds, internals, samples, cpu[:-1])


def drive() -> int:
    """The set-points of :data:`SCENARIO` at 2 kHz (EventsExecutor) until SIGINT."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from ptss_aftc.scenario_driver import ScenarioDriver

    rclpy.init()
    ex = EventsExecutor()
    node = ScenarioDriver(SCENARIO)
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def host(executor: str, args: list[str] | None = None) -> int:
    """Both nodes, configured from config/*.yaml (shaft fixed), on one ``executor``
    in a ``spin_once`` loop until SIGINT."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from ptss_aftc.controller_node import ControllerNode
    from ptss_sim.simulator_node import SimulatorNode

    rclpy.init(args=['--ros-args', '--params-file', str(CONTROLLER_YAML),
                     '--params-file', str(SIMULATOR_YAML), *(args or [])])
    kinds = {'events': EventsExecutor, 'single_threaded': SingleThreadedExecutor,
             'multi_threaded': MultiThreadedExecutor}
    ex = kinds[executor]()
    nodes = [ControllerNode(),
             SimulatorNode(parameter_overrides=[Parameter('fixed_shaft', value=True)])]
    for node in nodes:
        ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        for node in nodes:
            ex.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.realtime')
    sub = parser.add_subparsers(dest='command', required=True)
    h = sub.add_parser('host', help='run both nodes in this process (used by the benchmark)')
    h.add_argument('--executor', choices=EXECUTORS, default='events')
    sub.add_parser('drive', help='play SCENARIO (used by the benchmark)')
    r = sub.add_parser('run', help='one real-time run, printed')
    r.add_argument('mode', choices=('one_process', 'two_processes'))
    r.add_argument('--seconds', type=float, default=5.0)
    r.add_argument('--executor', choices=EXECUTORS, default='events')
    args, ros_args = parser.parse_known_args(argv)
    if args.command == 'host':
        return host(args.executor, ros_args)
    if args.command == 'drive':
        return drive()
    print(run_realtime(args.mode, args.seconds, args.executor))
    return 0


if __name__ == '__main__':
    sys.exit(main())
