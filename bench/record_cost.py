"""What the loop's record of itself costs the controller's tick (aftc/loop_record).

One ``ControllerNode`` in this process (the shipped defaults, active, no subscriber on
its topics), a valid sample handed to its supervisor before each tick, and its tick
timed with ``time.perf_counter_ns``: rounds of ticks with the record on, and with the
row-packing replaced by a stub that packs and publishes nothing ("off"), alternated so
that the machine's load falls on both alike. The ticks that publish a block (every
``BLOCK_TICKS``-th) are shown apart. Usage: ``python -m bench.record_cost [--ticks N]
[--rounds R]``.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bench.output import private_domain
from ptss_aftc.loading.loop_record import BLOCK_TICKS


class _Off:
    """The record's packer, packing and publishing nothing."""

    def add(self, *args) -> None:
        return None


def _ticks(node, n: int) -> np.ndarray:
    sup, out = node.supervisor, np.empty(n)
    for i in range(n):
        now = node._now()  # noqa: SLF001 - the node's own clock, as its tick reads it
        sup.joint_states(['load_motor'], [0.0], [0.0], [1.0], now, now, 1)
        t0 = time.perf_counter_ns()
        node._tick()  # noqa: SLF001 - the node's tick is what is timed
        out[i] = time.perf_counter_ns() - t0
    return out * 1e-3


def record_cost(ticks: int, rounds: int) -> str:
    """The table of tick times (µs) with the record off and on."""
    import rclpy
    from rclpy.context import Context

    from ptss_aftc.ros.controller_node import ControllerNode

    context = Context()
    rclpy.init(context=context)
    node = ControllerNode(context=context)
    try:
        packer, n = node._record, ticks - ticks % BLOCK_TICKS  # noqa: SLF001 - swapped below
        _ticks(node, n)  # warm-up; n keeps the rounds aligned to the blocks
        runs: dict[bool, list[np.ndarray]] = {False: [], True: []}
        for _ in range(rounds):
            for on in (False, True):
                node._record = packer if on else _Off()  # noqa: SLF001 - on or off
                runs[on].append(_ticks(node, n))
        node._record = packer  # noqa: SLF001 - restored
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    off, on = (np.concatenate(runs[k]) for k in (False, True))
    block = np.zeros(on.size, dtype=bool)
    block[BLOCK_TICKS - 1::BLOCK_TICKS] = True
    rows = [('off', off), ('on, all ticks', on), ('on, ticks that publish a block', on[block]),
            ('on, the other ticks', on[~block])]
    lines = ['| record | ticks | mean (µs) | p50 (µs) | p99 (µs) |', '|---|---|---|---|---|']
    lines += [f'| {name} | {t.size} | {t.mean():.2f} | {np.percentile(t, 50):.2f} | '
              f'{np.percentile(t, 99):.2f} |' for name, t in rows]
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.record_cost',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--ticks', type=int, default=8000, help='ticks per round')
    parser.add_argument('--rounds', type=int, default=6, help='rounds each way, alternated')
    args = parser.parse_args(argv)
    if args.ticks < BLOCK_TICKS or args.rounds < 1:
        parser.error(f'--ticks must be >= {BLOCK_TICKS} and --rounds >= 1')
    private_domain()
    print(record_cost(args.ticks, args.rounds), end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())
