"""``make soak``: a long two-process real-time run with a loading test repeating.

The controller (``--profile rt``: the shipped defaults, ``config/aftc_controller.yaml``;
``--profile no_rt``: ``config/aftc_controller_no_rt.yaml``) and the simulator run as their
entry points with the real-time settings on (``realtime.priority`` 50, memory lock;
where not permitted the nodes say so and run on), and an extra-torque test repeats for
the whole run against them: ``--driver loading_test`` (default), the lab's
``loading_test extra_torque --reset`` (a trip is reported in the results and cleared
for the next test); ``--driver lean``, ``bench.real_loop``'s lean driver (set-points at
1 kHz, the true torque kept, no bag; it resets the controller before each test), for a
machine where loading_test cannot keep up beside the two nodes. Every ``RSS_EVERY`` s the RSS of both processes is read
from /proc; the controller's /diagnostics give trips, loop rate and its own sample-age
percentiles. ``results/soak.md``: per minute, the late-window share (loop rate below
0.95 · rate_hz), sample-age p50/p99/max (periods), eM/eF of the tests that ended in that
minute, RSS of each process; at the end RSS growth from minute 1 on (start-up excluded; the trend, ``rss_growth``)
against the 2 MB target; trip causes, and the last line of each loading test that did not
measure.

Visitors (``--visitors S``, default 10; 0: none): every S s a new participant joins, as
a user's tools do while a test runs, alternately a ``ros2 node list``-like call (a node
that lists the nodes and exits) and a monitor (subscribes to /diagnostics and the loop
topics, lists the controller's parameters through its parameter service, as ``ros2
param list`` does, and holds a writer, never used, on ``loading/play``, as a second
``loading_test`` would, staying :data:`MONITOR_HOLD` s: a joining writer that the nodes'
readers match is what stalled Fast DDS's shared-memory transport; a writer on an input
topic would be a second rig, which the controller trips on, ``input_conflict``). Visitors
are plain rclpy (LOCALHOST: shared memory on their side); the nodes run the package's
DDS default (``ptss_aftc.ros.dds``; ``--transport shm`` for Fast DDS's). The report
adds: visitors joined, trips, the bags missing a sample (els/joint_states header
stamps inside the test window more than one period apart) and the verdict against the
targets (0 trips, no bag missing a sample, RSS growth ≤ 2 MB). Usage: ``python -m
bench.soak [--minutes 10] [--profile rt|no_rt] [--driver loading_test|lean]
[--visitors 10] [--transport default|shm] [--scheduling fifo|default] [--output F]`` (``make soak SOAK_PROFILE=no_rt
SOAK_DRIVER=lean SOAK_VISITORS=0``).
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench.nodes import (PROFILES, ROOT, SCHEDULING, TRANSPORTS, check_children, clean_env,
                         rt_nodes, scheduling_text, start_children, stop_and_read_first_log, stop_children,
                         use_transport)
from bench.output import load_average, private_domain, publish, table_head
from bench.real_loop import LEAN_RATE, SCENARIO, lean_error

RSS_EVERY = 10.0
TEST_SECONDS = 20.0
METRICS = re.compile(r'eM = ([0-9.]+) N·m, eF = ([0-9.]+) N·m')
TRIP_CAUSE = re.compile(r'TRIPPED at 0 V by (\w+)')
PERIOD_NS = 500_000  # the loop's sample period at rate_hz 2000
MONITOR_HOLD = 4.0   # s a monitor visitor stays on the graph
LIST_VISITOR = '''
import time
import rclpy
from rclpy.node import Node
rclpy.init()
node = Node('soak_visitor_list')
end = time.monotonic() + 2.0  # as ros2 node list without its daemon: wait, list, exit
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print(sorted(name for name, _ in node.get_node_names_and_namespaces()))
'''
MONITOR_VISITOR = f'''
import time
import rclpy
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from rcl_interfaces.srv import ListParameters
from std_msgs.msg import Float64, Float64MultiArray, String
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
rclpy.init()
node = Node('soak_visitor_monitor')
for topic, kind in (('/diagnostics', DiagnosticArray), ('els/joint_states', JointState),
                    ('els/motor_voltage', Float64), ('aftc/internal', Float64MultiArray)):
    node.create_subscription(kind, topic, lambda m: None, 10, raw=True)
client = node.create_client(ListParameters, '/aftc_controller/list_parameters')
node.create_publisher(String, 'loading/play', QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
end = time.monotonic() + {MONITOR_HOLD}
future = None
while time.monotonic() < end:
    if future is None and client.service_is_ready():
        future = client.call_async(ListParameters.Request())
    rclpy.spin_once(node, timeout_sec=0.05)
print('listed' if future is not None and future.done() else 'no answer')
'''
VISITORS = (('list', LIST_VISITOR), ('monitor', MONITOR_VISITOR))


def rss_kb(pid: int) -> int:
    with open(f'/proc/{pid}/status', encoding='ascii') as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith('VmRSS'))


def missing_samples(bag_path: Path) -> int:
    """Samples missing from a loading test's bag: els/joint_states header stamps inside
    its test window more than :data:`PERIOD_NS` apart, counted in periods. A bag of the
    loop's own record (a test the nodes played): the ticks missing from its
    aftc/loop_record blocks inside the window (each tick holds the sample it used).

    Raises:
        ptss_aftc.loading.bag_reader.BagError: no such bag, or not readable.
    """
    from ptss_aftc.loading.analysis import loop_record_of
    from ptss_aftc.loading.bag_reader import read_bag

    bag = read_bag(bag_path)
    window = bag.metadata.get('test_window') or {}
    if bag.metadata.get('signals') == 'aftc/loop_record':
        # Every tick's row is in the record unless its block was lost: the ticks missing
        # from it (a hole in their numbers) inside the window.
        rec = loop_record_of(bag)
        ticks, edges = rec.tick, 0
        if 'start_ns' in window:
            inside = (rec.tick_ns >= window['start_ns']) & (rec.tick_ns <= window['end_ns'])
            at = rec.tick_ns[inside]
            ticks = ticks[inside]
            # Ticks before the first recorded one or after the last (none: the window).
            late = (int(at[0]) - window['start_ns'], window['end_ns'] - int(at[-1])) \
                if at.size else (window['end_ns'] - window['start_ns'], 0)
            edges = sum(round(d / PERIOD_NS) for d in late if d > 1.5 * PERIOD_NS)
        return edges + sum(int(b) - int(a) - 1 for a, b in zip(ticks[:-1], ticks[1:])
                           if b - a > 1)
    else:
        stamps = bag.topic('els/joint_states').stamp_ns
    if 'start_ns' in window:
        stamps = stamps[(stamps >= window['start_ns']) & (stamps <= window['end_ns'])]
    steps = [int(d) for d in stamps[1:] - stamps[:-1]]
    return sum(round(d / PERIOD_NS) - 1 for d in steps if d > 1.5 * PERIOD_NS)


def soak(minutes: float, profile: str = 'rt', driver: str = 'loading_test',
         visit: float = 10.0, transport: str = 'default', scheduling: str = 'fifo',
         keep: Path | None = None) -> str:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from ptss_aftc.loading.metrics import tracking_metrics
    from ptss_aftc.loading.scenarios import get_scenario
    from ptss_aftc.ros.qos import PUBLISHER_QOS
    from ptss_aftc.ros.spinning import StopSignals, spin_until

    chosen = use_transport(transport)  # the nodes' (through clean_env) and this process's
    env = clean_env()
    nodes, logs = start_children(rt_nodes(profile, scheduling))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    executor = EventsExecutor(context=ctx)
    node = Node('soak_observer', context=ctx)
    per_min: dict[int, dict] = defaultdict(lambda: defaultdict(list))
    t0 = time.monotonic()

    def minute() -> int:
        return int((time.monotonic() - t0) // 60)

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == 'aftc_controller: torque loop':
                v = {kv.key: kv.value for kv in st.values}
                m = per_min[minute()]
                m['windows'].append(v)
                m['messages'].append(st.message)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, PUBLISHER_QOS)
    executor.add_node(node)
    test = None
    tests = 0
    next_rss = 0.0
    rss: list[tuple[float, int, int]] = []
    failed: list[tuple[int, int, str]] = []
    scratch = tempfile.TemporaryDirectory()
    npz = Path(scratch.name) / 'run.npz'
    bags: list[Path] = []
    visitors: list[subprocess.Popen] = []
    visits: dict[str, int] = defaultdict(int)
    next_visit = visit if visit > 0 else float('inf')

    def measured(out: str) -> tuple[float, float] | None:
        """eM, eF of the test that ended: loading_test's line, or the lean run's data."""
        if driver == 'loading_test':
            hit = METRICS.search(out)
            return (float(hit[1]), float(hit[2])) if hit else None
        try:
            t, e, _ = lean_error(npz)
            m = tracking_metrics(t, e, get_scenario(SCENARIO).period)
        except Exception:  # no data: reported as not measured
            return None
        return m.eM, m.eF

    def supervise() -> bool:
        """Between callbacks: start the next loading test when one ended (keeping its
        numbers), read the RSS when due, check the nodes still run. Never done."""
        nonlocal test, tests, next_rss, next_visit
        if test is None or test.poll() is not None:
            if test is not None:
                out = test.stdout.read()
                em_ef = measured(out) or (None, None)
                per_min[minute()]['tests'].append((test.returncode, *em_ef))
                if test.returncode != 0:
                    last = [ln for ln in out.splitlines() if ln.strip()][-1:] or ['(no output)']
                    failed.append((minute() + 1, test.returncode, last[0][-240:]))
                bags.append(Path(scratch.name) / f'bag{tests}')  # a test that ended
            tests += 1
            npz.unlink(missing_ok=True)
            cmd = ([sys.executable, '-m', 'ptss_aftc.ros.loading_test', 'extra_torque',
                    '--duration', str(TEST_SECONDS), '--reset', '--wait', '30',
                    '--bag', str(Path(scratch.name) / f'bag{tests}')]
                   if driver == 'loading_test' else
                   [sys.executable, '-m', 'bench.real_loop', 'drive', '--duration',
                    str(TEST_SECONDS), '--rate', str(LEAN_RATE), '--npz', str(npz)])
            test = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
        visitors[:] = [v for v in visitors if v.poll() is None]
        if time.monotonic() - t0 >= next_visit:  # on time, even if the last one still runs
            kind, code = VISITORS[sum(visits.values()) % len(VISITORS)]
            visitors.append(subprocess.Popen([sys.executable, '-c', code], env=env, cwd=ROOT,
                                             stdout=subprocess.DEVNULL,
                                             stderr=subprocess.DEVNULL))
            visits[kind] += 1
            next_visit += visit
        if time.monotonic() - t0 >= next_rss:
            rss.append((time.monotonic() - t0, rss_kb(nodes[0].pid), rss_kb(nodes[1].pid)))
            next_rss += RSS_EVERY
        check_children(nodes, logs)
        return False

    try:
        # SIGINT or SIGTERM ends the soak early, with its report.
        with StopSignals() as stop:
            spin_until(executor, supervise, timeout=minutes * 60.0, stop=stop)
    finally:
        stop_children([p for p in (test, *visitors) if p is not None])
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
        ctl_log = stop_and_read_first_log(nodes, logs)
        gaps = bag_gaps(bags if driver == 'loading_test' else [])
        if keep is not None:  # the tests' bags, for a look at the ones missing samples
            shutil.copytree(scratch.name, keep, dirs_exist_ok=True)
        scratch.cleanup()
    return report(minutes, per_min, rss, tests, ctl_log, profile, failed, driver,
                  dict(visits), visit, chosen, gaps, scheduling)


def bag_gaps(bags: list[Path]) -> list[int | None]:
    """:func:`missing_samples` of each bag (None: no bag, or not readable)."""
    from ptss_aftc.loading.bag_reader import BagError

    out: list[int | None] = []
    for bag in bags:
        try:
            out.append(missing_samples(bag))
        except BagError:
            out.append(None)
    return out


def report(minutes: float, per_min, rss, tests: int, ctl_log: str, profile: str = 'rt',
           failed: list[tuple[int, int, str]] = (), driver: str = 'loading_test',
           visits: dict[str, int] | None = None, visit: float = 0.0, chosen: str = '',
           gaps: list[int | None] = (), scheduling: str = 'fifo') -> str:
    load = load_average()
    how = ('`loading_test extra_torque --reset` (eM/eF of the sensor torque, its bag)'
           if driver == 'loading_test' else
           f'`python -m bench.real_loop drive` (set-points at {LEAN_RATE:g} Hz; eM/eF of the '
           'true torque)')
    lines = [f'# Soak: {minutes:g} min, two real-time processes, extra-torque tests '
             f'of {TEST_SECONDS:g} s repeating', '',
             f'Controller parameters: `config/{PROFILES[profile].name}` (`--profile {profile}`), '
             f'both nodes {scheduling_text(scheduling)}, `reference.mode:=scenario`. Tests: {how} (`--driver {driver}`).',
             '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; load average at the end '
             f'{load}; {tests} tests started. {chosen}.', '',
             *table_head('minute', 'windows', 'late windows (< 0.95 · rate)', 'trips',
                         'sample age p50 / p99 / max (periods, worst window)',
                         'tests: eM / eF (N·m)', 'RSS controller / simulator')]
    for k in sorted(per_min):
        m = per_min[k]
        ws = m['windows']
        late = sum(1 for w in ws if w.get('loop_rate_hz', 'n/a') != 'n/a'
                   and float(w['loop_rate_hz']) < 0.95 * 2000.0)
        trips = max((int(w['trips']) for w in ws), default=0)

        def worst(key: str) -> str:
            vals = [float(w[key]) for w in ws if w.get(key, 'n/a') != 'n/a']
            return f'{max(vals):.2f}' if vals else 'n/a'
        tests = ', '.join(f'{em:.2f} / {ef:.2f}' + ('' if rc == 0 else f' (exit {rc})')
                          if em is not None else f'exit {rc}' for rc, em, ef in m['tests'])
        mem = [(c, s) for t, c, s in rss if k * 60 <= t < (k + 1) * 60]
        mem_cell = f'{mem[-1][0] / 1024:.1f} / {mem[-1][1] / 1024:.1f} MB' if mem else ''
        lines.append(f'| {k + 1} | {len(ws)} | {late} | {trips} | {worst("sample_age_p50_periods")}'
                     f' / {worst("sample_age_p99_periods")} / {worst("sample_age_max_periods")}'
                     f' | {tests} | {mem_cell} |')
    after = [r for r in rss if r[0] >= 60.0] or rss
    if after:
        grow = rss_growth(rss)
        ends = [(after[-1][i] - after[0][i]) / 1024 for i in (1, 2)]
        lines += ['', f'RSS growth from {after[0][0]:.0f} s to {after[-1][0]:.0f} s (the trend of '
                  f'{len(after)} readings): controller {grow[0]:+.2f} MB, simulator {grow[1]:+.2f} MB '
                  f'(target ≤ 2 MB each: {"met" if max(grow) <= 2.0 else "**not met**"}); last '
                  f'reading minus first: {ends[0]:+.2f} / {ends[1]:+.2f} MB.']
    trips = [ln for ln in ctl_log.splitlines() if 'TRIPPED' in ln]
    causes: dict[str, int] = defaultdict(int)
    for ln in trips:
        hit = TRIP_CAUSE.search(ln)
        causes[hit[1] if hit else 'unknown'] += 1
    lines += ['', f'Controller log lines with a trip: {len(trips)}' +
              (' (' + ', '.join(f'{c}: {n}' for c, n in sorted(causes.items())) + ')' if trips else '') +
              (f'; first: `{trips[0][-200:]}`' if trips else '')]
    lines += visitors_summary(visits, visit, per_min, gaps, rss, driver)
    if failed:
        lines += ['', 'Loading tests that did not measure (minute, exit code, last line):', '']
        lines += [f'- {m}, exit {rc}: `{last}`' for m, rc, last in failed]
    return '\n'.join(lines) + '\n'


def rss_growth(rss) -> tuple[float, float]:
    """RSS growth (MB) of the controller and the simulator from 60 s on (start-up
    excluded): the least-squares line through the readings, over their span. Under
    mlockall the RSS moves by several MB between readings and comes back (locked
    allocations made and freed); a leak is a trend, and two end readings are two draws of
    that noise. Two readings give their difference; none, 0."""
    after = [r for r in rss if r[0] >= 60.0] or list(rss)
    if len(after) < 2:
        return 0.0, 0.0
    t = np.array([r[0] for r in after], dtype=float)
    span = t[-1] - t[0]
    if span <= 0.0:
        return 0.0, 0.0
    return tuple(float(np.polyfit(t, np.array([r[i] for r in after], dtype=float) / 1024, 1)[0]
                       * span) for i in (1, 2))


def visitors_summary(visits: dict[str, int] | None, visit: float, per_min,
                     gaps: list[int | None], rss, driver: str) -> list[str]:
    """The visitors check: participants joined, trips, bags missing a sample, RSS growth,
    against the targets (0 trips, no bag missing a sample, RSS growth ≤ 2 MB)."""
    trips = max((int(w['trips']) for m in per_min.values() for w in m['windows']), default=0)
    read = [g for g in gaps if g is not None]
    short = [g for g in read if g > 0]
    grow = max(rss_growth(rss))
    joined = ', '.join(f'{n} {k}' for k, n in sorted((visits or {}).items())) or 'none'
    bag_cell = (f'{len(short)} of {len(read)} bags read missing a sample'
                + (f' ({sum(short)} samples)' if short else '')
                + (f'; {len(gaps) - len(read)} tests left no readable bag' if len(read) < len(gaps) else '')
                if driver == 'loading_test' else 'no bags (lean driver)')
    met = trips == 0 and not short and grow <= 2.0
    verdict = ('**not met**' if not met else 'met' if read or driver != 'loading_test'
               else 'not shown (no loading test ended)')
    return ['', f'Visitors (a new participant every {visit:g} s): {joined}. Controller trips '
            f'(its /diagnostics count): {trips}. {bag_cell}. RSS growth (largest): '
            f'{grow:+.2f} MB. Targets (0 trips, no bag missing a sample, RSS growth ≤ 2 MB): '
            f'{verdict}.']


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.soak', description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--profile', choices=sorted(PROFILES), default='rt',
                        help='controller parameter file: rt (aftc_controller.yaml, the shipped '
                             'defaults) or no_rt (aftc_controller_no_rt.yaml)')
    parser.add_argument('--driver', choices=('loading_test', 'lean'), default='loading_test',
                        help="the repeating test: the lab's loading_test, or bench.real_loop's "
                             'lean driver (no bag)')
    parser.add_argument('--visitors', type=float, default=10.0, metavar='S',
                        help='a new participant joins every S s (0: none), alternately a '
                             'node list call and a monitor holding a publisher')
    parser.add_argument('--transport', choices=TRANSPORTS, default='default',
                        help="the nodes' DDS transport: the package default (UDP) or shm")
    parser.add_argument('--scheduling', choices=SCHEDULING, default='fifo',
                        help='fifo: both nodes SCHED_FIFO 50 with memory locked (the two '
                             'real-time processes); default: the default scheduler')
    parser.add_argument('--output', type=Path, default=ROOT / 'results' / 'soak.md')
    parser.add_argument('--keep', type=Path, metavar='DIR', help="copy the tests' bags here")
    args = parser.parse_args(argv)
    private_domain()
    publish(soak(args.minutes, args.profile, args.driver, args.visitors, args.transport,
                 args.scheduling, args.keep),
            args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
