"""``make real-loop``: the extra-torque test in the real loop, run after run, against lockstep.

Issue 12's real-loop target. The controller and the simulator run as two processes
(their entry points, the shipped parameter files, ``realtime.priority`` 50 and memory
lock as in ``make soak``); a third process drives the test, one run after another:

- ``--driver nodes`` (default): ``loading_test extra_torque --reset --player nodes``
  against a controller with ``reference.mode`` scenario: the simulator plays θd and the
  controller xd on their own clocks from one play request; the test's process only
  records (and publishes nothing at the control rate);
- ``--driver lean``: :func:`drive`, the package's ``ScenarioDriver`` (with its
  end phase) at ``--rate`` Hz and one raw subscription that keeps the
  ``actuator/joint_states`` bytes, parsed after the run;
- ``--driver loading_test``: ``loading_test extra_torque --reset``, the lab's command,
  which also records every topic into a bag (on a 2-core machine beside two
  SCHED_FIFO nodes it can be starved of CPU: it says so, and the run is INVALID).

Each run's validity (the bag's ``validity``, ``loading_test``'s exit status 3 when the
loop was not held) is a column of its own. The nodes' runs are judged on the measured
torque of each sample the controller used (the ``aftc/loop_record`` blocks the test
records), against lockstep's measured torque; the others on the **true** torque
(``actuator/joint_states`` effort, Ks (θm − θa)); inside the test window:

- eF, the largest |e| over the last two periods, at most ``RATIO`` × the lockstep eF
  of the same parameters and duration (``ptss_sim.batch.run``: the lockstep graph
  gives the batch run's numbers to a torque LSB, ``make bench`` row 3);
- no |e| above ``BOUND`` N·m after the first ``SETTLE`` s.

``results/real_loop.md``: one row per run and the count of runs that met both.
A trip during a run makes it fail (the controller's 0 V is not a loading test); the
next run clears it with ~/reset. Usage: ``python -m bench.real_loop [--runs 5]
[--duration 10] [--rate 1000] [--driver nodes|lean|loading_test] [--profile rt|no_rt]
[--scheduling fifo|default] [--output F]``.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench.nodes import (PROFILES, ROOT, SCHEDULING, SIMULATOR_YAML, clean_env, reset_controller,
                         rt_nodes, scheduling_text, start_children, stop_and_read_first_log)
from bench.output import load_average, private_domain, publish, table_head
from ptss_aftc.interface import ACTUATOR_JOINT_STATES, TORQUE_REFERENCE
from ptss_aftc.loading.analysis import analyze_bag, hold
from ptss_aftc.loading.bag_reader import read_bag
from ptss_aftc.loading.metrics import tracking_metrics
from ptss_aftc.loading.scenarios import get_scenario
from ptss_aftc.params.spec import flatten_ros_yaml

SCENARIO = 'extra_torque'
RATIO = 2.0    # eF against lockstep's (issue 12)
BOUND = 3.0    # N·m, the largest |e| allowed after SETTLE
SETTLE = 1.0   # s
SETTLE_DISCOVERY = 3.0  # s between the driver's endpoints matched and its first set-point
LEAN_RATE = 1000.0      # Hz, the lean driver's set-point rate (the real-loop test)


@dataclass(frozen=True)
class Verdict:
    """One run judged: eF (N·m) over the last two periods, the largest |e| after the
    settling time (N·m), and whether both are within their bounds."""

    eF: float
    late_max: float
    met: bool


def judge(t: np.ndarray, error: np.ndarray, period: float, lockstep_eF: float, *,
          ratio: float = RATIO, bound: float = BOUND, settle: float = SETTLE) -> Verdict:
    """The real-loop criteria on an error series ``error`` (N·m) at times ``t`` (s from
    the test's start).

    Raises:
        MetricsError: fewer than two periods of samples.
        ValueError: no sample after ``settle``.
    """
    eF = tracking_metrics(t, error, period).eF
    late = np.abs(error[t >= settle])
    if late.size == 0:
        raise ValueError(f'no sample after the first {settle:g} s')
    late_max = float(late.max())
    return Verdict(eF, late_max, bool(eF <= ratio * lockstep_eF and late_max <= bound))


def true_error(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, e): the true shaft torque minus the torque reference held at each
    actuator/joint_states sample inside the bag's test window; t from its first sample (s).

    Raises:
        BagError: the bag cannot be read or lacks a topic.
        ValueError: no test window, or no sample with a reference inside it.
    """
    data = read_bag(bag, required=(ACTUATOR_JOINT_STATES, TORQUE_REFERENCE))
    window = data.metadata.get('test_window')
    if window is None:
        raise ValueError(f'{bag}: no test_window in the bag metadata')
    act, ref = data.topic(ACTUATOR_JOINT_STATES), data.topic(TORQUE_REFERENCE)
    xd = hold(ref, act.receive_ns, ref.fields['data'])
    e = act.fields['effort'] - xd
    keep = ((act.stamp_ns >= int(window['start_ns'])) & (act.stamp_ns <= int(window['end_ns']))
            & np.isfinite(e))
    if not np.any(keep):
        raise ValueError(f'{bag}: no actuator/joint_states sample with a reference in the window')
    stamps = act.stamp_ns[keep]
    return (stamps - stamps[0]) * 1e-9, e[keep]


def sensor_error(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, e): the measured torque minus xd at each sample the controller used inside
    the bag's test window, from its aftc/loop_record blocks (``analyze_bag``)."""
    a = analyze_bag(bag)
    return a.t, a.error


def lockstep_reference(profile: str, duration: float, true: bool = True) -> Verdict:
    """The same test in the ideal loop: ``ptss_sim.batch.run`` with the profile's
    controller parameters, on the true torque (``true``) or the measured one. Its
    ``met`` compares it with itself."""
    from ptss_sim import batch

    params = flatten_ros_yaml(PROFILES[profile].read_text(encoding='utf-8'), 'aftc_controller')
    r = batch.run(params, SCENARIO, duration=duration)
    e = (r.torque_true if true else r.torque) - r.xd
    return judge(r.t, e, r.scenario.period, (r.metrics_true if true else r.metrics).eF)


def drive(duration: float, rate_hz: float, out: Path, settle: float = SETTLE_DISCOVERY,
          priority: int = 0) -> int:
    """The third process of ``--driver lean``: reset the controller (each run starts
    from the state a batch run starts from); create the driver's node, wait until its
    publishers and its actuator/joint_states subscription are matched and then
    ``settle`` s more; play the scenario with its end phase at ``rate_hz``, keeping
    every actuator/joint_states message; write ``out`` (.npz: header stamps ns, effort
    N·m, the test window's start and end ns, set-points published). ``priority`` > 0:
    all its threads SCHED_FIFO at that priority once the driver's node exists (where not
    permitted it says so and runs on)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from ptss_aftc.ros.cdr import parse_joint_state
    from ptss_aftc.ros.scenario_driver import EndPhase, ScenarioDriver
    from ptss_aftc.ros.spinning import StopSignals, spin_until
    from ptss_aftc.ros import dds

    dds.apply()  # an entry point of a child process, as the nodes' run_node does
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    with StopSignals() as stop:
        helper = Node('real_loop_reset')
        try:  # refused while a sample is late: up to 25 calls, 0.2 s apart
            if not reset_controller(helper, attempts=25, timeout=5.0, wait=30.0):
                print('real_loop drive: /aftc_controller/reset did not answer or refused',
                      file=sys.stderr)
                return 1
        finally:
            helper.destroy_node()
        received: list[bytes] = []
        driver = ScenarioDriver(get_scenario(SCENARIO).with_duration(duration), rate_hz=rate_hz,
                                end=EndPhase(), autostart=False)
        sub = driver.create_subscription(
            JointState, ACTUATOR_JOINT_STATES, received.append,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        events = EventsExecutor()
        events.add_node(driver)
        if priority > 0:
            from ptss_aftc.ros.realtime import RealtimeSettings, apply
            for refused in apply(RealtimeSettings(priority=priority)):
                print(f'real_loop drive: {refused}', file=sys.stderr)
        matched = None

        def settled() -> bool:
            nonlocal matched
            if matched is None and driver.subscribers() >= 1 and sub.get_publisher_count() >= 1:
                matched = time.monotonic()
            return matched is not None and time.monotonic() - matched >= settle
        if not spin_until(events, settled, timeout=30.0 + settle, stop=stop):
            print('real_loop drive: the controller and the simulator were not matched within '
                  '30 s', file=sys.stderr)
            return 1
        received.clear()
        driver.start()
        spin_until(events, lambda: driver.finished, timeout=duration + 30.0, stop=stop)
        if not driver.finished:  # stopped early (SIGINT, SIGTERM): still unload orderly
            driver.end_now()
            spin_until(events, lambda: driver.finished, timeout=5.0)
        driver.wait_for_ended(2.0)
        stamps = np.empty(len(received), dtype=np.int64)
        effort = np.empty(len(received))
        for i, buf in enumerate(received):
            stamp, _names, _pos, _vel, eff = parse_joint_state(buf)
            stamps[i], effort[i] = stamp, eff[0] if eff else np.nan
        np.savez(out, stamp_ns=stamps, effort=effort, start_ns=driver.start_ns or 0,
                 end_ns=driver.end_ns or 0, ticks=driver.ticks)
        events.remove_node(driver)
        driver.destroy_node()
        rclpy.try_shutdown()
    return 0 if driver.finished else 1


def lean_error(path: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """(t, e, set-points published) of a lean run's .npz: true torque minus xd of the
    scenario at each sample inside the test window, t from the window's first sample.

    Raises:
        ValueError: no sample inside the window.
    """
    d = np.load(path)
    stamps, effort = d['stamp_ns'], d['effort']
    keep = (stamps >= int(d['start_ns'])) & (stamps <= int(d['end_ns'])) & np.isfinite(effort)
    if not np.any(keep):
        raise ValueError(f'{path}: no actuator/joint_states sample inside the test window '
                         f'({stamps.size} received)')
    t_scenario = (stamps[keep] - int(d['start_ns'])) * 1e-9
    e = effort[keep] - np.asarray(get_scenario(SCENARIO).xd(t_scenario), dtype=float)
    return t_scenario - t_scenario[0], e, int(d['ticks'])


def one_run(driver: str, duration: float, rate_hz: float, where: Path,
            settle: float = SETTLE_DISCOVERY, priority: int = 0, record_all: bool = False
            ) -> tuple[int, str, tuple[np.ndarray, np.ndarray] | None]:
    """Run the third process once: (exit code, a note, (t, e) or None)."""
    if driver == 'lean':
        out = where.with_suffix('.npz')
        cmd = [sys.executable, '-m', 'bench.real_loop', 'drive', '--duration', str(duration),
               '--rate', str(rate_hz), '--npz', str(out), '--settle', str(settle),
               '--priority', str(priority)]
    else:
        # The nodes' test records the loop's blocks; --record-all adds the 2 kHz topics.
        cmd = [sys.executable, '-m', 'ptss_aftc.ros.loading_test', SCENARIO, '--duration',
               str(duration), '--reset', '--wait', '30', '--bag', str(where), '--player',
               'nodes' if driver == 'nodes' else 'driver',
               *(['--record-all'] if record_all or driver != 'nodes' else [])]
    try:
        proc = subprocess.run(cmd, env=clean_env(), cwd=ROOT, capture_output=True, text=True,
                              timeout=duration + 120.0)
    except subprocess.TimeoutExpired:
        return -1, 'timed out', None
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    note = next((ln.strip() for ln in lines if 'trip' in ln.lower() or 'starved' in ln
                 or 'INVALID result' in ln), '')
    try:
        if driver == 'lean':
            t, e, ticks = lean_error(out)
            expected = int(duration * rate_hz)
            if ticks < 0.9 * expected:
                note = (note + '; ' if note else '') + (f'driver published {ticks} of '
                                                        f'{expected} set-points')
            return proc.returncode, note, (t, e)
        return proc.returncode, note, (sensor_error if driver == 'nodes' else true_error)(where)
    except Exception as exc:  # a run that did not record is a row, not the end
        last = lines[-1] if lines else '(no output)'
        return proc.returncode, f'{str(exc)[:160]}; last line: `{last[-200:]}`', None


def validity(bag: Path) -> str:
    """'valid', or 'INVALID (n reasons)' with the first reason shortened, from the bag;
    '' when there is no bag (the lean driver)."""
    if not (bag / 'metadata.yaml').exists():
        return ''
    v = read_bag(bag).metadata.get('validity') or {}
    if v.get('valid'):
        return 'valid'
    reasons = v.get('reasons') or ['?']
    return f'INVALID ({len(reasons)}: {reasons[0][:90]}...)'


def real_loop(runs: int, duration: float, profile: str, driver: str = 'nodes',
              rate_hz: float = LEAN_RATE, keep: Path | None = None,
              settle: float = SETTLE_DISCOVERY, priority: int = 0, law: str = 'compiled',
              scheduling: str = 'fifo', record_all: bool = False) -> str:
    """The report of ``runs`` runs; each run's data (.npz or bag) under ``keep`` if
    given, else in a temporary directory removed at the end. ``law``: 'python' runs the
    controller with PTSS_NO_JIT=1 (its law as Python; the simulator unchanged)."""
    ref = lockstep_reference(profile, duration, true=driver != 'nodes')
    torque = ('measured torque (the controller\'s aftc/loop_record)' if driver == 'nodes'
              else 'true torque (actuator/joint_states)')
    period = get_scenario(SCENARIO).period
    cmds = rt_nodes(profile, scheduling)
    if driver == 'nodes':  # the controller plays xd itself (ptss_aftc.loading.play)
        cmds[0] = [*cmds[0], '-p', 'reference.mode:=scenario']
    nodes, logs = start_children(cmds, {'PTSS_NO_JIT': '1'} if law == 'python' else None)
    rows = []
    met = valid = 0
    started = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    try:
        with tempfile.TemporaryDirectory() as scratch:
            tmp = scratch if keep is None else keep
            Path(tmp).mkdir(parents=True, exist_ok=True)
            for i in range(runs):
                rc, note, series = one_run(driver, duration, rate_hz, Path(tmp) / f'run{i + 1}',
                                            settle, priority, record_all)
                load = load_average()
                verdict = validity(Path(tmp) / f'run{i + 1}') if driver != 'lean' else ''
                valid += verdict == 'valid'
                if series is None:
                    rows.append(f'| {i + 1} | {rc} | {verdict} | | | | **not measured**: '
                                f'{note} | {load} |')
                    continue
                v = judge(*series, period, ref.eF)
                ok = v.met and rc == 0
                met += ok
                rows.append(f'| {i + 1} | {rc} | {verdict} | {v.eF:.3f} | {v.eF / ref.eF:.2f} | '
                            f'{v.late_max:.2f} | {"met" if ok else "**not met**"}'
                            f'{"; " + note[:200] if note else ""} | {load} |')
    finally:
        ctl_log = stop_and_read_first_log(nodes, logs)
    trips = [ln for ln in ctl_log.splitlines() if 'TRIPPED' in ln]
    fifo = f', SCHED_FIFO {priority}' if priority > 0 else ''
    law_text = ('as Python (PTSS_NO_JIT=1)' if law == 'python'
                else 'compiled where numba is installed')
    how = {'lean': f'the lean driver (`python -m bench.real_loop drive`, set-points at '
                   f'{rate_hz:g} Hz, first set-point {settle:g} s after its endpoints matched'
                   f'{fifo})',
           'nodes': f'`loading_test {SCENARIO} --reset --player nodes` (the simulator plays '
                    'θd, the controller, `reference.mode:=scenario`, plays xd'
                    f'{"; --record-all" if record_all else ""})',
           'loading_test': f'`loading_test {SCENARIO} --reset --player driver`'}[driver]
    lines = [f'# Real loop: {runs} extra-torque tests of {duration:g} s, two processes, '
             'real-time settings', '',
             f'Controller parameters `config/{PROFILES[profile].name}` (`--profile {profile}`) '
             f'{scheduling_text(scheduling)}; simulator `config/{SIMULATOR_YAML.name}` with the '
             f'same; the controller\'s law {law_text}; '
             f'the test from a third process: {how}. Started {started}; load '
             f'average at the end {load_average()}.', '',
             f'Lockstep (the batch run of the same parameters, {duration:g} s, {torque}): '
             f'eF {ref.eF:.3f} N·m, largest |e| after {SETTLE:g} s {ref.late_max:.2f} N·m.', '',
             f'Target per run: eF ≤ {RATIO:g} × lockstep = {RATIO * ref.eF:.3f} N·m and '
             f'|e| ≤ {BOUND:g} N·m after {SETTLE:g} s, {torque}, '
             'and the third process ended normally (exit 0).', '',
             *table_head('run', 'driver exit', 'validity', 'eF (N·m)', '× lockstep',
                         f'largest |e| after {SETTLE:g} s (N·m)', 'verdict',
                         'load average after the run'),
             *rows, '',
             f'**{met} of {runs} runs met the target; {valid} of {runs} were valid.** '
             'Controller log lines with a trip: '
             f'{len(trips)}' + (f'; first: `{trips[0][-200:]}`' if trips else '') + '.']
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ['drive']:
        d = argparse.ArgumentParser(prog='python -m bench.real_loop drive')
        d.add_argument('--duration', type=float, required=True)
        d.add_argument('--rate', type=float, required=True)
        d.add_argument('--npz', type=Path, required=True)
        d.add_argument('--settle', type=float, default=SETTLE_DISCOVERY)
        d.add_argument('--priority', type=int, default=0)
        a = d.parse_args(argv[1:])
        return drive(a.duration, a.rate, a.npz, a.settle, a.priority)
    parser = argparse.ArgumentParser(prog='python -m bench.real_loop',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--rate', type=float, default=LEAN_RATE,
                        help=f'set-point rate of the lean driver (Hz; default {LEAN_RATE:g})')
    parser.add_argument('--driver', choices=('nodes', 'lean', 'loading_test'), default='nodes')
    parser.add_argument('--settle', type=float, default=SETTLE_DISCOVERY, metavar='S',
                        help='lean driver: s from its endpoints matched to its first set-point '
                             f'(default {SETTLE_DISCOVERY:g})')
    parser.add_argument('--driver-priority', type=int, default=0, metavar='P',
                        help='lean driver: SCHED_FIFO priority of its threads (0: normal)')
    parser.add_argument('--duration', type=float, default=get_scenario(SCENARIO).duration,
                        help='test duration (s; default the scenario\'s, 10 s)')
    parser.add_argument('--profile', choices=sorted(PROFILES), default='rt')
    parser.add_argument('--scheduling', choices=SCHEDULING, default='fifo',
                        help='the nodes: fifo (SCHED_FIFO 50, memory locked) or default')
    parser.add_argument('--law', choices=('compiled', 'python'), default='compiled',
                        help="the controller's AFTC law: compiled (numba, the default) or as "
                        'Python (PTSS_NO_JIT=1 for the controller only)')
    parser.add_argument('--record-all', action='store_true',
                        help='nodes driver: loading_test --record-all (the 2 kHz topics too, '
                        'best effort, beside the loop\'s blocks)')
    parser.add_argument('--output', type=Path, default=ROOT / 'results' / 'real_loop.md')
    parser.add_argument('--keep', type=Path, metavar='DIR',
                        help="keep each run's data here (run1.npz ..., or bags)")
    args = parser.parse_args(argv)
    if args.runs < 1 or not args.duration >= 2 * get_scenario(SCENARIO).period + SETTLE:
        parser.error('--runs must be >= 1 and --duration long enough for two periods after '
                     f'the first {SETTLE:g} s')
    private_domain()
    publish(real_loop(args.runs, args.duration, args.profile, args.driver, args.rate,
                      args.keep, args.settle, args.driver_priority, args.law, args.scheduling,
                      args.record_all),
            args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
