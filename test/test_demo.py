"""The demo's runs: the lockstep ROS graph recorded into a bag gives the batch runner's
numbers; the bags open with rosbags and, independently, with the mcap readers, and
hold every message the nodes published; the command line refuses bad input.

Why eM and eF must agree to one torque LSB (2·300/2^16 N·m): the graph and the batch
runner run the same core objects on the same inputs in the same sample order
(ptss_sim.batch.simulate's docstring); only the scenario time fed to the signal
generators differs by float rounding (integer clock ns against k·T), which can flip
the 16-bit quantization of one sample at most. The bag drops sample 0 (no torque
reference has been received yet), which cannot hold eM here (Tl = 0 at rest, xd(0) =
0) and leaves eF's window (the last two periods) alone; RMS then differs by the one
sample, a relative 1/(2n).
"""
from __future__ import annotations

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'  # in-process graph only

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
import pytest  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from ptss_aftc.loading.bagio import jazzy_typestore  # noqa: E402
from ptss_sim.ros.demo import (  # noqa: E402
    CONTROLLERS,
    main,
    paper_figures_markdown,
    plan,
    run_one,
    write_paper_figures,
)
from ptss_aftc.loading.scenarios import get_scenario  # noqa: E402
from ptss_sim.batch import run as batch_run  # noqa: E402

TORQUE_LSB = 2.0 * 300.0 / 2 ** 16  # N·m


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Two short runs of the demo: the extra-torque test in open loop and with the AFTC
    (whose error plot overlays the open loop), and static loading at 6 Hz with PID."""
    out = tmp_path_factory.mktemp('demo')
    et = get_scenario('extra_torque').with_duration(1.0)
    ol = run_one(et, CONTROLLERS['open_loop'], out)
    aftc = run_one(et, CONTROLLERS['aftc'], out, open_loop=ol.recording.bag)
    pid = run_one(get_scenario('static_6hz').with_duration(0.5), CONTROLLERS['pid'], out)
    return {'open_loop': ol, 'aftc': aftc, 'pid': pid}


@pytest.mark.parametrize('key', ['open_loop', 'aftc', 'pid'])
def test_bag_numbers_equal_the_batch_runner_to_one_torque_lsb(runs, key):
    r = runs[key]
    batch = batch_run(r.controller.params, r.scenario.name, duration=r.scenario.duration).metrics
    m = r.metrics
    assert abs(m.eM - batch.eM) <= TORQUE_LSB
    assert abs(m.eF - batch.eF) <= TORQUE_LSB
    assert m.rms == pytest.approx(batch.rms, rel=1.0 / m.samples + 1e-9)
    assert m.samples == batch.samples - 1
    # The graph's own recording, tick by tick, is the batch runner's to the LSB too.
    assert abs(r.recording.run.metrics.eF - batch.eF) <= TORQUE_LSB
    assert r.recording.run.timeouts == 0 and r.recording.run.stale_ticks == 0


def test_extra_torque_is_removed_and_the_overlay_is_plotted(runs):
    a = runs['aftc'].recording.analysis
    assert a.open_loop is not None and a.extra_torque_removed > 80.0
    assert {p.name for p in runs['aftc'].plots} >= {'torque.png', 'error.png', 'voltage.png',
                                                    'adaptive.png'}


@pytest.mark.parametrize('key', ['aftc', 'pid'])
def test_bag_holds_every_published_message_by_both_readers(runs, key):
    rec = runs[key].recording
    n = int(round(runs[key].scenario.duration * 2000))
    # n ticks: n samples, voltages and internals; the set-points of ticks 1 … n - 1.
    expected = {'/els/joint_states': n, '/actuator/joint_states': n,
                '/els/motor_voltage': n, '/aftc/internal': n,
                '/actuator/command': n - 1, '/load/torque_reference': n - 1}
    assert {f'/{t}': k for t, k in rec.published.items()} == expected

    with AnyReader([rec.bag], default_typestore=jazzy_typestore()) as reader:
        counts: dict[str, int] = {}
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert {t: counts[t] for t in expected} == expected
    assert counts['/loading_test/metadata'] == 1 and counts['/diagnostics'] >= 1

    mcap_counts: dict[str, int] = {}
    files = sorted(rec.bag.glob('*.mcap'))
    assert files
    for path in files:
        with open(path, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _, channel, _, decoded in reader.iter_decoded_messages():
                mcap_counts[channel.topic] = mcap_counts.get(channel.topic, 0) + 1
                if channel.topic == '/els/joint_states':
                    assert len(decoded.effort) == 1
    assert {t: mcap_counts[t] for t in expected} == expected


def test_plan_runs_every_controller_the_paper_compares_with_open_loop_first():
    runs = plan()
    assert runs[0] == ('extra_torque', 'open_loop')
    table2 = {c for s, c in runs if s == 'extra_torque'}
    assert {'open_loop', 'fuzzy', 'aftc'} <= table2
    for s in ('static_1hz', 'static_6hz', 'gradient'):
        assert {c for sc, c in runs if sc == s} == {'pid', 'fuzzy', 'aftc'}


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


def test_paper_figures_are_written_from_the_runs_and_embedded(runs, tmp_path):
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
