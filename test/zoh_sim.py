"""Test helper: sample a linear system driven through a zero-order hold.

y[k] is the output at t[k], the instant u[k] is applied and then held until t[k+1]
(the convention of ptss_aftc.lab.frequency_response). Against the continuous system this
record carries exactly the hold's response, zoh(omega, dt), up to aliasing.
"""
from __future__ import annotations

import numpy as np

from ptss_aftc.control.lti import DiscreteLti, TransferFunction


def simulate_zoh(tf: TransferFunction, u: np.ndarray, dt: float) -> np.ndarray:
    """Outputs y[k] = y(t_k) of tf at rest at t_0, input u[k] held over [t_k, t_k+1)."""
    sim = DiscreteLti(tf, dt)
    y = np.empty(len(u))
    for k, uk in enumerate(u):
        y[k] = sim.outputs(uk)[0]
        sim.step(uk)
    return y


def zoh(omega, dt: float) -> np.ndarray:
    """Frequency response of a zero-order hold of period dt: (1 - e^{-jw dt}) / (jw dt)."""
    x = 1j * np.asarray(omega, dtype=float) * dt
    return (1.0 - np.exp(-x)) / x
