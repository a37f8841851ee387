"""Real-time benchmark: controller and simulator at 2 kHz on wall-clock timers.

Three configurations, started as child processes (bench.nodes: the venv's python, a
clean environment):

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

What is measured, and from where: bench.loop_timing.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import os
import sys
import time

from ptss_aftc.loading.scenarios import Sine, get_scenario

from bench.loop_timing import RealtimeResult, analyse, controller_counts
from bench.nodes import (CONTROLLER_YAML, RT_ARGS, SIMULATOR_YAML, TRANSPORTS, check_children,
                         reset_controller, start_children, stop_children, use_transport)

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


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (s), from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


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


def _reset_if_tripped(node, reports: list, attempts: int = 10, timeout: float = 5.0) -> bool:
    """Call the controller's ~/reset (:func:`reset_controller`) if its newest
    /diagnostics report in ``reports`` shows a trip (start-up of the processes can stall
    a sample past sensor_timeout); whether a reset went through. A trip that stays is
    reported, not raised."""
    counts = [c for c in (controller_counts(b) for _, _, b in reports[-3:]) if c]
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
    result = analyse(mode, executor, seconds, internals, samples, diagnostics, cpu[:-2])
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
