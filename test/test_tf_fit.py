"""Tests of ptss_aftc.lab.tf_fit: fits of known systems (identification_fixtures) to their
coefficients, fit quality and stability, the actuator YAML, bad input."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from identification_fixtures import (G3, G5, GA, assert_coefficients_within, chirp_record,
                                     multisine_record)
from ptss_aftc.control.lti import TransferFunction
from ptss_aftc.lab.frequency_response import FrequencyResponse, IdentificationError
from ptss_aftc.lab.tf_fit import (actuator_yaml, fit_quality, fit_transfer_function,
                                  format_polynomial, write_actuator_yaml)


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
