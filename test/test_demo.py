"""The ``ptss_demo`` command: it refuses bad input with one line, and its paper figures
are written from the runs (``demo_runs``, the session's fixture of demo runs in
conftest.py) and embedded in the report.
"""
from __future__ import annotations


import pytest

from ptss_sim.ros.demo import main, paper_figures_markdown, write_paper_figures

pytestmark = pytest.mark.ros

ROS_AUTOMATIC_DISCOVERY_RANGE = 'OFF'  # in-process graph only (conftest.py's ros_domain)


@pytest.mark.parametrize('args, message', [
    (['--duration', '1.5'], '--duration must be a number > 2 s'),
    (['--duration', 'inf'], '--duration must be a number > 2 s'),
    ([], 'exists already; pass --force'),
])
def test_bad_input_gives_one_line_and_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / 'results'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    code = main(['--out', str(out), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert (out / 'keep.txt').read_text() == 'mine'


def test_paper_figures_are_written_from_the_runs_and_embedded(demo_runs, tmp_path):
    runs = demo_runs
    figs = write_paper_figures(list(runs.values()), tmp_path)
    # Fig. 3 always; an overlay for each paper scenario that was run (extra torque:
    # Fig. 7; static 6 Hz: Fig. 5); velocity synchronization with an extra-torque run.
    assert set(figs.paths) == {'fig3', 'fig5', 'fig7', 'velocity_sync'}
    for path in figs.paths.values():
        assert path.parent == tmp_path / 'figures' / 'paper'
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert figs.sync_duration == runs['aftc'].scenario.duration
    assert figs.sync['on'].eF < figs.sync['off'].eF
    text = '\n'.join(paper_figures_markdown(figs, tmp_path))
    for path in figs.paths.values():
        assert f'({path.relative_to(tmp_path).as_posix()})' in text
    assert 'observer_bandwidth = 0' in text and 'θd' in text
