"""ptss_sim.ros.demo_runs: a demo run, the lockstep ROS graph recorded into a bag,
gives the batch runner's numbers; the bags open with rosbags and, independently, with
the mcap readers, and hold every message the nodes published; the plan runs what the
paper compares.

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


from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.highlevel import AnyReader

from ptss_aftc.loading.bag_messages import jazzy_typestore
from ptss_sim.batch import run as batch_run
from ptss_sim.ros.demo_runs import plan

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROS_AUTOMATIC_DISCOVERY_RANGE = 'OFF'  # in-process graph only (conftest.py's ros_domain)

TORQUE_LSB = 2.0 * 300.0 / 2 ** 16  # N·m


@pytest.mark.parametrize('key', ['open_loop', 'aftc', 'pid'])
def test_bag_numbers_equal_the_batch_runner_to_one_torque_lsb(demo_runs, key):
    r = demo_runs[key]
    batch = batch_run(r.controller.params, r.scenario.name, duration=r.scenario.duration).metrics
    m = r.metrics
    assert abs(m.eM - batch.eM) <= TORQUE_LSB
    assert abs(m.eF - batch.eF) <= TORQUE_LSB
    assert m.rms == pytest.approx(batch.rms, rel=1.0 / m.samples + 1e-9)
    assert m.samples == batch.samples - 1
    assert r.recording.timeouts == 0 and r.recording.stale_ticks == 0


def test_extra_torque_is_removed_and_the_overlay_is_plotted(demo_runs):
    a = demo_runs['aftc'].recording.analysis
    assert a.open_loop is not None and a.extra_torque_removed > 80.0
    assert {p.name for p in demo_runs['aftc'].plots} >= {'torque.png', 'error.png', 'voltage.png',
                                                    'adaptive.png'}


@pytest.mark.parametrize('key', ['aftc', 'pid'])
def test_bag_holds_every_published_message_by_both_readers(demo_runs, key):
    rec = demo_runs[key].recording
    n = int(round(demo_runs[key].scenario.duration * 2000))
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
