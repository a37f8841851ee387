"""Would stepping N plants at once with numpy beat one compiled plant per run?

The plant's RK4 over one held 2 kHz period (10 sub-steps, Stribeck friction) written
for arrays of N plants (each its own Jm, Bm, torque and actuator path), against N calls
of the compiled single-plant kernel (ptss_sim.plant_kernel, numba) on the same inputs:
CPU µs per plant and period, and the largest difference of the two results.

``python -m bench.investigations.nplant``. A measurement, not a product part: the
vectorized step is not used anywhere (the per-run controller stays Python, ≥ 12 µs a
period each, so only the plant's share could shrink, and it does not).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ptss_sim import plant_kernel

KS, TC, DTS, WS, EPS, H = 1964.7, 3.3, 1.3, 0.05, 0.01, 5e-5


def rk4_many(th, om, path, tm, bm, jm):
    """plant_kernel.rk4_held for arrays: path[i] is θa of every plant at stage instant i."""
    half = 0.5 * H

    def friction(w):
        x = w / WS
        return (TC + DTS * np.exp(-x * x)) * np.tanh(w / EPS)

    a0 = path[0]
    for i in range(len(path) // 2):
        am, a1 = path[2 * i + 1], path[2 * i + 2]
        k1w = (tm - bm * om - KS * (th - a0) - friction(om)) / jm
        k2t = om + half * k1w
        k2w = (tm - bm * k2t - KS * (th + half * om - am) - friction(k2t)) / jm
        k3t = om + half * k2w
        k3w = (tm - bm * k3t - KS * (th + half * k2t - am) - friction(k3t)) / jm
        k4t = om + H * k3w
        k4w = (tm - bm * k4t - KS * (th + H * k3t - a1) - friction(k4t)) / jm
        th = th + H * (om + 2.0 * k2t + 2.0 * k3t + k4t) / 6.0
        om = om + H * (k1w + 2.0 * k2w + 2.0 * k3w + k4w) / 6.0
        a0 = a1
    return th, om


def compare(n: int, rng: np.random.Generator) -> tuple[float, float | None, float]:
    """(numpy µs per plant-period, compiled µs or None without numba, max |Δω|)."""
    th, om = rng.normal(0, 0.01, n), rng.normal(0, 1.0, n)
    path = rng.normal(0, 0.05, (21, n))
    tm, jm, bm = rng.normal(0, 100, n), 0.045 * rng.uniform(0.5, 1.5, n), 2.16 * rng.uniform(0.5, 1.5, n)
    reps = max(20, 4000 // n)
    t0 = time.process_time()
    for _ in range(reps):
        vec = rk4_many(th, om, path, tm, bm, jm)
    t_vec = (time.process_time() - t0) / reps / n * 1e6
    single = plant_kernel.compiled['rk4_held'] if plant_kernel.compiled else plant_kernel.rk4_held
    rows = np.ascontiguousarray(path.T)
    t0 = time.process_time()
    for _ in range(reps):
        one = [single(th[j], om[j], rows[j], tm[j], bm[j], KS, jm[j], TC, DTS, WS, EPS, H)
               for j in range(n)]
    t_one = (time.process_time() - t0) / reps / n * 1e6
    return t_vec, t_one, float(np.max(np.abs(vec[1] - np.array([w for _, w in one]))))


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(prog='python -m bench.investigations.nplant',
                            description=__doc__.split('\n')[0]).parse_args(argv)
    rng = np.random.default_rng(0)
    kind = 'compiled' if plant_kernel.compiled else 'Python (numba absent)'
    print(f'| plants N | numpy, N at once (µs per plant-period) | one {kind} call each | max |Δω| (rad/s) |')
    print('|---|---|---|---|')
    for n in (1, 8, 64, 512):
        t_vec, t_one, diff = compare(n, rng)
        print(f'| {n} | {t_vec:.2f} | {t_one:.2f} | {diff:.1e} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
