"""Calibrate the Coulomb friction Tc against Table 2's open-loop extra torque.

``python -m ptss_sim.calibrate`` runs the open-loop extra-torque experiment (u = 0,
θd = 0.1 sin 8πt, the 5th-order actuator) for a grid of Coulomb levels Tc, with
Ts - Tc, ωs and ε as in FrictionParams, fits eF(Tc) by a straight line (eF is
nearly linear in Tc) and prints the Tc that gives the paper's eF = 12.461 N·m.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import sys

import numpy as np

from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import PAPER_TABLE2, simulate
from ptss_sim.plant import FrictionParams, PlantParams


def open_loop_ef(tc: float, duration: float | None = None) -> float:
    """Open-loop eF (N·m) of the extra-torque experiment with Coulomb friction tc (N·m)."""
    base = FrictionParams()
    friction = replace(base, Tc=tc, Ts=tc + (base.Ts - base.Tc))
    sc = get_scenario('extra_torque')
    if duration is not None:
        sc = sc.with_duration(duration)
    return simulate(make_controller('open_loop'), sc,
                    plant_params=PlantParams(friction=friction)).metrics.eF


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='calibrate', description=__doc__.split('\n')[0])
    parser.add_argument('--tc', type=float, nargs='+', default=[2.3, 2.8, 3.3, 3.8, 4.3],
                        help='Coulomb levels to try (N·m)')
    parser.add_argument('--duration', type=float, default=None, help='s (default 10)')
    args = parser.parse_args(argv)
    target = PAPER_TABLE2['open_loop'][1]
    efs = []
    print('| Tc (N·m) | open-loop eF (N·m) |\n|---|---|')
    for tc in args.tc:
        efs.append(open_loop_ef(tc, args.duration))
        print(f'| {tc:.3f} | {efs[-1]:.3f} |')
    slope, offset = np.polyfit(args.tc, efs, 1)
    tc_star = (target - offset) / slope
    print(f'\neF ≈ {offset:.2f} + {slope:.2f}·Tc; the paper\'s eF = {target} N·m needs '
          f'Tc = {tc_star:.2f} N·m (FrictionParams().Tc = {FrictionParams().Tc})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
