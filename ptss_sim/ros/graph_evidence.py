"""``python -m ptss_sim.ros.graph_evidence``: the delay-and-noise evidence through the ROS graph.

The cases of ``python -m ptss_sim.closed_loop.studies evidence`` (batch), run as lockstep loading
tests through the real controller and simulator nodes: the simulator holds each
voltage for ``plant.voltage_delay`` periods (the loop's latency) and adds 0.2 N·m of
torque-sensor noise; the controller runs the default AFTC with ``aftc.loop_delay``
equal to the delay, or one sample short of it. The metric is eF of the simulator's
noise-free shaft torque (actuator/joint_states effort) over the last two periods.
Each case prints as it finishes; the table goes to stdout (and ``--output``).

The graph runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` (one process, nothing
leaves it).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from ptss_sim.ros.graph import run_lockstep
from ptss_aftc.errors import PtssError
from ptss_aftc.loading.metrics import OPEN_LOOP_EF, extra_torque_removed, is_bounded, tracking_metrics
from ptss_aftc.loading.scenarios import get_scenario

# (voltage_delay, aftc.loop_delay): the batch evidence cases, and the default before auto
# (loop_delay 3) against a loop of 2 samples. Each delay is stated: a node on sim time
# takes auto as 0 (it cannot see the simulator's voltage FIFO).
CASES: tuple[tuple[int, int], ...] = ((0, 0), (1, 1), (1, 0), (2, 2), (2, 1), (2, 3), (3, 3),
                                      (3, 2), (4, 4), (4, 3), (6, 6), (6, 5))


def run_case(delay: int, loop_delay: int, duration: float, noise: float,
             scenario: str = 'extra_torque') -> dict[str, float]:
    """One lockstep loading test; eF/eM of the true torque, saturation share, wall time."""
    sc = get_scenario(scenario).with_duration(duration)
    t0 = time.monotonic()
    run = run_lockstep(sc, {'aftc.loop_delay': loop_delay},
                       {'plant.voltage_delay': delay, 'plant.torque_noise_std': noise})
    n = min(len(run.t), len(run.torque_true))
    xd = run.internals['xd'][:n]
    m = tracking_metrics(run.t[:n], run.torque_true[:n] - xd, sc.period)
    u = run.internals['u'][:n]
    return {'eF': m.eF, 'eM': m.eM, 'saturated': float(np.mean(np.abs(u) >= 9.99)),
            'wall': time.monotonic() - t0, 'timeouts': run.timeouts}


def _row(delay: int, loop_delay: int, r: dict[str, float]) -> str:
    bounded = is_bounded(r['eM'], r['saturated'])
    return (f'| {delay} | {loop_delay} | {r["eF"]:.3f} | '
            f'{extra_torque_removed(OPEN_LOOP_EF, r["eF"]):.1f} % | {r["eM"]:.3f} | '
            f'{"yes" if bounded else "NO"} | {100 * r["saturated"]:.2f} % | {r["wall"]:.0f} s |')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='graph_evidence', description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='s of simulated time per case')
    parser.add_argument('--noise', type=float, default=0.2, help='torque-sensor noise σ, N·m')
    parser.add_argument('--cases', nargs='+', default=None,
                        help='DELAY:LOOP_DELAY pairs (default: the batch evidence cases)')
    parser.add_argument('--output', help='also write the Markdown table here')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    try:
        cases = ([tuple(int(x) for x in c.split(':')) for c in args.cases] if args.cases
                 else list(CASES))
    except ValueError:
        print('graph_evidence: --cases takes DELAY:LOOP_DELAY pairs of whole numbers',
              file=sys.stderr)
        return 2
    lines = ['| voltage_delay | aftc.loop_delay | eF (true torque) | removed | eM | bounded '
             '| saturated | wall |', '|---|---|---|---|---|---|---|---|']
    for delay, loop_delay in cases:
        try:
            r = run_case(delay, loop_delay, args.duration, args.noise)
        except (PtssError, ValueError) as exc:
            print(f'graph_evidence: case {delay}:{loop_delay}: {exc}', file=sys.stderr)
            return 1
        lines.append(_row(delay, loop_delay, r))
        print(lines[-1], file=sys.stderr, flush=True)
    text = '\n'.join(lines) + '\n'
    print(text)
    if args.output:
        with open(args.output, 'w', encoding='utf-8') as fh:
            fh.write(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
