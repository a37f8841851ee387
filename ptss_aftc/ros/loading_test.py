"""``loading_test``: play a scenario into the ELS loop, record the interface, print eM/eF.

The test publishes θd on actuator/command and xd on load/torque_reference through a
:class:`~ptss_aftc.ros.scenario_driver.ScenarioDriver`, records every interface topic
(``bag_messages.TOPIC_TYPES``) into a rosbag2 bag while it runs (``ptss_aftc.ros.bag_tap``)
and, at the end, prints the tracking metrics of the finished bag
(``analysis.analyze_bag``). It works against

- the simulator in lockstep (``--mode lockstep``: the simulator owns /clock, this
  process follows it with ``use_sim_time``, scenario time starts at its first tick);
- the simulator or a rig in real time (``--mode realtime``: wall clock, no /clock);
  against a controller with ``reference.mode`` scenario (``--player auto|nodes``) it
  publishes no set-point: the simulator plays θd and the controller xd on their own
  clocks from one play request (``ptss_aftc.ros.loading_play``); it then records the
  controller's record of its ticks (aftc/loop_record, :data:`REALTIME_UNRECORDED`),
  from which the run is judged and analysed.

The bag also stores the scenario, the controller node's parameters (fetched from it
with a parameter client), the package version and the controller's adaptive state at
the start and the end of the test. By default the test starts fresh: the controller's
``~/reset_adaptation`` just before the first set-point (``ptss_aftc.ros.fresh_start``).

Ctrl-C and SIGTERM stop the test: the driver ends it orderly from where it is (the
end phase: set-points ramped to 0, held, actuator/command_active false), the bag is
closed cleanly, the exit status is 128 + the signal number. A test is INVALID (exit
3, bag ``validity``) when the controller tripped or was not active during it, when its
voltage sat at the limit for longer than ``--max-saturation``, when a second
publisher of els/joint_states appeared during it (``ptss_aftc.ros.watch``), or when the
loop was not held or too few samples were recorded for the metrics (``record_checks``); one is
refused on a controller that is tripped (unless ``--reset``) or not active, and when
els/joint_states has more than one publisher (another rig or simulator on the domain).
SIGKILL leaves a bag that opens and holds all but the last ≤ 0.6 s (bag_writer).
"""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import math
from pathlib import Path
import signal
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ptss_aftc.errors import PtssError
from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT_STATES, AFTC_INTERNAL,
                                 AFTC_LOOP_RECORD, CLOCK, ELS_JOINT_STATES, MOTOR_VOLTAGE,
                                 TORQUE_REFERENCE)
from ptss_aftc.loading.bag_messages import DIAGNOSTICS_TOPIC
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.loading.analysis import BagAnalysis, analyze_bag
from ptss_aftc.loading.loop_record import LoopRecordError
from ptss_aftc.loading.record_checks import (block_problems, loop_problems, rate_warnings,
                                             window_problem)
from ptss_aftc.loading.scenarios import (Scenario, ScenarioError)
from ptss_aftc.ros import dds
from ptss_aftc.ros.bag_tap import BagTap, LoadingTestError, fetch_parameters
from ptss_aftc.ros.fresh_start import adaptive_record, start_state
from ptss_aftc.ros.loading_args import nodes_play, parser, scenario_of
from ptss_aftc.ros.loading_phases import hold_simulator, preflight, refuse_a_second_rig
from ptss_aftc.ros.loading_play import PlayClient, Throttled, request_scenario
from ptss_aftc.ros.scenario_driver import EndPhase, ScenarioDriver
from ptss_aftc.ros.spinning import StopSignals, spin_until
from ptss_aftc.ros.watch import (SATURATION_FRACTION, ControllerWatch, PublisherWatch,
                                 SaturationCounter, controller_problems, named)

EXIT_INVALID = 3
"""Exit status of a test that ran but whose result must not be used (the controller
tripped, was not active or saturated for longer than --max-saturation during it, a
second publisher of els/joint_states appeared, too few samples were recorded inside
its window for the metrics, or the loop was not held: ``record_checks``)."""
REALTIME_UNRECORDED = (AFTC_INTERNAL, ACTUATOR_JOINT_STATES, ELS_JOINT_STATES,
                       MOTOR_VOLTAGE, ACTUATOR_COMMAND, TORQUE_REFERENCE)
"""Left out of a test the nodes play in real time (unless --record-all): one Python
recorder cannot take 2 kHz topics whole beside two 2 kHz nodes on a 2-core machine,
and what it takes costs the nodes CPU. The loop records itself instead: the
controller's aftc/loop_record blocks hold each tick's sample, set-points and voltage
(ptss_aftc.loading.loop_record), and the test is judged and analysed from them
(``record_checks.block_problems``); /diagnostics stays whole. With --record-all the
2 kHz topics are kept as a best-effort extra, the verdict still comes from the
blocks."""
def _print_metrics(analysis: BagAnalysis, rec: BagRecorder, ticks: int,
                   reasons: Sequence[str] = ()) -> None:
    m = analysis.metrics
    flag = 'INVALID ' if reasons else ''
    print(f'loading_test: {flag}{analysis.scenario_name}: eM = {m.eM:.3f} N·m, eF = {m.eF:.3f} N·m '
          f'(last two periods of {analysis.period:g} s up to the scenario end), RMS = {m.rms:.3f} N·m over '
          f'{m.samples} samples; {ticks} set-points published; bag {rec.path} '
          f'({rec.message_count} messages)', flush=True)


def _run(args: argparse.Namespace, scenario: Scenario, bag_path: Path, ros_args: list[str],
         stop: StopSignals) -> int:
    lockstep = args.mode == 'lockstep'
    context = Context()
    rclpy.init(args=ros_args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    executor = EventsExecutor(context=context)
    sim_time = [Parameter('use_sim_time', value=True)] if lockstep else []
    tap = BagTap(context=context, parameter_overrides=sim_time)
    joined = time.monotonic()
    watch = ControllerWatch(tap, args.controller_node)
    executor.add_node(tap)
    driver: ScenarioDriver | None = None
    client: PlayClient | None = None
    start_ns: int | None = None
    not_done: str | None = None
    try:
        def spin(done: Callable[[], bool], timeout: float) -> bool:
            return spin_until(executor, done, timeout=timeout, stop=stop)

        parameters = fetch_parameters(tap, executor, args.controller_node, args.wait, stop)
        if stop.signum is None and not spin(lambda: not tap.unmatched([ELS_JOINT_STATES]),
                                            args.wait):
            if stop.signum is None:
                raise LoadingTestError(f'no publisher on {tap.names[ELS_JOINT_STATES]} within '
                                       f'{args.wait:g} s: is the simulator or the rig running?')
        if nodes_play(args, parameters):
            # Matched before the preflight: a publisher the controller matches joining a
            # running loop has stalled it for 0.33 s (shared notes), so not mid-test.
            client = PlayClient(context, stopped=lambda: stop.signum is not None)
            tap.voltages_from_blocks = True
            if not args.record_all:
                tap.drop(REALTIME_UNRECORDED)
            if not spin(client.matched, args.wait) and stop.signum is None:
                raise LoadingTestError(f'no scenario players on loading/play within '
                                       f'{args.wait:g} s: --player nodes needs the simulator '
                                       'in real time and the controller with reference.mode '
                                       'scenario')
        before = preflight(tap, watch, spin, args.controller_node, args.reset, args.wait)
        js_topic = tap.names[ELS_JOINT_STATES]
        refuse_a_second_rig(tap, spin, joined)
        rate = float(parameters.get('rate_hz', 2000.0))
        tap.saturation = SaturationCounter(float(parameters.get('voltage_limit', 10.0)))
        pubs = PublisherWatch(tap, js_topic)
        begun = None
        if client is not None and stop.signum is None:
            begun = start_state(args.start, tap, watch, spin, args.controller_node, args.wait)
            start_ns = client.arm(request_scenario(scenario, args.csv),
                                  EndPhase(args.end_ramp, args.end_hold))
        with BagRecorder(bag_path, storage=args.storage, scenario=scenario,
                         parameters=parameters) as rec:
            if client is not None:  # the nodes play; this process only records
                tap.attach(rec)
                watch.watching = True
                print(f'loading_test: recording {scenario.name} ({scenario.duration:g} s, '
                      f'{args.mode}, played by the nodes) into {bag_path}', flush=True)
                spin(Throttled(lambda: (pubs.poll(), client.done())[1]),
                     scenario.duration + args.end_ramp + args.end_hold + args.wait)
                if not client.done():  # a signal, or a player that went silent
                    not_done = f'the scenario players did not report done ({client.progress()})'
                    client.abort()
                    spin_until(executor, client.done,
                               timeout=10.0 * (args.end_ramp + args.end_hold) + 1.0)
                # The answers come on their own executor, the recorder's topics may still
                # be queued: record until the end phase's samples are in.
                last_ns = start_ns + int((scenario.duration + args.end_ramp) * 1e9) \
                    if start_ns is not None else 0
                spin(lambda: tap.last_tick_ns >= last_ns, args.wait)
                finished_ns = tap.get_clock().now().nanoseconds
                ticks = client.ticks()
                end_ns = None if start_ns is None else \
                    start_ns + int(round(scenario.duration * 1e9))
            else:
                driver = ScenarioDriver(scenario, rate, end=EndPhase(args.end_ramp, args.end_hold),
                                        autostart=False, context=context,
                                        parameter_overrides=sim_time)
                executor.add_node(driver)
                if lockstep and not hold_simulator(driver, tap, spin, args.wait):
                    if stop.signum is None:
                        raise LoadingTestError(f'no {CLOCK} within {args.wait:g} s: is the '
                                               'simulator running with lockstep: true?')
                # Fresh: reset while a lockstep simulator holds (no tick before the first
                # set-point).
                begun = start_state(args.start, tap, watch, spin, args.controller_node,
                                    args.wait)
                tap.attach(rec)
                watch.watching = True
                if stop.signum is None:
                    driver.start(tick_now=lockstep)
                print(f'loading_test: recording {scenario.name} ({scenario.duration:g} s, '
                      f'{args.mode}) into {bag_path}', flush=True)
                # The scenario, then its end phase: set-points ramped to 0 and held, then
                # actuator/command_active false (the controller disarms its command watchdog).
                def finished() -> bool:
                    pubs.poll()
                    return driver.finished
                spin(finished, (scenario.duration + args.end_ramp + args.end_hold) * 100.0
                     + args.wait)
                if stop.signum is not None and driver.start_ns is not None:
                    # Stopped early: still unload orderly (ramp from where it is, hold,
                    # actuator/command_active false), not leave the rig loaded and tripping.
                    driver.end_now()
                    spin_until(executor, lambda: driver.finished,
                               timeout=10.0 * (args.end_ramp + args.end_hold) + 1.0)
                driver.stop()  # publish nothing more
                finished_ns = driver.get_clock().now().nanoseconds
                if lockstep:
                    # The simulator holds for the next command: the loop's last messages are
                    # in once none comes. Released, it steps as fast as the controller answers
                    # again, faster than this process records: from then on only the
                    # controller's /diagnostics, for its state after the test.
                    spin(tap.quiet, 1.0)
                    tap.record_only([DIAGNOSTICS_TOPIC])
                ticks, start_ns, end_ns = driver.ticks, driver.start_ns, driver.end_ns
                # Gone, the driver no longer holds a lockstep simulator back waiting for its
                # commands; actuator/command_active false is delivered first.
                driver.wait_for_ended(1.0)
                executor.remove_node(driver)
                driver.destroy_node()
                driver = None
            # The first /diagnostics from after the end phase: did the controller trip?
            if stop.signum is None:
                spin(lambda: watch.latest is not None and watch.latest.stamp_ns >= finished_ns,
                     args.wait)
            final = watch.latest if watch.latest.stamp_ns >= finished_ns else None
            watch.watching = False
            spin(tap.quiet, 1.0)
            tap.detach()
            pubs.poll(force=True)
            if pubs.extra is not None and not named(pubs.extra[1]):
                spin(lambda: (pubs.poll(force=True), named(pubs.extra[1]))[1], 1.0)
            reasons = controller_problems(before, watch.seen, final)
            sat = tap.saturation
            record, used, samples = None, None, tap.counts[ELS_JOINT_STATES]
            if client is not None:  # the loop's own record judges the nodes' test
                try:
                    record = tap.loop_record()
                except LoopRecordError as exc:
                    reasons.append(f'{AFTC_LOOP_RECORD}: {exc}')
                used = record.stamp_ns[record.samples()] if record is not None else []
                # The samples the controller received over the record (a tick may hold
                # one twice when the two nodes' timers drift: received, not skipped).
                samples = (int(record.received[-1] - record.received[0]) + 1
                           if record is not None and len(record) else 0)
                rec.annotate('signals', AFTC_LOOP_RECORD)
            window = (None if start_ns is None else
                      window_problem(tap.referenced_stamps if client is None else used,
                                     start_ns, end_ns, rate, scenario.period))
            for problem in (sat.problem(rate, args.max_saturation), pubs.problem(), window,
                            not_done):
                if problem is not None:
                    reasons.append(problem)
            if start_ns is not None and client is None:
                reasons += loop_problems(tap.joint_stamps, tap.joint_received,
                                         tap.voltage_received, start_ns, end_ns, rate,
                                         voltage_gaps=not lockstep)
            elif start_ns is not None and record is not None:
                reasons += block_problems(record, start_ns, end_ns, rate)
                rec.annotate('loop_record', {
                    'blocks': int(record.blocks.size), 'missing_blocks': record.missing_blocks(),
                    'rows_per_block': record.rows_per_block, 'ticks': len(record),
                    'samples_received': samples, 'samples_used': len(used)})
            if begun is not None:
                rec.annotate('adaptive_state',
                             adaptive_record(begun, final, start_ns, finished_ns))
            rec.annotate('saturation', {
                'voltage_limit': sat.limit, 'fraction': SATURATION_FRACTION,
                'ticks': sat.ticks, 'saturated_ticks': sat.saturated,
                'longest_ticks': sat.longest, 'longest_s': sat.longest / rate,
                'max_saturation_s': args.max_saturation})
            if start_ns is not None:
                rec.annotate('test_window', {
                    'start_ns': start_ns, 'end_ns': end_ns,
                    'clock': 'sim' if lockstep else 'wall',
                    'description': 'node-clock time (ns, the els/joint_states header-stamp '
                                   'base) of the first set-point and of the scenario end; '
                                   'metrics end at end_ns'})
            warnings = rate_warnings(scenario.duration, rate, ticks, samples,
                                     end_ns - start_ns if start_ns is not None else 0,
                                     args.end_ramp + args.end_hold)
            reasons += warnings  # a starved source or loop: not held, never "degraded"
            rec.annotate('validity', {'valid': not reasons, 'reasons': reasons,
                                      'warnings': []})
        if stop.signum is not None:
            print(f'loading_test: stopped by {signal.Signals(stop.signum).name}; bag {bag_path} '
                  f'closed with {rec.message_count} messages', file=sys.stderr)
            return 128 + stop.signum
        try:
            _print_metrics(analyze_bag(bag_path), rec, ticks, reasons)
        except PtssError as exc:  # the bag is kept; an INVALID one is exit 3 still
            print(f'loading_test: error: no metrics from {bag_path} ({rec.message_count} '
                  f'messages): {exc}', file=sys.stderr)
            if not reasons:
                return 1
        if reasons:
            print(f'loading_test: INVALID result, do not use it: {"; ".join(reasons)}',
                  file=sys.stderr)
            return EXIT_INVALID
        return 0
    finally:
        if driver is not None:
            driver.destroy_node()
        if client is not None:
            client.destroy()
        tap.destroy_node()
        rclpy.try_shutdown(context=context)


def main(argv: Sequence[str] | None = None) -> int:
    """The ``loading_test`` command. Exit status: 0 done, 1 the test failed or was
    refused (no controller, controller inactive or tripped, more than one publisher of
    els/joint_states, no sensors, no /clock, a bag or metric error), 2 bad arguments,
    3 (EXIT_INVALID) the test ran but the controller tripped, was inactive or saturated
    for longer than --max-saturation during it, a second publisher of
    els/joint_states appeared, or too few samples were recorded inside its window for
    the metrics (the bag is marked invalid),
    128 + N stopped by signal N (SIGINT, SIGTERM)."""
    own_command_line = argv is None  # an entry point: no participant yet (ptss_aftc.ros.dds)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(remove_ros_args(['loading_test', *argv])[1:])
    if not (math.isfinite(args.wait) and args.wait > 0.0):
        print(f'loading_test: error: --wait must be a finite number > 0 s, got {args.wait!r}',
              file=sys.stderr)
        return 2
    if not (math.isfinite(args.max_saturation) and args.max_saturation >= 0.0):
        print('loading_test: error: --max-saturation must be a finite number >= 0 s, got '
              f'{args.max_saturation!r}', file=sys.stderr)
        return 2
    if args.player == 'nodes' and args.mode == 'lockstep':
        print('loading_test: error: --player nodes is real time only (in lockstep the '
              'simulator waits for the driver\'s commands)', file=sys.stderr)
        return 2
    for name in ('end_ramp', 'end_hold'):
        value = getattr(args, name)
        if not (math.isfinite(value) and 0.0 <= value <= 60.0):
            print(f'loading_test: error: --{name.replace("_", "-")} must be in [0, 60] s, '
                  f'got {value!r}', file=sys.stderr)
            return 2
    try:
        scenario = scenario_of(args)
    except ScenarioError as exc:
        print(f'loading_test: error: {exc}', file=sys.stderr)
        return 2
    bag_path = Path(args.bag or f'loading_test_{Path(scenario.name).name.replace(":", "_")}_'
                    f'{time.strftime("%Y%m%d_%H%M%S")}')
    if bag_path.exists():
        print(f'loading_test: error: {bag_path} exists already; not overwriting',
              file=sys.stderr)
        return 2
    if own_command_line:
        print(f'loading_test: {dds.apply().line()}', flush=True)
    with StopSignals() as stop:
        try:
            return _run(args, scenario, bag_path, ['loading_test', *argv], stop)
        except PtssError as exc:
            if stop.signum is not None:  # a wait cut short by the signal
                print(f'loading_test: stopped by {signal.Signals(stop.signum).name} before '
                      'recording', file=sys.stderr)
                return 128 + stop.signum
            print(f'loading_test: error: {exc}', file=sys.stderr)
            return 1
        except ExternalShutdownException:
            print('loading_test: error: the ROS context was shut down', file=sys.stderr)
            return 1


if __name__ == '__main__':
    sys.exit(main())
