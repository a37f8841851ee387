"""Tests of ptss_aftc.loading.bag_writer: the bag's layout and self-description, the
stored bytes, crash safety, bad options and input."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
import yaml

from bag_fixtures import DT_NS, T0_NS, mcap_messages, record_full_interface
from ptss_aftc import __version__
from ptss_aftc.loading.bag_messages import (FLOAT64, JOINT_STATE, BagError, describe_scenario,
                                            float64_msg, joint_state_msg)
from ptss_aftc.loading.bag_reader import read_bag
from ptss_aftc.loading.bag_writer import SEGMENT_DURATION, BagRecorder
from ptss_aftc.loading.scenarios import get_scenario


def test_bag_describes_itself_in_topic_and_custom_data(tmp_path):
    path = tmp_path / 'run'
    record_full_interface(path, 10)
    data = read_bag(path)
    scenario = describe_scenario(get_scenario('static_6hz'))
    assert scenario['period'] == pytest.approx(1 / 6) and scenario['frequency'] == 6.0
    assert data.metadata['scenario'] == scenario
    assert data.metadata['controller_parameters'] == {'controller': 'aftc', 'k1': 0.25,
                                                      'gamma1': 2.0}
    assert data.metadata['package_version'] == __version__
    meta = data.topic('loading_test/metadata')
    assert meta.receive_ns[0] == T0_NS  # stamped with the first data message
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data']['ptss_aftc.package_version'] == __version__
    assert yaml.safe_load(info['custom_data']['ptss_aftc.scenario']) == scenario
    qos = next(t['topic_metadata']['offered_qos_profiles']
               for t in info['topics_with_message_count']
               if t['topic_metadata']['name'] == '/loading_test/metadata')
    assert qos[0]['durability'] == 'transient_local'


def test_split_bag_opens_with_the_independent_mcap_reader(tmp_path):
    n = 600
    path = tmp_path / 'run'
    record_full_interface(path, n, segment_duration=0.05, pause_every=50)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = info['relative_file_paths']
    assert len(files) >= 3, 'the recording should have been split into segments'
    assert sorted(os.listdir(path)) == sorted(files + ['metadata.yaml'])
    counts: dict[str, int] = {}
    efforts = []
    for name in files:
        for _, channel, _, decoded in mcap_messages(path / name):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == '/els/joint_states':
                efforts.append(decoded.effort[0])
    assert counts == {'/els/joint_states': n, '/actuator/command': n,
                      '/load/torque_reference': n, '/els/motor_voltage': n,
                      '/actuator/joint_states': n, '/aftc/internal': n, '/diagnostics': 6,
                      '/loading_test/metadata': 1}
    np.testing.assert_array_equal(efforts, np.sin(np.arange(n) / 50))
    assert info['message_count'] == sum(counts.values())
    assert sum(f['message_count'] for f in info['files']) == sum(counts.values())
    per_topic = {t['topic_metadata']['name']: t['message_count']
                 for t in info['topics_with_message_count']}
    assert per_topic == counts
    assert info['starting_time']['nanoseconds_since_epoch'] == T0_NS
    assert info['duration']['nanoseconds'] == (n - 1) * DT_NS


def test_rclpy_bytes_with_padding_are_stored_verbatim(tmp_path):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000
    msg.name, msg.position, msg.velocity = ['actuator'], [0.25], [-1.5]
    raw = serialize_message(msg)  # effort empty: rclpy pads past rosbags' strict size
    path = tmp_path / 'run'
    with BagRecorder(path) as bag:
        bag.add_topic('actuator/joint_states', JOINT_STATE)
        for k in range(3):
            bag.write_raw('actuator/joint_states', T0_NS + k, raw)
    stored = [message.data for name in os.listdir(path) if name.endswith('.mcap')
              for _, channel, message, _ in mcap_messages(path / name)
              if channel.topic == '/actuator/joint_states']
    assert stored == [raw] * 3


def test_annotation_reaches_the_metadata_when_the_bag_closes(tmp_path):
    path = tmp_path / 'run'
    with BagRecorder(path) as bag:
        bag.add_topic('load/torque_reference', FLOAT64)
        bag.write('load/torque_reference', T0_NS, float64_msg(1.0))
        bag.annotate('test_window', {'start_ns': T0_NS, 'end_ns': T0_NS + DT_NS})
        with pytest.raises(BagError, match='not finite JSON'):
            bag.annotate('bad', float('inf'))
    assert read_bag(path).metadata['test_window'] == {'start_ns': T0_NS, 'end_ns': T0_NS + DT_NS}
    with pytest.raises(BagError, match='not open'):
        bag.annotate('late', 1)


def test_an_annotation_made_after_the_last_segment_closed_reaches_the_metadata(tmp_path):
    # loading_test annotates a bag's validity at the end; when nothing was recorded for
    # a segment's duration before that, the last segment is closed already.
    path = tmp_path / 'run'
    with BagRecorder(path, segment_duration=0.05) as bag:
        bag.add_topic('load/torque_reference', FLOAT64)
        bag.write('load/torque_reference', T0_NS, float64_msg(1.0))
        deadline = time.monotonic() + 10.0
        while not list(path.glob('*.mcap')):  # the segment closed and moved in
            assert time.monotonic() < deadline
            time.sleep(0.02)
        bag.annotate('validity', {'valid': False})
    data = read_bag(path)
    assert data.metadata['validity'] == {'valid': False}
    assert len(data.topic('load/torque_reference')) == 1


# --- writing mistakes -----------------------------------------------------------

def test_recorder_refuses_an_existing_path(tmp_path):
    with pytest.raises(BagError, match='exists already'):
        BagRecorder(tmp_path)


@pytest.mark.parametrize('kwargs, match', [
    ({'storage': 'rosbag1'}, 'unknown storage'),
    ({'segment_duration': 0.0}, 'segment_duration'),
    ({'parameters': {'k1': float('nan')}}, 'finite JSON'),
    ({'parameters': {'k1': object()}}, 'finite JSON'),
])
def test_recorder_rejects_bad_options(tmp_path, kwargs, match):
    with pytest.raises(BagError, match=match):
        BagRecorder(tmp_path / 'run', **kwargs)


def test_recorder_rejects_bad_topics_and_messages(tmp_path):
    with BagRecorder(tmp_path / 'run') as bag:
        with pytest.raises(BagError, match='unknown message type'):
            bag.add_topic('x', 'std_msgs/msg/NoSuchType')
        bag.add_topic('x', FLOAT64)
        bag.add_topic('/x', FLOAT64)  # the same topic again is fine
        with pytest.raises(BagError, match='already added as std_msgs/msg/Float64'):
            bag.add_topic('x', JOINT_STATE)
        with pytest.raises(BagError, match='unknown topic'):
            bag.write('y', 0, float64_msg(1.0))
        with pytest.raises(BagError, match='not a CDR message'):
            bag.write_raw('x', 0, b'\x12\x34\x00\x00' + bytes(8))
        with pytest.raises(BagError, match='cannot serialize'):
            bag.write('x', 0, joint_state_msg(0, 'a', 1.0))
        bag.write('x', 0, float64_msg(1.0))
    with pytest.raises(BagError, match='not open'):
        bag.write('x', 1, float64_msg(2.0))
    assert bag.message_count == 2  # the value and the self-description


# --- crash safety (subprocesses) ------------------------------------------------

# Each recorder prints "<messages written> <stamp of the last one, ns>" after every
# message, so the test knows what was written up to the signal.
# Ctrl-C raises KeyboardInterrupt here as in a terminal, even where this test run
# inherited SIGINT ignored (started in the background of a non-interactive shell). It is
# held off between a write and its line (an interrupt there would leave one message
# more in the bag than reported) and delivered right after.
_RECORDER = textwrap.dedent('''
    import signal, sys, time
    from ptss_aftc.loading.bag_messages import FLOAT64, float64_msg
    from ptss_aftc.loading.bag_writer import BagRecorder
    signal.signal(signal.SIGINT, signal.default_int_handler)
    path, storage, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    written = 0
    with BagRecorder(path, storage=storage) as bag:
        bag.add_topic('load/torque_reference', FLOAT64)
        print('recording', flush=True)
        while True:
            if written < count:
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
                stamp = time.time_ns()
                bag.write('load/torque_reference', stamp, float64_msg(written))
                written += 1
                print(written, stamp, flush=True)
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
            time.sleep(0.001)
''')

_RCLPY_RECORDER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from ptss_aftc.loading.bag_messages import FLOAT64, float64_msg
    from ptss_aftc.loading.bag_writer import BagRecorder
    rclpy.init()
    node = rclpy.create_node('recorder_under_test')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    written = 0
    try:
        with BagRecorder(sys.argv[1]) as bag:
            bag.add_topic('load/torque_reference', FLOAT64)

            def tick():
                global written
                stamp = time.time_ns()
                bag.write('load/torque_reference', stamp, float64_msg(written))
                written += 1
                print(written, stamp, flush=True)

            node.create_timer(0.001, tick)
            print('recording', flush=True)
            while True:
                executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
''')


def _start(tmp_path: Path, script: str, *args: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF',
               ROS_DOMAIN_ID=str(100 + os.getpid() % 100))
    src = tmp_path / 'recorder.py'
    src.write_text(script)
    # Unbuffered: a buffered reader would read ahead of the line it returns, and
    # communicate() in _stop reads the pipe past that buffer, losing those lines.
    proc = subprocess.Popen([sys.executable, str(src), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, bufsize=0, env=env, cwd=tmp_path)
    assert proc.stdout is not None
    line = proc.stdout.readline().decode()
    if line.strip() != 'recording':
        proc.kill()
        pytest.fail(f'recorder did not start: {line!r} {proc.communicate(timeout=10)}')
    return proc


def _wait_written(proc: subprocess.Popen, count: int) -> str:
    """Read the recorder's progress lines until it reports ``count`` messages; returns
    that line."""
    assert proc.stdout is not None
    for raw in iter(proc.stdout.readline, b''):  # byte by byte: no read-ahead
        line = raw.decode()
        if int(line.split()[0]) >= count:
            return line
    pytest.fail(f'recorder stopped early: {proc.communicate(timeout=10)}')


def _stop(proc: subprocess.Popen, sig: int, seen: str) -> tuple[int, int]:
    """Send ``sig``; the messages written and the stamp (ns) of the last, by the
    recorder's own report (its last line, ``seen`` if it printed nothing since)."""
    proc.send_signal(sig)
    out, err = (b.decode() for b in proc.communicate(timeout=10))
    last = (seen + out).strip().split('\n')[-1].split()
    assert len(last) == 2, err
    return int(last[0]), int(last[1])


def _closed_messages(path: Path) -> int:
    """Messages in the bag's closed segments, by its metadata.yaml (0 before the first)."""
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())
    except FileNotFoundError:
        return 0
    return int(info['rosbag2_bagfile_information']['message_count'])


def _assert_contiguous_prefix(values: np.ndarray) -> None:
    np.testing.assert_array_equal(values, np.arange(values.size, dtype=float))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_while_writing_loses_only_the_open_segment(tmp_path, storage):
    path = tmp_path / 'run'
    proc = _start(tmp_path, _RECORDER, str(path), storage, str(10**9))
    seen = _wait_written(proc, 1500)  # some segments of SEGMENT_DURATION closed
    written, last_stamp = _stop(proc, signal.SIGKILL, seen)
    data = read_bag(path, required=['load/torque_reference'])
    ref = data.topic('load/torque_reference')
    # Messages are stored in order: the bag holds a gap-free prefix of them, and what
    # it lacks was written within the open segment (SEGMENT_DURATION, checked every
    # fifth of it) and the one being closed, on the messages' own stamps.
    _assert_contiguous_prefix(ref.fields['data'])
    assert 0 < len(ref) <= written + 1  # + the one being written at the kill
    assert last_stamp - ref.receive_ns[-1] <= 2 * SEGMENT_DURATION * 1e9
    assert any('unfinished last segment' in w for w in data.warnings)


def test_sigkill_of_an_idle_recorder_keeps_everything(tmp_path):
    path = tmp_path / 'run'
    proc = _start(tmp_path, _RECORDER, str(path), 'mcap', '200')
    seen = _wait_written(proc, 200)
    # Idle now: the storage thread closes the open segment once it is due.
    for _ in range(400):
        if _closed_messages(path) == 200 + 1:  # and the self-description
            break
        time.sleep(0.05)
    written, _ = _stop(proc, signal.SIGKILL, seen)
    ref = read_bag(path).topic('load/torque_reference')
    assert len(ref) == written == 200
    _assert_contiguous_prefix(ref.fields['data'])


@pytest.mark.parametrize('script, sig', [(_RECORDER, signal.SIGINT),
                                         (_RCLPY_RECORDER, signal.SIGTERM)],
                         ids=['ctrl-c', 'sigterm-under-rclpy'])
@pytest.mark.ros
def test_interrupt_closes_the_bag_cleanly(tmp_path, script, sig):
    path = tmp_path / 'run'
    args = (str(path), 'mcap', str(10**9)) if script is _RECORDER else (str(path),)
    proc = _start(tmp_path, script, *args)
    seen = _wait_written(proc, 300)
    written, last_stamp = _stop(proc, sig, seen)
    data = read_bag(path)
    ref = data.topic('load/torque_reference')
    assert len(ref) == written  # everything, up to the signal
    _assert_contiguous_prefix(ref.fields['data'])
    assert ref.receive_ns[-1] == last_stamp
    assert data.warnings == ()
    assert not (path / '.recording').exists()
