"""Prepared CDR bytes: what goes out is the message with the new values, as rclpy would
serialize it."""
from __future__ import annotations

import math
import struct

from hypothesis import given, settings, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from ptss_aftc.ros.cdr import (CdrError, PreparedDoubles, PreparedJointState, PreparedTime,
                               header_stamp_ns, parse_float64, parse_float64_array,
                               parse_joint_state)


def test_a_float64_is_repacked_with_each_value():
    prepared = PreparedDoubles(Float64(), 1)
    for u in (0.0, -9.75, 10.0, math.pi):
        out = prepared.pack(u)
        assert out == serialize_message(Float64(data=u))
        assert deserialize_message(out, Float64).data == u


def test_an_array_keeps_its_layout_and_takes_the_new_doubles():
    msg = Float64MultiArray(data=[0.0] * 3)
    msg.layout.dim = [MultiArrayDimension(label='a,b,c', size=3, stride=3)]
    prepared = PreparedDoubles(msg, 3)
    out = deserialize_message(prepared.pack(1.5, -2.0, 7.25), Float64MultiArray)
    assert list(out.data) == [1.5, -2.0, 7.25] and out.layout.dim[0].label == 'a,b,c'
    assert list(deserialize_message(prepared.pack(0.0, 0.0, 1.0), Float64MultiArray).data) == \
        [0.0, 0.0, 1.0]


# Taken raw: the parsers against rclpy's own serialization -------------------------------

_names = st.lists(st.text(max_size=12).filter(lambda s: '\x00' not in s), max_size=4)
_doubles = st.lists(st.floats(allow_nan=False), max_size=5)


def _joint_state(sec, nanosec, frame, names, position, velocity, effort) -> JointState:
    msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nanosec, frame
    return msg


@settings(max_examples=300, deadline=None)
@given(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 999_999_999),
       st.text(max_size=9).filter(lambda s: '\x00' not in s), _names, _doubles, _doubles,
       _doubles)
def test_any_joint_state_parses_to_its_fields(sec, nanosec, frame, names, pos, vel, eff):
    # Arrays of unequal lengths too: the supervisor, not the parser, rejects those.
    cdr = serialize_message(_joint_state(sec, nanosec, frame, names, pos, vel, eff))
    stamp, n, p, v, e = parse_joint_state(cdr)
    assert stamp == sec * 1_000_000_000 + nanosec
    assert (n, list(p), list(v), list(e)) == (names, pos, vel, eff)


def test_the_header_stamp_alone_is_read_from_either_byte_order():
    cdr = serialize_message(_joint_state(-3, 999_999_999, 'f', ['a'], [1.0], [], []))
    assert header_stamp_ns(cdr) == -3 * 1_000_000_000 + 999_999_999
    assert header_stamp_ns(b'\x00\x00\x00\x00' + struct.pack('>iI', 7, 8)) == 7_000_000_008
    for bad in (cdr[:11], b'', b'\x07\x07' + cdr[2:]):
        with pytest.raises(CdrError):
            header_stamp_ns(bad)


def test_non_finite_values_come_through_for_the_supervisor_to_reject():
    cdr = serialize_message(_joint_state(1, 2, '', ['load_motor'], [math.inf], [math.nan],
                                         [-math.inf]))
    _, _, p, v, e = parse_joint_state(cdr)
    assert p[0] == math.inf and math.isnan(v[0]) and e[0] == -math.inf


def test_every_truncation_and_a_corrupt_length_raise_a_cdr_error():
    cdr = serialize_message(_joint_state(5, 6, 'base', ['load_motor', 'x'], [1.0, 2.0],
                                         [3.0, 4.0], [5.0, 6.0]))
    # 124 bytes of fields: 4 + 8 stamp + 'base' 9 + pad 3 + 4 + names 15 + pad 1 + 6 + pad 2
    # + 4 + pad 4 + 16 + 4 + pad 4 + 16 + 4 + pad 4 + 16 (the serializer may add more).
    assert parse_joint_state(cdr[:124])[1] == ['load_motor', 'x']
    for cut in range(124):
        with pytest.raises(CdrError):
            parse_joint_state(cdr[:cut])
    bad = bytearray(cdr)
    struct.pack_into('<I', bad, 24, 10 ** 6)  # the name count, far past the end
    with pytest.raises(CdrError, match='do not fit'):
        parse_joint_state(bytes(bad))
    bad = bytearray(cdr)
    bad[4 + 8 + 4 + 4] = 1  # frame_id 'base' loses its NUL
    with pytest.raises(CdrError):
        parse_joint_state(bytes(bad))
    with pytest.raises(CdrError, match='encapsulation'):
        parse_joint_state(b'\x07\x07' + cdr[2:])


def test_a_float64_parses_and_anything_else_is_refused():
    for u in (0.0, -3.5, math.inf):
        assert parse_float64(serialize_message(Float64(data=u))) == u
    big_endian = b'\x00\x00\x00\x00' + struct.pack('>d', 2.75)
    assert parse_float64(big_endian) == 2.75
    for bad in (b'', b'\x00\x01\x00\x00', serialize_message(Float64(data=1.0)) + b'\x00' * 8):
        with pytest.raises(CdrError):
            parse_float64(bad)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.text(max_size=9).filter(lambda s: '\x00' not in s),
                          st.integers(0, 2 ** 32 - 1), st.integers(0, 2 ** 32 - 1)), max_size=3),
       st.integers(0, 2 ** 32 - 1), _doubles)
def test_any_float64_array_parses_to_its_data(dims, offset, data):
    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=lab, size=n, stride=k) for lab, n, k in dims]
    msg.layout.data_offset = offset
    assert list(parse_float64_array(serialize_message(msg))) == data


def test_a_truncated_or_corrupt_float64_array_raises_a_cdr_error():
    msg = Float64MultiArray(data=[1.0, -2.0])
    msg.layout.dim = [MultiArrayDimension(label='x1,u', size=2, stride=2)]
    cdr = serialize_message(msg)
    # 4 + dims 4 + label 4 + 5 + pad 3 + 8 + offset 4 + count 4 + 16 = 52 bytes of fields
    assert parse_float64_array(cdr[:52]) == (1.0, -2.0)
    for cut in range(52):
        with pytest.raises(CdrError):
            parse_float64_array(cdr[:cut])
    bad = bytearray(cdr)
    bad[4 + 4 + 4 + 4] = 1  # the label loses its NUL
    with pytest.raises(CdrError):
        parse_float64_array(bytes(bad))
    bad = bytearray(cdr)
    struct.pack_into('<I', bad, 4, 10 ** 6)  # the dimension count, far past the end
    with pytest.raises(CdrError, match='do not fit'):
        parse_float64_array(bytes(bad))


def test_a_prepared_joint_state_is_what_rclpy_serializes():
    prepared = PreparedJointState('load_motor')
    for ns, q, w, tl in ((0, 0.0, 0.0, 0.0), (1_500_000_001, -0.25, 3.0, 297.5),
                         (2 ** 31 * 10 ** 9 - 1, 1e-300, -1e300, math.inf)):
        out = prepared.pack(ns, q, w, tl)
        msg = _joint_state(ns // 10 ** 9, ns % 10 ** 9, '', ['load_motor'], [q], [w], [tl])
        # The same fields (the serializer's trailing bytes are not initialized).
        assert deserialize_message(out, JointState) == msg
        assert parse_joint_state(out) == (ns, ['load_motor'], (q,), (w,), (tl,))


def test_a_prepared_clock_is_what_rclpy_serializes():
    prepared = PreparedTime(Clock())
    for ns in (0, 999_999_999, 12_345_678_901_234):
        expected = Clock()
        expected.clock.sec, expected.clock.nanosec = ns // 10 ** 9, ns % 10 ** 9
        assert deserialize_message(prepared.pack(ns), Clock) == expected
    with pytest.raises(CdrError):
        PreparedTime(Float64MultiArray())
