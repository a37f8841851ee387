"""ptss_aftc.loading.scenarios: the paper's experiments as the paper states them, each
signal's derivative against a numerical one, the chirp and multi-sine shapes, and the
refusals (unknown name, too short, bad CSV)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ptss_aftc.loading.scenarios import (K_TG, SCENARIOS, Chirp, MultiSine, Scenario,
                                         ScenarioError, Signal, Sine, Table, get_scenario,
                                         load_csv_scenario)

H = 1e-6  # s, central-difference step


def _numeric_derivative(sig: Signal, t: np.ndarray) -> np.ndarray:
    return (sig.value(t + H) - sig.value(t - H)) / (2 * H)


@pytest.mark.parametrize('name, amplitude, hz', [
    ('static_1hz', 80.0, 1.0),      # Fig. 4: xd = 80 sin(2π t) N·m, shaft fixed
    ('static_6hz', 40.0, 6.0),      # Fig. 5: xd = 40 sin(12π t) N·m
])
def test_static_loading_scenarios_are_the_papers(name, amplitude, hz):
    sc = get_scenario(name)
    t = np.linspace(0.0, 2.0, 4001)
    assert sc.fixed_shaft and not sc.moves_actuator
    np.testing.assert_allclose(sc.xd(t), amplitude * np.sin(2 * np.pi * hz * t), atol=1e-12)
    np.testing.assert_allclose(sc.theta_d(t), 0.0)
    assert sc.period == pytest.approx(1.0 / hz)


def test_extra_torque_scenario_is_table_2s():
    # θd = 0.1 sin(8π t) rad, xd = 0; eF over the last two periods of the command.
    sc = get_scenario('extra_torque')
    t = np.linspace(0.0, 1.0, 2001)
    np.testing.assert_allclose(sc.theta_d(t), 0.1 * np.sin(8 * np.pi * t), atol=1e-15)
    np.testing.assert_allclose(sc.xd(t), 0.0)
    assert sc.period == pytest.approx(0.25) and sc.moves_actuator and not sc.fixed_shaft


def test_gradient_loading_reference_is_k_times_the_command():
    # Figs. 8-9: θd = 0.2 sin(4π t) rad, xd = K θd with K = 100 N·m/rad.
    sc = get_scenario('gradient')
    t = np.linspace(0.0, 1.0, 2001)
    assert K_TG == 100.0
    np.testing.assert_allclose(sc.xd(t), 100.0 * 0.2 * np.sin(4 * np.pi * t), atol=1e-12)
    np.testing.assert_allclose(sc.xd_dot(t), 100.0 * 0.2 * 4 * np.pi * np.cos(4 * np.pi * t),
                               atol=1e-9)


SIGNALS = {
    'sine': Sine(2.0, 3.0, 0.4),
    'chirp': Chirp(0.05, 0.2, 15.0, 4.0),
    'multisine': MultiSine((0.005,) * 5, (0.5, 1.0, 1.5, 2.0, 2.5)),
    'table': Table((0.0, 0.3, 1.0, 2.0), (0.0, 1.0, -1.0, 0.5)),
}


@pytest.mark.parametrize('name', sorted(SIGNALS))
def test_derivative_agrees_with_the_numerical_derivative_of_the_value(name):
    sig = SIGNALS[name]
    t = np.linspace(0.01, 1.99, 397)
    t = t[np.all(np.abs(t[:, None] - np.array([0.3, 1.0])) > 1e-3, axis=1)]  # off the table's corners
    scale = float(np.max(np.abs(sig.derivative(t))))
    np.testing.assert_allclose(sig.derivative(t), _numeric_derivative(sig, t),
                               atol=1e-5 * scale + 1e-9)


def test_chirp_starts_and_ends_at_rest_and_sweeps_from_f0_to_f1():
    c = Chirp(1.0, 1.0, 10.0, 8.0, fade=0.5)
    assert c.value(0.0) == 0.0 and c.derivative(0.0) == 0.0
    assert abs(c.value(8.0)) < 1e-12 and abs(c.derivative(8.0)) < 1e-9
    assert c.value(9.0) == 0.0 and c.derivative(-1.0) == 0.0
    # Zero crossings per second = 2 × the instantaneous frequency f0 + (f1 - f0) t / T.
    t = np.arange(0.0, 8.0, 1e-5)
    v = c.value(t)
    for t0, t1 in ((1.0, 2.0), (6.0, 7.0)):
        s = (t >= t0) & (t < t1)
        crossings = np.count_nonzero(np.diff(np.sign(v[s])) != 0)
        f_mid = 1.0 + 9.0 * (t0 + t1) / 2 / 8.0
        assert crossings == pytest.approx(2 * f_mid * (t1 - t0), abs=2)


def test_multisine_schroeder_phases_lower_the_crest_factor():
    # 30 tones in phase peak at Σa = 30 a; the Schroeder phases keep the peak near the
    # RMS √(30/2) a times a crest factor well under 2.
    sig = get_scenario('multisine').theta_d_signal
    t = np.arange(0.0, 2.0, 1e-4)  # one period of the 0.5 Hz grid
    v = sig.value(t)
    rms = 0.005 * math.sqrt(30 / 2)
    assert float(np.max(np.abs(v))) / rms < 2.0
    assert float(np.sqrt(np.mean(v ** 2))) == pytest.approx(rms, rel=1e-6)


def test_with_duration_keeps_the_signals_and_refuses_less_than_two_periods():
    sc = get_scenario('extra_torque')
    short = sc.with_duration(0.5)
    assert short.duration == 0.5 and short.theta_d(0.1) == sc.theta_d(0.1) and short.period == sc.period
    for bad in (0.49, float('nan'), float('inf') * -1):
        with pytest.raises(ScenarioError, match='at least two periods'):
            sc.with_duration(bad)


def test_unknown_scenario_names_the_known_ones():
    with pytest.raises(ScenarioError) as exc:
        get_scenario('square_wave')
    assert all(n in str(exc.value) for n in SCENARIOS)


def test_every_built_in_scenario_holds_at_least_two_periods():
    for sc in SCENARIOS.values():
        assert isinstance(sc, Scenario) and sc.duration >= 2 * sc.period


def _csv(tmp_path, text):
    p = tmp_path / 'sc.csv'
    p.write_text(text, encoding='utf-8')
    return str(p)


def test_csv_scenario_interpolates_its_samples(tmp_path):
    path = _csv(tmp_path, 't,theta_d,xd\n0,0,0\n1,0.1,10\n2,0,20\n')
    sc = load_csv_scenario(path, period=1.0)
    assert sc.moves_actuator and sc.duration == 2.0
    assert float(sc.theta_d(0.5)) == pytest.approx(0.05) and float(sc.xd(1.5)) == pytest.approx(15.0)
    assert float(sc.xd_dot(0.5)) == pytest.approx(10.0)


def test_csv_scenario_without_a_command_is_static_loading(tmp_path):
    sc = load_csv_scenario(_csv(tmp_path, 't,theta_d,xd\n0,0,0\n1,0,5\n2,0,0\n'), period=1.0)
    assert sc.fixed_shaft and not sc.moves_actuator


@pytest.mark.parametrize('text, match', [
    ('t,xd\n0,0\n1,1\n2,0\n', 'missing column'),
    ('t,theta_d,xd\n0,0,0\n2,0,1\n1,0,0\n', 'increasing'),
    ('t,theta_d,xd\n0,0,0\n1,0,nan\n2,0,0\n', 'finite'),
    ('t,theta_d,xd\n0,0,0\n1,0,1\n', 'shorter than two periods'),
])
def test_bad_csv_scenario_is_refused_with_the_reason(tmp_path, text, match):
    with pytest.raises(ScenarioError, match=match):
        load_csv_scenario(_csv(tmp_path, text), period=1.0)


def test_missing_csv_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read'):
        load_csv_scenario(str(tmp_path / 'absent.csv'), period=1.0)


def test_a_table_scenario_interpolates_its_columns_and_refuses_bad_ones():
    from ptss_aftc.loading.scenarios import table_scenario
    sc = table_scenario([0.0, 1.0, 2.0], [0.0, 0.1, 0.0], [0.0, 10.0, 0.0], 1.0, 'csv:x')
    assert sc.moves_actuator and sc.duration == 2.0 and sc.theta_d(0.5) == pytest.approx(0.05)
    assert sc.xd(1.5) == pytest.approx(5.0)
    for bad, match in ((([0, 1], [0], [0, 0]), 'one length'), (([0, 0], [0, 0], [0, 0]),
                       'increasing'), (([0, 1], [0, float('nan')], [0, 0]), 'finite'),
                       (([0, 1], [0, 0], [0, 0]), 'two periods')):
        with pytest.raises(ScenarioError, match=match):
            table_scenario(*bad, 1.0, 'bad')
