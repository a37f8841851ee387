"""The loop's record of itself in blocks (ptss_aftc.loading.loop_record): what goes in
comes out, the bytes are a Float64MultiArray any CDR reader decodes, and holes show."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ptss_aftc.loading.bag_messages import (FLOAT64_MULTI_ARRAY, deserialize_cdr,
                                            float64_multiarray_fields, jazzy_typestore)
from ptss_aftc.loading.loop_record import (COLUMNS, HEADER, LABEL, VERSION, BlockPacker,
                                           LoopRecordError, unpack_blocks)

T0 = 1_700_000_000_123_456_789  # ns, an epoch time with nanoseconds
PERIOD = 500_000


def _loop(packer: BlockPacker, ticks: int, first_sample: int = 3,
          repeat: frozenset[int] = frozenset()) -> list[bytes]:
    """Ticks 1..ticks at 2 kHz; no sample before tick ``first_sample``, then sample k
    (stamp 0.1 ms before its tick), the previous sample again on the ticks in
    ``repeat``."""
    out, sample, received = [], None, 0
    for k in range(1, ticks + 1):
        now = T0 + k * PERIOD
        if k >= first_sample and k not in repeat:
            received += 1
            sample = (now - 100_000, 0.5 * k, 1e-3 * k, -2e-3 * k)
        block = packer.add(k, now, sample, 0.01 * k, -0.25 * k, 0.001 * k, received)
        if block is not None:
            out.append(block)
    return out


def _data(block: bytes) -> tuple[float, ...]:
    label, data = float64_multiarray_fields(block)
    assert label == LABEL
    return data


def test_rows_come_back_as_they_went_in():
    blocks = _loop(BlockPacker(rows=4), 12, repeat=frozenset({7}))
    rec = unpack_blocks(_data(b) for b in blocks)
    k = np.arange(1, 13)
    assert rec.blocks.tolist() == [0, 1, 2] and rec.rows_per_block == 4
    assert rec.tick.tolist() == k.tolist()
    assert rec.tick_ns.tolist() == (T0 + k * PERIOD).tolist()
    assert rec.has_sample.tolist() == [False, False] + [True] * 10
    # Tick 7 held sample 6 again: same stamp and values, not fresh.
    held = np.where(k == 7, 6, k)
    assert rec.stamp_ns[2:].tolist() == (T0 + held * PERIOD - 100_000)[2:].tolist()
    assert rec.stamp_ns[:2].tolist() == [-1, -1]
    np.testing.assert_array_equal(rec.torque[2:], 0.5 * held[2:])
    assert math.isnan(rec.torque[0]) and math.isnan(rec.omega_m[1])
    np.testing.assert_array_equal(rec.omega_m[2:], -2e-3 * held[2:])
    np.testing.assert_array_equal(rec.xd, -0.25 * k)
    np.testing.assert_array_equal(rec.u, 0.001 * k)
    assert rec.fresh.tolist() == [False, False] + [True] * 4 + [False] + [True] * 5
    assert rec.received.tolist() == [0, 0, 1, 2, 3, 4, 4, 5, 6, 7, 8, 9]
    assert rec.stamp_ns[rec.samples()].tolist() == sorted(set(rec.stamp_ns[2:].tolist()))


def test_a_block_is_a_float64_multiarray_of_the_documented_layout():
    block = _loop(BlockPacker(rows=3), 3)[0]
    msg = deserialize_cdr(jazzy_typestore(), block, FLOAT64_MULTI_ARRAY, 'block')
    assert [d.label for d in msg.layout.dim] == [LABEL]
    data = np.asarray(msg.data)
    assert data.size == msg.layout.dim[0].size == HEADER + 3 * len(COLUMNS)
    base = T0 + PERIOD
    assert data[:HEADER].tolist() == [VERSION, 0, 3, len(COLUMNS), base // 10 ** 9,
                                      base % 10 ** 9]
    row3 = dict(zip(COLUMNS, data[HEADER + 2 * len(COLUMNS):], strict=True))
    assert row3 == {'tick': 3, 't_tick': 2 * PERIOD, 't_sample': 2 * PERIOD - 100_000,
                    'torque': 1.5, 'theta_m': 3e-3, 'omega_m': -6e-3, 'theta_d': 0.03,
                    'xd': -0.75, 'u': 0.003, 'fresh': 1.0, 'received': 1.0}


def test_a_lost_block_leaves_a_hole_and_a_repeated_or_late_one_does_not():
    blocks = [_data(b) for b in _loop(BlockPacker(rows=5), 30)]
    assert unpack_blocks(blocks).missing_blocks() == 0
    late = [blocks[1], blocks[0], *blocks[2:], blocks[3]]
    rec = unpack_blocks(late)
    assert rec.missing_blocks() == 0 and rec.tick.tolist() == list(range(1, 31))
    lost = unpack_blocks(blocks[:2] + blocks[4:])
    assert lost.missing_blocks() == 2
    assert np.diff(lost.tick).max() == 11


def test_other_layouts_are_refused_with_the_reason():
    good = list(_data(_loop(BlockPacker(rows=2), 2)[0]))
    with pytest.raises(LoopRecordError, match='layout version 2'):
        unpack_blocks([[2.0, *good[1:]]])
    with pytest.raises(LoopRecordError, match='in 27 values'):
        unpack_blocks([good[:-1]])
    with pytest.raises(LoopRecordError, match='fewer than'):
        unpack_blocks([good[:3]])
    other = list(_data(_loop(BlockPacker(rows=3), 3)[0]))
    with pytest.raises(LoopRecordError, match='different row counts'):
        unpack_blocks([good, other])
    with pytest.raises(LoopRecordError, match='at least one row'):
        BlockPacker(rows=0)
    assert len(unpack_blocks([])) == 0
