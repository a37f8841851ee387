"""``make bench``: how much of the paper's 500 µs sample period the Python stack uses.

Prints one Markdown table, each figure beside its target, and writes it to
results/bench.md with the machine it ran on:

1. core ``step`` cost per controller (µs per call, and share of the period);
2. batch closed loop (no ROS), 10 s extra-torque experiment, default plant sub-step;
3. ROS lockstep closed loop (both nodes + driver on one executor): sim s per wall s,
   and as a ratio to the floor of the same graph with no work (bench/lockstep_floor.py);
4. real time at 2 kHz, in one process and in two processes over DDS: rate, period,
   late periods, sample-to-voltage latency, CPU per process (bench/realtime.py);
5. ratios of figures measured in the same run, and the executor comparison behind
   the choice of the EventsExecutor.

Medians and p99 are over every call (1), every run (2, 3; with 5 runs the p99 is
close to the worst run) or every period and tick (4). Usage:
``python -m bench.run [--quick] [--output results/bench.md]``.
"""
from __future__ import annotations

import argparse
from datetime import datetime, timezone
import math
import os
from pathlib import Path
import platform
import sys
import time

from bench import study as study_bench
from bench.output import load_average, private_domain, publish, table_head
from bench.offline import PERIOD, STEP_CONTROLLERS, batch_runs, lockstep_runs, step_costs
from bench.realtime import CONFIGS, EXECUTORS, RealtimeResult, run_realtime

ROOT = Path(__file__).resolve().parent.parent
PERIOD_US = PERIOD * 1e6


def machine() -> str:
    """One line: CPU model, cores, OS, Python, rclpy, load average."""
    model = 'unknown CPU'
    try:
        with open('/proc/cpuinfo', encoding='ascii', errors='replace') as fh:
            model = next(line.split(':', 1)[1].strip() for line in fh
                         if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    try:
        from importlib.metadata import version
        rclpy_version = version('ros-jazzy-rclpy')
    except Exception:  # the package name differs between wheel builds
        rclpy_version = 'unknown'
    load = load_average()
    return (f'{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, '
            f'Python {platform.python_version()} ({platform.python_implementation()}), '
            f'rclpy wheels {rclpy_version}; load average (1/5/15 min) {load}')


def _us(x: float) -> str:
    return f'{x:.1f} µs' if x < 1000 else f'{x / 1000:.2f} ms'


def _ok(good: bool) -> str:
    return 'met' if good else '**not met**'


def _rt_rows(r: RealtimeResult | str, label: str) -> list[str]:
    if isinstance(r, str):
        return [f'| 4 | {label} | failed: {r} | | ≥ 1995 Hz | **not measured** |']
    lat = r.latency
    lat_cell = (f'{_us(lat.median)} | {_us(lat.p99)}' if lat else 'n/a | n/a')
    cpu = ', '.join(f'{c * 100:.0f} %' for c in r.cpu)
    per_tick = r.cpu[0] / r.rate_hz * 1e6
    who = 'controller, simulator' if len(r.cpu) > 1 else 'both nodes'
    slow = '—' if r.rate_p1_hz is None else f'{r.rate_p1_hz:.1f} Hz'
    law = ('law ran in ? of the ticks' if r.law_share is None
           else f'law ran in {r.law_share * 100:.1f} % of the ticks')
    if r.trip_cause != 'none':
        law = f'**controller tripped ({r.trip_cause})**: {law}'
    return [
        f'| 4 | {label}: controller rate (whole run; p1 of 1 s windows) | {r.rate_hz:.1f} Hz | '
        f'{slow} | ≥ 1995 Hz | {_ok(r.rate_hz >= 1995.0)} |',
        f'| 4 | {label}: period (n = {r.period.n}, {r.lost_messages} unseen) | '
        f'{_us(r.period.median)} | '
        f'{_us(r.period.p99)} (max {_us(r.period.max)}) | p99 ≤ 650 µs | '
        f'{_ok(r.period.p99 <= 650.0)} |',
        f'| 4 | {label}: periods > 1.5 T | {r.late_share * 100:.2f} % | — | < 0.5 % | '
        f'{_ok(r.late_share < 0.005)} |',
        f'| 4 | {label}: latency sample → voltage ({r.latency_kept * 100:.0f} % of ticks '
        f'matched) | {lat_cell} | — | {law} |',
        f'| 4 | {label}: CPU per process ({who}) | {cpu} of a core | — | — | '
        f'{"controller" if len(r.cpu) > 1 else "the"} process: {_us(per_tick)} CPU per tick '
        f'= {per_tick / PERIOD_US * 100:.0f} % of T; harness: driver '
        f'{r.cpu_harness[0] * 100:.0f} %, observer {r.cpu_harness[1] * 100:.0f} % |',
    ]


def _targets(label: str, r: RealtimeResult) -> str:
    """The issue's targets for a two-process run: met or not, by name."""
    rt = 'priority 50' in label
    lat = r.latency.p99 if r.latency else math.inf
    checks = ([('rate ≥ 1995 Hz', r.rate_hz >= 1995.0), ('p99 ≤ 600 µs', r.period.p99 <= 600.0),
               ('late < 0.5 %', r.late_share < 0.005)] if rt else
              [('rate ≥ 1990 Hz', r.rate_hz >= 1990.0), ('late < 2 %', r.late_share < 0.02)])
    if rt and 'controller' in label:
        checks.append(('latency p99 ≤ 300 µs', lat <= 300.0) if 'sample' in label
                      else ('latency p99 ≤ 2 T', lat <= 2 * PERIOD_US))
    return ', '.join(f'{name}: {"met" if ok else "**not met**"}' for name, ok in checks)


def floor_table(results: dict[str, RealtimeResult | str], seconds: float) -> list[str]:
    """The controller against the floor (bench/floor.py), two processes each."""
    lines = ['', f'### Real time, two processes, {seconds:.0f} s each: the controller against '
             f'the floor', '',
             'CPU per tick: the controller (or floor) process\'s CPU time over its ticks. '
             'Ratios: to the floor run with the same trigger and priority (target ≤ 1.2×).', '',
             *table_head('run', 'rate', 'period p50', 'period p99', '> 1.5 T', 'latency p50',
                         'latency p99', 'CPU per tick', '× floor (CPU, p99)', 'load avg',
                         'targets')]
    for label, r in results.items():
        if isinstance(r, str):
            lines.append(f'| {label} | failed: {r} | | | | | | | | | |')
            continue
        tick = r.cpu[0] / r.rate_hz * 1e6
        floor = results.get(label.replace('controller', 'floor'))
        if label.startswith('floor') or isinstance(floor, str) or floor is None:
            if label.startswith('controller') and 'sample' in label and 'priority' not in label:
                floor = results.get('floor, timer')
            else:
                floor = None
        ratio = '—'
        if floor is not None and not isinstance(floor, str):
            ftick = floor.cpu[0] / floor.rate_hz * 1e6
            ratio = f'{tick / ftick:.2f}×, {r.period.p99 / floor.period.p99:.2f}×'
        lat = (f'{_us(r.latency.median)} | {_us(r.latency.p99)}' if r.latency else 'n/a | n/a')
        trip = '' if r.trip_cause in ('none', 'n/a') else f'; **tripped ({r.trip_cause})**'
        lines.append(f'| {label} | {r.rate_hz:.1f} Hz | {_us(r.period.median)} | '
                     f'{_us(r.period.p99)} | {r.late_share * 100:.2f} % | {lat} | {_us(tick)} | '
                     f'{ratio} | {r.load:.2f} | {_targets(label, r)}{trip} |')
    return lines


def bench(quick: bool) -> str:
    """Run every benchmark and return the Markdown report."""
    repeats = 2 if quick else 5
    rt_seconds = 3.0 if quick else 30.0
    exec_seconds = 3.0 if quick else 5.0
    started = datetime.now(timezone.utc)
    t0 = time.monotonic()
    header = machine()

    def say(what: str) -> None:
        print(f'  [{time.monotonic() - t0:5.0f} s] {what}', file=sys.stderr, flush=True)

    say('core step costs')
    steps = step_costs(repeats)
    say('batch closed loop')
    batch = batch_runs(repeats)
    say('ROS lockstep closed loop')
    lock = lockstep_runs(repeats)
    rt = {}
    for mode in ('one_process', 'two_processes'):
        say(f'real time, {mode}, {rt_seconds:.0f} s')
        try:
            rt[mode] = run_realtime(mode, rt_seconds)
        except RuntimeError as exc:
            rt[mode] = str(exc).splitlines()[0]
    floors: dict[str, RealtimeResult | str] = {}
    for label, (mode, ctl_extra, sim_extra) in CONFIGS.items():
        say(f'real time, {label}, {rt_seconds:.0f} s')
        try:
            floors[label] = run_realtime(mode, rt_seconds, ctl_extra=ctl_extra,
                                         sim_extra=sim_extra)
        except RuntimeError as exc:
            floors[label] = str(exc).splitlines()[0]
    execs = {}
    for ex in EXECUTORS:
        say(f'executor comparison: {ex}, one process, {exec_seconds:.0f} s')
        try:
            execs[ex] = run_realtime('one_process', exec_seconds, ex)
        except RuntimeError as exc:
            execs[ex] = str(exc).splitlines()[0]

    lines = [f'## Benchmark: Python stack vs the 2 kHz loop (T = {PERIOD_US:.0f} µs)', '',
             f'Run {started:%Y-%m-%d %H:%M} UTC on {header}.'
             + (' **Quick mode** (short runs): not for the record.' if quick else ''), '',
             *table_head('#', 'figure', 'median', 'p99', 'target', 'verdict / ratio')]
    for label, _ in STEP_CONTROLLERS:
        s = steps[label]
        target = 'median ≤ 15 µs' if label == 'AFTC, default preset' else '—'
        verdict = _ok(s.median <= 15.0) if target != '—' else ''
        lines.append(f'| 1 | step cost, {label} (n = {s.n}) | {_us(s.median)} = '
                     f'{s.median / PERIOD_US * 100:.1f} % of T | {_us(s.p99)} = '
                     f'{s.p99 / PERIOD_US * 100:.1f} % of T | {target} | {verdict} |')
    speed = [batch.sim_seconds / w for w in (batch.wall.median, batch.wall.p99)]
    lines.append(f'| 2 | batch, {batch.sim_seconds:.0f} s extra torque (eF {batch.eF:.3f} N·m): '
                 f'wall time | {batch.wall.median:.2f} s = {speed[0]:.1f}× real time | '
                 f'{batch.wall.p99:.2f} s = {speed[1]:.1f}× | ≥ 10× real time | '
                 f'{_ok(speed[0] >= 10.0)} |')
    batch_rate = batch.sim_seconds / batch.wall.median
    floor_rate = 1.0 / lock.floor.median
    for kind, st in (('closed loop: controller, simulator, driver', lock.bare),
                     ('run_lockstep, also recording every message', lock.recorded),
                     ('floor: three bare nodes, the same messages, no work', lock.floor)):
        rate = [1.0 / c for c in (st.median, st.p99)]
        verdict = (f'{_ok(rate[0] >= 3.0)}; {floor_rate / rate[0]:.2f}× the floor\'s wall time'
                   if st is lock.bare else f'= batch / {batch_rate / rate[0]:.1f}')
        lines.append(f'| 3 | ROS lockstep, {kind}; {lock.sim_seconds:.0f} s extra torque: '
                     f'sim s per wall s | {rate[0]:.2f} | {rate[1]:.2f} (slowest) | '
                     f'{"≥ 3" if st is lock.bare else "—"} | {verdict} |')
    lines.append(f'| 3 | ROS lockstep vs batch, eF over the same {lock.sim_seconds:.0f} s | '
                 f'ROS {lock.eF_ros:.4f} N·m | batch {lock.eF_batch:.4f} N·m | equal | '
                 f'{_ok(abs(lock.eF_ros - lock.eF_batch) <= 0.0092)} (to a torque LSB) |')
    lines += _rt_rows(rt['one_process'], f'real time, one process ({rt_seconds:.0f} s)')
    lines += _rt_rows(rt['two_processes'], f'real time, two processes ({rt_seconds:.0f} s)')
    aftc = steps[STEP_CONTROLLERS[0][0]]
    lines.append(f'| 5 | AFTC step / period | {aftc.median / PERIOD_US * 100:.1f} % | '
                 f'{aftc.p99 / PERIOD_US * 100:.1f} % | — | core law uses '
                 f'{aftc.median / PERIOD_US * 100:.1f} % of T |')
    say('robustness study: per core and 2 workers vs 1')
    lines += study_bench.rows(quick)
    lines += floor_table(floors, rt_seconds)
    lines += ['', f'### Executor, both nodes in one process, {exec_seconds:.0f} s each', '',
              *table_head('executor', 'rate', 'period p50', 'period p99', 'periods > 1.5 T',
                          'CPU')]
    for ex, r in execs.items():
        if isinstance(r, str):
            lines.append(f'| {ex} | failed: {r} | | | | |')
        else:
            lines.append(f'| {ex} | {r.rate_hz:.0f} Hz | {_us(r.period.median)} | '
                         f'{_us(r.period.p99)} | {r.late_share * 100:.2f} % | '
                         f'{r.cpu[0] * 100:.0f} % |')
    lines += ['', f'Load average at the end: {load_average()}; '
              f'total {time.monotonic() - t0:.0f} s.']
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.run',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='short runs, for development')
    parser.add_argument('--output', type=Path, default=ROOT / 'results' / 'bench.md')
    args = parser.parse_args(argv)
    private_domain()
    publish(bench(args.quick), args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
