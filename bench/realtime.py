"""Real-time benchmark: controller and simulator at 2 kHz on wall-clock timers.

Two configurations, both started as child processes with the venv's python and a
clean environment (so the ROS wheels' start-up re-exec sets LD_LIBRARY_PATH itself):

* ``two_processes``: the real executables, ``python -m ptss_aftc.ros.controller_node`` and
  ``python -m ptss_sim.ros.simulator_node``, with config/*.yaml, talking over DDS;
* ``one_process``: both nodes in one executor in one process (``python -m
  bench.realtime host``, below), with the executor chosen on the command line;
* ``floor``: as ``two_processes`` with the controller replaced by ``bench.floor``, a
  bare rclpy node with the same interface and a trivial law (what rclpy alone costs).

Extra ROS arguments for the controller (or floor) and for the simulator select the
trigger and the real-time settings of a run (:data:`CONFIGS`).

The scenario, :data:`SCENARIO`, is static loading at a quarter of the paper's
amplitude (shaft fixed, xd = 20 sin(2π t) N·m, as in test_integration: the paper's
80 N·m leaves little margin to the 250 N·m trip when a loaded machine stretches the
loop), played by a :class:`~ptss_aftc.ros.scenario_driver.ScenarioDriver` in a third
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
* CPU per process: utime + stime from /proc/<pid>/stat over the window;
* whether the ticks ran the law: the controller's /diagnostics counters (ticks,
  tripped, waiting, stale) at the first and last report of the window. A tripped
  controller publishes 0 V without computing, so its timing flatters the stack.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from ptss_aftc.loading.scenarios import Sine, get_scenario

from bench.offline import PERIOD, Stats

ROOT = Path(__file__).resolve().parent.parent
CONTROLLER_YAML = ROOT / 'config' / 'aftc_controller.yaml'
SIMULATOR_YAML = ROOT / 'config' / 'els_simulator.yaml'
LATE_FACTOR = 1.5       # a period longer than 1.5 T counts as late
MATCH_WINDOW_NS = 5_000_000
RATE_WINDOW_NS = 1_000_000_000
EXECUTORS: tuple[str, ...] = ('events', 'single_threaded', 'multi_threaded')
SCENARIO = replace(get_scenario('static_1hz'), reference=Sine(20.0, 1.0))
# The shipped sensor_timeout (5 ms, ten periods) latches a trip at the first stall of a
# shared machine, and a tripped controller no longer runs the law: the rest of the run
# would time a loop that does not compute. The benchmark relaxes it so stalls are
# measured, not fatal; trips are still detected and reported. The controller runs the
# latency_tolerant preset, the one docs/lab-setup.md gives for loops without a real-time OS:
# with the default preset the latency of such a loop exceeds its delay margin and the
# run ends in a torque_limit trip (docs/lab-setup.md).
TIMEOUT_ARGS: tuple[str, ...] = ('-p', 'sensor_timeout:=0.05', '-p', 'aftc.preset:=latency_tolerant')


TRANSPORTS = ('default', 'shm')
"""--transport: the package's DDS default (ptss_aftc.ros.dds: UDP on the loopback) or
Fast DDS's shared memory + UDP, which rmw_fastrtps sets for LOCALHOST discovery
(PTSS_DDS_DEFAULTS=0, passed to every child)."""


def use_transport(name: str) -> str:
    """Select ``name`` (:data:`TRANSPORTS`) for this process and, through
    :func:`clean_env`, its children; apply it to this process before its first
    participant (:func:`ptss_aftc.ros.dds.apply`). The choice's log line."""
    from ptss_aftc.ros import dds

    if name not in TRANSPORTS:
        raise ValueError(f'unknown transport {name!r}; known: {", ".join(TRANSPORTS)}')
    if name == 'shm':
        os.environ[dds.OPT_OUT] = '0'
    else:
        os.environ.pop(dds.OPT_OUT, None)
    return dds.apply().line()


def clean_env() -> dict[str, str]:
    """The environment for a child node: no inherited ROS-wheel bootstrap variables,
    this process's ROS_DOMAIN_ID, localhost-only discovery (and PTSS_DDS_DEFAULTS, the
    transport choice of :func:`use_transport`; the nodes apply it themselves)."""
    keep = ('PATH', 'HOME', 'LANG', 'TMPDIR', 'PTSS_DDS_DEFAULTS')
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env.update(ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '0'),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=str(ROOT),
               PYTHONUNBUFFERED='1')
    return env


def start_children(cmds: list[list[str]], first_env: dict[str, str] | None = None
                   ) -> tuple[list[subprocess.Popen], list]:
    """Start each command line as a child in :func:`clean_env` (the first one with
    ``first_env`` added), at the repository root, its output into a temporary file; the
    processes and the files."""
    logs = [tempfile.TemporaryFile('w+') for _ in cmds]
    envs = [clean_env() for _ in cmds]
    envs[0].update(first_env or {})
    procs = [subprocess.Popen(c, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                              text=True) for c, log, env in zip(cmds, logs, envs)]
    return procs, logs


def check_children(procs: list[subprocess.Popen], logs: list) -> None:
    """Raises:
        RuntimeError: a child has exited (with the end of its output).
    """
    for p, log in zip(procs, logs):
        if p.poll() is not None:
            log.seek(0)
            raise RuntimeError(f'{" ".join(p.args[1:4])} exited with {p.returncode}: '
                               f'{log.read()[-2000:]}')


def stop_children(procs: list[subprocess.Popen], timeout: float = 10.0) -> None:
    """SIGINT to every child still running, then wait ``timeout`` s for each before
    killing it."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def stop_and_read_first_log(procs: list[subprocess.Popen], logs: list) -> str:
    """Stop ``procs`` (start_children's), close their logs, return the first one's text
    (the controller's, where it was started first)."""
    stop_children(procs)
    logs[0].seek(0)
    text = logs[0].read()
    for log in logs:
        log.close()
    return text


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (s), from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


RT_ARGS: tuple[str, ...] = ('-p', 'realtime.priority:=50', '-p', 'realtime.lock_memory:=true')
SAMPLE_ARGS: tuple[str, ...] = ('-p', 'trigger:=sample')
# label: (mode, controller (or floor) arguments, simulator arguments)
CONFIGS: dict[str, tuple[str, tuple[str, ...], tuple[str, ...]]] = {
    'floor, timer': ('floor', (), ()),
    'controller, timer': ('two_processes', (), ()),
    'controller, sample': ('two_processes', SAMPLE_ARGS, ()),
    'floor, timer, priority 50': ('floor', RT_ARGS, RT_ARGS),
    'controller, timer, priority 50': ('two_processes', RT_ARGS, RT_ARGS),
    'floor, sample, priority 50': ('floor', SAMPLE_ARGS + RT_ARGS, RT_ARGS),
    'controller, sample, priority 50': ('two_processes', SAMPLE_ARGS + RT_ARGS, RT_ARGS),
}


def commands(mode: str, executor: str = 'events', ctl_extra: tuple[str, ...] = (),
             sim_extra: tuple[str, ...] = ()) -> list[list[str]]:
    """The child command lines of a configuration."""
    sim_args = ['--ros-args', '--params-file', str(SIMULATOR_YAML), '-p', 'fixed_shaft:=true',
                *sim_extra]
    ctl_args = ['--ros-args', '--params-file', str(CONTROLLER_YAML), *TIMEOUT_ARGS, *ctl_extra]
    if mode == 'two_processes':
        return [[sys.executable, '-m', 'ptss_aftc.ros.controller_node', *ctl_args],
                [sys.executable, '-m', 'ptss_sim.ros.simulator_node', *sim_args]]
    if mode == 'floor':
        return [[sys.executable, '-m', 'bench.floor', '--ros-args', *ctl_extra],
                [sys.executable, '-m', 'ptss_sim.ros.simulator_node', *sim_args]]
    if mode == 'one_process':
        return [[sys.executable, '-m', 'bench.realtime', 'host', '--executor', executor]]
    raise ValueError(f'unknown mode {mode!r}; known: two_processes, one_process, floor')


@dataclass(frozen=True)
class RealtimeResult:
    """One real-time run. Periods and latencies in µs; CPU as a fraction of one core
    per child process (controller first in two_processes)."""

    mode: str
    executor: str
    seconds: float
    rate_hz: float
    rate_p1_hz: float | None  # 1st percentile of the rates of 1 s windows: the slow tail
    period: Stats
    late_share: float
    latency: Stats | None
    latency_kept: float
    cpu: tuple[float, ...]
    lost_messages: int
    law_share: float | None   # ticks that ran the control law (not tripped/waiting/stale)
    trip_cause: str           # the controller's trip_cause at the end ('none': no trip)
    cpu_harness: tuple[float, float] = (math.nan, math.nan)  # driver, observer (cores)
    load: float = math.nan    # 1-minute load average at the end of the run


@dataclass(frozen=True)
class LoopTiming:
    """What the records of one run say: rate (Hz), periods and latencies (µs), the
    share of ticks whose sample was identified, and messages the observer never saw."""

    rate_hz: float
    window_rates_hz: np.ndarray
    periods_us: np.ndarray
    latencies_us: np.ndarray
    matched_share: float
    lost: int


def loop_timing(tick_ns, tick_seq, tick_x1, sample_ns, sample_torque) -> LoopTiming:
    """Controller timing from the ticks' publication times (ns) and sequence numbers,
    the torque x1 each tick used, and the samples' stamps (ns) and torques.

    Periods are taken only between consecutive sequence numbers; the rate also per
    RATE_WINDOW_NS window of publication time (full windows only). A tick's sample is
    the one stamped at most MATCH_WINDOW_NS before it whose torque equals x1; ticks
    with no such sample, or with several, get no latency.
    """
    tick_ns = np.asarray(tick_ns, dtype=np.int64)
    tick_seq = np.asarray(tick_seq, dtype=np.int64)
    gaps = np.diff(tick_seq)
    periods = np.diff(tick_ns)[gaps == 1] * 1e-3
    rate = (tick_seq[-1] - tick_seq[0]) / ((tick_ns[-1] - tick_ns[0]) * 1e-9)
    edges = np.searchsorted(tick_ns, np.arange(tick_ns[0], tick_ns[-1], RATE_WINDOW_NS))
    window_rates = [(tick_seq[b] - tick_seq[a]) / ((tick_ns[b] - tick_ns[a]) * 1e-9)
                    for a, b in zip(edges[:-1], edges[1:])]
    order = np.argsort(sample_ns)
    stamp = np.asarray(sample_ns, dtype=np.int64)[order]
    torque = np.asarray(sample_torque, dtype=float)[order]
    lo = np.searchsorted(stamp, tick_ns - MATCH_WINDOW_NS)
    hi = np.searchsorted(stamp, tick_ns, side='right')
    latencies = []
    for t, x, a, b in zip(tick_ns, tick_x1, lo, hi):
        hits = np.flatnonzero(torque[a:b] == x)
        if hits.size == 1:
            latencies.append((t - stamp[a + hits[0]]) * 1e-3)
    return LoopTiming(float(rate), np.asarray(window_rates), periods, np.asarray(latencies),
                      len(latencies) / len(tick_ns), int(np.sum(gaps - 1)))


def _controller_counts(raw: bytes) -> dict[str, str]:
    """The key-value pairs of the controller's status in a /diagnostics message."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    msg = deserialize_message(raw, DiagnosticArray)
    for status in msg.status:
        if status.name == 'aftc_controller: torque loop':
            return {kv.key: kv.value for kv in status.values}
    return {}


def _law_share(first: dict[str, str], last: dict[str, str]) -> float | None:
    """Share of the ticks between two /diagnostics reports that ran the control law."""
    def delta(key: str) -> int:
        return int(last.get(key, 0)) - int(first.get(key, 0))
    ticks = delta('ticks')
    if ticks <= 0:
        return None
    skipped = delta('tripped_ticks') + delta('waiting_ticks') + delta('stale_ticks')
    return 1.0 - skipped / ticks


def _analyse(mode: str, executor: str, seconds: float, internals: list, samples: list,
             diagnostics: list, cpu: tuple[float, ...]) -> RealtimeResult:
    """Deserialize the recorded messages and summarize them (:func:`loop_timing`)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ptss_aftc.control.control_input import INTERNAL_LABELS

    if not internals or not samples:
        raise RuntimeError(f'{mode}: nothing recorded ({len(internals)} ticks, '
                           f'{len(samples)} samples)')
    ix1 = INTERNAL_LABELS.index('x1')
    x1 = [deserialize_message(b, Float64MultiArray).data[ix1] for _, _, b in internals]
    msgs = [deserialize_message(b, JointState) for _, _, b in samples]
    timing = loop_timing(
        [s for s, _, _ in internals], [q for _, q, _ in internals], x1,
        [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs],
        [m.effort[0] for m in msgs])
    periods = timing.periods_us
    reports = [_controller_counts(b) for _, _, b in diagnostics]
    reports = [r for r in reports if r]
    law = _law_share(reports[0], reports[-1]) if len(reports) > 1 else None
    return RealtimeResult(
        mode, executor, seconds, timing.rate_hz,
        float(np.percentile(timing.window_rates_hz, 1)) if timing.window_rates_hz.size else None,
        Stats.of(periods),
        float(np.mean(periods > LATE_FACTOR * PERIOD * 1e6)),
        Stats.of(timing.latencies_us) if timing.latencies_us.size else None,
        timing.matched_share, cpu, timing.lost, law,
        reports[-1].get('trip_cause', 'unknown') if reports
        else ('n/a' if mode == 'floor' else 'unknown'))


def _poll(subscriptions, stores, heard: dict, record) -> None:
    """Take every queued message of each subscription (raw bytes and DDS MessageInfo),
    keeping them in the matching store where the matching ``record`` flag is set."""
    for sub, store, keep in zip(subscriptions, stores, record):
        with sub.handle:
            while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                raw, info = taken
                heard[sub.topic_name] += 1
                if keep:
                    store.append((info['source_timestamp'],
                                  info['publication_sequence_number'], raw))


def reset_controller(node, attempts: int = 10, timeout: float = 5.0,
                     wait: float | None = None) -> bool:
    """Call the controller's ~/reset until it succeeds (it refuses while a sample is
    late): up to ``attempts`` calls 0.2 s apart, each reply awaited ``timeout`` s on a
    private executor, the service ``wait`` s (default ``timeout``); whether a reset
    went through."""
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, '/aftc_controller/reset')
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        if not client.wait_for_service(timeout_sec=timeout if wait is None else wait):
            return False
        for _ in range(attempts):
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=timeout)
            if future.done() and future.result().success:
                return True
            time.sleep(0.2)
        return False
    finally:
        executor.remove_node(node)
        node.destroy_client(client)


def _reset_if_tripped(node, reports: list, attempts: int = 10, timeout: float = 5.0) -> bool:
    """Call the controller's ~/reset (:func:`reset_controller`) if its newest
    /diagnostics report in ``reports`` shows a trip (start-up of the processes can stall
    a sample past sensor_timeout); whether a reset went through. A trip that stays is
    reported, not raised."""
    counts = [c for c in (_controller_counts(b) for _, _, b in reports[-3:]) if c]
    if not counts or counts[-1].get('trip_cause', 'none') == 'none':
        return False
    return reset_controller(node, attempts, timeout)


def run_realtime(mode: str, seconds: float = 30.0, executor: str = 'events',
                 warmup: float = 2.0, startup_timeout: float = 60.0,
                 ctl_extra: tuple[str, ...] = (), sim_extra: tuple[str, ...] = (),
                 ctl_env: dict[str, str] | None = None) -> RealtimeResult:
    """Start the children and the driver, record ``seconds`` after ``warmup`` s of the
    scenario, stop them all (SIGINT). ``ctl_env``: more environment for the controller
    (or floor) process only, e.g. PTSS_NO_JIT=1.

    The observer polls its subscriptions (reliable, depth 1000) every millisecond
    instead of spinning an executor: it needs the DDS MessageInfo, which the
    EventsExecutor of these wheels cannot pass, and a polling loop costs about a tenth
    of a core (reported as the observer's CPU) where a SingleThreadedExecutor at 4 kHz
    of messages fell behind and took far more from the processes being measured.

    Raises:
        RuntimeError: a child died, or the loop did not come up in ``startup_timeout`` s.
    """
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ptss_aftc.interface import AFTC_INTERNAL, ELS_JOINT_STATES

    cmds = commands(mode, executor, ctl_extra, sim_extra)
    cmds.append([sys.executable, '-m', 'bench.realtime', 'drive'])
    procs, logs = start_children(cmds, ctl_env)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    internals: list = []
    samples: list = []
    diagnostics: list = []
    try:
        observer = Node('bench_observer', context=ctx)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        subs = [observer.create_subscription(Float64MultiArray, AFTC_INTERNAL, lambda _m: None,
                                             qos, raw=True),
                observer.create_subscription(JointState, ELS_JOINT_STATES, lambda _m: None,
                                             qos, raw=True),
                observer.create_subscription(DiagnosticArray, '/diagnostics', lambda _m: None,
                                             qos, raw=True)]
        heard = {s.topic_name: 0 for s in subs}

        def observe(duration: float, record: bool, done=lambda: False) -> bool:
            deadline = time.monotonic() + duration
            while time.monotonic() < deadline and not done():
                _poll(subs, (internals, samples, diagnostics), heard, (record, record, True))
                check_children(procs, logs)
                time.sleep(0.001)
            return done()

        if not observe(startup_timeout, False,
                       lambda: min(heard[s.topic_name] for s in subs[:2]) > 100):
            raise RuntimeError(f'{mode}: loop not heard within {startup_timeout} s: {heard}')
        observe(warmup, False)
        if _reset_if_tripped(observer, diagnostics):
            observe(warmup, False)
        del diagnostics[:]
        pids = [p.pid for p in procs] + [os.getpid()]
        cpu0 = [cpu_seconds(pid) for pid in pids]
        t0 = time.monotonic()
        observe(seconds, True)
        wall = time.monotonic() - t0
        cpu = tuple((cpu_seconds(pid) - c) / wall for pid, c in zip(pids, cpu0))
    finally:
        rclpy.try_shutdown(context=ctx)
        stop_children(procs)
        for log in logs:
            log.close()
    result = _analyse(mode, executor, seconds, internals, samples, diagnostics, cpu[:-2])
    return replace(result, cpu_harness=(cpu[-2], cpu[-1]), load=os.getloadavg()[0])


def drive() -> int:
    """The set-points of :data:`SCENARIO` at 2 kHz (EventsExecutor) until SIGINT or
    SIGTERM."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ptss_aftc.ros import dds
    from ptss_aftc.ros.scenario_driver import ScenarioDriver
    from ptss_aftc.ros.spinning import StopSignals, spin

    dds.apply()  # a child process's entry point, as the nodes' run_node does
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    with StopSignals() as stop:
        node = ScenarioDriver(SCENARIO)
        try:
            spin(node, stop)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


def host(executor: str, args: list[str] | None = None) -> int:
    """Both nodes, configured from config/*.yaml (shaft fixed, TIMEOUT_ARGS), on one
    ``executor`` in the package's spin loop until SIGINT or SIGTERM."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ptss_aftc.ros import dds
    from ptss_aftc.ros.controller_node import ControllerNode
    from ptss_aftc.ros.spinning import StopSignals, spin_until
    from ptss_sim.ros.simulator_node import SimulatorNode

    dds.apply()
    rclpy.init(args=['--ros-args', '--params-file', str(CONTROLLER_YAML),
                     '--params-file', str(SIMULATOR_YAML), *TIMEOUT_ARGS, *(args or [])],
               signal_handler_options=SignalHandlerOptions.NO)
    kinds = {'events': EventsExecutor, 'single_threaded': SingleThreadedExecutor,
             'multi_threaded': MultiThreadedExecutor}
    with StopSignals() as stop:
        ex = kinds[executor]()
        nodes = [ControllerNode(),
                 SimulatorNode(parameter_overrides=[Parameter('fixed_shaft', value=True)])]
        for node in nodes:
            ex.add_node(node)
        try:
            spin_until(ex, lambda: False, stop=stop)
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
    r.add_argument('mode', choices=('one_process', 'two_processes', 'floor'))
    r.add_argument('--seconds', type=float, default=5.0)
    r.add_argument('--executor', choices=EXECUTORS, default='events')
    r.add_argument('--transport', choices=TRANSPORTS, default='default',
                   help="every participant's DDS transport: the package default (UDP) or "
                        "shared memory (Fast DDS's, PTSS_DDS_DEFAULTS=0)")
    r.add_argument('--priority', action='store_true',
                   help='the controller and the simulator with RT_ARGS (SCHED_FIFO 50)')
    args, ros_args = parser.parse_known_args(argv)
    if args.command == 'host':
        return host(args.executor, ros_args)
    if args.command == 'drive':
        return drive()
    print(use_transport(args.transport))
    rt = RT_ARGS if args.priority else ()
    print(run_realtime(args.mode, args.seconds, args.executor, ctl_extra=(*ros_args, *rt),
                       sim_extra=rt))
    return 0


if __name__ == '__main__':
    sys.exit(main())
