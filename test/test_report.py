"""Tests of ptss_aftc.loading.report: the Markdown from bags of known sinusoids
(loading_fixtures), the report directory, the bag_report command."""
from __future__ import annotations

import json
from pathlib import Path
import sys

import pytest
import yaml

from loading_fixtures import T0_NS, write_sine_test, write_tripped_test
from ptss_aftc.loading.analysis import ReportError, analyze_bag
from ptss_aftc.loading.bag_messages import JOINT_STATE, joint_state_msg
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.loading.report import main, markdown_summary, write_report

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


def test_markdown_follows_the_topics_present(tmp_path):
    write_sine_test(tmp_path / 'run', extras=False)
    md = write_report(analyze_bag(tmp_path / 'run'), tmp_path / 'out')
    assert sorted(p.name for p in md.parent.iterdir()) == ['error.png', 'report.md',
                                                           'torque.png']
    assert 'adaptive' not in md.read_text()


def test_markdown_lists_the_controller_trips(tmp_path):
    md = markdown_summary(analyze_bag(write_tripped_test(tmp_path / 'tripped')))
    assert '## Controller trips' in md and '| 1.2000 | torque_limit |' in md
    assert '| 2.4000 | command_timeout | command_timeout detail |' in md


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


def _window_without_samples(path: Path) -> Path:
    # A loading test whose recorder fell behind: no sample stamped inside its window.
    write_sine_test(path, duration=1.0, extras=False, window=(5.0, 6.0))
    return path


@pytest.mark.parametrize('make, match', [
    (lambda p: p, 'no bag at'),
    (_empty_bag, 'holds no messages'),
    (_truncated_bag, 'truncated or corrupt'),
    (_bag_without_reference, 'missing topic'),
    (_bag_with_wrong_type, 'expected std_msgs/msg/Float64'),
    (_short_bag, 'shorter than two'),
    (_window_without_samples, 'no els/joint_states sample with a torque reference inside the '
                              'stored test window (0 samples there, 2001 in all)'),
], ids=['missing', 'empty', 'truncated', 'no-reference', 'wrong-type', 'too-short',
        'empty-window'])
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
