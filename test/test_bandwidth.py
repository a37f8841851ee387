"""Tests of ptss_aftc.lab.bandwidth: stepped-sine test signal, Tl/xd analysis, double ten.

Known linear "torque loops" stand in for the ELS: a gain with a pure delay (simulated
analytically, so the expected response is exactly K e^{-j w tau}) and a second-order
low-pass (simulated exactly through a 2 kHz zero-order hold, so the expected response
is G(jw) times the hold's). Expected crossing frequencies come from closed forms or
from bisection on those expected responses, not from the code under test.
"""
from __future__ import annotations

from functools import cache
import math

import numpy as np
import pytest

from ptss_aftc.lab.bandwidth import (BandwidthError, SteppedSine, bandwidth_report, chirp_scenario,
                                 fine_double_ten, stepped_sine_response, stepped_sine_scenario,
                                 write_bandwidth_plot)
from ptss_aftc.lab.frequency_response import FrequencyResponse, welch_response
from ptss_aftc.control.lti import TransferFunction
from zoh_sim import simulate_zoh, zoh

DT = 5e-4  # s, 2 kHz
WN, ZETA = 2 * np.pi * 10.0, 0.5  # rad/s, -: the second-order loop
G2 = TransferFunction.from_coefficients([WN ** 2], [1.0, 2 * ZETA * WN, WN ** 2])
AMPLITUDE = 40.0  # N·m, like the paper's 6 Hz static test
GRID = tuple(np.geomspace(1.0, 50.0, 25))  # Hz, 14.7 points per decade
# N·m torque-sensor noise std. A tone estimate over N samples has a relative amplitude
# error of about NOISE sqrt(2/N) / (AMPLITUDE |G|): at 42 Hz (5 periods, 238 samples,
# |G| = 0.057) that is 0.2 %, so 1 % holds by five standard deviations.
NOISE = 0.05


def bisect(f, lo: float, hi: float) -> float:
    """Root of f in [lo, hi] (f changes sign), to 1e-12 relative."""
    flo = f(lo)
    assert flo * f(hi) < 0.0
    while hi - lo > 1e-12 * hi:
        mid = 0.5 * (lo + hi)
        if f(mid) * flo > 0.0:
            lo, flo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def record(signal, response_of, seed=0, t_start=0.0, extra=0.05):
    """Sample xd = signal and tl = response_of(t, xd) (+ seeded noise) at 2 kHz."""
    t = np.arange(0.0, t_start + signal.duration + extra, DT)
    xd = signal.value(t - t_start)
    tl = response_of(t, xd) + np.random.default_rng(seed).normal(0.0, NOISE, t.size)
    return t, xd, tl


@cache  # four tests read the same analysis
def lowpass_report(seed=1):
    sig = SteppedSine(AMPLITUDE, GRID, periods=5, settle=0.2)
    t, xd, tl = record(sig, lambda t, x: simulate_zoh(G2, x, DT), seed)
    fr = stepped_sine_response(t, xd, tl, sig)
    return fr, bandwidth_report(fr)


# --- the stepped-sine signal -------------------------------------------------------

def test_stepped_sine_steps_hold_whole_periods_and_the_signal_is_continuous():
    sig = SteppedSine(2.0, (1.0, 3.0, 7.0), periods=4, settle=0.3)
    # settle rounded up to whole periods: 1, 1, 3 periods; then 4 analysed.
    expected = [(1.0, 1.0, 5.0), (3.0, 5.0 + 1 / 3, 5.0 + 5 / 3),
                (7.0, 5.0 + 5 / 3 + 3 / 7, 5.0 + 5 / 3 + 7 / 7)]
    for (f, a, e), (f_exp, a_exp, e_exp) in zip(sig.segments(), expected):
        assert f == f_exp and a == pytest.approx(a_exp) and e == pytest.approx(e_exp)
    assert sig.duration == pytest.approx(expected[-1][2])
    t = np.linspace(-1.0, sig.duration + 1.0, 200001)
    v = sig.value(t)
    assert np.max(np.abs(np.diff(v))) < 2.0 * 2 * np.pi * 7.0 * (t[1] - t[0]) * 1.01
    assert np.all(v[(t < 0.0) | (t >= sig.duration)] == 0.0)
    assert np.max(np.abs(v)) == pytest.approx(2.0, rel=1e-6)


def test_stepped_sine_derivative_is_the_analytic_slope():
    sig = SteppedSine(2.0, (1.0, 3.0, 7.0), periods=4, settle=0.3)
    t = np.linspace(0.01, sig.duration - 0.01, 5001)
    h = 1e-6
    numeric = (sig.value(t + h) - sig.value(t - h)) / (2 * h)
    boundaries = np.array([a for _, a, _ in sig.segments()] + [e for _, _, e in sig.segments()])
    away = np.min(np.abs(t[:, None] - boundaries[None, :]), axis=1) > 1e-5
    np.testing.assert_allclose(sig.derivative(t)[away], numeric[away],
                               atol=1e-5 * 2.0 * 2 * np.pi * 7.0)
    assert float(sig.value(0.1)) == pytest.approx(2.0 * math.sin(2 * math.pi * 0.1))


@pytest.mark.parametrize('kwargs, message', [
    ({'amplitude': 0.0}, 'amplitude'),
    ({'frequencies': ()}, 'frequencies'),
    ({'frequencies': (1.0, -2.0)}, 'frequencies'),
    ({'frequencies': (1.0, 2.0, 1.0)}, 'distinct'),
    ({'periods': 0}, 'periods'),
    ({'periods': 2.5}, 'periods'),
    ({'settle': -0.1}, 'settle'),
])
def test_stepped_sine_rejects_bad_parameters(kwargs, message):
    args = {'amplitude': 10.0, 'frequencies': (1.0, 2.0)} | kwargs
    with pytest.raises(BandwidthError, match=message):
        SteppedSine(**args)


def test_loading_scenarios_fix_the_shaft_and_play_the_reference():
    sc = stepped_sine_scenario(AMPLITUDE, (1.0, 5.0), periods=3)
    assert sc.fixed_shaft and not sc.moves_actuator
    assert sc.duration == pytest.approx(sc.reference.duration)
    t = np.linspace(0.0, sc.duration, 101)
    np.testing.assert_array_equal(sc.xd(t), SteppedSine(AMPLITUDE, (1.0, 5.0), 3).value(t))
    ch = chirp_scenario(AMPLITUDE, 0.5, 20.0, 10.0)
    assert ch.fixed_shaft and ch.duration > 10.0
    assert np.max(np.abs(ch.xd(np.linspace(0.0, 10.0, 20001)))) == pytest.approx(AMPLITUDE, rel=1e-3)
    with pytest.raises(BandwidthError, match='finite and > 0'):
        chirp_scenario(AMPLITUDE, 0.0, 20.0, 10.0)


# --- analysis against known systems ------------------------------------------------

def test_gain_and_delay_reproduce_amplitude_phase_and_crossings():
    k, tau = 0.95, 0.002  # -, s
    sig = SteppedSine(AMPLITUDE, tuple(np.geomspace(2.0, 150.0, 40)), periods=5, settle=0.1)
    t, xd, tl = record(sig, lambda t, x: k * sig.value(t - tau), seed=2)
    report = bandwidth_report(stepped_sine_response(t, xd, tl, sig))
    np.testing.assert_allclose(report.amplitude_ratio, k, rtol=0.01)
    np.testing.assert_allclose(report.phase_lag_deg, np.degrees(report.omega * tau), atol=1.0)
    # The lag w tau reaches 10 and 90 degrees at these; the gain never falls 3 dB.
    assert report.double_ten == pytest.approx(math.radians(10.0) / tau, rel=0.01)
    assert report.minus_90deg == pytest.approx(math.radians(90.0) / tau, rel=0.01)
    assert report.minus_3db is None


def test_second_order_loop_reproduces_amplitude_within_1_percent_and_phase_within_1_degree():
    fr, report = lowpass_report()
    expected = G2.freqresp(fr.omega) * zoh(fr.omega, DT)
    np.testing.assert_allclose(report.amplitude_ratio, np.abs(expected), rtol=0.01)
    np.testing.assert_allclose(report.phase_lag_deg, -np.degrees(np.angle(expected)), atol=1.0)


def test_second_order_loop_crossing_frequencies_match_the_analytic_ones():
    _, report = lowpass_report()

    def crossings(response):
        """(lag 10 deg, lag 90 deg, ratio 1/sqrt 2) frequencies of response(w), rad/s."""
        def lag(w):
            return -math.degrees(np.angle(response(w)))
        return (bisect(lambda w: lag(w) - 10.0, 1.0, 60.0),
                bisect(lambda w: lag(w) - 90.0, 1.0, 200.0),
                bisect(lambda w: abs(response(w)) - 1 / math.sqrt(2.0), 1.0, 200.0))

    # Continuous G2 has closed forms: lag 10 deg at w = (sqrt(b^2 + 4 wn^2) - b) / 2,
    # b = 2 zeta wn / tan 10 deg; -90 deg at wn; -3 dB at
    # wn sqrt(1 - 2 zeta^2 + sqrt((1 - 2 zeta^2)^2 + 1)). They check the bisection.
    b = 2 * ZETA * WN / math.tan(math.radians(10.0))
    x = 1 - 2 * ZETA ** 2
    np.testing.assert_allclose(
        crossings(lambda w: complex(G2.freqresp(w))),
        [(math.sqrt(b * b + 4 * WN * WN) - b) / 2, WN, WN * math.sqrt(x + math.sqrt(x * x + 1))],
        rtol=1e-9)
    # The record is of the held system (the hold lags w dt/2: 1.5 % lower at 10 deg).
    ten, ninety, half = crossings(lambda w: complex(G2.freqresp(w) * zoh(w, DT)))
    # The amplitude error (peak 1.155 at zeta 0.5) exceeds 10 % only well above the
    # 10-degree point, so the phase decides the double ten.
    assert report.double_ten == pytest.approx(ten, rel=0.01)
    assert report.minus_90deg == pytest.approx(ninety, rel=0.01)
    assert report.minus_3db == pytest.approx(half, rel=0.01)


def test_chirp_analysis_of_the_second_order_loop_within_1_percent_and_1_degree():
    sc = chirp_scenario(AMPLITUDE, 0.5, 20.0, 20.0)
    t = np.arange(0.0, sc.duration, DT)
    xd = sc.xd(t)
    tl = simulate_zoh(G2, xd, DT) + np.random.default_rng(3).normal(0.0, NOISE, t.size)
    report = bandwidth_report(welch_response(t, xd, tl, segment_time=4.0, band=(6.0, 110.0)))
    expected = G2.freqresp(report.omega) * zoh(report.omega, DT)
    np.testing.assert_allclose(report.amplitude_ratio, np.abs(expected), rtol=0.01)
    np.testing.assert_allclose(report.phase_lag_deg, -np.degrees(np.angle(expected)), atol=1.0)
    assert report.minus_90deg == pytest.approx(WN, rel=0.01)


def test_the_record_clock_may_start_before_the_signal():
    k, tau = 1.0, 0.001
    sig = SteppedSine(AMPLITUDE, (2.0, 8.0), periods=4, settle=0.1)
    t, xd, tl = record(sig, lambda t, x: k * sig.value(t - 3.0 - tau), t_start=3.0)
    report = bandwidth_report(stepped_sine_response(t, xd, tl, sig, t_start=3.0))
    np.testing.assert_allclose(report.phase_lag_deg, np.degrees(report.omega * tau), atol=0.5)


def test_double_ten_is_none_when_it_holds_everywhere_or_fails_at_once():
    w = np.geomspace(1.0, 100.0, 10)
    good = bandwidth_report(FrequencyResponse(w, np.full(w.size, 1.02 + 0j), np.ones(w.size)))
    assert good.double_ten is None and good.minus_3db is None and good.minus_90deg is None
    assert 'above the highest test frequency' in good.markdown()
    loud = bandwidth_report(FrequencyResponse(w, np.full(w.size, 1.2 + 0j), np.ones(w.size)))
    assert loud.double_ten is None
    assert 'below the lowest test frequency' in loud.markdown()


def test_amplitude_overshoot_can_end_the_double_ten_band():
    # Ratio 1 + w/1000 with no phase: crosses 1.1 at w = 100 (interpolated in dB).
    w = np.geomspace(10.0, 1000.0, 81)
    report = bandwidth_report(FrequencyResponse(w, 1.0 + w / 1000.0 + 0j, np.ones(w.size)))
    assert report.double_ten == pytest.approx(100.0, rel=0.01)


def _delay_loop(tau: float, calls: list):
    """measure(frequencies Hz) for Tl = xd delayed by tau s, exactly; records each grid."""
    def measure(f_hz):
        calls.append(tuple(f_hz))
        w = 2 * np.pi * np.asarray(f_hz)
        return bandwidth_report(FrequencyResponse(w, np.exp(-1j * w * tau), np.ones(w.size)))
    return measure


def test_fine_double_ten_places_the_crossing_within_the_fine_step():
    # A pure delay of 2 ms lags 10 degrees at (10°/360°)/tau = 13.89 Hz; interpolated in
    # log-frequency between 10 and 20 Hz the coarse grid puts it 0.8 Hz low.
    tau, calls = 0.002, []
    true_hz = (10.0 / 360.0) / tau
    result = fine_double_ten(_delay_loop(tau, calls), (1.0, 5.0, 10.0, 20.0, 40.0), step_hz=1.0)
    assert abs(result.coarse.double_ten / (2 * np.pi) - true_hz) > 0.5
    assert len(calls) == 2 and calls[1][0] == pytest.approx(10.0) and calls[1][-1] == pytest.approx(20.0)
    assert np.max(np.diff(calls[1])) <= 1.0 + 1e-9
    lo, hi = result.bracket_hz
    assert lo < true_hz < hi and hi - lo <= 1.0 + 1e-9
    assert result.double_ten / (2 * np.pi) == pytest.approx(true_hz, abs=0.05)


def test_fine_double_ten_without_a_bracket_keeps_the_coarse_answer():
    calls = []
    result = fine_double_ten(_delay_loop(1e-5, calls), (1.0, 5.0, 10.0))
    assert result.double_ten is None and result.bracket_hz is None and result.fine is None
    assert len(calls) == 1
    with pytest.raises(BandwidthError, match='step_hz'):
        fine_double_ten(_delay_loop(1e-5, []), (1.0, 5.0), step_hz=0.0)


def test_markdown_lists_every_frequency_and_the_three_bandwidths():
    _, report = lowpass_report()
    text = report.markdown()
    rows = [line for line in text.splitlines() if line.startswith('| ') and 'Hz' not in line]
    assert len(rows) == len(GRID)
    assert f'{report.double_ten:.4g} rad/s' in text
    assert f'{report.minus_3db:.4g} rad/s' in text
    assert f'{report.minus_90deg:.4g} rad/s' in text
    assert sum('pass' in r for r in rows) == int(np.sum(report.passes()))


def test_bandwidth_plot_is_written_as_png(tmp_path):
    _, report = lowpass_report()
    path = tmp_path / 'bandwidth.png'
    write_bandwidth_plot(str(path), report)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_analysis_rejects_bad_records():
    sig = SteppedSine(AMPLITUDE, (2.0, 8.0), periods=4, settle=0.1)
    t, xd, tl = record(sig, lambda t, x: x)
    short = t < 0.8 * sig.duration
    with pytest.raises(BandwidthError, match='does not cover the 8 Hz step'):
        stepped_sine_response(t[short], xd[short], tl[short], sig)
    with pytest.raises(BandwidthError, match='one length'):
        stepped_sine_response(t, xd[:-1], tl, sig)
    with pytest.raises(BandwidthError, match='2 Hz step: .*non-finite'):
        stepped_sine_response(t, xd, np.where(t > 1.0, np.nan, tl), sig)
    empty = FrequencyResponse(np.array([]), np.array([], dtype=complex), np.array([]))
    with pytest.raises(BandwidthError, match='no frequency-response samples'):
        bandwidth_report(empty)
