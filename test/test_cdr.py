"""Prepared CDR bytes: what goes out is the message with the new values, as rclpy would
serialize it."""
from __future__ import annotations

import math

from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from ptss_aftc.ros.cdr import PreparedDoubles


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
