"""The hot path's messages as CDR bytes: prepared for publishing, parsed when taken raw.

rclpy converts every message between C and Python, on ``publish`` and on take, which
at 2 kHz costs more than the control law: publishing a one-joint JointState object
costs several times what publishing its bytes does, and taking one several times what
parsing its bytes does. Publishers also take serialized bytes, and a subscription
created with ``raw=True`` hands its callback the bytes.

* :class:`PreparedDoubles`: a message whose size never changes (std_msgs/Float64, a
  Float64MultiArray of fixed length) serialized once; only its last ``n`` doubles are
  packed before each publish.
* :class:`PreparedJointState`: a one-joint sensor_msgs/JointState (the simulator's
  samples), stamp and position, velocity and effort packed in place.
* :class:`PreparedTime`: a message that is one builtin_interfaces/Time (rosgraph_msgs/Clock).
* :func:`parse_joint_state`, :func:`parse_float64`, :func:`parse_float64_array`: the fields
  of raw JointState, Float64 and Float64MultiArray bytes; :class:`CdrError` for bytes that
  are not one.

The layout is plain CDR (XCDR1) as Fast DDS and Cyclone write it for these types: a
4-byte encapsulation header (byte 1: 1 little-endian, 0 big-endian), then the fields,
each aligned to its size counted from the end of the header.
"""
from __future__ import annotations

import struct
from typing import Any

from rclpy.serialization import serialize_message

from ptss_aftc.errors import PtssError

_BODY = 4  # the encapsulation header


class CdrError(PtssError, ValueError):
    """Bytes that are not a message of the expected type."""


class PreparedDoubles:
    """``msg`` serialized once; :meth:`pack` the values of its last ``n`` doubles."""

    def __init__(self, msg: Any, n: int) -> None:
        self._cdr = bytearray(serialize_message(msg))
        self._at = len(self._cdr) - 8 * n
        self._pack = struct.Struct(f'<{n}d').pack_into

    def pack(self, *values: float) -> bytes:
        """The message's CDR bytes with ``values`` as its last doubles."""
        self._pack(self._cdr, self._at, *values)
        return bytes(self._cdr)


class PreparedTime:
    """A message that is one builtin_interfaces/Time, e.g. ``Clock()``: :meth:`pack`
    the time in ns."""

    def __init__(self, msg: Any) -> None:
        self._cdr = bytearray(serialize_message(msg))
        if len(self._cdr) != _BODY + 8:
            raise CdrError(f'{type(msg).__name__} is not a single builtin_interfaces/Time')
        self._pack = struct.Struct('<iI').pack_into

    def pack(self, ns: int) -> bytes:
        self._pack(self._cdr, _BODY, ns // 1_000_000_000, ns % 1_000_000_000)
        return bytes(self._cdr)


class PreparedJointState:
    """A sensor_msgs/JointState of the one joint ``name`` (and ``frame_id``): :meth:`pack`
    its stamp, position, velocity and effort into the bytes serialized once.

    The offsets are found by serializing the message with marker values, so they are
    rclpy's own layout, not one written out here.
    """

    _MARKERS = (1.25e-301, 2.5e-301, 5.0e-301)

    def __init__(self, name: str, frame_id: str = '') -> None:
        from sensor_msgs.msg import JointState  # only the nodes that publish it need it

        msg = JointState(name=[name], position=[self._MARKERS[0]],
                         velocity=[self._MARKERS[1]], effort=[self._MARKERS[2]])
        msg.header.frame_id = frame_id
        self._cdr = bytearray(serialize_message(msg))
        self._at = []
        for marker in self._MARKERS:
            raw = struct.pack('<d', marker)
            at = self._cdr.find(raw)
            if at < 0 or self._cdr.find(raw, at + 1) >= 0:
                raise CdrError('JointState layout: a marker value is not found exactly once')
            self._at.append(at)
        self._stamp = struct.Struct('<iI').pack_into
        self._double = struct.Struct('<d').pack_into

    def pack(self, stamp_ns: int, position: float, velocity: float, effort: float) -> bytes:
        cdr, put = self._cdr, self._double
        self._stamp(cdr, _BODY, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
        put(cdr, self._at[0], position)
        put(cdr, self._at[1], velocity)
        put(cdr, self._at[2], effort)
        return bytes(cdr)


def _endian(buf: bytes) -> str:
    if len(buf) < _BODY or buf[0] != 0 or buf[1] not in (0, 1):
        raise CdrError(f'not plain CDR: encapsulation header {bytes(buf[:4]).hex() or "absent"}')
    return '<' if buf[1] == 1 else '>'


def parse_float64(buf: bytes) -> float:
    """The ``data`` of std_msgs/Float64 bytes.

    Raises:
        CdrError: not 12 bytes of plain CDR.
    """
    end = _endian(buf)
    if len(buf) != _BODY + 8:
        raise CdrError(f'a Float64 is {_BODY + 8} bytes, got {len(buf)}')
    return struct.unpack_from(end + 'd', buf, _BODY)[0]


def header_stamp_ns(buf: bytes) -> int:
    """The header stamp (ns) of message bytes that begin with a std_msgs/Header
    (sensor_msgs/JointState), without parsing the rest.

    Raises:
        CdrError: not plain CDR, or too short for a stamp.
    """
    end = _endian(buf)
    if len(buf) < _BODY + 8:
        raise CdrError(f'{len(buf)} bytes are too short for a header stamp')
    sec, nanosec = struct.unpack_from(end + 'iI', buf, _BODY)
    return sec * 1_000_000_000 + nanosec


def _doubles(buf: bytes, at: int, end: str) -> tuple[tuple[float, ...], int]:
    """The sequence<double> at ``at`` (its uint32 count 4-aligned, the doubles 8-aligned,
    from the end of the encapsulation header), and the offset after it.

    Raises:
        CdrError: the doubles run past the end. struct.error: the count does.
    """
    at += -(at - _BODY) % 4
    (count,) = struct.unpack_from(end + 'I', buf, at)
    at += 4
    if count:
        at += -(at - _BODY) % 8
    if at + 8 * count > len(buf):
        raise CdrError(f'{count} doubles do not fit in {len(buf)} bytes')
    return struct.unpack_from(f'{end}{count}d', buf, at), at + 8 * count


def parse_joint_state(buf: bytes) -> tuple[int, list[str], tuple[float, ...],
                                            tuple[float, ...], tuple[float, ...]]:
    """(header stamp in ns, name, position, velocity, effort) of sensor_msgs/JointState
    bytes.

    Raises:
        CdrError: truncated or inconsistent bytes (a length past the end, a string
            without its terminating NUL or not UTF-8).
    """
    end = _endian(buf)
    u32 = struct.Struct(end + 'I').unpack_from
    size = len(buf)
    try:
        sec, nanosec = struct.unpack_from(end + 'iI', buf, _BODY)
        at = _BODY + 8
        (n,) = u32(buf, at)                           # header.frame_id (length with NUL)
        if n < 1 or at + 4 + n > size or buf[at + 3 + n] != 0:
            raise CdrError('the frame_id runs past the end or lacks its NUL')
        at += 4 + n
        at += -(at - _BODY) % 4
        (count,) = u32(buf, at)
        at += 4
        if count > (size - at) // 5:                  # each name: length + at least a NUL
            raise CdrError(f'{count} joint names do not fit in {size} bytes')
        names = []
        for _ in range(count):
            at += -(at - _BODY) % 4
            (n,) = u32(buf, at)
            if n < 1 or at + 4 + n > size or buf[at + 3 + n] != 0:
                raise CdrError('a joint name runs past the end or lacks its NUL')
            names.append(bytes(buf[at + 4:at + 3 + n]).decode('utf-8'))
            at += 4 + n
        arrays = []
        for _ in range(3):                            # position, velocity, effort
            values, at = _doubles(buf, at, end)
            arrays.append(values)
    except struct.error as exc:
        raise CdrError(f'JointState bytes end early ({size} bytes): {exc}') from None
    except UnicodeDecodeError as exc:
        raise CdrError(f'a joint name is not UTF-8: {exc}') from None
    # Bytes after the last field are ignored, as DDS readers do: rclpy's serializer
    # itself leaves up to 8 of them (Fast DDS rounds the buffer up).
    return sec * 1_000_000_000 + nanosec, names, arrays[0], arrays[1], arrays[2]


def parse_float64_array(buf: bytes) -> tuple[float, ...]:
    """The ``data`` of std_msgs/Float64MultiArray bytes (the layout is skipped).

    Raises:
        CdrError: truncated or inconsistent bytes (a length past the end, a label
            without its terminating NUL).
    """
    end = _endian(buf)
    u32 = struct.Struct(end + 'I').unpack_from
    size = len(buf)
    try:
        (count,) = u32(buf, _BODY)                    # layout.dim
        at = _BODY + 4
        if count > (size - at) // 13:                 # each: label length, NUL, size, stride
            raise CdrError(f'{count} dimensions do not fit in {size} bytes')
        for _ in range(count):
            (n,) = u32(buf, at)
            if n < 1 or at + 4 + n > size or buf[at + 3 + n] != 0:
                raise CdrError('a dimension label runs past the end or lacks its NUL')
            at += 4 + n
            at += -(at - _BODY) % 4 + 8               # size, stride
        return _doubles(buf, at + 4, end)[0]          # after layout.data_offset
    except struct.error as exc:
        raise CdrError(f'Float64MultiArray bytes end early ({size} bytes): {exc}') from None
