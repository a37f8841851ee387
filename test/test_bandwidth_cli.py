"""Tests of the bandwidth_test command (ptss_sim.ros.bandwidth_cli).

The known-system bag (bandwidth_fixtures) checks the report the command writes from a
bag; the analytic response itself is test_bandwidth_bag's. The closed-loop tests run
the controllers in the batch loop and through the ROS graph.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from bandwidth_fixtures import ARGS, write_known_bag
from ptss_sim.ros.bandwidth_cli import main

pytestmark = pytest.mark.slow  # closed-loop runs of the bandwidth test in every test


@pytest.fixture(scope='module')
def known_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('known') / 'bag'
    return path, write_known_bag(path)


def test_report_from_a_bag_of_a_known_linear_system(known_bag, tmp_path):
    path, _ = known_bag
    out = tmp_path / 'r'
    assert main(['--from-bag', str(path), *ARGS, '--out', str(out)]) == 0
    assert '| 40 | 251.3 |' in (out / 'report.md').read_text()
    assert (out / 'bode.png').stat().st_size > 10_000


def test_batch_run_and_its_bag_give_the_same_report(tmp_path, capsys):
    args = ['--controller', 'pid', '--frequencies', '5', '30', '--periods', '3']
    assert main([*args, '--out', str(tmp_path / 'run'), '--bag', str(tmp_path / 'bag')]) == 0
    assert main(['--from-bag', str(tmp_path / 'bag'), *args[2:],
                 '--out', str(tmp_path / 'again')]) == 0
    table = [(tmp_path / d / 'report.md').read_text().split('| f (Hz)')[1] for d in ('run', 'again')]
    assert table[0] == table[1]


@pytest.mark.ros
@pytest.mark.slow
def test_lockstep_graph_run_matches_the_batch_loop(tmp_path):
    # The graph and the batch loop agree to one torque LSB per sample (test_integration).
    args = ['--controller', 'aftc', '--frequencies', '10', '40', '--periods', '3']
    assert main([*args, '--mode', 'lockstep', '--out', str(tmp_path / 'ros')]) == 0
    assert (tmp_path / 'ros' / 'bag' / 'metadata.yaml').exists()
    assert main([*args, '--out', str(tmp_path / 'batch')]) == 0

    def rows(d):
        text = (tmp_path / d / 'report.md').read_text()
        return [line.split('|')[3:6] for line in text.splitlines() if line.startswith('| 10 ')
                or line.startswith('| 40 ')]
    ros, batch = rows('ros'), rows('batch')
    assert len(ros) == 2
    for r, b in zip(ros, batch):
        assert float(r[0]) == pytest.approx(float(b[0]), abs=2e-4)  # amplitude ratio
        assert float(r[2]) == pytest.approx(float(b[2]), abs=0.05)  # phase lag, deg


# --- bad input ----------------------------------------------------------------------

def error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    return err


def test_bag_of_another_scenario_is_refused(known_bag, tmp_path, capsys):
    path, _ = known_bag
    assert main(['--from-bag', str(path), '--amplitude', '40', '--frequencies', '2', '10',
                 '--periods', '5', '--out', str(tmp_path / 'x')]) == 1
    assert 'pass the --amplitude, --frequencies' in error_line(capsys)
    assert not (tmp_path / 'x').exists()


@pytest.mark.parametrize('args, message', [
    (['--amplitude', '-1'], 'amplitude must be a finite number > 0'),
    (['--frequencies', '5', '5'], 'frequencies must be distinct'),
    (['--periods', '0'], 'periods must be an integer >= 1'),
    (['--from-bag', '/nonexistent/bag'], 'no bag at /nonexistent/bag'),
    (['--from-bag', '/nonexistent/bag', '--bag', 'b'], 'cannot be used with --from-bag'),
])
def test_bad_options_are_one_line_errors(args, message, tmp_path, capsys):
    assert main([*args, '--out', str(tmp_path / 'o')]) == 1
    assert message in error_line(capsys)


def test_existing_output_is_refused_without_force(tmp_path, capsys):
    out = tmp_path / 'o'
    out.mkdir()
    assert main(['--frequencies', '20', '--periods', '2', '--out', str(out)]) == 1
    assert 'exists already; use --force' in error_line(capsys)
    assert main(['--frequencies', '20', '--periods', '2', '--out', str(out), '--force']) == 0
    assert Path(out / 'report.md').exists()


def test_unknown_controller_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(['--controller', 'lqr'])
    assert exc.value.code == 2
    assert 'invalid choice' in error_line(capsys)
