"""Tests of ptss_aftc.loading.bag_messages: builders, the self-description, the tolerant
CDR decoder, the samples' fields read from their bytes (against that decoder), and the
rosbags releases it was tested with."""
from __future__ import annotations

from importlib.metadata import version
import math
from pathlib import Path
import re

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.serde import SerdeError
from sensor_msgs.msg import JointState

from ptss_aftc.loading.bag_messages import (FLOAT64, JOINT_STATE, MAX_TRAILING_BYTES,
                                            ROSBAGS_TESTED, BagError, describe_scenario,
                                            FLOAT64_MULTI_ARRAY, deserialize_cdr,
                                            float64_cdr, float64_msg, float64_multiarray_cdr,
                                            float64_multiarray_fields, float64_value,
                                            float64_multiarray_msg,
                                            jazzy_typestore, joint_state_cdr,
                                            joint_state_fields, joint_state_msg,
                                            self_description)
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


# The samples packed as bytes: what the type store serializes -----------------------------

_text = st.text(max_size=10).filter(lambda s: '\x00' not in s)
_value = st.none() | st.floats(allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(stamp=st.integers(-2**31 * 10**9, 2**31 * 10**9 - 1), name=_text, position=_value, velocity=_value,
       effort=_value)
def test_joint_state_cdr_is_the_type_stores_bytes(stamp, name, position, velocity, effort):
    args = (stamp, name, position, velocity, effort)
    assert joint_state_cdr(*args) == bytes(jazzy_typestore().serialize_cdr(
        joint_state_msg(*args), JOINT_STATE))


@pytest.mark.parametrize('value', [0.0, -9.75, math.pi, math.inf, -0.0])
def test_float64_cdr_is_the_type_stores_bytes(value):
    assert float64_cdr(value) == bytes(jazzy_typestore().serialize_cdr(float64_msg(value), FLOAT64))


# The samples' fields from their bytes: what the full decoder gives, or None ------------

def _decoded_fields(raw: bytes):
    """What deserialize_cdr makes of ``raw`` as joint_state_fields' tuple, or None if it
    refuses the bytes (the oracle: rosbags' decoder; read_bag turns both errors into its
    BagError)."""
    try:
        m = deserialize_cdr(jazzy_typestore(), raw, JOINT_STATE, 'bag: /a')
    except (BagError, SerdeError):
        return None
    first = [float(a[0]) if a.size else math.nan for a in (m.position, m.velocity, m.effort)]
    return (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, *first)


def _same(fast, full) -> bool:
    return fast is None or (full is not None and np.array_equal(fast, full, equal_nan=True))


_doubles = st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3)


@settings(max_examples=150, deadline=None)
@given(sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1), frame=_text,
       names=st.lists(_text, max_size=3), position=_doubles, velocity=_doubles,
       effort=_doubles, cut=st.integers(0, 120), flip=st.integers(0, 119),
       pad=st.integers(0, MAX_TRAILING_BYTES + 1))
def test_joint_state_fields_are_the_decoders_or_none(sec, nanosec, frame, names, position,
                                                     velocity, effort, cut, flip, pad):
    types = jazzy_typestore().types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame)
    msg = types[JOINT_STATE](header=header, name=names, position=np.array(position),
                             velocity=np.array(velocity), effort=np.array(effort))
    raw = bytes(jazzy_typestore().serialize_cdr(msg, JOINT_STATE))
    # Whole bytes are read as the decoder reads them, up to rclpy's trailing padding.
    assert np.array_equal(joint_state_fields(raw), _decoded_fields(raw), equal_nan=True)
    padded = raw + bytes(pad)
    assert (joint_state_fields(padded) is None) == (pad > MAX_TRAILING_BYTES)
    assert _same(joint_state_fields(padded), _decoded_fields(padded))
    # Cut or with a byte changed: the decoder's fields, or None when in doubt.
    for bad in (raw[:cut], raw[:flip] + bytes([raw[flip] ^ 0xA5]) + raw[flip + 1:]
                if flip < len(raw) else raw):
        fast, full = joint_state_fields(bad), _decoded_fields(bad)
        assert _same(fast, full), (bad, fast, full)
        assert full is not None or fast is None


def test_joint_state_fields_of_rclpy_and_builder_bytes():
    assert joint_state_fields(_padded_joint_state()) == (12_000_500_000, 0.25, -1.5, pytest.approx(
        math.nan, nan_ok=True))
    raw = jazzy_typestore().serialize_cdr(joint_state_msg(3_000_000_007, 'j', 1.0, None, -2.0),
                                          JOINT_STATE)
    stamp, p, v, e = joint_state_fields(raw)
    assert (stamp, p, e) == (3_000_000_007, 1.0, -2.0) and math.isnan(v)
    big_endian = b'\x00\x00' + bytes(raw[2:])
    assert joint_state_fields(big_endian) is None      # left to the full decoder


@settings(max_examples=100, deadline=None)
@given(dims=st.lists(st.tuples(_text, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)),
                     max_size=3),
       offset=st.integers(0, 2**32 - 1), data=_doubles, cut=st.integers(0, 80),
       flip=st.integers(0, 79))
def test_multiarray_fields_are_the_decoders_or_none(dims, offset, data, cut, flip):
    types = jazzy_typestore().types
    layout = types['std_msgs/msg/MultiArrayLayout'](
        dim=[types['std_msgs/msg/MultiArrayDimension'](label=a, size=b, stride=c)
             for a, b, c in dims], data_offset=offset)
    msg = types[FLOAT64_MULTI_ARRAY](layout=layout, data=np.array(data, dtype=np.float64))
    raw = bytes(jazzy_typestore().serialize_cdr(msg, FLOAT64_MULTI_ARRAY))

    def decoded(b):
        try:
            m = deserialize_cdr(jazzy_typestore(), b, FLOAT64_MULTI_ARRAY, 'bag: /a')
        except (BagError, SerdeError):
            return None
        return (m.layout.dim[0].label if m.layout.dim else '', tuple(m.data))

    def same(fast, full):
        return fast is None or (full is not None and fast[0] == full[0]
                                and np.array_equal(fast[1], full[1], equal_nan=True))
    assert float64_multiarray_fields(raw) is not None and same(float64_multiarray_fields(raw),
                                                               decoded(raw))
    for bad in (raw[:cut], raw[:flip] + bytes([raw[flip] ^ 0x5A]) + raw[flip + 1:]
                if flip < len(raw) else raw, raw + bytes(MAX_TRAILING_BYTES + 1)):
        fast, full = float64_multiarray_fields(bad), decoded(bad)
        assert same(fast, full), (bad, fast, full)
        assert full is not None or fast is None


def test_multiarray_cdr_is_the_type_stores_bytes():
    for labels, values in ((['xd', 'lambda1_hat'], [1.5, -2.0]), ([], []), (['a'], [math.pi])):
        assert float64_multiarray_cdr(labels, values) == bytes(jazzy_typestore().serialize_cdr(
            float64_multiarray_msg(labels, values), FLOAT64_MULTI_ARRAY))
    with pytest.raises(BagError, match='comma-free'):
        float64_multiarray_cdr(['a,b'], [1.0])


@pytest.mark.parametrize('value', [0.0, -9.75, math.pi, math.inf])
def test_float64_value_is_the_decoders_or_none(value):
    raw = bytes(jazzy_typestore().serialize_cdr(float64_msg(value), FLOAT64))
    assert float64_value(raw) == deserialize_cdr(jazzy_typestore(), raw, FLOAT64, 'b').data
    assert float64_value(raw + bytes(MAX_TRAILING_BYTES)) == value
    for bad in (raw + bytes(MAX_TRAILING_BYTES + 1), raw[:11], b'\x00\x00' + raw[2:],
                b'\x01\x01' + raw[2:]):
        assert float64_value(bad) is None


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
