"""``make soak``: a long two-process real-time run with a loading test repeating.

The controller (default preset, shipped parameters) and the simulator run as their
entry points with the real-time settings on (``realtime.priority`` 50, memory lock;
where not permitted the nodes say so and run on), and ``loading_test extra_torque``
repeats for the whole run against them (``--reset``: a trip is reported in the results
and cleared for the next test). Every ``RSS_EVERY`` s the RSS of both processes is read
from /proc; the controller's /diagnostics give trips, loop rate and its own sample-age
percentiles. ``results/soak.md``: per minute, the late-window share (loop rate below
0.95 · rate_hz), sample-age p50/p99/max (periods), eM/eF of the tests that ended in that
minute, RSS of each process; at the end RSS growth from minute 1 (start-up excluded)
against the 2 MB target. Usage: ``python -m bench.soak [--minutes 10] [--output F]``.
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

from bench.output import load_average, private_domain, publish, table_head
from bench.realtime import (CONTROLLER_YAML, ROOT, SIMULATOR_YAML, check_children, clean_env,
                            start_children, stop_children)

RT = ['-p', 'realtime.priority:=50', '-p', 'realtime.lock_memory:=true']
RSS_EVERY = 10.0
TEST_SECONDS = 20.0
METRICS = re.compile(r'eM = ([0-9.]+) N·m, eF = ([0-9.]+) N·m')


def rss_kb(pid: int) -> int:
    with open(f'/proc/{pid}/status', encoding='ascii') as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith('VmRSS'))


def soak(minutes: float) -> str:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from ptss_aftc.ros.qos import PUBLISHER_QOS
    from ptss_aftc.ros.spinning import StopSignals, spin_until

    env = clean_env()
    nodes, logs = start_children([
        [sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args',
         '--params-file', str(CONTROLLER_YAML), *RT],
        [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args',
         '--params-file', str(SIMULATOR_YAML), *RT]])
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
            if st.name.startswith('aftc_controller'):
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

    def supervise() -> bool:
        """Between callbacks: start the next loading test when one ended (keeping its
        numbers), read the RSS when due, check the nodes still run. Never done."""
        nonlocal test, tests, next_rss
        if test is None or test.poll() is not None:
            if test is not None:
                hit = METRICS.search(test.stdout.read())
                per_min[minute()]['tests'].append((test.returncode,
                                                   float(hit[1]) if hit else None,
                                                   float(hit[2]) if hit else None))
            tests += 1
            test = subprocess.Popen(
                [sys.executable, '-m', 'ptss_aftc.ros.loading_test', 'extra_torque',
                 '--duration', str(TEST_SECONDS), '--reset', '--wait', '30',
                 '--bag', str(Path(tempfile.mkdtemp()) / 'bag')],
                env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                text=True)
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
        if test is not None:
            stop_children([test])
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
        stop_children(nodes)
        logs[0].seek(0)
        ctl_log = logs[0].read()
        for log in logs:
            log.close()
    return report(minutes, per_min, rss, tests, ctl_log)


def report(minutes: float, per_min, rss, tests: int, ctl_log: str) -> str:
    load = load_average()
    lines = [f'# Soak: {minutes:g} min, two processes, real-time settings, extra-torque tests '
             f'of {TEST_SECONDS:g} s repeating', '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; load average at the end '
             f'{load}; {tests} loading tests started.', '',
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
        grow = [(after[-1][i] - after[0][i]) / 1024 for i in (1, 2)]
        lines += ['', f'RSS growth from {after[0][0]:.0f} s to {after[-1][0]:.0f} s: controller '
                  f'{grow[0]:+.2f} MB, simulator {grow[1]:+.2f} MB (target ≤ 2 MB each: '
                  f'{"met" if max(grow) <= 2.0 else "**not met**"}).']
    trips = [ln for ln in ctl_log.splitlines() if 'TRIPPED' in ln]
    lines += ['', f'Controller log lines with a trip: {len(trips)}' +
              (f'; first: `{trips[0][-200:]}`' if trips else '')]
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.soak', description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--output', type=Path, default=ROOT / 'results' / 'soak.md')
    args = parser.parse_args(argv)
    private_domain()
    publish(soak(args.minutes), args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
