"""Tests of ptss_aftc.loading.bag_reader: bags into time series, self-description, bags
from other writers, bad input."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
import yaml

from bag_fixtures import (DT_NS, LABELS, T0_NS, record_full_interface, small_bag,
                          write_lab_bag)
from ptss_aftc.loading.bag_messages import FLOAT64, JOINT_STATE, STRING, BagError, joint_state_msg
from ptss_aftc.loading.bag_reader import read_bag
from ptss_aftc.loading.bag_writer import BagRecorder


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_returns_the_values_written(tmp_path, storage):
    n = 1000
    path = tmp_path / 'run'
    record_full_interface(path, n, storage)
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


def test_self_description_survives_without_the_topic(tmp_path):
    path = tmp_path / 'run'
    record_full_interface(path, 10)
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


def test_reads_a_bag_from_another_writer_with_namespaced_topics(tmp_path):
    path = tmp_path / 'lab'
    write_lab_bag(path, 200)
    data = read_bag(path, required=['els/joint_states', 'load/torque_reference'])
    np.testing.assert_array_equal(data.topic('els/joint_states').fields['effort'],
                                  np.arange(200.0))
    np.testing.assert_array_equal(data.topic('load/torque_reference').fields['data'],
                                  -np.arange(200.0))
    assert data.topic('els/joint_states').topic == '/lab/els/joint_states'
    assert data.metadata == {}
    assert data.other_topics == {'/rosout': 'rcl_interfaces/msg/Log'}


def test_rclpy_bytes_with_padding_are_read(tmp_path):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000
    msg.name, msg.position, msg.velocity = ['actuator'], [0.25], [-1.5]
    path = tmp_path / 'run'
    with BagRecorder(path) as bag:
        bag.add_topic('actuator/joint_states', JOINT_STATE)
        for k in range(3):  # effort empty: rclpy pads past rosbags' strict size
            bag.write_raw('actuator/joint_states', T0_NS + k, serialize_message(msg))
    act = read_bag(path).topic('actuator/joint_states')
    np.testing.assert_array_equal(act.stamp_ns, [12_000_500_000] * 3)
    np.testing.assert_array_equal(act.fields['position'], [0.25] * 3)
    np.testing.assert_array_equal(act.fields['velocity'], [-1.5] * 3)
    assert np.all(np.isnan(act.fields['effort']))


def test_another_interface_reads_only_its_topics(tmp_path):
    path = small_bag(tmp_path / 'run', {'a/value': FLOAT64, 'els/joint_states': JOINT_STATE})
    data = read_bag(path, required=['a/value'], topics={'a/value': FLOAT64})
    np.testing.assert_array_equal(data.topic('a/value').fields['data'], np.arange(20.0))
    np.testing.assert_array_equal(data.topic('a/value').receive_ns, T0_NS + np.arange(20) * DT_NS)
    assert 'els/joint_states' not in data.series
    assert data.other_topics == {'/els/joint_states': JOINT_STATE,
                                 '/loading_test/metadata': STRING}


def test_read_rejects_an_interface_type_without_a_series(tmp_path):
    path = small_bag(tmp_path / 'run', {'a/value': FLOAT64})
    with pytest.raises(BagError, match='no time series for type.*rcl_interfaces/msg/Log'):
        read_bag(path, topics={'rosout': 'rcl_interfaces/msg/Log'})


# --- reading bad input ----------------------------------------------------------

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
    path = small_bag(tmp_path / 'run', {'els/joint_states': JOINT_STATE})
    (file,) = path.glob('*.mcap')
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    with pytest.raises(BagError, match='truncated or corrupt'):
        read_bag(path)


def test_read_rejects_a_corrupt_sqlite3_bag(tmp_path):
    path = small_bag(tmp_path / 'run', {'els/joint_states': JOINT_STATE}, storage='sqlite3')
    (file,) = path.glob('*.db3')
    file.write_bytes(b'not a database at all' * 100)
    with pytest.raises(BagError, match='truncated or corrupt'):
        read_bag(path)


def test_read_rejects_a_missing_required_topic(tmp_path):
    path = small_bag(tmp_path / 'run', {'els/joint_states': JOINT_STATE})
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
    path = small_bag(tmp_path / 'run', {'els/joint_states': FLOAT64})
    with pytest.raises(BagError, match='/els/joint_states has type std_msgs/msg/Float64, '
                                       'expected sensor_msgs/msg/JointState'):
        read_bag(path)


def test_read_rejects_an_ambiguous_topic(tmp_path):
    path = small_bag(tmp_path / 'run', {'/a/els/joint_states': JOINT_STATE,
                                         '/b/els/joint_states': JOINT_STATE})
    with pytest.raises(BagError, match='ambiguous'):
        read_bag(path)


def test_read_rejects_storage_files_that_disagree_with_metadata_yaml(tmp_path):
    path = tmp_path / 'lab'
    write_lab_bag(path, 20)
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
