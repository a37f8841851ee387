"""``bandwidth_test``: the torque loop's frequency response under static loading.

Plays the stepped-sine static-loading scenario (``bandwidth.stepped_sine_scenario``:
shaft fixed, xd = A sin(2π f_i t) on step i) with one controller, and reports the
amplitude ratio and phase lag of Tl against xd per frequency, the double-ten, −3 dB
and −90° frequencies (``bandwidth.bandwidth_report``), as Markdown (``report.md``) and
a Bode plot (``bode.png``) in the output directory.

- ``--mode batch`` (default): ``ptss_sim.batch.simulate``, the ROS-free loop with the
  lockstep graph's sample timing; ``--bag`` also writes the run as a bag
  (``ptss_sim.run_bag``).
- ``--mode lockstep``: through the ROS graph in one process
  (``lockstep_test.record_lockstep``), recorded into a bag (``--bag``, default
  ``OUT/bag``), and analysed from that bag.
- ``--from-bag BAG``: analyse an existing bag of this scenario (from the simulator or
  the rig), played with the ``--amplitude``, ``--frequencies``, ``--periods`` and
  ``--settle`` given (checked against the scenario description the bag stores).

From a bag, Tl is ``els/joint_states`` effort at the header stamps and xd the
reference held at each sample (``analysis.analyze_bag``: the last one received before
the sample, what the controller used with it). The signal's t = 0 is the sample
before the first non-zero xd (a step starts at a zero crossing). No rclpy, except in
lockstep mode.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Sequence

from ptss_aftc.errors import PtssError
from ptss_aftc.loading.bag_messages import BagError
from ptss_aftc.lab.bandwidth import (BandwidthError, BandwidthReport, bandwidth_report,
                                     stepped_sine_scenario, write_bandwidth_plot)
from ptss_aftc.lab.frequency_response import FrequencyResponse
from ptss_aftc.params.controller_params import LOSS_OF_CONTROL_OFF
from ptss_aftc.loading.scenarios import Scenario
from ptss_aftc.cli import CliError, OneLineParser
from ptss_aftc.lab.bandwidth_bag import (DEFAULT_AMPLITUDE, DEFAULT_FREQUENCIES, response_from_bag,
                                         response_from_run)

CONTROLLER_CHOICES = ('aftc', 'pid', 'fuzzy')


def run_batch(controller: str, scenario: Scenario, bag: Path | None) -> FrequencyResponse:
    """Run the scenario with ``controller`` in the batch loop (writing ``bag`` if given)
    and return Tl/xd per step.

    Raises:
        CliError: the bag cannot be written, or unusable data.
    """
    from ptss_sim.batch import simulate  # ptss_sim imports this package
    from ptss_sim.run_bag import write_run_bag
    from ptss_aftc.control.registry import make_controller

    run = simulate(make_controller(controller), scenario)
    if bag is not None:
        try:
            write_run_bag(run, bag, parameters={'controller': controller})
        except BagError as exc:
            raise CliError(str(exc)) from None
    return response_from_run(run.t, run.xd, run.torque, scenario.reference)


def run_lockstep(controller: str, scenario: Scenario, bag: Path) -> FrequencyResponse:
    """Run the scenario through the ROS graph in lockstep, record ``bag``, analyse it.

    Raises:
        CliError: the graph or the recording failed, or unusable data.
    """
    from ptss_sim.ros.lockstep_test import record_lockstep

    # A sweep drives the loop past its bandwidth on purpose (the AFTC at 40 N·m: |e1|
    # above loss_of_control.error_limit from the 80 Hz step on, measured in batch),
    # which the node's loss_of_control trip would stop at 0 V; the batch loop has none.
    try:
        record_lockstep(scenario, bag, {'controller': controller, **LOSS_OF_CONTROL_OFF})
    except (PtssError, ValueError) as exc:
        raise CliError(str(exc)) from None
    return response_from_bag(bag, scenario)


def write_outputs(report: BandwidthReport, out: Path, title: str, header: str) -> Path:
    """report.md (``header`` then the report's Markdown, the plot linked) and bode.png
    into ``out`` (created if needed; the lockstep bag may be inside); returns the
    Markdown file.

    Raises:
        CliError: ``out`` cannot be written.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_bandwidth_plot(str(out / 'bode.png'), report, title=title)
        md = out / 'report.md'
        md.write_text(f'{header}\n{report.markdown(title)}\n![Bode plot](bode.png)\n',
                      encoding='utf8')
    except (PtssError, OSError) as exc:
        raise CliError(f'cannot write {out}: {exc}') from None
    return md


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='bandwidth_test', description='Stepped-sine static-loading test of the '
                'torque loop: amplitude ratio and phase lag of Tl against xd per frequency, '
                'double-ten, -3 dB and -90° frequencies, Markdown table and Bode plot.')
    p.add_argument('--controller', choices=CONTROLLER_CHOICES, default='aftc')
    p.add_argument('--amplitude', type=float, default=DEFAULT_AMPLITUDE, metavar='N·m',
                   help='sine amplitude (default %(default)g N·m)')
    p.add_argument('--frequencies', type=float, nargs='+', metavar='HZ',
                   default=list(DEFAULT_FREQUENCIES), help='step frequencies in playing '
                   'order (default: 17 steps 1-150 Hz)')
    p.add_argument('--periods', type=int, default=10, help='analysed periods per step '
                   '(default %(default)d)')
    p.add_argument('--settle', type=float, default=0.2, metavar='S', help='minimum settling '
                   'time per step, rounded up to whole periods (default %(default)g s)')
    p.add_argument('--mode', choices=('batch', 'lockstep'), default='batch',
                   help='batch: ROS-free loop (fast); lockstep: the ROS graph, recorded')
    p.add_argument('--bag', metavar='DIR', help='new bag of the run (lockstep default: '
                   'OUT/bag; batch: none unless given)')
    p.add_argument('--from-bag', metavar='BAG', help='analyse this bag instead of running')
    p.add_argument('--out', metavar='DIR', help='output directory (default: '
                   'bandwidth_<controller>, or BAG_bandwidth with --from-bag)')
    p.add_argument('--force', action='store_true', help='write into an existing --out')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The ``bandwidth_test`` command; exit status 0 ok, 1 bad input or failed run, 2 usage."""
    args = _parser().parse_args(argv)
    prog = 'bandwidth_test'
    try:
        try:
            scenario = stepped_sine_scenario(args.amplitude, args.frequencies, args.periods,
                                             args.settle)
        except BandwidthError as exc:
            raise CliError(str(exc)) from None
        if args.from_bag:
            if args.bag:
                raise CliError('--bag records a run; it cannot be used with --from-bag')
            default_out = f'{str(args.from_bag).rstrip("/")}_bandwidth'
        else:
            default_out = f'bandwidth_{args.controller}'
        out = Path(args.out or default_out)
        if out.exists() and not args.force:  # before the run, to fail fast
            raise CliError(f'{out} exists already; use --force to overwrite')
        if args.from_bag:
            fr = response_from_bag(args.from_bag, scenario)
            source = f'bag `{args.from_bag}`'
            title = f'Tl/xd: {Path(args.from_bag).name}'
        elif args.mode == 'lockstep':
            bag = Path(args.bag) if args.bag else out / 'bag'
            if bag.exists():
                raise CliError(f'{bag} exists already; not overwriting a bag')
            fr = run_lockstep(args.controller, scenario, bag)
            source = f'{args.controller}, ROS graph in lockstep, bag `{bag}`'
            title = f'Tl/xd: {args.controller} (lockstep)'
        else:
            bag = Path(args.bag) if args.bag else None
            if bag is not None and bag.exists():
                raise CliError(f'{bag} exists already; not overwriting a bag')
            fr = run_batch(args.controller, scenario, bag)
            source = f'{args.controller}, batch loop' + (f', bag `{bag}`' if bag else '')
            title = f'Tl/xd: {args.controller} (batch)'
        try:
            report = bandwidth_report(fr)
        except BandwidthError as exc:
            raise CliError(str(exc)) from None
        header = f'# bandwidth_test: {source}\n\n{scenario.description}.\n'
        md = write_outputs(report, out, title, header)
    except CliError as exc:
        print(f'{prog}: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    print(md.read_text(encoding='utf8'))
    print(f'{prog}: wrote {md} and {out / "bode.png"}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
