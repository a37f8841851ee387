"""The checks loading_test makes of its record before closing the bag (ROS-free)."""
from __future__ import annotations

import numpy as np

from ptss_aftc.loading.bag_messages import float64_multiarray_fields
from ptss_aftc.loading.loop_record import BlockPacker, unpack_blocks
from ptss_aftc.loading.record_checks import (MIN_WINDOW_COVERAGE, block_problems, rate_warnings,
                                             window_problem)

T0 = 1_700_000_000_000_000_000
RATE = 2000.0


def _stamps(start: float, end: float) -> np.ndarray:
    """Stamps (ns) of samples at 2 kHz from ``start`` to ``end`` s after T0."""
    return T0 + np.arange(int(round(start * RATE)), int(round(end * RATE)) + 1) * 500_000


def test_a_filled_window_has_no_problem_and_one_that_is_not_is_named():
    window = (T0, T0 + 10 ** 9)
    assert window_problem(_stamps(-0.2, 1.3), *window, RATE, 0.25) is None
    # The 0.24 s a starved recorder kept of a 1 s window (CI, 2026-12-17).
    problem = window_problem(_stamps(0.76, 1.3), *window, RATE, 0.25)
    assert problem is not None
    assert '481 els/joint_states samples' in problem and '(24 %)' in problem
    assert 'spanning 0.24 s (the metrics need 0.5 s)' in problem
    assert 'no metrics' in window_problem([], *window, RATE, 0.25)


def test_the_window_needs_both_the_samples_and_the_span_of_two_periods():
    window = (T0, T0 + 10 ** 9)
    # Enough samples but bunched into less than two periods of eF...
    assert window_problem(_stamps(0.6, 1.0), *window, 1000.0, 0.25) is not None
    # ...and the full span with too few samples: every fifth of them.
    sparse = _stamps(0.0, 1.0)[::5]
    assert sparse.size < MIN_WINDOW_COVERAGE * RATE
    assert 'spanning 1 s' in window_problem(sparse, *window, RATE, 0.25)
    assert window_problem(_stamps(0.0, 1.0)[::2], *window, RATE, 0.25) is None


def test_rate_warnings_name_a_starved_driver_and_a_starved_loop():
    assert rate_warnings(1.0, RATE, 2400, 2400, 10 ** 9, 0.2) == []
    driver, loop = rate_warnings(1.0, RATE, 1000, 1000, 10 ** 9, 0.2)
    assert '1000 set-points published of 2400' in driver and '(42 %)' in driver
    assert '1000 els/joint_states samples recorded of about 2400' in loop
    # A test that never started (no window) warns about its driver only.
    assert len(rate_warnings(1.0, RATE, 0, 0, 0, 0.2)) == 1


def _loop(stamps: np.ndarray, voltages: np.ndarray | None = None) -> list[str]:
    """loop_problems of samples ``stamps`` (received 0.1 ms after their stamp) and
    voltages received 0.2 ms after each sample (or at ``voltages``), window 1 s."""
    from ptss_aftc.loading.record_checks import loop_problems
    volts = stamps + 200_000 if voltages is None else voltages
    return loop_problems(stamps, stamps + 100_000, volts, T0, T0 + 10 ** 9, RATE)


def test_a_held_loop_and_half_a_percent_missing_are_valid():
    full = _stamps(-0.1, 1.1)
    assert _loop(full) == []
    # 0.5 % of the window's samples and voltages missing, spread out: valid.
    inside = (full >= T0) & (full <= T0 + 10 ** 9)
    drop = np.flatnonzero(inside)[::200]
    kept = np.delete(full, drop)
    assert 0.004 < drop.size / inside.sum() < 0.006
    assert _loop(kept) == []


def test_two_percent_missing_samples_or_voltages_is_invalid():
    from ptss_aftc.loading.record_checks import MAX_MISSING
    full = _stamps(-0.1, 1.1)
    kept = np.delete(full, np.arange(0, full.size, 50))  # 2 % spread out, no long gap
    (problem,) = _loop(kept, full + 200_000)
    assert 'els/joint_states samples' in problem and '% missing > 1 %' in problem
    assert MAX_MISSING == 0.01
    # The samples all there, 2 % of the voltages missing.
    volts = np.delete(full + 200_000, np.arange(0, full.size, 50))
    (problem,) = _loop(full, volts)
    assert 'els/motor_voltage messages' in problem and '2.0 % missing' in problem


def test_a_gap_of_eleven_periods_is_invalid_and_one_of_ten_is_not():
    full = _stamps(-0.1, 1.1)
    i = int(np.searchsorted(full, T0 + 500_000_000))
    ten = np.delete(full, np.arange(i, i + 9))      # 10 periods between two samples
    eleven = np.delete(full, np.arange(i, i + 10))  # 11 periods
    assert _loop(ten, full + 200_000) == []
    problems = _loop(eleven, full + 200_000)
    assert len(problems) == 1 and '1 gap(s) in the els/joint_states samples' in problems[0]
    assert 'the longest 5.5 ms' in problems[0]
    # The same gap in the voltages alone (by receive time at the recorder).
    problems = _loop(full, eleven + 200_000)
    assert len(problems) == 1 and 'els/motor_voltage messages (by receive time' in problems[0]
    # In lockstep wall time says nothing of the loop: voltages judged by count only.
    from ptss_aftc.loading.record_checks import loop_problems
    assert loop_problems(full, full + 100_000, eleven + 200_000, T0, T0 + 10 ** 9, RATE,
                         voltage_gaps=False) == []


def test_a_stall_of_the_recorder_alone_is_not_a_loop_gap_but_its_lost_voltages_count():
    from ptss_aftc.loading.record_checks import loop_problems
    full = _stamps(-0.1, 1.1)
    # The recorder stops receiving for 50 ms (100 periods): every topic's messages then
    # arrive together at its end (reliable QoS), while their stamps show the loop ran on.
    received = full + 200_000
    stall = (received > T0 + 500_000_000) & (received < T0 + 550_000_000)
    received = np.where(stall, T0 + 550_000_000, received)
    volts = received + 100_000
    assert loop_problems(full, received, volts, T0, T0 + 10 ** 9, RATE) == []
    # The same recorder stall, and the loop lost its voltages meanwhile: the count says so.
    lost = volts[~stall]
    (problem,) = loop_problems(full, received, lost, T0, T0 + 10 ** 9, RATE)
    assert 'els/motor_voltage messages' in problem and '% missing' in problem


def test_a_loop_that_stopped_before_the_window_ended_is_invalid():
    problems = _loop(_stamps(-0.1, 0.9))
    assert any('gap(s) in the els/joint_states' in p and '100 ms' in p for p in problems)
    assert any('% missing' in p for p in problems)
    assert 'no els/joint_states sample' in _loop(_stamps(1.2, 1.5))[0]


def _loop_blocks(seconds: float = 2.0, stall: tuple[float, float] | None = None,
                 skip_every: int = 0, stale_from: float | None = None) -> list:
    """The blocks of a 2 kHz loop from T0: tick k at T0 + k·T using sample k (stamped
    0.2 ms before), no tick during ``stall`` (s), every ``skip_every``-th sample never
    received, the sample frozen from ``stale_from`` s on."""
    packer, blocks, received, tick = BlockPacker(), [], 0, 0
    sample = None
    for k in range(int(seconds * RATE)):
        now = T0 + k * 500_000
        if skip_every and k % skip_every == 0:
            pass
        elif stale_from is None or k < stale_from * RATE:
            received += 1
            sample = (now - 200_000, 1.0, 0.0, 0.0)
        if stall is not None and stall[0] * RATE <= k < stall[1] * RATE:
            continue
        tick += 1
        block = packer.add(tick, now, sample, 0.0, 0.0, 0.0, received)
        if block is not None:
            blocks.append(float64_multiarray_fields(block)[1])
    return blocks


def test_a_held_loop_record_has_no_problem():
    window = (T0 + 200_000_000, T0 + 1_800_000_000)
    assert block_problems(unpack_blocks(_loop_blocks()), *window, RATE) == []
    # One sample in 200 never arriving (0.5 %) is within MAX_MISSING.
    assert block_problems(unpack_blocks(_loop_blocks(skip_every=200)), *window, RATE) == []


def test_a_lost_block_or_a_starved_loop_in_the_record_is_invalid():
    window = (T0 + 200_000_000, T0 + 1_800_000_000)
    blocks = _loop_blocks()
    lost = block_problems(unpack_blocks(blocks[:30] + blocks[31:]), *window, RATE)
    assert any('blocks missing' in r and '40 ticks lost' in r for r in lost)
    # The recorder took the blocks only from 0.5 s on, and lost the last ones.
    assert any('blocks missing' in r for r in block_problems(
        unpack_blocks(blocks[25:]), *window, RATE))
    assert any('blocks missing' in r for r in block_problems(
        unpack_blocks(blocks[:-15]), *window, RATE))
    # The loop stalled 20 ms (40 periods): ticks missing and a gap in them.
    stalled = block_problems(unpack_blocks(_loop_blocks(stall=(1.0, 1.02))), *window, RATE)
    assert any('gap(s) in the ticks' in r for r in stalled)
    # Every 20th sample lost on the way (5 %).
    starved = block_problems(unpack_blocks(_loop_blocks(skip_every=20)), *window, RATE)
    assert any('samples received by the controller' in r and '5.0 % missing' in r
               for r in starved)
    # The sensor froze for the last 0.3 s of the window: stale ticks, a gap in the samples.
    frozen = block_problems(unpack_blocks(_loop_blocks(stale_from=1.5)), *window, RATE)
    assert any('held no sample or one older' in r for r in frozen)
    assert any('gap(s) in the samples the ticks used' in r for r in frozen)
    assert 'no aftc/loop_record tick' in block_problems(unpack_blocks([]), *window, RATE)[0]
