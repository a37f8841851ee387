"""Message types of the loading-test bags: the Jazzy type store, the interface's topics
and types, message builders, the bag's self-description and a tolerant CDR decoder.

Messages are ``rosbags`` objects (no rclpy). :func:`deserialize_cdr` decodes tolerating
up to 8 trailing bytes: ``rclpy.serialization.serialize_message`` pads a message that
ends in an empty float64 sequence (a JointState with empty effort) with 4 bytes of
garbage past the size rosbags' strict decoder accepts, so bytes from a tool that
serialized with rclpy would not read. (The wire bytes of a ``raw=True`` subscription,
which ``ros2 bag record`` stores, have the exact size, without that padding.) The
decoder calls the per-type ``deserialize_cdr_le`` / ``deserialize_cdr_be`` functions
of ``Typestore.get_msgdef``, which are not part of rosbags' documented API:
:data:`ROSBAGS_TESTED` is the range of rosbags releases this was tested with, pinned
in requirements.txt and setup.py.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from functools import cache
import json
import math
import struct
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from ptss_aftc import __version__
from ptss_aftc.errors import PtssError
from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT_STATES, AFTC_INTERNAL,
                                 AFTC_LOOP_RECORD, ELS_JOINT_STATES, MOTOR_VOLTAGE,
                                 TORQUE_REFERENCE)
from ptss_aftc.loading.scenarios import Scenario, Sine

ROSBAGS_TESTED = ('0.11.9', '0.12')
"""rosbags releases the bag modules were tested with: from the first (included) to the
second (excluded); the same range as requirements.txt and setup.py."""

JOINT_STATE = 'sensor_msgs/msg/JointState'
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
STRING = 'std_msgs/msg/String'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'

METADATA_TOPIC = 'loading_test/metadata'
DIAGNOSTICS_TOPIC = '/diagnostics'

TOPIC_TYPES: dict[str, str] = {
    ELS_JOINT_STATES: JOINT_STATE,
    ACTUATOR_COMMAND: FLOAT64,
    TORQUE_REFERENCE: FLOAT64,
    MOTOR_VOLTAGE: FLOAT64,
    ACTUATOR_JOINT_STATES: JOINT_STATE,
    AFTC_INTERNAL: FLOAT64_MULTI_ARRAY,
    AFTC_LOOP_RECORD: FLOAT64_MULTI_ARRAY,
    DIAGNOSTICS_TOPIC: DIAGNOSTIC_ARRAY,
    METADATA_TOPIC: STRING,
}
"""The loading-test interface: name (relative unless it starts with '/') → type."""

CUSTOM_DATA_PREFIX = 'ptss_aftc.'
"""Prefix of the bag's self-description keys in metadata.yaml ``custom_data``."""

MAX_TRAILING_BYTES = 8
"""Bytes past a message's end that :func:`deserialize_cdr` accepts (rclpy's padding)."""


class BagError(PtssError):
    """A bag that cannot be written or read as asked; the message is one line."""


@cache
def jazzy_typestore() -> Typestore:
    """The rosbags type store of the ROS 2 Jazzy message types."""
    return get_typestore(Stores.ROS2_JAZZY)


def absolute_topic(topic: str) -> str:
    """``topic`` with a leading '/' (the bag's names are absolute)."""
    return topic if topic.startswith('/') else f'/{topic}'


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (its type name if it has none)."""
    return ' '.join(str(exc).split()) or type(exc).__name__


def is_cdr(data: bytes | bytearray | memoryview) -> bool:
    """True if ``data`` starts with a plain CDR encapsulation header (big or little
    endian) and is long enough to hold one."""
    return len(data) >= 4 and bytes(data[:2]) in (b'\x00\x00', b'\x00\x01')


# --- builders -------------------------------------------------------------------

def _header(stamp_ns: int) -> object:
    types = jazzy_typestore().types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='')


def float64_msg(value: float) -> object:
    """A std_msgs/Float64 rosbags message holding ``value`` (SI unit of the topic)."""
    return jazzy_typestore().types[FLOAT64](data=float(value))


def joint_state_msg(stamp_ns: int, name: str, position: float | None = None,
                    velocity: float | None = None, effort: float | None = None) -> object:
    """A one-joint sensor_msgs/JointState rosbags message.

    ``stamp_ns`` is the sample time (ns); position (rad), velocity (rad/s) and effort
    (N·m) left as ``None`` become empty sequences, as a publisher that does not
    measure them sends.
    """
    def seq(v: float | None) -> np.ndarray:
        return np.array([] if v is None else [float(v)], dtype=np.float64)

    return jazzy_typestore().types[JOINT_STATE](
        header=_header(stamp_ns), name=[name], position=seq(position), velocity=seq(velocity),
        effort=seq(effort))


def _pad(out: bytearray, to: int) -> None:
    out += bytes(-(len(out) - 4) % to)          # aligned from the end of the CDR header


def joint_state_cdr(stamp_ns: int, name: str, position: float | None = None,
                    velocity: float | None = None, effort: float | None = None) -> bytes:
    """The CDR bytes of :func:`joint_state_msg` with these arguments, as the type store
    serializes it (little endian), packed directly: a bag writer's fast path for its
    samples (``BagRecorder.write_raw``)."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    text = name.encode()
    out = bytearray(b'\x00\x01\x00\x00')
    out += struct.pack('<iII', sec, nanosec, 1) + b'\x00'   # stamp, frame_id ''
    _pad(out, 4)
    out += struct.pack('<II', 1, len(text) + 1) + text + b'\x00'
    for value in (position, velocity, effort):
        _pad(out, 4)
        if value is None:
            out += struct.pack('<I', 0)
        else:
            out += struct.pack('<I', 1)
            _pad(out, 8)
            out += struct.pack('<d', float(value))
    return bytes(out)


def float64_cdr(value: float) -> bytes:
    """The CDR bytes of :func:`float64_msg` (little endian), packed directly."""
    return b'\x00\x01\x00\x00' + struct.pack('<d', float(value))


def _array_parts(labels: Iterable[str], values: Iterable[float]) -> tuple[str, np.ndarray]:
    labels, data = list(labels), np.asarray(list(values), dtype=np.float64)
    if any(',' in x for x in labels) or len(labels) != data.size:
        raise BagError(f'need one comma-free label per value, got {len(labels)} labels '
                       f'for {data.size} values')
    return ','.join(labels), data


def float64_multiarray_msg(labels: Iterable[str], values: Iterable[float]) -> object:
    """A std_msgs/Float64MultiArray with ``layout.dim[0].label`` = comma-joined labels.

    Raises:
        BagError: a label holds a comma, or the counts of labels and values differ.
    """
    label, data = _array_parts(labels, values)
    types = jazzy_typestore().types
    dim = types['std_msgs/msg/MultiArrayDimension'](label=label, size=data.size,
                                                    stride=data.size)
    layout = types['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
    return types[FLOAT64_MULTI_ARRAY](layout=layout, data=data)


def float64_multiarray_cdr(labels: Iterable[str], values: Iterable[float]) -> bytes:
    """The CDR bytes of :func:`float64_multiarray_msg` (little endian), packed directly.

    Raises:
        BagError: as :func:`float64_multiarray_msg`.
    """
    label, data = _array_parts(labels, values)
    text = label.encode()
    out = bytearray(b'\x00\x01\x00\x00')
    out += struct.pack('<II', 1, len(text) + 1) + text + b'\x00'   # one dimension
    _pad(out, 4)
    out += struct.pack('<IIII', data.size, data.size, 0, data.size)  # size, stride, offset
    if data.size:
        _pad(out, 8)
        out += data.astype('<f8').tobytes()
    return bytes(out)


def string_msg(text: str) -> object:
    """A std_msgs/String rosbags message."""
    return jazzy_typestore().types[STRING](data=text)


# --- self-description -------------------------------------------------------------

def describe_scenario(scenario: Scenario) -> dict[str, Any]:
    """The facts of a scenario a report needs, as plain data.

    ``period`` is the t_p of eF (s); ``frequency`` (Hz) is present when the test signal
    (the torque reference, or the actuator command if the reference follows it or is
    zero) is a single sine.
    """
    out: dict[str, Any] = {
        'name': scenario.name, 'description': scenario.description,
        'duration': scenario.duration, 'period': scenario.period,
        'fixed_shaft': scenario.fixed_shaft, 'gradient': scenario.gradient,
    }
    signal = scenario.reference if type(scenario.reference) is Sine else scenario.theta_d_signal
    if type(signal) is Sine:
        out['frequency'] = signal.frequency
    return out


def self_description(scenario: Scenario | Mapping[str, Any] | None,
                     parameters: Mapping[str, Any] | None) -> dict[str, Any]:
    """What a bag says about itself: package and version, the scenario
    (:func:`describe_scenario`) and the controller parameters.

    Raises:
        BagError: the scenario or parameters are not finite JSON data.
    """
    if isinstance(scenario, Scenario):
        scenario = describe_scenario(scenario)
    doc = {'package': 'ptss_aftc', 'package_version': __version__,
           'scenario': dict(scenario) if scenario is not None else None,
           'controller_parameters': dict(parameters) if parameters is not None else None}
    try:
        json.dumps(doc, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise BagError(f'scenario and parameters must be finite JSON data: {exc}') from None
    return doc


# --- decoding ---------------------------------------------------------------------

def deserialize_cdr(typestore: Typestore, raw: bytes | memoryview, msgtype: str,
                    where: str) -> Any:
    """Decode the CDR bytes of one ``msgtype`` message, tolerating up to
    :data:`MAX_TRAILING_BYTES` of trailing padding (module docstring). ``where`` names
    the message in errors (bag and topic).

    Raises:
        BagError: not CDR, bytes that do not decode as ``msgtype``, or more trailing
            bytes than rclpy's padding.
    """
    if not is_cdr(raw):
        raise BagError(f'{where}: a message is not CDR (bad encapsulation header)')
    msgdef = typestore.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        msg, pos = func(memoryview(raw)[4:], 0, msgdef.cls, typestore)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError) as exc:
        raise BagError(f'{where}: a message does not decode as {msgtype} '
                       f'({one_line(exc)})') from None
    if len(raw) - 4 - pos > MAX_TRAILING_BYTES:
        raise BagError(f'{where}: a message is {len(raw) - 4 - pos} bytes longer '
                       f'than a {msgtype}')
    return msg


# The two message types of every sample, decoded without building the message.
_U32 = struct.Struct('<I').unpack_from
_STAMP = struct.Struct('<iI').unpack_from
_F64 = struct.Struct('<d').unpack_from


def float64_value(raw: bytes | memoryview) -> float | None:
    """The ``data`` of little-endian CDR std_msgs/Float64 bytes that
    :func:`deserialize_cdr` accepts; None for other bytes (decode those with it)."""
    if 12 <= len(raw) <= 12 + MAX_TRAILING_BYTES and raw[0] == 0 and raw[1] == 1:
        return _F64(raw, 4)[0]
    return None


def _string(body: memoryview, pos: int) -> tuple[str, int]:
    """The CDR string at ``pos`` (a uint32 length with its NUL, the bytes, the NUL),
    checked and decoded as rosbags does, and the offset after it.

    Raises:
        ValueError: a length past the end or a missing NUL (UnicodeDecodeError: not UTF-8).
    """
    (n,) = _U32(body, pos)
    if n < 1 or pos + 4 + n > len(body) or body[pos + 3 + n] != 0:
        raise ValueError('not a CDR string')
    return bytes(body[pos + 4:pos + 3 + n]).decode(), pos + 4 + n


def _doubles_at(body: memoryview, pos: int) -> tuple[tuple[float, ...], int] | None:
    """The sequence<float64> whose count is at ``pos`` (checked as rosbags does), and
    the offset after it; None if it does not fit."""
    (count,) = _U32(body, pos)
    pos += 4
    if pos + 8 * count > len(body):
        return None
    if count:
        pos = (pos + 7) & -8
        if pos + 8 * count > len(body):
            return None
    return struct.unpack_from(f'<{count}d', body, pos), pos + 8 * count


def _body(raw: bytes | memoryview) -> memoryview | None:
    """The bytes after a little-endian CDR header, or None (big endian, not CDR)."""
    return memoryview(raw)[4:] if len(raw) >= 4 and raw[0] == 0 and raw[1] == 1 else None


def joint_state_fields(raw: bytes | memoryview) -> tuple[int, float, float, float] | None:
    """(header stamp in ns, position[0], velocity[0], effort[0]; NaN for an empty
    sequence) of little-endian CDR sensor_msgs/JointState bytes that
    :func:`deserialize_cdr` accepts, read at the offsets and with the checks of rosbags'
    decoder (string lengths, terminators and UTF-8, sequence counts, trailing bytes),
    without building the message; None for any other bytes (decode those with
    :func:`deserialize_cdr`, which says what is wrong).
    """
    body = _body(raw)
    if body is None:
        return None
    try:
        sec, nanosec = _STAMP(body, 0)
        pos = (_string(body, 8)[1] + 3) & -4                    # header.frame_id
        (count,) = _U32(body, pos)
        pos += 4
        if pos + 5 * count > len(body):
            return None
        for _ in range(count):                                  # the joint names
            pos = _string(body, (pos + 3) & -4)[1]
        pos = (pos + 3) & -4
        firsts = []
        for _ in range(3):                                      # position, velocity, effort
            seq = _doubles_at(body, pos)
            if seq is None:
                return None
            firsts.append(seq[0][0] if seq[0] else math.nan)
            pos = seq[1]
    except (struct.error, ValueError):                         # UnicodeDecodeError too
        return None
    if len(body) - pos > MAX_TRAILING_BYTES:
        return None
    return sec * 1_000_000_000 + nanosec, firsts[0], firsts[1], firsts[2]


def float64_multiarray_fields(raw: bytes | memoryview) -> tuple[str, tuple[float, ...]] | None:
    """(``layout.dim[0].label``, '' without dimensions; ``data``) of little-endian CDR
    std_msgs/Float64MultiArray bytes that :func:`deserialize_cdr` accepts, read as
    :func:`joint_state_fields` reads a JointState; None for any other bytes."""
    body = _body(raw)
    if body is None:
        return None
    try:
        (count,) = _U32(body, 0)                                # layout.dim
        pos, label = 4, ''
        if pos + count > len(body):
            return None
        for i in range(count):                                  # label, size, stride
            text, pos = _string(body, (pos + 3) & -4)
            label = text if i == 0 else label
            pos = ((pos + 3) & -4) + 8
            _U32(body, pos - 4)
        _U32(body, pos)                                         # layout.data_offset
        seq = _doubles_at(body, pos + 4)
    except (struct.error, ValueError):
        return None
    if seq is None or len(body) - seq[1] > MAX_TRAILING_BYTES:
        return None
    return label, seq[0]
