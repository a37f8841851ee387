"""Tests of ptss_aftc.loading.report: numbers from bags of known sinusoids, files, the CLI.

The expected figures follow from the signals written: with xd = A sin(ωt) and
Tl = R·A sin(ωt − φ), e1 = Tl − xd is a sinusoid of amplitude A·|R·e^{−jφ} − 1|, so
eF is that amplitude, the final RMS is that amplitude / √2, Tl/xd = R and the lag φ.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ptss_aftc.loading.bagio import (
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    BagRecorder,
    float64_msg,
    float64_multiarray_msg,
    joint_state_msg,
)
from ptss_aftc.loading.metrics import MetricsError
from ptss_aftc.loading.report import (
    ErrorTrace,
    ReportError,
    analyze_bag,
    error_overlay,
    main,
    markdown_summary,
    membership_figure,
    tone_response,
    write_error_overlay,
    write_membership_functions,
    write_report,
)
from ptss_aftc.loading.scenarios import get_scenario

T0_NS = 1_700_000_000_000_000_000
DT = 5e-4  # s, 2 kHz
F, A = 2.0, 40.0  # Hz, N·m
SCENARIO = {'name': 'synthetic_2hz', 'period': 1 / F, 'frequency': F}


def error_amplitude(ratio: float, lag_deg: float, amplitude: float = A) -> float:
    """|R e^{-jφ} - 1| · A, N·m."""
    return amplitude * abs(ratio * np.exp(-1j * math.radians(lag_deg)) - 1.0)


def write_sine_test(path: Path, *, ratio: float = 0.9, lag_deg: float = 10.0,
                    amplitude: float = A, frequency: float = F, duration: float = 3.0,
                    scenario=SCENARIO, spike: tuple[float, float] | None = None,
                    jitter: float = 0.0, extras: bool = True, xd_every: int = 1,
                    topics: dict[str, str] | None = None) -> dict[str, np.ndarray]:
    """A loading test with xd = A sin(ωt), Tl = R A sin(ωt − φ) (+ a spike of
    (time, N·m) on one sample), the signals taken at header stamps jittered by up to
    ``jitter`` s; returns what was written."""
    rng = np.random.default_rng(1)
    k = np.arange(int(round(duration / DT)) + 1)
    stamp = k * DT + rng.uniform(-jitter, jitter, k.size)
    w = 2 * math.pi * frequency
    xd = amplitude * np.sin(w * stamp)
    tl = ratio * amplitude * np.sin(w * stamp - math.radians(lag_deg))
    if spike is not None:
        tl[int(round(spike[0] / DT))] += spike[1]
    types = topics or {'els/joint_states': JOINT_STATE, 'load/torque_reference': FLOAT64}
    if extras and topics is None:
        types |= {'els/motor_voltage': FLOAT64, 'aftc/internal': FLOAT64_MULTI_ARRAY}
    with BagRecorder(path, scenario=scenario, parameters={'controller': 'aftc', 'k1': 0.25}
                     ) as bag:
        for topic, msgtype in types.items():
            bag.add_topic(topic, msgtype)
        for i in k:
            recv = T0_NS + int(i) * 500_000
            stamp_ns = T0_NS + int(round(stamp[i] * 1e9))
            bag.write('els/joint_states', recv,
                      joint_state_msg(stamp_ns, 'load_motor', 0.0, 0.0, tl[i]))
            if 'load/torque_reference' in types and i % xd_every == 0:
                bag.write('load/torque_reference', recv, float64_msg(xd[i]))
            if 'els/motor_voltage' in types:
                bag.write('els/motor_voltage', recv, float64_msg(0.01 * i))
            if 'aftc/internal' in types:
                bag.write('aftc/internal', recv, float64_multiarray_msg(
                    ['xd', 'lambda1_hat', 'lambda2_hat'], [xd[i], 1e-3 * i, 2e-3 * i]))
    return {'stamp': stamp, 'xd': xd, 'tl': tl}


# --- tone_response --------------------------------------------------------------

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


# --- analyze_bag ----------------------------------------------------------------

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


# --- files ----------------------------------------------------------------------

def test_write_report_writes_markdown_and_plots(tmp_path):
    write_sine_test(tmp_path / 'closed')
    write_sine_test(tmp_path / 'open', ratio=0.6, lag_deg=40.0, extras=False)
    a = analyze_bag(tmp_path / 'closed', open_loop=tmp_path / 'open')
    md = write_report(a, tmp_path / 'out')
    names = sorted(p.name for p in (tmp_path / 'out').iterdir())
    assert names == ['adaptive.png', 'error.png', 'report.md', 'torque.png', 'voltage.png']
    for png in (tmp_path / 'out').glob('*.png'):
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = md.read_text()
    assert f'| {a.metrics.eM:.3f} | {a.metrics.eF:.3f} |' in text
    assert f'**{a.extra_torque_removed:.1f} %**' in text
    assert '| 40.000 | 36.000 | 0.9000 | 10.00 |' in text
    assert 'synthetic_2hz' in text and '| k1 | 0.25 |' in text
    assert '![adaptive](adaptive.png)' in text
    with pytest.raises(ReportError, match='exists already'):
        write_report(a, tmp_path / 'out')
    write_report(a, tmp_path / 'out', force=True)


def test_plots_follow_the_topics_present(tmp_path):
    write_sine_test(tmp_path / 'run', extras=False)
    md = write_report(analyze_bag(tmp_path / 'run'), tmp_path / 'out')
    assert sorted(p.name for p in md.parent.iterdir()) == ['error.png', 'report.md',
                                                           'torque.png']
    assert 'adaptive' not in markdown_summary(analyze_bag(tmp_path / 'run'))


# --- command line ---------------------------------------------------------------

@pytest.fixture(scope='module')
def good_bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('bags') / 'run'
    write_sine_test(path, extras=False)
    return path


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('bag_report: error: '), err
    return lines[0]


def test_cli_writes_the_report_next_to_the_bag(good_bag, capsys):
    out = Path(f'{good_bag}_report')
    assert main([str(good_bag)]) == 0
    assert capsys.readouterr().out.strip() == str(out / 'report.md')
    assert (out / 'torque.png').exists()
    assert main([str(good_bag)]) == 1
    assert '--force' in _one_error_line(capsys)
    assert main([str(good_bag), '--force', '--period', '1.0', '--frequency', '2']) == 0
    assert '| period t_p | 1 s (command line) |' in (out / 'report.md').read_text()


def test_cli_with_open_loop_and_out(good_bag, tmp_path, capsys):
    write_sine_test(tmp_path / 'open', ratio=0.6, lag_deg=40.0, extras=False)
    assert main([str(good_bag), '--open-loop', str(tmp_path / 'open'),
                 '--out', str(tmp_path / 'r')]) == 0
    assert 'Extra torque removed' in (tmp_path / 'r' / 'report.md').read_text()


def _bag_without_reference(path: Path) -> Path:
    write_sine_test(path, topics={'els/joint_states': JOINT_STATE})
    return path


def _bag_with_wrong_type(path: Path) -> Path:
    with BagRecorder(path) as rec:
        rec.add_topic('els/joint_states', JOINT_STATE)
        rec.add_topic('load/torque_reference', JOINT_STATE)
        rec.write('els/joint_states', T0_NS, joint_state_msg(T0_NS, 'load_motor', effort=1.0))
    return path


def _empty_bag(path: Path) -> Path:
    with BagRecorder(path) as rec:
        rec.add_topic('els/joint_states', JOINT_STATE)
    return path


def _truncated_bag(path: Path) -> Path:
    write_sine_test(path, extras=False, duration=1.0)
    for file in path.glob('*.mcap'):
        file.write_bytes(file.read_bytes()[:100])
    return path


def _short_bag(path: Path) -> Path:
    write_sine_test(path, duration=0.8, extras=False)
    return path


@pytest.mark.parametrize('make, match', [
    (lambda p: p, 'no bag at'),
    (_empty_bag, 'holds no messages'),
    (_truncated_bag, 'truncated or corrupt'),
    (_bag_without_reference, 'missing topic'),
    (_bag_with_wrong_type, 'expected std_msgs/msg/Float64'),
    (_short_bag, 'shorter than two'),
], ids=['missing', 'empty', 'truncated', 'no-reference', 'wrong-type', 'too-short'])
def test_cli_reports_bad_bags_in_one_line(tmp_path, capsys, make, match):
    bag = make(tmp_path / 'bag')
    assert main([str(bag), '--out', str(tmp_path / 'out')]) == 1
    assert match in _one_error_line(capsys)
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('argv', [['--period', 'abc', 'x'], [], ['x', '--bogus']])
def test_cli_usage_errors_exit_2_in_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    _one_error_line(capsys)


def test_cli_non_positive_period_is_one_line(good_bag, tmp_path, capsys):
    assert main([str(good_bag), '--period', '-1', '--out', str(tmp_path / 'o')]) == 1
    assert 'period must be' in _one_error_line(capsys)


# --- the paper's figures --------------------------------------------------------

def test_error_overlay_draws_one_line_per_controller_from_bags(tmp_path):
    ratios = {'open loop': (0.5, 30.0), 'PID': (0.9, 10.0), 'AFTC': (0.99, 1.0)}
    traces = []
    for i, (label, (ratio, lag)) in enumerate(ratios.items()):
        write_sine_test(tmp_path / f'bag{i}', ratio=ratio, lag_deg=lag, extras=False)
        traces.append(ErrorTrace.from_analysis(label, analyze_bag(tmp_path / f'bag{i}')))
    fig = error_overlay(traces, 'Fig. 4: synthetic')
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == list(ratios)
    for ln, tr in zip(lines, traces):
        np.testing.assert_array_equal(ln.get_ydata(), tr.error)
        # e1 = Tl − xd of a sinusoid: its peak is the amplitude A·|R e^{−jφ} − 1|.
        assert np.max(np.abs(ln.get_ydata())) == pytest.approx(
            error_amplitude(*ratios[tr.label]), rel=1e-3)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(ratios)
    assert ax.get_title() == 'Fig. 4: synthetic' and 'N·m' in ax.get_ylabel()
    png = write_error_overlay(traces, tmp_path / 'fig4.png', 'Fig. 4: synthetic')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_error_overlay_refuses_no_traces_and_mismatched_arrays():
    with pytest.raises(ReportError, match='no traces'):
        error_overlay([], 'x')
    with pytest.raises(ReportError, match="trace 'bad'"):
        error_overlay([ErrorTrace('bad', np.arange(3.0), np.zeros(4))], 'x')


def test_membership_figure_draws_the_seven_functions_of_the_fuzzy_module(tmp_path):
    from ptss_aftc.control import fuzzy
    (ax,) = membership_figure().axes
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == list(fuzzy.LABELS)
    for ln, b in zip(lines, fuzzy.CENTERS):
        z, mu = ln.get_xdata(), ln.get_ydata()
        assert z[0] == -3.0 and z[-1] == 3.0
        # Eq. (12) peaks at 1 on its centre; h = 0.4247 makes neighbours cross at 0.5.
        assert mu[np.argmin(np.abs(z - b))] == pytest.approx(1.0)
        for half in (b - 0.5, b + 0.5):
            if -3.0 <= half <= 3.0:
                assert mu[np.argmin(np.abs(z - half))] == pytest.approx(0.5, abs=1e-3)
    png = write_membership_functions(tmp_path / 'fig3.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_without_matplotlib_the_cli_says_how_to_install_it_and_leaves_no_directory(
        good_bag, tmp_path, capsys, monkeypatch):
    for name in ('matplotlib', 'matplotlib.figure', 'matplotlib.backends.backend_agg'):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError
    out = tmp_path / 'no_mpl'
    assert main([str(good_bag), '--out', str(out)]) == 1
    line = _one_error_line(capsys)
    assert 'matplotlib' in line and 'python3-matplotlib' in line and 'pip install' in line
    assert not out.exists()
    monkeypatch.undo()
    assert main([str(good_bag), '--out', str(out)]) == 0  # the next run needs no --force


def test_a_bag_marked_invalid_gets_no_numbers_without_allow_invalid(tmp_path, capsys):
    import json
    import yaml
    path = tmp_path / 'invalid'
    write_sine_test(path, extras=False)
    meta = path / 'metadata.yaml'
    info = yaml.safe_load(meta.read_text())
    info['rosbag2_bagfile_information']['custom_data']['ptss_aftc.validity'] = json.dumps(
        {'valid': False, 'reasons': ['controller tripped by sensor_timeout: stale'],
         'warnings': []})
    meta.write_text(yaml.safe_dump(info))
    assert main([str(path), '--out', str(tmp_path / 'r')]) == 1
    line = _one_error_line(capsys)
    assert 'INVALID' in line and 'sensor_timeout' in line and '--allow-invalid' in line
    assert not (tmp_path / 'r').exists()
    assert main([str(path), '--out', str(tmp_path / 'r'), '--allow-invalid']) == 0
    assert 'INVALID' in capsys.readouterr().err
    assert '**INVALID: controller tripped' in (tmp_path / 'r' / 'report.md').read_text()


# --- the trip on the plots -------------------------------------------------------

def _controller_diagnostics(stamp_ns: int, cause: str, trips: int, tripped_ticks: int):
    """A /diagnostics message as the controller publishes it (the keys report reads)."""
    from ptss_aftc.loading.bagio import DIAGNOSTIC_ARRAY, jazzy_typestore
    types = jazzy_typestore().types
    kv = types['diagnostic_msgs/msg/KeyValue']
    values = {'state': 'active', 'trip_cause': cause,
              'trip_detail': '' if cause == 'none' else f'{cause} detail',
              'trips': str(trips), 'tripped_ticks': str(tripped_ticks)}
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=2 if cause != 'none' else 0, name='aftc_controller: torque loop',
        message='x', hardware_id='els', values=[kv(key=k, value=v) for k, v in values.items()])
    return types[DIAGNOSTIC_ARRAY](header=joint_state_msg(stamp_ns, 'x').header,
                                   status=[status])


def test_trips_from_diagnostics_are_marked_on_the_time_series_plots(tmp_path):
    from ptss_aftc.loading.bagio import DIAGNOSTIC_ARRAY
    from ptss_aftc.loading.report import plot_figures
    path = tmp_path / 'tripped'
    # Statuses at 2 Hz: a torque_limit trip reported at 1.5 s after 600 tripped ticks
    # (so at 1.2 s), a reset, then a command_timeout reported at 2.5 s after 200 more
    # tripped ticks (2.4 s): onsets by a tripped status after an untripped one and by a
    # trip count that went up.
    statuses = [(0.5, 'none', 0, 0), (1.0, 'none', 0, 0), (1.5, 'torque_limit', 1, 600),
                (2.0, 'none', 1, 1600), (2.5, 'command_timeout', 2, 1800),
                (3.0, 'command_timeout', 2, 2800)]
    # xd a 2 Hz sine, Tl = 0.9 xd, 3 s at 2 kHz, header stamps = receive times.
    with BagRecorder(path, scenario=SCENARIO,
                     parameters={'controller': 'aftc', 'rate_hz': 2000}) as bag:
        for topic, msgtype in {'els/joint_states': JOINT_STATE, 'load/torque_reference': FLOAT64,
                               'els/motor_voltage': FLOAT64,
                               '/diagnostics': DIAGNOSTIC_ARRAY}.items():
            bag.add_topic(topic, msgtype)
        k = np.arange(int(round(3.0 / DT)) + 1)
        for i in k:
            ns = T0_NS + int(i) * 500_000
            xd = A * math.sin(2 * math.pi * F * i * DT)
            bag.write('els/joint_states', ns, joint_state_msg(ns, 'load_motor', 0.0, 0.0,
                                                              0.9 * xd))
            bag.write('load/torque_reference', ns, float64_msg(xd))
            bag.write('els/motor_voltage', ns, float64_msg(1.0))
        for t, cause, trips, ticks in statuses:
            ns = T0_NS + int(round(t * 1e9))
            bag.write('/diagnostics', ns, _controller_diagnostics(ns, cause, trips, ticks))
    a = analyze_bag(path)
    assert [(round(tr.t, 6), tr.cause) for tr in a.trips] == [(1.2, 'torque_limit'),
                                                              (2.4, 'command_timeout')]
    figures = plot_figures(a)

    def trip_lines(ax):
        return [(float(line.get_xdata()[0]), line.get_label()) for line in ax.get_lines()
                if line.get_label().startswith('trip:')
                and line.get_xdata()[0] == line.get_xdata()[1]]

    def trip_texts(ax):
        return [x.get_text().strip() for x in ax.texts]

    full, zoom = figures['error.png'].axes
    assert trip_lines(full) == [(pytest.approx(1.2), 'trip: torque_limit'),
                                (pytest.approx(2.4), 'trip: command_timeout')]
    assert trip_texts(full) == ['trip: torque_limit', 'trip: command_timeout']
    # The zoom (last two periods, 2.0-3.0 s) shows only the trip inside it.
    assert trip_lines(zoom) == [(pytest.approx(2.4), 'trip: command_timeout')]
    assert len(trip_lines(figures['torque.png'].axes[0])) == 2
    assert len(trip_lines(figures['voltage.png'].axes[0])) == 2
    # A bag without /diagnostics: no markers.
    plain = tmp_path / 'plain'
    write_sine_test(plain)
    assert analyze_bag(plain).trips == ()
    assert trip_lines(plot_figures(analyze_bag(plain))['error.png'].axes[0]) == []
    # The Markdown lists the trips.
    md = markdown_summary(a)
    assert '## Controller trips' in md and '| 1.2000 | torque_limit |' in md
