"""Messages of a fixed layout published as prepared CDR bytes, their trailing doubles
rewritten in place.

rclpy converts a Python message to C for every ``publish``, which at 2 kHz costs more
than the control law; a publisher also takes the serialized bytes. For a message
whose size never changes (std_msgs/Float64, a Float64MultiArray of fixed length)
:class:`PreparedDoubles` serializes it once and then only packs the new values
(little-endian doubles, the last ``n`` of the CDR buffer) before each publish.
"""
from __future__ import annotations

import struct
from typing import Any

from rclpy.serialization import serialize_message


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
