"""Test helper: frequency-response records of known transfer functions for the
identification tests (estimation and fit).

Data come from known transfer functions simulated exactly (ZOH, 2 kHz, the convention
of zoh_sim) with seeded measurement noise; the expected coefficients and responses are
the known systems', never the code's own output.
"""
from __future__ import annotations

import numpy as np

from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.lab.frequency_response import tone_response, welch_response
from ptss_aftc.loading.scenarios import Chirp, MultiSine
from zoh_sim import simulate_zoh

DT = 5e-4  # s, the rig's 2 kHz
GA = TransferFunction.from_coefficients([7328.0], [1.0, 108.0, 7372.0])  # Eq. (71)
G5 = TransferFunction.from_coefficients(  # the 5th-order actuator, aftc-equations.md sec. 2
    [3.4e9, 2.0e13, 2.8e16], [1.0, 4.8e4, 1.2e8, 6.7e11, 5.8e14, 2.4e16])
# A third-order system with a zero: poles -60, -60 +- 134j (wn 150, zeta 0.4), zero -120,
# unit DC gain.
G3 = TransferFunction.from_coefficients([11250.0, 1.35e6], [1.0, 180.0, 29700.0, 1.35e6])
NOISE = 2e-4  # rad, measurement noise std (about 1 % of the outputs' RMS below)


def multisine_record(tf, tones_hz, seed, amplitude=0.005, duration=12.0, settle=2.0):
    """A multi-sine through tf; returns the hold-compensated tone estimate."""
    sig = MultiSine((amplitude,) * len(tones_hz), tuple(tones_hz))
    t = np.arange(0.0, duration, DT)
    u = sig.value(t)
    y = simulate_zoh(tf, u, DT) + np.random.default_rng(seed).normal(0.0, NOISE, t.size)
    return tone_response(t, u, y, 2 * np.pi * np.asarray(tones_hz), settle).without_hold(DT)


def chirp_record(tf, seed, f1=15.0, band=(0.0, 95.0)):
    """The scenarios' identification chirp (0.05 rad, 0.2 -> f1 Hz in 20 s) through tf,
    recorded from rest to rest; returns the hold-compensated Welch estimate."""
    sig = Chirp(0.05, 0.2, f1, 20.0)
    t = np.arange(0.0, 21.0, DT)
    u = sig.value(t)
    y = simulate_zoh(tf, u, DT) + np.random.default_rng(seed).normal(0.0, NOISE, t.size)
    return welch_response(t, u, y, segment_time=4.0, band=band).without_hold(DT)


def assert_coefficients_within(fitted: TransferFunction, true: TransferFunction, rel: float):
    assert len(fitted.num) == len(true.num) and len(fitted.den) == len(true.den)
    np.testing.assert_allclose(fitted.num, true.num, rtol=rel)
    np.testing.assert_allclose(fitted.den, true.den, rtol=rel)
