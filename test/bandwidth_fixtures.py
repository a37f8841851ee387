"""Test helper: a bag of the stepped-sine scenario whose torque is a known linear
system's response to the reference (exact continuous response, computed independently
of the analysis), for the bandwidth tests."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ptss_aftc.control.lti import DiscreteLti, TransferFunction
from ptss_aftc.lab.bandwidth import stepped_sine_scenario
from ptss_aftc.loading.scenarios import Scenario
from ptss_sim.batch import RunResult
from ptss_sim.run_bag import write_run_bag

T = 1.0 / 2000.0
WN, ZETA = 2.0 * np.pi * 40.0, 0.5  # known loop: wn²/(s² + 2ζ wn s + wn²), lag 90° at 40 Hz
LOOP = TransferFunction.from_coefficients([WN ** 2], [1.0, 2.0 * ZETA * WN, WN ** 2])
FREQS = ['2', '10', '20', '40', '60', '80']
ARGS = ['--amplitude', '40', '--frequencies', *FREQS, '--periods', '5']


def continuous_response(tf, signal, t, sub=10):
    """y(t_k) of tf at rest driven by the continuous signal: ZOH sub-steps of T/sub with
    the input taken at each sub-step's midpoint (the hold's lag cancels; the residual
    amplitude error (w h / 2)² / 6 is below 3e-5 at 80 Hz)."""
    h = T / sub
    sim = DiscreteLti(tf, h)
    y = np.empty(t.size)
    mid = signal.value(t[0] + h * (np.arange(t.size * sub) + 0.5))
    for k in range(t.size):
        y[k] = sim.outputs(0.0)[0]
        for j in range(sub):
            sim.step(float(mid[k * sub + j]))
    return y


def known_run(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t (s), xd and Tl (N·m) of LOOP in the loop's 2 kHz samples of ``scenario``."""
    t = np.arange(int(round(scenario.duration / T))) * T
    xd = scenario.xd(t)
    xd[0] = 0.0  # no set-point before the first tick, as in the loop
    return t, xd, continuous_response(LOOP, scenario.reference, t)


def write_known_bag(path: Path) -> Scenario:
    """The bag of LOOP's run of the stepped sine of FREQS at 40 N·m; returns the scenario."""
    scenario = stepped_sine_scenario(40.0, [float(f) for f in FREQS], periods=5)
    t, xd, tl = known_run(scenario)
    zeros = np.zeros_like(t)
    write_run_bag(RunResult(scenario, 'known', t, xd, tl, tl, zeros, zeros, zeros), path)
    return scenario
