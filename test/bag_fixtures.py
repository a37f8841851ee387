"""Test helper: bags of known content for the bag tests (writer, reader, messages).

Values are known in closed form (sample k of a topic holds a simple function of k), so
a test compares what it reads with what was written, not with the code's own output.
"""
from __future__ import annotations

import math
from pathlib import Path
import time

from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
import yaml

from ptss_aftc.loading.bag_messages import (DIAGNOSTIC_ARRAY, FLOAT64, FLOAT64_MULTI_ARRAY,
                                            JOINT_STATE, float64_msg, float64_multiarray_msg,
                                            jazzy_typestore, joint_state_msg)
from ptss_aftc.loading.bag_writer import BagRecorder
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


def mcap_messages(file: Path) -> list[tuple]:
    """(schema, channel, message, decoded) of an .mcap file, by the mcap library."""
    with open(file, 'rb') as f:
        return list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def diagnostics(stamp_ns: int, level: int) -> object:
    types = jazzy_typestore().types
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name='aftc', message='ok', hardware_id='', values=[])
    return types[DIAGNOSTIC_ARRAY](header=joint_state_msg(stamp_ns, 'x').header, status=[status])


def record_full_interface(path: Path, n: int, storage: str = 'mcap',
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
                bag.write('/diagnostics', t, diagnostics(t, k // 100 % 3))
            if pause_every and k % pause_every == 0:
                time.sleep(0.02)


NEVER = {'sec': 9223372036, 'nsec': 854775807}
LAB_QOS = [{'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
             'durability': 'volatile', 'deadline': NEVER, 'lifespan': NEVER,
             'liveliness': 'automatic', 'liveliness_lease_duration': NEVER,
             'avoid_ros_namespace_conventions': False}]


def lab_metadata(path: Path, file_name: str, topics: dict[str, tuple[str, int]],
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
                                'offered_qos_profiles': LAB_QOS,
                                'type_description_hash': jazzy_typestore().hash_rihs01(msgtype)},
             'message_count': count} for name, (msgtype, count) in topics.items()],
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': total}],
        'custom_data': None, 'ros_distro': 'jazzy'}}
    (path / 'metadata.yaml').write_text(yaml.safe_dump(doc))


def write_lab_bag(path: Path, n: int, namespace: str = '/lab') -> None:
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
                topic, 'cdr', schema, {'offered_qos_profiles': yaml.safe_dump(LAB_QOS)})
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
    lab_metadata(path, name, topics, T0_NS, (n - 1) * DT_NS)


def small_bag(path: Path, topics: dict[str, str], n: int = 20, storage: str = 'mcap') -> Path:
    with BagRecorder(path, storage=storage) as bag:
        for topic, msgtype in topics.items():
            bag.add_topic(topic, msgtype)
        for k in range(n):
            for topic, msgtype in topics.items():
                msg = (joint_state_msg(k, 'load_motor', 0.0, 0.0, 1.0) if msgtype == JOINT_STATE
                       else float64_msg(k))
                bag.write(topic, T0_NS + k * DT_NS, msg)
    return path
