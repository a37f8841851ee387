"""Speed of the robustness study's pieces: one batch run per core, and 2 workers vs 1.

1. per core: the 10 s AFTC extra-torque batch run (sim s per CPU s) with the loop
   compiled whole, with the plant and the law compiled in a Python loop, only the
   plant, or nothing; and the plant step alone (µs per 2 kHz period, 10 RK4 sub-steps);
2. scaling: batch runs on a LocalCluster of 2 single-threaded worker processes,
   pinned to one worker or spread over both, in interleaved rounds; the ratio of the
   summed wall times, measured in one run.

``python -m bench.study [--quick]``; ``make bench`` reports these rows too.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

from ptss_aftc import jit
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim import plant_kernel
from ptss_sim.actuator import Actuator
from ptss_sim.batch import simulate
from ptss_sim.plant import ElsPlant, PlantParams


def _plant_us(n: int = 4000) -> float:
    """CPU µs of one plant step (2 kHz period, 10 RK4 sub-steps, the actuator)."""
    plant = ElsPlant(PlantParams(), Actuator.fifth_order())
    t0 = time.process_time()
    for k in range(n):
        plant.step(math.sin(0.01 * k), 0.1 * math.sin(0.0125 * k), 5e-4)
    return (time.process_time() - t0) / n * 1e6


MODES = {'loop': 'the loop compiled whole (numba)',
         'law': 'plant and law compiled, loop in Python',
         'plant': 'plant compiled, law and loop in Python', 'python': 'all Python'}


def per_core(repeats: int = 3) -> dict[str, tuple[float, float]]:
    """{mode of MODES: (median sim s per CPU s of the 10 s AFTC extra-torque run, median
    plant step µs)}: batch.simulate with the loop compiled whole (loop_kernel), or its
    Python loop with the plant's inner loops (plant_kernel) and the AFTC law
    (its compiled backend) compiled, only the plant, or nothing, taking turns run by run in this
    process, so the ratios are of one moment of the machine (only 'python' without numba).

    CPU time of this process, not wall time: on a shared machine under load the wall
    time measures the other tenants (the bench prints the load average)."""
    sc = get_scenario('extra_torque')
    plant = plant_kernel.compiled
    # mode: (the plant's kernels, the law's backend, the loop's backend)
    kernels = {'loop': (plant, 'compiled', 'compiled'), 'law': (plant, 'compiled', 'python'),
               'plant': (plant, 'python', 'python'), 'python': (None, 'python', 'python')}
    if plant is None or not jit.enabled():
        kernels = {'python': (None, 'python', 'python')}
    speeds: dict[str, list[float]] = {k: [] for k in kernels}
    plant_us: dict[str, list[float]] = {k: [] for k in kernels}
    try:
        for _ in range(repeats):
            for mode, (plant_k, law, loop) in kernels.items():
                plant_kernel.compiled = plant_k
                t0 = time.process_time()
                simulate(AftcController(backend=law), sc, backend=loop)
                speeds[mode].append(sc.duration / (time.process_time() - t0))
                plant_us[mode].append(_plant_us())
    finally:
        plant_kernel.compiled = plant
    return {m: (statistics.median(speeds[m]), statistics.median(plant_us[m])) for m in kernels}


SCALING_SECONDS = 120.0
"""Simulated s of each scaling run, the long end of a study's 10-120 s runs (about 0.5 s
of wall time each, compiled)."""
SCALING_ROUNDS = 4
"""Rounds of the scaling measurement, each a 1-worker and a 2-worker batch, in the order
1-2, 2-1, 1-2, 2-1: this VM's speed drifts by more than the difference measured (one
pass of 24 runs each way gave 1.55-2.17 in ten back-to-back measurements, 2026-12-19),
and a drift that is linear over the rounds cancels in the sums."""


def _job(seed: int, seconds: float = SCALING_SECONDS) -> float:
    """One study run, as ptss_sim.closed_loop.robustness_study runs it (no internals)."""
    sc = get_scenario('extra_torque').with_duration(seconds)
    return simulate(make_controller('aftc'), sc, plant_params=PlantParams(torque_noise_std=0.2),
                    seed=seed, internals=False).metrics.eF


def scaling(runs: int = 12, seconds: float = SCALING_SECONDS,
            rounds: int = SCALING_ROUNDS) -> tuple[float, float, float, list[float]]:
    """(wall s on 1 worker, wall s on 2 workers, their ratio, the ratio of each round),
    the walls summed over ``rounds`` rounds of ``runs`` batch runs of ``seconds``
    simulated s each, every run a new seed (a study's tasks are 10-120 s runs: with 2 s
    ones the scheduler's per-task round trips weigh more than in a study)."""
    from distributed import Client, LocalCluster, wait
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=':0',
                      silence_logs=40) as cluster, Client(cluster) as client:
        client.wait_for_workers(2)
        one = sorted(client.scheduler_info()['workers'])[:1]
        wait(client.map(_job, range(1000, 1002), [1.0] * 2, pure=False))  # warm both workers
        seeds = iter(range(10 ** 6))

        def batch(workers: list[str] | None) -> float:
            t0 = time.perf_counter()
            wait(client.map(_job, [next(seeds) for _ in range(runs)], [seconds] * runs,
                            workers=workers, pure=False))
            return time.perf_counter() - t0
        walls = []  # (1 worker, 2 workers) per round
        for r in range(rounds):
            if r % 2 == 0:
                single = batch(one)
                walls.append((single, batch(None)))
            else:
                both = batch(None)
                walls.append((batch(one), both))
    t1, t2 = sum(w[0] for w in walls), sum(w[1] for w in walls)
    return t1, t2, t1 / t2, [a / b for a, b in walls]


def rows(quick: bool = False) -> list[str]:
    """Markdown table rows (the columns of bench.run's table)."""
    modes = per_core(2 if quick else 3)
    n, seconds, rounds = (4, 20.0, 2) if quick else (12, SCALING_SECONDS, SCALING_ROUNDS)
    t1, t2, ratio, each = scaling(n, seconds, rounds)
    out = []
    for mode, (speed, plant_us) in modes.items():
        # The target is the shipped path's (the first mode); the others are its ablation.
        target, verdict = (('≥ 25×', 'met' if speed >= 25 else '**not met**')
                           if mode == next(iter(modes)) else ('—', 'ablation'))
        out.append(f'| 6 | study: batch run per core, 10 s AFTC extra torque, {MODES[mode]} '
                   f'(sim s per CPU s) | {speed:.1f}× real time | — | {target} | {verdict} |')
    for mode, label in (('law', 'compiled'), ('python', 'as Python')):
        if mode in modes:
            out.append(f'| 6 | study: plant step alone (RK4, 10 sub-steps, actuator), {label} | '
                       f'{modes[mode][1]:.1f} µs | — | — | |')
    if len(modes) == 4:
        loop, law, plant_only, slow = (modes[m][0] for m in ('loop', 'law', 'plant', 'python'))
        out.append(f'| 6 | study: batch run, each part compiled in turn, in the same run | '
                   f'loop whole {loop / law:.1f}× faster than plant + law | — | — | law '
                   f'{law / plant_only:.2f}× faster than plant alone, all {loop / slow:.1f}× '
                   'faster than all Python |')
    out.append(f'| 6 | study: {rounds} rounds of {n} runs of {seconds:g} s on a LocalCluster, 1 '
               f'worker vs 2 (interleaved) | {t1:.1f} s vs {t2:.1f} s | — | ≥ 1.8× | '
               f'{ratio:.2f}×: {"met" if ratio >= 1.8 else "**not met**"} (rounds: '
               f'{", ".join(f"{r:.2f}" for r in each)}; load average {os.getloadavg()[0]:.1f} '
               f'on {os.cpu_count()} cores) |')
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.study', description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true')
    args = parser.parse_args(argv)
    print('| # | figure | median | p99 | target | verdict / ratio |\n|---|---|---|---|---|---|')
    print('\n'.join(rows(args.quick)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
