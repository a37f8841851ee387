"""The torque loop's frequency response Tl/xd per stepped-sine step, from a run's
arrays (the batch loop) or from a bag of the stepped-sine static-loading scenario
(the simulator's or the rig's).

From a bag, Tl is ``els/joint_states`` effort at the header stamps and xd the
reference held at each sample (``analysis.analyze_bag``: the last one received before
the sample, what the controller used with it). The signal's t = 0 is the sample
before the first non-zero xd (a step starts at a zero crossing).
"""
from __future__ import annotations

import os

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.cli import CliError
from ptss_aftc.lab.bandwidth import SteppedSine, stepped_sine_response
from ptss_aftc.lab.frequency_response import FrequencyResponse
from ptss_aftc.loading.analysis import analyze_bag
from ptss_aftc.loading.scenarios import Scenario

DEFAULT_AMPLITUDE = 40.0  # N·m, the paper's 6 Hz static test
DEFAULT_FREQUENCIES: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0,
                                          40.0, 50.0, 60.0, 70.0, 80.0, 100.0, 120.0, 150.0)
"""Hz: dense where the loops leave the double-ten band (25-60 Hz on the simulator)."""


def response_from_run(t: np.ndarray, xd: np.ndarray, torque: np.ndarray,
                      signal: SteppedSine) -> FrequencyResponse:
    """Tl/xd per step from arrays on the loop's samples (t in s from the signal's t = 0).

    Raises:
        CliError: the record does not cover a step, or unusable data.
    """
    try:
        return stepped_sine_response(t, xd, torque, signal, t_start=0.0)
    except PtssError as exc:
        raise CliError(str(exc)) from None


def response_from_bag(path: str | os.PathLike[str], scenario: Scenario) -> FrequencyResponse:
    """Tl/xd per step from a bag of ``scenario`` (module docstring for the alignment).

    Raises:
        CliError: an unreadable bag, a bag of another scenario, no non-zero reference,
            or a record that does not cover every step.
    """
    try:
        analysis = analyze_bag(path, period=scenario.period)
    except PtssError as exc:
        raise CliError(str(exc)) from None
    stored = analysis.metadata.get('scenario') or {}
    if stored and stored.get('description') != scenario.description:
        raise CliError(f'{path} holds "{stored.get("description", stored.get("name"))}", not '
                       f'"{scenario.description}"; pass the --amplitude, --frequencies, '
                       '--periods and --settle it was played with')
    moving = np.flatnonzero(analysis.xd != 0.0)
    if moving.size == 0:
        raise CliError(f'{path}: the torque reference is zero throughout')
    t = analysis.t
    dt = float(np.median(np.diff(t)))
    t_start = t[moving[0]] - dt
    try:
        return stepped_sine_response(t, analysis.xd, analysis.torque, scenario.reference,
                                     t_start=t_start)
    except PtssError as exc:
        raise CliError(f'{path}: {exc}') from None
