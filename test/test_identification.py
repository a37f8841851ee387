"""Tests of ptss_aftc.lab.identification: frequency-response estimation and the TF fit.

Data come from known transfer functions simulated exactly (ZOH, 2 kHz, the convention
of zoh_sim) with seeded measurement noise; the expected coefficients and responses are
the known systems', never the code's own output.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from ptss_aftc.lab.identification import (FrequencyResponse, IdentificationError, actuator_yaml,
                                      fit_quality, fit_transfer_function, format_polynomial,
                                      fundamental_period, tone_response, welch_response,
                                      write_actuator_yaml, write_bode_plot)
from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.loading.scenarios import Chirp, MultiSine
from zoh_sim import simulate_zoh, zoh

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


# --- frequency-response estimation -------------------------------------------------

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


# --- the fit: order n against an order-n system ------------------------------------

def test_order2_multisine_fit_recovers_the_paper_actuator_model_within_2_percent():
    fr = multisine_record(GA, 0.5 * np.arange(1, 31), seed=10)
    fit = fit_transfer_function(fr, order=2, band=(0.0, 100.0))
    assert_coefficients_within(fit.tf, GA, 0.02)
    assert fit.stable and fit.converged


def test_order2_chirp_fit_recovers_the_paper_actuator_model_within_2_percent():
    fit = fit_transfer_function(chirp_record(GA, seed=11), order=2)
    assert_coefficients_within(fit.tf, GA, 0.02)
    assert fit.stable


@pytest.mark.parametrize('source', ['multisine', 'chirp'])
def test_order3_fit_with_a_zero_recovers_its_coefficients_within_2_percent(source):
    if source == 'multisine':
        fr = multisine_record(G3, 0.5 * np.arange(1, 81), seed=12)  # 0.5-40 Hz
    else:
        fr = chirp_record(G3, seed=13, f1=40.0, band=(1.5, 250.0))
    fit = fit_transfer_function(fr, order=3, num_order=1)
    assert_coefficients_within(fit.tf, G3, 0.02)
    assert fit.stable


def test_noiseless_exact_data_is_fitted_to_machine_accuracy():
    w = np.geomspace(1.0, 300.0, 40)
    fit = fit_transfer_function(FrequencyResponse(w, G3.freqresp(w), np.ones(w.size)),
                                order=3, num_order=1)
    assert_coefficients_within(fit.tf, G3, 1e-8)
    assert fit.quality.max_relative_error < 1e-9


# --- the order-2 fit of the 5th-order actuator over 0-80 rad/s ---------------------

def test_order2_fit_of_the_fifth_order_actuator_below_80_rad_s():
    fr = multisine_record(G5, 0.5 * np.arange(1, 26), seed=20)  # 0.5-12.5 Hz, to 78.5 rad/s
    fit = fit_transfer_function(fr, order=2, band=(0.0, 80.0))
    assert fit.stable and fit.tf.order == 2 and len(fit.tf.num) == 1
    w = fr.omega
    truth = FrequencyResponse(w, G5.freqresp(w), np.ones(w.size))
    direct = fit_quality(fit.tf, truth)
    data_error = fit_quality(G5, fr).max_relative_error  # estimation error of the data
    # The band error reported against the data differs from the error against the true
    # response by at most the data's own error (triangle inequality, to first order).
    assert abs(fit.quality.max_relative_error - direct.max_relative_error) <= 1.05 * data_error
    # Below 80 rad/s G5 is its pole at -43.55 rad/s plus a small lag: the order-2 model
    # K p q / ((s + p)(s + q)) with that pole, G5's DC gain and q = 1/tau (tau: the low-
    # frequency group delay of the rest of G5) is a direct reduction; a least-squares
    # fit must do at least as well against the true response.
    p = -np.max(G5.poles().real[np.abs(G5.poles().imag) < 1e-9])
    k = G5.dc_gain()
    wl = np.array([0.01, 0.1])
    rest = G5.freqresp(wl) * (1j * wl + p) / (k * p)
    tau = -np.diff(np.unwrap(np.angle(rest)))[0] / np.diff(wl)[0]
    q = 1.0 / tau
    reduction = TransferFunction.from_coefficients([k * p * q], [1.0, p + q, p * q])
    bound = fit_quality(reduction, truth)
    assert direct.max_relative_error <= bound.max_relative_error
    assert direct.rms_relative_error <= bound.rms_relative_error
    # The paper's Ga is far from this G5 (as reconstructed): DC gain 0.994 against 1.167.
    assert fit_quality(GA, truth).rms_relative_error > 100 * direct.rms_relative_error


# --- fit quality, stability, inputs ------------------------------------------------

def test_fit_quality_measures_relative_and_phase_error():
    w = np.geomspace(1.0, 100.0, 20)
    gain_off = FrequencyResponse(w, GA.freqresp(w) / 1.05, np.ones(w.size))
    q = fit_quality(GA, gain_off)
    assert q.max_relative_error == pytest.approx(0.05, rel=1e-12)
    assert q.rms_relative_error == pytest.approx(0.05, rel=1e-12)
    assert q.max_phase_error_deg == pytest.approx(0.0, abs=1e-9)
    turned = FrequencyResponse(w, GA.freqresp(w) * np.exp(1j * np.radians(3.0)), np.ones(w.size))
    q = fit_quality(GA, turned)
    assert q.max_phase_error_deg == pytest.approx(3.0, rel=1e-9)
    assert q.max_relative_error == pytest.approx(2 * np.sin(np.radians(1.5)), rel=1e-9)
    assert q.band == (1.0, 100.0) and q.points == 20


def test_an_unstable_system_is_fitted_and_reported_unstable_and_refused_as_yaml():
    unstable = TransferFunction.from_coefficients([100.0], [1.0, -4.0, 100.0])
    w = np.geomspace(1.0, 100.0, 30)
    fit = fit_transfer_function(FrequencyResponse(w, unstable.freqresp(w), np.ones(w.size)))
    assert not fit.stable
    assert 'stable: NO' in fit.summary()
    with pytest.raises(IdentificationError, match='unstable'):
        actuator_yaml(fit.tf)


def test_band_restricts_the_fitted_samples():
    w = np.geomspace(1.0, 1000.0, 60)
    fit = fit_transfer_function(FrequencyResponse(w, G5.freqresp(w), np.ones(w.size)),
                                band=(0.0, 80.0))
    assert fit.quality.band[1] <= 80.0 and fit.quality.points == np.sum(w <= 80.0)


def test_summary_states_model_poles_and_errors():
    w = np.geomspace(1.0, 100.0, 30)
    fit = fit_transfer_function(FrequencyResponse(w, GA.freqresp(w), np.ones(w.size)))
    text = fit.summary()
    assert 'G(s) = (7328) / (s^2 + 108 s + 7372)' in text
    assert 'stable: yes' in text and 'relative error max' in text


def test_format_polynomial():
    assert format_polynomial([7328.0]) == '7328'
    assert format_polynomial([1.0, 108.0, 7372.0]) == 's^2 + 108 s + 7372'
    assert format_polynomial([-2.0, 0.0, -1.0, 0.5]) == '-2 s^3 - s + 0.5'


@pytest.mark.parametrize('kwargs, message', [
    ({'order': 0}, 'order must be'),
    ({'order': 2, 'num_order': 3}, 'num_order must be'),
    ({'order': 2, 'num_order': -1}, 'num_order must be'),
    ({'order': 2.0}, 'order must be'),
    ({'max_iterations': -1}, 'max_iterations'),
    ({'band': (200.0, 300.0)}, 'no frequency-response sample'),
    ({'band': (50.0, 10.0)}, 'band must satisfy'),
    ({'weights': [1.0, 2.0]}, 'weights must be'),
])
def test_fit_rejects_bad_arguments(kwargs, message):
    w = np.geomspace(1.0, 100.0, 10)
    fr = FrequencyResponse(w, GA.freqresp(w), np.ones(w.size))
    with pytest.raises(IdentificationError, match=message):
        fit_transfer_function(fr, **kwargs)


def test_fit_rejects_too_few_samples_for_the_unknowns():
    w = np.array([10.0, 20.0])
    with pytest.raises(IdentificationError, match='fewer than the 7 unknowns'):
        fit_transfer_function(FrequencyResponse(w, G3.freqresp(w), np.ones(2)), order=3,
                              num_order=3)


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


# --- outputs: YAML and Bode plot ---------------------------------------------------

def test_actuator_yaml_holds_the_coefficients_under_the_controller_parameters(tmp_path):
    path = tmp_path / 'actuator.yaml'
    write_actuator_yaml(str(path), GA, comment='fitted from test data\nband 0-80 rad/s')
    text = path.read_text(encoding='utf-8')
    assert text.startswith('# fitted from test data\n# band 0-80 rad/s\n')
    params = yaml.safe_load(text)['aftc_controller']['ros__parameters']
    assert params['actuator_model']['num'] == list(GA.num)
    assert params['actuator_model']['den'] == list(GA.den)
    assert all(isinstance(c, float) for c in params['actuator_model']['den'])


def test_write_actuator_yaml_reports_an_unwritable_path(tmp_path):
    with pytest.raises(IdentificationError, match='cannot write'):
        write_actuator_yaml(str(tmp_path / 'missing' / 'a.yaml'), GA)


def test_bode_plot_is_written_as_png(tmp_path):
    w = np.geomspace(1.0, 100.0, 20)
    path = tmp_path / 'bode.png'
    write_bode_plot(str(path), FrequencyResponse(w, G5.freqresp(w), np.ones(w.size)),
                    models={'Ga (Eq. 71)': GA}, title='G5 vs Ga', marks={'80 rad/s': 80.0})
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    with pytest.raises(IdentificationError, match='cannot write'):
        write_bode_plot(str(tmp_path / 'missing' / 'b.png'),
                        FrequencyResponse(w, GA.freqresp(w), np.ones(w.size)))
