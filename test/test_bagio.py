"""Tests of ptss_aftc.loading.bagio: recording, reading, crash safety, bad input."""
from __future__ import annotations

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.serde import SerdeError
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
import yaml

from ptss_aftc import __version__
from ptss_aftc.loading.bagio import (
    DIAGNOSTIC_ARRAY,
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    BagError,
    BagRecorder,
    describe_scenario,
    float64_msg,
    float64_multiarray_msg,
    jazzy_typestore,
    joint_state_msg,
    read_bag,
)
from ptss_aftc.loading.scenarios import get_scenario

T0_NS = 1_700_000_000_000_000_000  # an epoch time, as a lab recorder stamps
DT_NS = 500_000  # 2 kHz
LABELS = ['xd', 'x1', 'e1', 'e2', 'mu', 'omega_a_hat', 'lambda1_hat', 'lambda2_hat', 'u']
INTERFACE = {
    '/els/joint_states': JOINT_STATE,
    '/actuator/command': FLOAT64,
    '/load/torque_reference': FLOAT64,
    '/els/motor_voltage': FLOAT64,
    '/actuator/joint_states': JOINT_STATE,
    '/aftc/internal': FLOAT64_MULTI_ARRAY,
    '/diagnostics': DIAGNOSTIC_ARRAY,
}


def _mcap_messages(file: Path) -> list[tuple]:
    """(schema, channel, message, decoded) of an .mcap file, by the mcap library."""
    with open(file, 'rb') as f:
        return list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def _diagnostics(stamp_ns: int, level: int) -> object:
    types = jazzy_typestore().types
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name='aftc', message='ok', hardware_id='', values=[])
    return types[DIAGNOSTIC_ARRAY](header=joint_state_msg(stamp_ns, 'x').header, status=[status])


def _record_full_interface(path: Path, n: int, storage: str = 'mcap',
                           segment_duration: float = 0.5, pause_every: int = 0) -> None:
    """n samples of every interface topic; value k of sample k is known in closed form."""
    with BagRecorder(path, storage=storage, scenario=get_scenario('static_6hz'),
                     parameters={'controller': 'aftc', 'k1': 0.25, 'gamma1': 2.0},
                     segment_duration=segment_duration) as bag:
        for topic, msgtype in INTERFACE.items():
            bag.add_topic(topic, msgtype)
        for k in range(n):
            t = T0_NS + k * DT_NS
            bag.write('els/joint_states', t, joint_state_msg(t, 'load_motor', 0.001 * k,
                                                             0.01 * k, math.sin(k / 50)))
            bag.write('actuator/command', t, float64_msg(-0.5 * k))
            bag.write('load/torque_reference', t, float64_msg(2.0 * k))
            bag.write('els/motor_voltage', t, float64_msg(k / 1000))
            bag.write('actuator/joint_states', t, joint_state_msg(t, 'actuator', 3.0 * k,
                                                                  4.0 * k))
            bag.write('aftc/internal', t, float64_multiarray_msg(
                LABELS, [k + i / 10 for i in range(len(LABELS))]))
            if k % 100 == 0:
                bag.write('/diagnostics', t, _diagnostics(t, k // 100 % 3))
            if pause_every and k % pause_every == 0:
                time.sleep(0.02)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_returns_the_values_written(tmp_path, storage):
    n = 1000
    path = tmp_path / 'run'
    _record_full_interface(path, n, storage)
    data = read_bag(path, required=['els/joint_states', 'load/torque_reference'])
    k = np.arange(n)
    t = T0_NS + k * DT_NS
    js = data.topic('els/joint_states')
    assert js.topic == '/els/joint_states' and js.msgtype == JOINT_STATE
    np.testing.assert_array_equal(js.receive_ns, t)
    np.testing.assert_array_equal(js.stamp_ns, t)
    np.testing.assert_allclose(js.fields['position'], 0.001 * k, rtol=0, atol=0)
    np.testing.assert_allclose(js.fields['velocity'], 0.01 * k, rtol=0, atol=0)
    np.testing.assert_allclose(js.fields['effort'], np.sin(k / 50), rtol=0, atol=0)
    np.testing.assert_array_equal(data.topic('actuator/command').fields['data'], -0.5 * k)
    assert data.topic('actuator/command').stamp_ns is None
    np.testing.assert_array_equal(data.topic('load/torque_reference').fields['data'], 2.0 * k)
    np.testing.assert_array_equal(data.topic('els/motor_voltage').fields['data'], k / 1000)
    act = data.topic('actuator/joint_states')
    np.testing.assert_array_equal(act.fields['position'], 3.0 * k)
    assert np.all(np.isnan(act.fields['effort']))  # effort left empty by the simulator
    internal = data.topic('aftc/internal')
    assert list(internal.fields) == LABELS
    for i, label in enumerate(LABELS):
        np.testing.assert_array_equal(internal.fields[label], k + i / 10)
    diag = data.topic('/diagnostics')
    np.testing.assert_array_equal(diag.fields['level'], (np.arange(10) % 3).astype(float))
    assert data.start_ns == T0_NS
    assert data.message_count == 6 * n + 10 + 1
    assert data.other_topics == {}
    assert data.warnings == ()


def test_bag_describes_itself_in_topic_and_custom_data(tmp_path):
    path = tmp_path / 'run'
    _record_full_interface(path, 10)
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


def test_self_description_survives_without_the_topic(tmp_path):
    path = tmp_path / 'run'
    _record_full_interface(path, 10)
    info_path = path / 'metadata.yaml'
    doc = yaml.safe_load(info_path.read_text())
    files = doc['rosbag2_bagfile_information']['relative_file_paths']
    # A reader that only looks at custom_data: drop the topic from the metadata's view.
    doc['rosbag2_bagfile_information']['topics_with_message_count'] = [
        t for t in doc['rosbag2_bagfile_information']['topics_with_message_count']
        if t['topic_metadata']['name'] != '/loading_test/metadata']
    info_path.write_text(yaml.safe_dump(doc))
    assert files
    data = read_bag(path)
    assert 'loading_test/metadata' not in data.series
    assert data.metadata['scenario']['name'] == 'static_6hz'
    assert data.metadata['controller_parameters']['k1'] == 0.25


def test_split_bag_opens_with_the_independent_mcap_reader(tmp_path):
    n = 600
    path = tmp_path / 'run'
    _record_full_interface(path, n, segment_duration=0.05, pause_every=50)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = info['relative_file_paths']
    assert len(files) >= 3, 'the recording should have been split into segments'
    assert sorted(os.listdir(path)) == sorted(files + ['metadata.yaml'])
    counts: dict[str, int] = {}
    efforts = []
    for name in files:
        for _, channel, _, decoded in _mcap_messages(path / name):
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


def test_rclpy_bytes_with_padding_are_stored_verbatim_and_read(tmp_path):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000
    msg.name, msg.position, msg.velocity = ['actuator'], [0.25], [-1.5]
    raw = serialize_message(msg)  # effort empty: rclpy pads past rosbags' strict size
    with pytest.raises(SerdeError, match='size mismatch'):
        jazzy_typestore().deserialize_cdr(raw, JOINT_STATE)
    path = tmp_path / 'run'
    with BagRecorder(path) as bag:
        bag.add_topic('actuator/joint_states', JOINT_STATE)
        for k in range(3):
            bag.write_raw('actuator/joint_states', T0_NS + k, raw)
    stored = [message.data for name in os.listdir(path) if name.endswith('.mcap')
              for _, channel, message, _ in _mcap_messages(path / name)
              if channel.topic == '/actuator/joint_states']
    assert stored == [raw] * 3
    act = read_bag(path).topic('actuator/joint_states')
    np.testing.assert_array_equal(act.stamp_ns, [12_000_500_000] * 3)
    np.testing.assert_array_equal(act.fields['position'], [0.25] * 3)
    np.testing.assert_array_equal(act.fields['velocity'], [-1.5] * 3)
    assert np.all(np.isnan(act.fields['effort']))


_NEVER = {'sec': 9223372036, 'nsec': 854775807}
_LAB_QOS = [{'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
             'durability': 'volatile', 'deadline': _NEVER, 'lifespan': _NEVER,
             'liveliness': 'automatic', 'liveliness_lease_duration': _NEVER,
             'avoid_ros_namespace_conventions': False}]


def _lab_metadata(path: Path, file_name: str, topics: dict[str, tuple[str, int]],
                  start: int, duration: int) -> None:
    """metadata.yaml as ros2 bag record (Jazzy) writes it."""
    total = sum(c for _, c in topics.values())
    doc = {'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {'name': name, 'type': msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': _LAB_QOS,
                                'type_description_hash': jazzy_typestore().hash_rihs01(msgtype)},
             'message_count': count} for name, (msgtype, count) in topics.items()],
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': total}],
        'custom_data': None, 'ros_distro': 'jazzy'}}
    (path / 'metadata.yaml').write_text(yaml.safe_dump(doc))


def _write_lab_bag(path: Path, n: int, namespace: str = '/lab') -> None:
    """A bag as the lab's recorder writes it: the wire bytes of rclpy publishers in an
    MCAP from another writer (the mcap library, zstd chunks), namespaced topics, a
    topic that carried nothing, no self-description."""
    path.mkdir()
    name = f'{path.name}_0.mcap'
    typestore = jazzy_typestore()
    topics = {f'{namespace}/els/joint_states': (JOINT_STATE, n),
              f'{namespace}/load/torque_reference': (FLOAT64, n),
              '/rosout': ('rcl_interfaces/msg/Log', 0)}
    with open(path / name, 'wb') as f:
        writer = McapWriter(f)
        writer.start(profile='ros2', library='lab recorder')
        channels = {}
        for topic, (msgtype, _) in topics.items():
            schema = writer.register_schema(
                msgtype, 'ros2msg', typestore.generate_msgdef(msgtype, ros_version=2)[0].encode())
            channels[topic] = writer.register_channel(
                topic, 'cdr', schema, {'offered_qos_profiles': yaml.safe_dump(_LAB_QOS)})
        for k in range(n):
            t = T0_NS + k * DT_NS
            js = JointState()
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(t, 1_000_000_000)
            js.name, js.position, js.velocity, js.effort = ['load_motor'], [0.0], [0.0], [k]
            writer.add_message(channels[f'{namespace}/els/joint_states'], t,
                               serialize_message(js), t)
            writer.add_message(channels[f'{namespace}/load/torque_reference'], t,
                               serialize_message(Float64(data=-float(k))), t)
        writer.finish()
    _lab_metadata(path, name, topics, T0_NS, (n - 1) * DT_NS)


def test_reads_a_bag_from_another_writer_with_namespaced_topics(tmp_path):
    path = tmp_path / 'lab'
    _write_lab_bag(path, 200)
    data = read_bag(path, required=['els/joint_states', 'load/torque_reference'])
    np.testing.assert_array_equal(data.topic('els/joint_states').fields['effort'],
                                  np.arange(200.0))
    np.testing.assert_array_equal(data.topic('load/torque_reference').fields['data'],
                                  -np.arange(200.0))
    assert data.topic('els/joint_states').topic == '/lab/els/joint_states'
    assert data.metadata == {}
    assert data.other_topics == {'/rosout': 'rcl_interfaces/msg/Log'}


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


def test_multiarray_builder_rejects_mismatched_labels():
    with pytest.raises(BagError, match='one comma-free label per value'):
        float64_multiarray_msg(['a', 'b'], [1.0])
    with pytest.raises(BagError, match='one comma-free label per value'):
        float64_multiarray_msg(['a,b'], [1.0])


# --- reading bad input ----------------------------------------------------------

def _small_bag(path: Path, topics: dict[str, str], n: int = 20, storage: str = 'mcap') -> Path:
    with BagRecorder(path, storage=storage) as bag:
        for topic, msgtype in topics.items():
            bag.add_topic(topic, msgtype)
        for k in range(n):
            for topic, msgtype in topics.items():
                msg = (joint_state_msg(k, 'load_motor', 0.0, 0.0, 1.0) if msgtype == JOINT_STATE
                       else float64_msg(k))
                bag.write(topic, T0_NS + k * DT_NS, msg)
    return path


def test_read_rejects_a_missing_path(tmp_path):
    with pytest.raises(BagError, match='no bag at'):
        read_bag(tmp_path / 'nothing')


def test_read_rejects_a_directory_that_is_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='not a rosbag2 bag.*ros2 bag reindex'):
        read_bag(tmp_path)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_read_rejects_an_empty_bag(tmp_path, storage):
    path = tmp_path / 'run'
    with BagRecorder(path, storage=storage) as bag:
        bag.add_topic('els/joint_states', JOINT_STATE)
    with pytest.raises(BagError, match='holds no messages'):
        read_bag(path)


def test_read_rejects_a_truncated_mcap(tmp_path):
    path = _small_bag(tmp_path / 'run', {'els/joint_states': JOINT_STATE})
    (file,) = path.glob('*.mcap')
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    with pytest.raises(BagError, match='truncated or corrupt'):
        read_bag(path)


def test_read_rejects_a_corrupt_sqlite3_bag(tmp_path):
    path = _small_bag(tmp_path / 'run', {'els/joint_states': JOINT_STATE}, storage='sqlite3')
    (file,) = path.glob('*.db3')
    file.write_bytes(b'not a database at all' * 100)
    with pytest.raises(BagError, match='truncated or corrupt'):
        read_bag(path)


def test_read_rejects_a_missing_required_topic(tmp_path):
    path = _small_bag(tmp_path / 'run', {'els/joint_states': JOINT_STATE})
    with pytest.raises(BagError, match='missing topic.*load/torque_reference'):
        read_bag(path, required=['els/joint_states', 'load/torque_reference'])


def test_read_rejects_a_required_topic_without_messages(tmp_path):
    path = tmp_path / 'run'
    with BagRecorder(path) as bag:
        bag.add_topic('els/joint_states', JOINT_STATE)
        bag.add_topic('load/torque_reference', FLOAT64)
        bag.write('els/joint_states', T0_NS, joint_state_msg(0, 'load_motor', effort=1.0))
    with pytest.raises(BagError, match='load/torque_reference hold no messages'):
        read_bag(path, required=['els/joint_states', 'load/torque_reference'])


def test_read_rejects_an_interface_topic_of_another_type(tmp_path):
    path = _small_bag(tmp_path / 'run', {'els/joint_states': FLOAT64})
    with pytest.raises(BagError, match='/els/joint_states has type std_msgs/msg/Float64, '
                                       'expected sensor_msgs/msg/JointState'):
        read_bag(path)


def test_read_rejects_an_ambiguous_topic(tmp_path):
    path = _small_bag(tmp_path / 'run', {'/a/els/joint_states': JOINT_STATE,
                                         '/b/els/joint_states': JOINT_STATE})
    with pytest.raises(BagError, match='ambiguous'):
        read_bag(path)


def test_read_rejects_storage_files_that_disagree_with_metadata_yaml(tmp_path):
    path = tmp_path / 'lab'
    _write_lab_bag(path, 20)
    meta = path / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    for topic in doc['rosbag2_bagfile_information']['topics_with_message_count']:
        topic['topic_metadata']['offered_qos_profiles'][0]['durability'] = 'transient_local'
    meta.write_text(yaml.safe_dump(doc))
    with pytest.raises(BagError, match='lists 20 messages but the storage yields 0'):
        read_bag(path)


def test_read_rejects_a_message_that_does_not_decode(tmp_path):
    path = tmp_path / 'run'
    with BagRecorder(path) as bag:
        bag.add_topic('els/joint_states', JOINT_STATE)
        bag.write_raw('els/joint_states', T0_NS, b'\x00\x01\x00\x00' + bytes(6))
    with pytest.raises(BagError, match='does not decode as sensor_msgs/msg/JointState'):
        read_bag(path)


# --- crash safety (subprocesses) ------------------------------------------------

_RECORDER = textwrap.dedent('''
    import sys, time
    from ptss_aftc.loading.bagio import BagRecorder, FLOAT64, float64_msg
    path, storage, active = sys.argv[1], sys.argv[2], float(sys.argv[3])
    written = 0
    try:
        with BagRecorder(path, storage=storage) as bag:
            bag.add_topic('load/torque_reference', FLOAT64)
            start = time.monotonic()
            print('recording', flush=True)
            while time.monotonic() - start < active:
                bag.write('load/torque_reference', time.time_ns(), float64_msg(written))
                written += 1
                time.sleep(0.001)
            print('idle', written, flush=True)
            while True:
                time.sleep(0.01)
    finally:
        print('written', written, flush=True)
''')

_RCLPY_RECORDER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from ptss_aftc.loading.bagio import BagRecorder, FLOAT64, float64_msg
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
                bag.write('load/torque_reference', time.time_ns(), float64_msg(written))
                written += 1

            node.create_timer(0.001, tick)
            print('recording', flush=True)
            while True:
                executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        print('written', written, flush=True)
''')


def _start(tmp_path: Path, script: str, *args: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF',
               ROS_DOMAIN_ID=str(100 + os.getpid() % 100))
    src = tmp_path / 'recorder.py'
    src.write_text(script)
    proc = subprocess.Popen([sys.executable, str(src), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if line.strip() != 'recording':
        proc.kill()
        pytest.fail(f'recorder did not start: {line!r} {proc.communicate(timeout=10)}')
    return proc


def _assert_contiguous_prefix(values: np.ndarray) -> None:
    np.testing.assert_array_equal(values, np.arange(values.size, dtype=float))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_while_writing_keeps_everything_older_than_a_second(tmp_path, storage):
    path = tmp_path / 'run'
    proc = _start(tmp_path, _RECORDER, str(path), storage, '60')
    time.sleep(2.0)
    kill_ns = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=10)
    data = read_bag(path, required=['load/torque_reference'])
    ref = data.topic('load/torque_reference')
    # Messages are written in order, so the bag holds all those older than 1 s if it
    # holds a gap-free prefix that reaches past kill - 1 s.
    _assert_contiguous_prefix(ref.fields['data'])
    assert ref.receive_ns[-1] >= kill_ns - 1_000_000_000
    assert any('unfinished last segment' in w for w in data.warnings)


def test_sigkill_of_an_idle_recorder_keeps_everything(tmp_path):
    path = tmp_path / 'run'
    proc = _start(tmp_path, _RECORDER, str(path), 'mcap', '0.5')
    assert proc.stdout is not None
    idle, written = proc.stdout.readline().split()
    assert idle == 'idle'
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=10)
    ref = read_bag(path).topic('load/torque_reference')
    assert len(ref) == int(written)
    _assert_contiguous_prefix(ref.fields['data'])


@pytest.mark.parametrize('script, sig', [(_RECORDER, signal.SIGINT),
                                         (_RCLPY_RECORDER, signal.SIGTERM)],
                         ids=['ctrl-c', 'sigterm-under-rclpy'])
def test_interrupt_closes_the_bag_cleanly(tmp_path, script, sig):
    path = tmp_path / 'run'
    args = (str(path), 'mcap', '60') if script is _RECORDER else (str(path),)
    proc = _start(tmp_path, script, *args)
    time.sleep(1.5)
    stop_ns = time.time_ns()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=10)
    written = int(out.split()[-1])
    assert written > 100, err
    data = read_bag(path)
    ref = data.topic('load/torque_reference')
    assert len(ref) == written  # everything, up to the signal
    _assert_contiguous_prefix(ref.fields['data'])
    assert ref.receive_ns[-1] >= stop_ns - int(0.1e9)
    assert data.warnings == ()
    assert not (path / '.recording').exists()
