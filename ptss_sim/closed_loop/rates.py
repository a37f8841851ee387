"""The `paper` AFTC preset at several sampling rates (``make paper-rates``).

The printed law is a continuous-time design. In SI units its torque loop k1·Ks ≈ 2161
rad/s is so fast that at the paper's 2 kHz (k1·Ks·T ≈ 1.08) the sampled loop is past
the edge of stability (docs/deviations.md); as T → 0 the sampled law approaches the
continuous one. This command runs the preset as printed (``make_controller('aftc',
'paper', rate_hz=f)``, its actuator model discretized at f) on the paper's
four experiments at several rates f through ``ptss_sim.batch.simulate(...,
rate_hz=f)`` and prints a Markdown table: eM / eF, the extra torque removed (against
the open loop run at the same rate) and the saturation share, the fraction of samples
with |u| ≥ 0.999·10 V. The plant integrates with RK4 sub-steps of dt/ceil(dt/substep)
≤ 50 µs at every rate (``PlantParams.substeps``); the table shows them. No ROS.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
import math
import sys
import time

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.cli import OneLineParser
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.metrics import TrackingMetrics, extra_torque_removed
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import RunResult, emit, simulate
from ptss_sim.plant import PlantParams

RATES_HZ: tuple[float, ...] = (2000.0, 5000.0, 10000.0, 20000.0)
EXPERIMENTS: tuple[str, ...] = ('extra_torque', 'static_1hz', 'static_6hz', 'gradient')
VOLTAGE_LIMIT = 10.0  # V, the DA card
MAX_SUBSTEP = 50e-6   # s: the plant's accuracy was argued for this RK4 step (plant.py)


def saturation_share(voltage: np.ndarray, limit: float = VOLTAGE_LIMIT) -> float:
    """Fraction of samples with |u| ≥ 0.999·limit (V)."""
    v = np.asarray(voltage, dtype=float)
    return float(np.mean(np.abs(v) >= 0.999 * limit)) if v.size else 0.0


@dataclass(frozen=True)
class RateRun:
    """One experiment at one rate: metrics in N·m, the saturation share (0-1), the RK4
    sub-step the plant took (s) and, for the extra-torque test, the open-loop eF at the
    same rate and the extra torque removed (%)."""

    scenario: str
    rate_hz: float
    duration: float
    substep: float
    substeps: int
    metrics: TrackingMetrics
    saturation: float
    open_loop_eF: float | None = None
    removed: float | None = None


def run_at_rate(scenario: str, rate_hz: float, *, preset: str = 'paper',
                duration: float | None = None,
                plant_params: PlantParams = PlantParams()) -> RateRun:
    """The AFTC ``preset`` on one experiment at ``rate_hz``; for an experiment that moves
    the actuator with xd = 0 (extra torque) also the open loop, for the removal.

    Raises:
        ValueError: rate_hz <= 0, unknown scenario or preset, a duration shorter than
            two periods, or a plant sub-step above 50 µs at this rate.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f'rate must be a finite number > 0 Hz, got {rate_hz!r}')
    dt = 1.0 / rate_hz
    n = plant_params.substeps(dt)
    if dt / n > MAX_SUBSTEP * (1.0 + 1e-9):
        raise ValueError(f'RK4 sub-step {dt / n * 1e6:.1f} µs at {rate_hz:g} Hz exceeds '
                         f'{MAX_SUBSTEP * 1e6:.0f} µs (plant substep {plant_params.substep!r} s)')
    sc = get_scenario(scenario)
    if duration is not None:
        sc = sc.with_duration(duration)

    def go(controller: str, **kw) -> RunResult:
        return simulate(make_controller(controller, rate_hz=rate_hz, **kw), sc,
                        plant_params=plant_params, rate_hz=rate_hz)

    r = go('aftc', gains=preset)
    ol_ef = removed = None
    if sc.moves_actuator and sc.gradient is None:
        ol_ef = go('open_loop').metrics.eF
        removed = extra_torque_removed(ol_ef, r.metrics.eF)
    return RateRun(scenario, rate_hz, sc.duration, dt / n, n, r.metrics,
                   saturation_share(r.voltage), ol_ef, removed)


def rate_runs(rates: Sequence[float] = RATES_HZ, experiments: Sequence[str] = EXPERIMENTS, *,
              preset: str = 'paper', duration: float | None = None,
              progress: Callable[[str], None] | None = None) -> list[RateRun]:
    """:func:`run_at_rate` for every experiment × rate, experiment by experiment.

    Raises:
        ValueError: as run_at_rate, checked for every rate, experiment and the preset
            before the first run.
    """
    for f in rates:
        if not (math.isfinite(f) and f > 0.0):
            raise ValueError(f'rate must be a finite number > 0 Hz, got {f!r}')
    for sc in experiments:
        scenario = get_scenario(sc)
        if duration is not None:
            scenario.with_duration(duration)
    if preset not in PRESETS:
        raise ValueError(f'unknown AFTC preset {preset!r}; known: {sorted(PRESETS)}')
    out = []
    for sc in experiments:
        for f in rates:
            if progress:
                progress(f'{sc} at {f / 1000:g} kHz')
            out.append(run_at_rate(sc, f, preset=preset, duration=duration))
    return out


def _num(x: float) -> str:
    return f'{x:.3f}' if math.isfinite(x) else 'not finite'


def rates_table(runs: Sequence[RateRun], preset: str = 'paper') -> str:
    """Markdown: one row per experiment and rate."""
    durations = sorted({r.duration for r in runs})
    lines = [f'AFTC preset `{preset}`, nominal plant, no delay, no noise; run length '
             f'{", ".join(f"{d:g}" for d in durations)} s; eM, eF in N·m (eF: last two '
             'periods); saturated: share of samples with |u| ≥ 9.99 V; removed: 100·(1 − '
             'eF/eF_open loop), open loop at the same rate.', '',
             '| experiment | rate | T (µs) | RK4 sub-step (µs) × n | eM | eF | removed '
             '| saturated |', '|---|---|---|---|---|---|---|---|']
    for r in runs:
        removed = ('—' if r.removed is None
                   else f'{r.removed:.1f} % (open loop {r.open_loop_eF:.3f})')
        lines.append(f'| {r.scenario} | {r.rate_hz / 1000:g} kHz | {1e6 / r.rate_hz:g} | '
                     f'{r.substep * 1e6:g} × {r.substeps} | {_num(r.metrics.eM)} | '
                     f'{_num(r.metrics.eF)} | {removed} | {100 * r.saturation:.1f} % |')
    return '\n'.join(lines) + '\n'


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='paper_rates', description="The paper's AFTC preset on the four "
                      'experiments at several sampling rates (batch, no ROS): eM / eF, extra '
                      'torque removed, saturation share.')
    p.add_argument('--rates', type=float, nargs='+', default=list(RATES_HZ), metavar='HZ',
                   help='sampling rates (Hz); default: %(default)s')
    p.add_argument('--experiments', nargs='+', default=list(EXPERIMENTS), metavar='NAME',
                   help='scenarios; default: %(default)s')
    p.add_argument('--preset', default='paper', help='AFTC preset (default: %(default)s)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help="length of every run (s, at least two periods of each experiment); "
                   "default: each scenario's own (10 s)")
    p.add_argument('--output', metavar='FILE', help='also write the Markdown to this file')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The ``paper_rates`` command: 0 done, 2 bad arguments."""
    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    try:
        runs = rate_runs(args.rates, args.experiments, preset=args.preset,
                         duration=args.duration,
                         progress=lambda s: print(f'  running {s}', file=sys.stderr))
    except (PtssError, ValueError) as exc:
        print(f'paper_rates: error: {exc}', file=sys.stderr)
        return 2
    emit(rates_table(runs, args.preset), args.output, t0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
