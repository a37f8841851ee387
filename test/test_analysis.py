"""Tests of ptss_aftc.loading.analysis: numbers from bags of known sinusoids (see
loading_fixtures), the sine fit, the tone response, the controller's trips."""
from __future__ import annotations

import math

import numpy as np
import pytest

from loading_fixtures import (DT, F, SCENARIO, T0_NS, A, TRIPS, error_amplitude,
                              write_sine_test, write_tripped_test)
from ptss_aftc.loading.analysis import ReportError, analyze_bag, sine_phasors, tone_response
from ptss_aftc.loading.bag_messages import (FLOAT64, FLOAT64_MULTI_ARRAY, JOINT_STATE, BagError,
                                            float64_cdr, float64_msg, joint_state_cdr,
                                            joint_state_msg)
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.loading.loop_record import BlockPacker
from ptss_aftc.loading.metrics import MetricsError
from ptss_aftc.loading.scenarios import get_scenario

def test_sine_phasors_recover_each_tone_of_each_signal_from_jittered_samples():
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0.0, 3.0, 4000))
    w = np.array([2.0, 7.0, 11.5])
    x = np.array([[1.5 + 0.5j, -2.0j, 0.25], [3.0, 1.0 - 1.0j, 0.0]])  # signal × tone
    data = np.column_stack([4.0 + sum((x[s, i] * np.exp(1j * w[i] * t)).real
                                      for i in range(w.size)) for s in range(2)])
    np.testing.assert_allclose(sine_phasors(t, data, w), x.T, atol=1e-12)
    np.testing.assert_allclose(sine_phasors(t, data[:, 0], w), x[0], atol=1e-12)


@pytest.mark.parametrize('ratio, lag', [(0.9, 10.0), (1.2, -30.0), (0.5, 170.0)])
def test_tone_response_recovers_ratio_and_lag_from_jittered_samples(ratio, lag):
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.0, 2.0, 3000))
    w = 2 * math.pi * 3.0
    xd = 5.0 * np.sin(w * t + 0.3) + 1.0  # an offset must not leak into the tone
    tl = ratio * 5.0 * np.sin(w * t + 0.3 - math.radians(lag)) - 2.0
    r = tone_response(t, xd, tl, 3.0)
    assert r.reference_amplitude == pytest.approx(5.0, rel=1e-9)
    assert r.measured_amplitude == pytest.approx(5.0 * ratio, rel=1e-9)
    assert r.amplitude_ratio == pytest.approx(ratio, rel=1e-9)
    assert r.phase_lag_deg == pytest.approx(lag, abs=1e-7)
    assert r.error_amplitude == pytest.approx(error_amplitude(ratio, lag, 5.0), rel=1e-9)
    whole = math.floor((t[-1] - t[0]) * 3.0)
    assert r.periods == whole - 1  # the first period is left out
    assert r.t_end == t[-1] and r.t_start >= t[-1] - r.periods / 3.0


def test_tone_response_without_reference_tone_has_no_ratio():
    t = np.arange(0.0, 1.0, DT)
    r = tone_response(t, np.zeros_like(t), 12.0 * np.sin(2 * math.pi * 4 * t), 4.0)
    assert r.amplitude_ratio is None and r.phase_lag_deg is None
    assert r.measured_amplitude == pytest.approx(12.0, rel=1e-9)


@pytest.mark.parametrize('frequency, match', [(0.0, 'finite number > 0'),
                                              (float('nan'), 'finite number > 0'),
                                              (0.5, 'shorter than one period')])
def test_tone_response_rejects_bad_frequency(frequency, match):
    t = np.arange(0.0, 1.0, DT)
    with pytest.raises(ReportError, match=match):
        tone_response(t, np.sin(t), np.sin(t), frequency)


def test_analysis_of_a_known_sinusoid_matches_the_signal_written(tmp_path):
    ratio, lag, spike = 0.9, 10.0, (0.1, 100.0)
    sig = write_sine_test(tmp_path / 'run', ratio=ratio, lag_deg=lag, spike=spike,
                          jitter=5e-5)
    a = analyze_bag(tmp_path / 'run')
    ae = error_amplitude(ratio, lag)
    # The spike sample: e1 = R A sin(ωt − φ) − A sin(ωt) + B at its stamp.
    ts = sig['stamp'][int(round(spike[0] / DT))]
    w = 2 * math.pi * F
    e_spike = ratio * A * math.sin(w * ts - math.radians(lag)) - A * math.sin(w * ts) + spike[1]
    assert a.metrics.eM == pytest.approx(e_spike, rel=1e-12)
    assert a.metrics.eF == pytest.approx(ae, rel=1e-4)  # max of a 1000-sample sinusoid
    assert a.metrics.rms_final == pytest.approx(ae / math.sqrt(2), rel=2e-3)
    assert a.period == 0.5 and a.frequency == F
    assert a.time_base == 'header stamps'
    np.testing.assert_allclose(a.t, sig['stamp'] - sig['stamp'][0], atol=1e-9)
    r = a.response
    assert r is not None
    assert r.amplitude_ratio == pytest.approx(ratio, rel=1e-9)
    assert r.phase_lag_deg == pytest.approx(lag, abs=1e-6)
    assert r.reference_amplitude == pytest.approx(A, rel=1e-9)
    assert r.error_amplitude == pytest.approx(ae, rel=1e-9)
    span = sig['stamp'][-1] - sig['stamp'][0]  # just under 3 s with the jitter
    assert r.periods == math.floor(span * F) - 1  # whole periods, the first one left out
    np.testing.assert_array_equal(a.internals['lambda2_hat'], 2e-3 * np.arange(a.t.size))
    np.testing.assert_array_equal(a.voltage, 0.01 * np.arange(a.t.size))


def test_extra_torque_removed_against_an_open_loop_bag(tmp_path):
    write_sine_test(tmp_path / 'closed', ratio=0.95, lag_deg=3.0)
    write_sine_test(tmp_path / 'open', ratio=0.6, lag_deg=40.0)
    a = analyze_bag(tmp_path / 'closed', open_loop=tmp_path / 'open')
    expected = 100.0 * (1.0 - error_amplitude(0.95, 3.0) / error_amplitude(0.6, 40.0))
    assert a.extra_torque_removed == pytest.approx(expected, abs=0.01)
    assert a.open_loop is not None
    assert a.open_loop.metrics.eF == pytest.approx(error_amplitude(0.6, 40.0), rel=1e-4)


def test_extra_torque_test_with_zero_reference(tmp_path):
    scenario = {'name': 'extra_torque', 'period': 0.25, 'frequency': 4.0}
    write_sine_test(tmp_path / 'run', ratio=1.0, lag_deg=0.0, amplitude=12.0, frequency=4.0,
                    scenario=scenario, duration=1.0, extras=False)
    bag = tmp_path / 'zero'
    with BagRecorder(bag, scenario=scenario) as rec:  # same Tl, xd = 0
        rec.add_topic('els/joint_states', JOINT_STATE)
        rec.add_topic('load/torque_reference', FLOAT64)
        for i in range(2001):
            t = T0_NS + i * 500_000
            tl = 12.0 * math.sin(2 * math.pi * 4.0 * i * DT)
            rec.write('els/joint_states', t, joint_state_msg(t, 'load_motor', effort=tl))
            rec.write('load/torque_reference', t, float64_msg(0.0))
    a = analyze_bag(bag)
    assert a.metrics.eF == pytest.approx(12.0, rel=1e-4)
    assert a.response is not None and a.response.amplitude_ratio is None
    assert a.response.measured_amplitude == pytest.approx(12.0, rel=1e-9)


def test_reference_is_held_at_the_samples(tmp_path):
    sig = write_sine_test(tmp_path / 'run', xd_every=2, extras=False)
    a = analyze_bag(tmp_path / 'run')
    k = np.arange(sig['xd'].size)
    np.testing.assert_array_equal(a.xd, sig['xd'][k - k % 2])
    np.testing.assert_array_equal(a.error, sig['tl'] - sig['xd'][k - k % 2])


def test_samples_before_the_first_reference_are_dropped(tmp_path):
    path = tmp_path / 'run'
    with BagRecorder(path, scenario=SCENARIO) as rec:
        rec.add_topic('els/joint_states', JOINT_STATE)
        rec.add_topic('load/torque_reference', FLOAT64)
        for i in range(3000):
            t = T0_NS + i * 500_000
            rec.write('els/joint_states', t, joint_state_msg(t, 'load_motor', effort=1.0))
            if i >= 10:
                rec.write('load/torque_reference', t, float64_msg(0.5))
    a = analyze_bag(path)
    assert a.t.size == 2990 and a.t[0] == 0.0
    np.testing.assert_array_equal(a.error, 0.5)
    assert any('10 of 3000 samples dropped' in w for w in a.warnings)


def test_period_and_frequency_default_from_the_stored_scenario(tmp_path):
    scenario = get_scenario('static_6hz')
    write_sine_test(tmp_path / 'run', frequency=6.0, duration=1.0, scenario=scenario,
                    extras=False)
    a = analyze_bag(tmp_path / 'run')
    assert a.period == pytest.approx(1 / 6) and a.frequency == 6.0
    assert 'static_6hz' in a.period_source and 'static_6hz' in a.frequency_source
    b = analyze_bag(tmp_path / 'run', period=0.25, frequency=3.0)
    assert (b.period, b.frequency) == (0.25, 3.0)
    assert b.period_source == b.frequency_source == 'command line'


def test_a_bag_without_scenario_needs_a_period(tmp_path):
    write_sine_test(tmp_path / 'run', scenario=None, extras=False)
    with pytest.raises(ReportError, match='pass --period'):
        analyze_bag(tmp_path / 'run')
    a = analyze_bag(tmp_path / 'run', period=0.5)
    assert a.frequency == 2.0 and a.frequency_source == '1 / period'
    assert a.response is not None and a.response.amplitude_ratio == pytest.approx(0.9)


def test_a_stored_multitone_scenario_gets_no_tone_response(tmp_path):
    write_sine_test(tmp_path / 'run', scenario={'name': 'chirp', 'period': 1.0}, extras=False)
    a = analyze_bag(tmp_path / 'run')
    assert a.response is None and a.frequency is None


def test_a_record_shorter_than_two_periods_is_refused(tmp_path):
    write_sine_test(tmp_path / 'run', duration=0.8, extras=False)
    with pytest.raises(MetricsError, match='shorter than two periods'):
        analyze_bag(tmp_path / 'run')


def test_the_metrics_cover_the_stored_test_window_only(tmp_path):
    write_sine_test(tmp_path / 'run', duration=3.0, extras=False, window=(0.5, 2.0))
    a = analyze_bag(tmp_path / 'run')
    assert a.t.size == 3001 and a.t[-1] == pytest.approx(1.5)
    with pytest.raises(ReportError, match='no els/joint_states sample with a torque reference '
                       r'inside the stored test window \(0 samples there, 6001 in all\)'):
        write_sine_test(tmp_path / 'late', duration=3.0, extras=False, window=(4.0, 5.0))
        analyze_bag(tmp_path / 'late')


def test_joint_states_without_effort_is_refused(tmp_path):
    path = tmp_path / 'run'
    with BagRecorder(path, scenario=SCENARIO) as rec:
        rec.add_topic('els/joint_states', JOINT_STATE)
        rec.add_topic('load/torque_reference', FLOAT64)
        for i in range(10):
            rec.write('els/joint_states', T0_NS + i, joint_state_msg(T0_NS + i, 'load_motor', 0.0))
            rec.write('load/torque_reference', T0_NS + i, float64_msg(0.0))
    with pytest.raises(ReportError, match='no effort'):
        analyze_bag(path)


def test_trip_onsets_from_diagnostics_are_at_the_tick_of_the_trip(tmp_path):
    # The statuses report each trip after its tripped ticks (loading_fixtures).
    a = analyze_bag(write_tripped_test(tmp_path / 'tripped'))
    assert [(round(tr.t, 6), tr.cause) for tr in a.trips] == list(TRIPS)
    assert [tr.detail for tr in a.trips] == ['torque_limit detail', 'command_timeout detail']
    plain = tmp_path / 'plain'
    write_sine_test(plain)
    assert analyze_bag(plain).trips == ()


def _one_loop_recorded_two_ways(tmp_path, ratio: float = 0.9, lag: float = 10.0):
    """One 2 kHz loop (xd = A sin ωt, Tl = R A sin(ωt − φ) at the sample stamps, a
    sample every 0.5 ms, a tick 0.15 ms after each, every fifth sample held on a second
    tick too), recorded as its topics ('topics') and as the controller's blocks only
    ('blocks'), with the same test window; returns the paths and the samples' values."""
    k = np.arange(int(round(3.0 / DT)) + 1)
    stamp = T0_NS + k * 500_000
    w = 2 * math.pi * F
    xd = A * np.sin(w * (stamp - T0_NS) * 1e-9)
    tl = ratio * A * np.sin(w * (stamp - T0_NS) * 1e-9 - math.radians(lag))
    u = 0.001 * k
    window = {'start_ns': T0_NS + 500_000_000, 'end_ns': T0_NS + 2_500_000_000, 'clock': 'wall'}
    paths = {'topics': tmp_path / 'topics', 'blocks': tmp_path / 'blocks'}
    with BagRecorder(paths['topics'], scenario=SCENARIO, parameters={}) as bag:
        for topic, msgtype in (('load/torque_reference', FLOAT64),
                               ('els/joint_states', JOINT_STATE),
                               ('els/motor_voltage', FLOAT64)):
            bag.add_topic(topic, msgtype)
        for i in k:
            # The reference for sample i, the sample, then the voltage of its tick.
            bag.write_raw('load/torque_reference', int(stamp[i]), float64_cdr(xd[i]))
            bag.write_raw('els/joint_states', int(stamp[i]) + 100_000,
                          joint_state_cdr(int(stamp[i]), 'load_motor', 0.0, 0.0, tl[i]))
            bag.write_raw('els/motor_voltage', int(stamp[i]) + 150_000, float64_cdr(u[i]))
        bag.annotate('test_window', window)
    packer, tick = BlockPacker(), 0
    with BagRecorder(paths['blocks'], scenario=SCENARIO, parameters={}) as bag:
        bag.add_topic('aftc/loop_record', FLOAT64_MULTI_ARRAY)
        for i in k:
            for again in ((0, 1) if i % 5 == 0 else (0,)):
                tick += 1
                now = int(stamp[i]) + 150_000 + again * 250_000
                block = packer.add(tick, now, (int(stamp[i]), tl[i], 0.0, 0.0), 0.0, xd[i],
                                   u[i], i + 1)
                if block is not None:
                    bag.write_raw('aftc/loop_record', now, block)
        bag.annotate('test_window', window)
    return paths, {'stamp': stamp, 'xd': xd, 'tl': tl, 'u': u}


def test_a_bag_of_blocks_only_analyses_to_the_numbers_of_the_topics(tmp_path):
    paths, sig = _one_loop_recorded_two_ways(tmp_path)
    topics, blocks = analyze_bag(paths['topics']), analyze_bag(paths['blocks'])
    assert topics.signals == 'els/joint_states' and blocks.signals == 'aftc/loop_record'
    inside = (sig['stamp'] >= T0_NS + 500_000_000) & (sig['stamp'] <= T0_NS + 2_500_000_000)
    # The blocks end at the last full one, short of the record's end but not of the window.
    assert blocks.metrics.samples == topics.metrics.samples == int(np.sum(inside))
    for name in ('eM', 'eF', 'rms', 'rms_final'):
        assert getattr(blocks.metrics, name) == getattr(topics.metrics, name), name
    assert blocks.metrics.eF == pytest.approx(error_amplitude(0.9, 10.0), rel=1e-4)
    np.testing.assert_array_equal(blocks.t, topics.t)
    np.testing.assert_array_equal(blocks.xd, sig['xd'][inside])
    # The voltage the tick computed from each sample; the topics hold the one in force
    # when the sample reached the recorder, the tick before's.
    np.testing.assert_array_equal(blocks.voltage, sig['u'][inside])
    np.testing.assert_array_equal(topics.voltage[1:], sig['u'][inside][:-1])
    assert blocks.response.phase_lag_deg == pytest.approx(10.0, abs=1e-6)


def test_the_blocks_are_chosen_when_the_bag_says_so_or_has_no_samples(tmp_path):
    paths, _ = _one_loop_recorded_two_ways(tmp_path)
    with pytest.raises(BagError, match='no aftc/loop_record blocks'):
        analyze_bag(paths['topics'], signals='loop_record')
    with pytest.raises(BagError, match='missing topic.*els/joint_states'):
        analyze_bag(paths['blocks'], signals='topics')
    with pytest.raises(ReportError, match='signals must be one of'):
        analyze_bag(paths['blocks'], signals='raw')
