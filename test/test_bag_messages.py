"""Tests of ptss_aftc.loading.bag_messages: builders, the self-description, the tolerant
CDR decoder, and the rosbags releases it was tested with."""
from __future__ import annotations

from importlib.metadata import version
from pathlib import Path
import re

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.serde import SerdeError
from sensor_msgs.msg import JointState

from ptss_aftc.loading.bag_messages import (JOINT_STATE, MAX_TRAILING_BYTES, ROSBAGS_TESTED,
                                            BagError, describe_scenario, deserialize_cdr,
                                            float64_multiarray_msg, jazzy_typestore,
                                            joint_state_msg, self_description)
from ptss_aftc.loading.scenarios import get_scenario

ROOT = Path(__file__).resolve().parents[1]


def _release(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r'\d+', text)[:3])


def test_installed_rosbags_is_a_release_the_decoder_was_tested_with():
    # deserialize_cdr uses rosbags' per-type decoders, which are not documented API.
    low, high = ROSBAGS_TESTED
    assert _release(low) <= _release(version('rosbags')) < _release(high), (
        f'rosbags {version("rosbags")} is outside the tested range {low} to {high}: run the '
        'bag tests against it, then widen ROSBAGS_TESTED and the pins')


def test_requirements_and_setup_pin_the_tested_range():
    pin = f'rosbags>={ROSBAGS_TESTED[0]},<{ROSBAGS_TESTED[1]}'
    assert pin in (ROOT / 'requirements.txt').read_text().split()
    assert f"'{pin}'" in (ROOT / 'setup.py').read_text()


def _padded_joint_state() -> bytes:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000
    msg.name, msg.position, msg.velocity = ['actuator'], [0.25], [-1.5]
    return serialize_message(msg)  # effort empty: rclpy pads past rosbags' strict size


def test_decoder_reads_rclpy_bytes_the_strict_decoder_refuses():
    raw = _padded_joint_state()
    with pytest.raises(SerdeError, match='size mismatch'):
        jazzy_typestore().deserialize_cdr(raw, JOINT_STATE)
    msg = deserialize_cdr(jazzy_typestore(), raw, JOINT_STATE, 'bag: /a')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000)
    assert list(msg.name) == ['actuator']
    np.testing.assert_array_equal(msg.position, [0.25])
    np.testing.assert_array_equal(msg.velocity, [-1.5])
    assert msg.effort.size == 0


def test_decoder_reads_its_own_builders_bytes():
    raw = jazzy_typestore().serialize_cdr(joint_state_msg(3_000_000_007, 'j', 1.0, None, -2.0),
                                          JOINT_STATE)
    msg = deserialize_cdr(jazzy_typestore(), raw, JOINT_STATE, 'bag: /a')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 7)
    np.testing.assert_array_equal(msg.position, [1.0])
    assert msg.velocity.size == 0  # None: an empty sequence, as a publisher that does not measure it
    np.testing.assert_array_equal(msg.effort, [-2.0])


def test_decoder_rejects_bad_bytes():
    typestore = jazzy_typestore()
    with pytest.raises(BagError, match='bag: /a: a message is not CDR'):
        deserialize_cdr(typestore, b'\x12\x34\x00\x00' + bytes(8), JOINT_STATE, 'bag: /a')
    with pytest.raises(BagError, match='does not decode as sensor_msgs/msg/JointState'):
        deserialize_cdr(typestore, b'\x00\x01\x00\x00' + bytes(6), JOINT_STATE, 'bag: /a')
    raw = _padded_joint_state() + bytes(MAX_TRAILING_BYTES)
    with pytest.raises(BagError, match='bytes longer than a sensor_msgs/msg/JointState'):
        deserialize_cdr(typestore, raw, JOINT_STATE, 'bag: /a')


def test_multiarray_builder_rejects_mismatched_labels():
    with pytest.raises(BagError, match='one comma-free label per value'):
        float64_multiarray_msg(['a', 'b'], [1.0])
    with pytest.raises(BagError, match='one comma-free label per value'):
        float64_multiarray_msg(['a,b'], [1.0])


def test_scenario_description_gives_period_and_frequency_of_a_single_tone():
    static = describe_scenario(get_scenario('static_6hz'))
    assert static['period'] == pytest.approx(1 / 6) and static['frequency'] == 6.0
    assert 'frequency' not in describe_scenario(get_scenario('multisine'))


@pytest.mark.parametrize('parameters', [{'k1': float('nan')}, {'k1': object()}])
def test_self_description_refuses_what_json_cannot_hold(parameters):
    with pytest.raises(BagError, match='finite JSON'):
        self_description(None, parameters)
