"""The compiled AFTC law in the real loop: the controller node with its law compiled
(AftcController's backend 'auto', where numba is installed) and as Python (PTSS_NO_JIT=1 for
the controller process only), taking turns in one run, both triggers, the real-time
settings on (priority 50, memory locked), two processes and the bench's driver and
observer (bench.realtime). CPU per tick, rate, late share and sample-to-voltage latency
of each; the ratios are compiled over Python.

``python -m bench.law_ablation [--seconds 30] [--rounds 1]`` (about 2.5 min a round).
"""
from __future__ import annotations

import argparse
import statistics
import sys

from bench.realtime import RT_ARGS, SAMPLE_ARGS, RealtimeResult, run_realtime

LAWS = {'compiled': None, 'Python': {'PTSS_NO_JIT': '1'}}
TRIGGERS = {'timer': (), 'sample': SAMPLE_ARGS}


def cpu_per_tick_us(r: RealtimeResult) -> float:
    """The controller process's CPU per tick (µs)."""
    return r.cpu[0] / r.rate_hz * 1e6


def table(runs: dict[tuple[str, str], list[RealtimeResult]]) -> str:
    """Markdown: a row per (trigger, law), medians over the rounds, and the ratios."""
    out = ['| trigger | law | rounds | rate | > 1.5 T | latency p50 | latency p99 | '
           'CPU per tick | compiled / Python (CPU, latency p99) |', '|---|---|---|---|---|---|---|---|---|']
    for trigger in TRIGGERS:
        med = {}
        for law in LAWS:
            rs = runs.get((trigger, law), [])
            if not rs:
                continue
            cpu = statistics.median(cpu_per_tick_us(r) for r in rs)
            p99 = statistics.median(r.latency.p99 if r.latency else float('nan') for r in rs)
            med[law] = (cpu, p99)
            ratio = ''
            if law == 'Python' and 'compiled' in med:
                ratio = f'{med["compiled"][0] / cpu:.2f}×, {med["compiled"][1] / p99:.2f}×'
            lat = (f'{statistics.median(r.latency.median for r in rs if r.latency):.1f} µs'
                   if any(r.latency for r in rs) else '—')
            out.append(f'| {trigger} | {law} | {len(rs)} | '
                       f'{statistics.median(r.rate_hz for r in rs):.1f} Hz | '
                       f'{100 * statistics.median(r.late_share for r in rs):.2f} % | {lat} | '
                       f'{p99:.1f} µs | {cpu:.1f} µs | {ratio} |')
    return '\n'.join(out) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.law_ablation',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--rounds', type=int, default=1)
    args = parser.parse_args(argv)
    runs: dict[tuple[str, str], list[RealtimeResult]] = {}
    for k in range(args.rounds):
        for trigger, extra in TRIGGERS.items():
            for law, env in LAWS.items():
                print(f'  round {k + 1}: {trigger} trigger, law {law}', file=sys.stderr, flush=True)
                try:
                    r = run_realtime('two_processes', args.seconds, ctl_extra=extra + RT_ARGS,
                                     sim_extra=RT_ARGS, ctl_env=env)
                except RuntimeError as exc:
                    print(f'  failed: {str(exc).splitlines()[0]}', file=sys.stderr)
                    continue
                runs.setdefault((trigger, law), []).append(r)
    print(table(runs))
    return 0


if __name__ == '__main__':
    sys.exit(main())
