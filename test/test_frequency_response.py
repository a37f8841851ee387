"""Tests of ptss_aftc.lab.frequency_response: tone and Welch estimates of known systems
(identification_fixtures), the hold correction, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from identification_fixtures import DT, GA, chirp_record, multisine_record
from ptss_aftc.lab.frequency_response import (FrequencyResponse, IdentificationError,
                                             fundamental_period, tone_response, welch_response)
from ptss_aftc.loading.scenarios import MultiSine
from zoh_sim import simulate_zoh, zoh


def test_fundamental_period_of_the_half_hertz_grid_is_two_seconds():
    tones = 2 * np.pi * 0.5 * np.arange(1, 31)
    assert fundamental_period(tones) == pytest.approx(2.0, rel=1e-12)
    assert fundamental_period([2 * np.pi * 3.0, 2 * np.pi * 4.5]) == pytest.approx(1 / 1.5)


def test_tone_response_of_noiseless_data_is_the_held_system_response():
    tones = 0.5 * np.arange(1, 31)
    sig = MultiSine((0.005,) * 30, tuple(tones))
    t = np.arange(0.0, 8.0, DT)
    u = sig.value(t)
    fr = tone_response(t, u, simulate_zoh(GA, u, DT), 2 * np.pi * tones, settle_time=2.0)
    expected = GA.freqresp(fr.omega) * zoh(fr.omega, DT)
    # Only aliasing (|GA| < 5e-5 beyond the sampling frequency) separates the two.
    np.testing.assert_allclose(fr.response, expected, rtol=1e-4)
    np.testing.assert_allclose(fr.coherence, 1.0, atol=1e-9)


def test_without_hold_removes_the_half_sample_lag():
    w = np.array([10.0, 100.0, 1000.0])
    fr = FrequencyResponse(w, GA.freqresp(w) * zoh(w, DT), np.ones(3))
    np.testing.assert_allclose(fr.without_hold(DT).response, GA.freqresp(w), rtol=1e-12)
    # The lag removed is w*dt/2 (0.25 ms of delay at 2 kHz).
    lag = np.angle(GA.freqresp(w) / fr.response)
    np.testing.assert_allclose(lag, w * DT / 2, rtol=1e-12)


def test_tone_response_on_noisy_data_tracks_the_true_response_and_lowers_coherence():
    fr = multisine_record(GA, 0.5 * np.arange(1, 31), seed=3)
    rel = np.abs(fr.response / GA.freqresp(fr.omega) - 1.0)
    # Noise 2e-4 rad against 5e-3 rad tones over 5 periods of 2 s: each estimate's
    # relative std is about 2e-4 / (5e-3 |G| sqrt(0.5 * 20000)) < 1e-3.
    assert rel.max() < 5e-3
    assert np.all(fr.coherence < 1.0) and np.all(fr.coherence > 0.99)


def test_welch_estimate_of_a_chirp_tracks_the_true_response_where_it_sweeps():
    fr = chirp_record(GA, seed=4, band=(1.5, 90.0))
    rel = np.abs(fr.response / GA.freqresp(fr.omega) - 1.0)
    assert rel.max() < 0.01
    assert fr.coherence.min() > 0.99


def test_welch_coherence_is_low_where_the_chirp_does_not_reach():
    # The chirp stops at 5 Hz (31 rad/s): above 60 rad/s only noise is left.
    fr = chirp_record(GA, seed=5, f1=5.0, band=(60.0, 200.0))
    assert np.median(fr.coherence) < 0.5


def test_frequency_response_rejects_bad_data():
    with pytest.raises(IdentificationError, match='one length'):
        FrequencyResponse(np.array([1.0, 2.0]), np.array([1.0]), np.array([1.0, 1.0]))
    with pytest.raises(IdentificationError, match='strictly increasing'):
        FrequencyResponse(np.array([2.0, 1.0]), np.ones(2), np.ones(2))
    with pytest.raises(IdentificationError, match='non-finite'):
        FrequencyResponse(np.array([1.0, 2.0]), np.array([1.0, np.nan]), np.ones(2))


def series(n=4000):
    t = np.arange(n) * DT
    u = np.sin(2 * np.pi * 5.0 * t)
    return t, u, 0.5 * u


@pytest.mark.parametrize('mangle, message', [
    (lambda t, u, y: (t, u[:-1], y), 'one length'),
    (lambda t, u, y: (t, u, np.where(t > 0.1, np.nan, y)), 'non-finite'),
    (lambda t, u, y: (t * (1 + 0.01 * np.sin(t)), u, y), 'uniformly sampled'),
    (lambda t, u, y: (t[:4], u[:4], y[:4]), 'at least 8 samples'),
    (lambda t, u, y: (t, u.reshape(2, -1), y), '1-D'),
])
def test_estimators_reject_bad_series(mangle, message):
    t, u, y = mangle(*series())
    with pytest.raises(IdentificationError, match=message):
        tone_response(t, u, y, [2 * np.pi * 5.0])
    with pytest.raises(IdentificationError, match=message):
        welch_response(t, u, y, segment_time=0.5)


def test_tone_response_rejects_unusable_tones():
    t, u, y = series()  # 2 s at 2 kHz, a 5 Hz sine
    with pytest.raises(IdentificationError, match='common frequency grid'):
        tone_response(t, u, y, [2 * np.pi * 5.0, 2 * np.pi * 5.0 * np.sqrt(2.0)])
    with pytest.raises(IdentificationError, match='Nyquist'):
        tone_response(t, u, y, [2 * np.pi * 1500.0])
    with pytest.raises(IdentificationError, match='shorter than one common period'):
        tone_response(t, u, y, [2 * np.pi * 0.25])
    with pytest.raises(IdentificationError, match='shorter than one common period'):
        tone_response(t, u, y, [2 * np.pi * 5.0], settle_time=1.9)
    with pytest.raises(IdentificationError, match='no input amplitude'):
        tone_response(t, u, y, [2 * np.pi * 5.0, 2 * np.pi * 10.0])
    with pytest.raises(IdentificationError, match='settle_time'):
        tone_response(t, u, y, [2 * np.pi * 5.0], settle_time=-1.0)


def test_welch_response_rejects_bad_segments_and_bands():
    t, u, y = series()
    with pytest.raises(IdentificationError, match='samples per segment'):
        welch_response(t, u, y, segment_time=5.0)
    with pytest.raises(IdentificationError, match='segment_time'):
        welch_response(t, u, y, segment_time=0.0)
    with pytest.raises(IdentificationError, match='no frequency bin'):
        welch_response(t, u, y, segment_time=0.5, band=(1.0, 2.0))
