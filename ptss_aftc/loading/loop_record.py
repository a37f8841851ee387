"""The loop's record of itself: one row per control tick, published in blocks on
``aftc/loop_record`` (std_msgs/Float64MultiArray). No rclpy.

A real-time loading test cannot have a third Python process take the loop's 2 kHz
topics whole beside two 2 kHz nodes on a small machine. So the controller node keeps,
per tick, the row the analysis needs in a preallocated message (:class:`BlockPacker`)
and publishes it every :data:`BLOCK_TICKS` ticks; the recorder then takes one message
per block.

Layout of a block (``layout.dim[0].label`` = :data:`LABEL`; ``data``, float64):

- a header of :data:`HEADER` values: layout version (:data:`VERSION`), block sequence
  number (0, 1, ... from the node's start: a lost block leaves a hole), rows, columns
  per row, and the block's base time (the first row's tick) as whole seconds and
  nanoseconds;
- then ``rows`` rows of :data:`COLUMNS`, row-major:

  ``tick`` the tick's sequence number (1, 2, ... from the node's start; a lost block
  leaves a hole here too); ``t_tick``, ``t_sample`` the tick's node-clock time and the
  header stamp of the sample it held, in ns after the base time (``t_sample`` NaN with
  no sample); ``torque`` Tl (N·m), ``theta_m`` θm (rad), ``omega_m`` ωm (rad/s) of that
  sample (NaN with none); ``theta_d`` θd (rad) and ``xd`` (N·m) the set-points of the
  tick; ``u`` the voltage published (V); ``fresh`` 1 when the sample is newer than the
  previous row's, else 0; ``received`` the els/joint_states messages the node had
  received by then (a cumulative count, so a sample that arrived and was overwritten
  before a tick still counts as delivered).

Times as ns offsets from the base stay exact integers in float64 for 104 days.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math
import struct

import numpy as np

from ptss_aftc.errors import PtssError

__all__ = ['LABEL', 'VERSION', 'HEADER', 'COLUMNS', 'BLOCK_TICKS', 'LoopRecordError',
           'BlockPacker', 'LoopRecord', 'unpack_blocks', 'block_cdr']

LABEL = 'ptss_aftc/loop_record'
"""``layout.dim[0].label`` of a block: tells it from any other Float64MultiArray."""
VERSION = 1
HEADER = 6
"""Values before the rows: version, block, rows, columns, base seconds, base nanoseconds."""
COLUMNS = ('tick', 't_tick', 't_sample', 'torque', 'theta_m', 'omega_m', 'theta_d', 'xd',
           'u', 'fresh', 'received')
BLOCK_TICKS = 40
"""Ticks per block: 50 blocks/s at 2 kHz, each ~3.5 kB; a lost block costs 20 ms of
record, well under a loading test's period."""
_NAN = math.nan


class LoopRecordError(PtssError, ValueError):
    """Bytes or values that are no loop-record block of this layout; one line."""


def block_cdr(values: Sequence[float] | np.ndarray) -> bytes:
    """The little-endian CDR bytes of a Float64MultiArray with one dimension labelled
    :data:`LABEL` (size = stride = the count) and ``values`` as its data."""
    data = np.asarray(values, dtype='<f8')
    text = LABEL.encode()
    out = bytearray(b'\x00\x01\x00\x00')
    out += struct.pack('<II', 1, len(text) + 1) + text + b'\x00'
    out += bytes(-(len(out) - 4) % 4)        # aligned from the end of the CDR header
    out += struct.pack('<IIII', data.size, data.size, 0, data.size)
    out += bytes(-(len(out) - 4) % 8)
    return bytes(out + data.tobytes())


class BlockPacker:
    """Rows packed into one preallocated block message; :meth:`add` returns the block's
    CDR bytes when it is full (every ``rows`` calls), else None.

    The tick only writes its row into the bytes (no list grows, no message is built).

    Raises (at construction):
        LoopRecordError: ``rows`` < 1.
    """

    def __init__(self, rows: int = BLOCK_TICKS) -> None:
        if rows < 1:
            raise LoopRecordError(f'a block needs at least one row, got {rows}')
        self.rows = rows
        self.blocks = 0  # sequence number of the block being filled
        size = HEADER + rows * len(COLUMNS)
        self._cdr = bytearray(block_cdr(np.zeros(size)))
        self._at = len(self._cdr) - 8 * size
        self._row = struct.Struct(f'<{len(COLUMNS)}d').pack_into
        self._head = struct.Struct(f'<{HEADER}d').pack_into
        self._stride = 8 * len(COLUMNS)
        self._k = 0
        self._base = 0
        self._last_stamp: int | None = None

    def add(self, tick: int, tick_ns: int, sample: tuple[int, float, float, float] | None,
            theta_d: float, xd: float, u: float, received: int) -> bytes | None:
        """One tick's row: ``sample`` is (stamp ns, Tl, θm, ωm) or None."""
        k = self._k
        if k == 0:
            self._base = tick_ns
        base = self._base
        if sample is None:
            self._row(self._cdr, self._at + 8 * HEADER + k * self._stride, tick,
                      tick_ns - base, _NAN, _NAN, _NAN, _NAN, theta_d, xd, u, 0.0, received)
        else:
            stamp = sample[0]
            fresh = 1.0 if stamp != self._last_stamp else 0.0
            self._last_stamp = stamp
            self._row(self._cdr, self._at + 8 * HEADER + k * self._stride, tick,
                      tick_ns - base, stamp - base, sample[1], sample[2], sample[3], theta_d,
                      xd, u, fresh, received)
        self._k = k + 1
        if self._k < self.rows:
            return None
        self._head(self._cdr, self._at, VERSION, self.blocks, self.rows, len(COLUMNS),
                   base // 1_000_000_000, base % 1_000_000_000)
        self._k = 0
        self.blocks += 1
        return bytes(self._cdr)


@dataclass(frozen=True)
class LoopRecord:
    """Blocks unpacked into per-tick arrays, in tick order, without duplicates.

    ``blocks``: the block sequence numbers received (sorted); ``tick`` (int64) the tick
    numbers; ``tick_ns``, ``stamp_ns`` (int64, node clock; ``stamp_ns`` is -1 where
    ``has_sample`` is False); the other columns (float64; ``fresh`` bool,
    ``received`` int64) as in the module's layout.
    """

    blocks: np.ndarray
    rows_per_block: int
    tick: np.ndarray
    tick_ns: np.ndarray
    stamp_ns: np.ndarray
    has_sample: np.ndarray
    torque: np.ndarray
    theta_m: np.ndarray
    omega_m: np.ndarray
    theta_d: np.ndarray
    xd: np.ndarray
    u: np.ndarray
    fresh: np.ndarray
    received: np.ndarray

    def __len__(self) -> int:
        return int(self.tick.size)

    def missing_blocks(self) -> int:
        """Block sequence numbers absent between the first and the last received."""
        if self.blocks.size == 0:
            return 0
        return int(self.blocks[-1] - self.blocks[0] + 1 - self.blocks.size)

    def samples(self) -> np.ndarray:
        """Indices of the rows that first held each sample (fresh, with a sample), in
        stamp order: one per distinct sample the controller used."""
        idx = np.flatnonzero(self.fresh & self.has_sample)
        if idx.size == 0:
            return idx
        _, first = np.unique(self.stamp_ns[idx], return_index=True)
        return idx[first]


def unpack_blocks(blocks: Iterable[Sequence[float] | np.ndarray]) -> LoopRecord:
    """The record of the blocks' ``data`` (one sequence of floats each, any order).

    Raises:
        LoopRecordError: a block of another version or shape, or blocks of different
            row counts.
    """
    heads, bodies = [], []
    for i, values in enumerate(blocks):
        data = np.asarray(values, dtype=np.float64)
        if data.ndim != 1 or data.size < HEADER:
            raise LoopRecordError(f'block {i}: {data.size} values, fewer than its '
                                  f'{HEADER}-value header')
        version, seq, rows, cols = data[:4]
        if version != VERSION or cols != len(COLUMNS) or rows < 1 or rows != int(rows) \
                or data.size != HEADER + int(rows) * len(COLUMNS):
            raise LoopRecordError(
                f'block {i}: layout version {version:g}, {rows:g} rows of {cols:g} columns '
                f'in {data.size} values; expected version {VERSION}, {len(COLUMNS)} '
                f'columns, {HEADER} + rows * {len(COLUMNS)} values')
        heads.append((int(seq), int(rows), int(data[4]) * 1_000_000_000 + int(data[5])))
        bodies.append(data[HEADER:].reshape(int(rows), len(COLUMNS)))
    counts = {h[1] for h in heads}
    if len(counts) > 1:
        raise LoopRecordError(f'blocks of different row counts: {sorted(counts)}')
    rows = counts.pop() if counts else 0
    order = sorted(range(len(heads)), key=lambda j: heads[j][0])
    seqs, kept = [], []
    for j in order:
        if not seqs or heads[j][0] != seqs[-1]:  # a block recorded twice: once
            seqs.append(heads[j][0])
            kept.append(j)
    table = (np.concatenate([bodies[j] for j in kept]) if kept
             else np.zeros((0, len(COLUMNS))))
    base = np.repeat(np.array([heads[j][2] for j in kept], dtype=np.int64), rows)
    col = {name: table[:, c] for c, name in enumerate(COLUMNS)}
    has = np.isfinite(col['t_sample'])
    stamp = np.where(has, base + np.nan_to_num(col['t_sample']).astype(np.int64), -1)
    return LoopRecord(np.asarray(seqs, dtype=np.int64), rows, col['tick'].astype(np.int64),
                      base + col['t_tick'].astype(np.int64), stamp, has, col['torque'],
                      col['theta_m'], col['omega_m'], col['theta_d'], col['xd'], col['u'],
                      col['fresh'] > 0.5, col['received'].astype(np.int64))
