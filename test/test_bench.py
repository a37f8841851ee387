"""The benchmarks' analyses on records of known timing: the real-time loop's
(bench/loop_timing.py), the stalls', the real loop's, the soak's.

No wall clock is involved: the records are synthetic, so every expected figure
follows from how they were made.
"""
import struct

import numpy as np
import pytest

from bench.loop_timing import loop_timing

T_NS = 500_000


def _records(n=200, tick_offset_ns=180_000, jitter_ns=0):
    """Samples every T with a torque that rises by one unit per sample; ticks every T,
    ``tick_offset_ns`` after each sample, each using that sample's torque."""
    sample_ns = np.arange(n) * T_NS
    torque = np.arange(n, dtype=float)
    tick_ns = sample_ns + tick_offset_ns + jitter_ns
    return tick_ns, np.arange(1, n + 1), torque.copy(), sample_ns, torque


def test_periods_rate_and_latency_of_a_regular_loop():
    timing = loop_timing(*_records())
    assert timing.rate_hz == pytest.approx(2000.0)
    assert np.all(timing.periods_us == 500.0)
    assert np.all(timing.latencies_us == 180.0)
    assert timing.matched_share == 1.0 and timing.lost == 0


def test_a_late_tick_shows_as_one_long_and_one_short_period():
    tick_ns, seq, x1, sample_ns, torque = _records()
    tick_ns[100] += 400_000
    timing = loop_timing(tick_ns, seq, x1, sample_ns, torque)
    assert sorted(timing.periods_us)[-1] == 900.0 and sorted(timing.periods_us)[0] == 100.0
    assert timing.latencies_us.max() == 580.0


def test_lost_messages_give_no_period_and_are_counted():
    tick_ns, seq, x1, sample_ns, torque = _records()
    keep = np.ones(len(seq), bool)
    keep[[50, 51, 120]] = False
    timing = loop_timing(tick_ns[keep], seq[keep], x1[keep], sample_ns, torque)
    assert timing.lost == 3
    assert np.all(timing.periods_us == 500.0) and timing.periods_us.size == len(seq) - 1 - 5
    assert timing.rate_hz == pytest.approx(2000.0)


def test_ticks_whose_torque_matches_several_samples_get_no_latency():
    tick_ns, seq, x1, sample_ns, torque = _records()
    torque[60] = x1[60] = torque[61]
    timing = loop_timing(tick_ns, seq, x1, sample_ns, torque)
    # Tick 60 sees only sample 60 yet; tick 61 sees samples 60 and 61, equal: dropped.
    assert timing.matched_share == pytest.approx((len(seq) - 1) / len(seq))
    assert np.all(timing.latencies_us == 180.0)


def test_a_stall_lowers_the_slowest_one_second_window():
    tick_ns, seq, x1, sample_ns, torque = _records(n=8000)
    tick_ns[3000:] += 100_000_000   # one 100 ms stall in the second second
    timing = loop_timing(tick_ns, seq, x1, sample_ns + np.where(seq > 3000, 100_000_000, 0),
                         torque)
    assert timing.window_rates_hz.min() < 0.95 * 2000.0
    assert np.median(timing.window_rates_hz) == pytest.approx(2000.0, rel=1e-3)


def test_stall_analysis_finds_gaps_tells_the_observer_apart_and_folds_onsets():
    from bench.investigations.stalls import gaps, overlaps, phase
    times = [i * 0.0005 for i in range(2000)]           # 1 s at 2 kHz
    stalled = [t for t in times if not 0.3 < t < 0.635] + [1.0 + t for t in times if t < 0.5]
    found = gaps(sorted(stalled))
    assert len(found) == 1 and found[0][0] == pytest.approx(0.3, abs=1e-3)
    assert found[0][1] == pytest.approx(0.335, abs=1e-3)
    assert overlaps((0.5, 0.3), found) and not overlaps((0.7, 0.1), found)
    # Onsets 3 s, 60 s and 105.02 s after the first: on a 3 s grid (to 20 ms), not on 5 s.
    onsets = [10.0, 13.0, 70.0, 115.02]
    assert phase(onsets, 3.0) == pytest.approx([0.0, 0.0, 0.02], abs=1e-9)
    assert phase(onsets, 5.0) == pytest.approx([-2.0, 0.0, 0.02], abs=1e-9)


def test_real_loop_judge_takes_ef_over_the_last_two_periods_and_the_peak_after_settling():
    from bench.real_loop import judge
    period, lockstep = 0.25, 0.3
    t = np.arange(0, 10.0, 0.0005)
    e = 0.2 * np.sin(2 * np.pi * t / period)
    e[t < 0.5] = 20.0                       # the start transient: before SETTLE, not judged
    v = judge(t, e, period, lockstep)
    assert v.eF == pytest.approx(0.2, rel=1e-3) and v.late_max == pytest.approx(0.2, rel=1e-3)
    assert v.met
    spike = e.copy()
    spike[(t > 4.0) & (t < 4.01)] = 3.5     # one burst above 3 N·m mid-run
    assert not judge(t, spike, period, lockstep).met
    assert not judge(t, 3.3 * e, period, lockstep).met   # eF 0.66 N·m > 2 × 0.3
    with pytest.raises(ValueError, match='no sample after'):
        judge(t[t < 0.9], e[t < 0.9], period, lockstep)


def test_real_loop_lean_error_keeps_the_test_window_and_subtracts_the_reference(tmp_path):
    from bench.real_loop import lean_error
    start = 5_000_000_000
    stamps = start + np.arange(-200, 2200) * 500_000   # 0.1 s before the test to 1.1 s
    effort = np.full(stamps.size, 7.0)                 # extra_torque: xd = 0 throughout
    np.savez(tmp_path / 'run.npz', stamp_ns=stamps, effort=effort, start_ns=start,
             end_ns=start + 1_000_000_000, ticks=1000)
    t, e, ticks = lean_error(tmp_path / 'run.npz')
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0) and t.size == 2001
    assert np.all(e == 7.0) and ticks == 1000
    np.savez(tmp_path / 'empty.npz', stamp_ns=stamps[:100], effort=effort[:100], start_ns=start,
             end_ns=start + 1, ticks=0)
    with pytest.raises(ValueError, match='no actuator/joint_states sample inside'):
        lean_error(tmp_path / 'empty.npz')


def test_law_ablation_table_takes_medians_and_the_compiled_over_python_ratio():
    from bench.law_ablation import cpu_per_tick_us, table
    from bench.offline import Stats
    from bench.loop_timing import RealtimeResult

    def run(cpu: float, p99: float) -> RealtimeResult:
        lat = Stats(200.0, p99, p99, 100)
        return RealtimeResult('two_processes', 'events', 30.0, 2000.0, 1990.0,
                              Stats(500.0, 600.0, 700.0, 100), 0.004, lat, 0.9, (cpu, 0.5),
                              0, 1.0, 'none')

    assert cpu_per_tick_us(run(0.8, 400.0)) == pytest.approx(400.0)
    text = table({('timer', 'compiled'): [run(0.70, 600.0), run(0.72, 620.0), run(0.74, 640.0)],
                  ('timer', 'Python'): [run(0.80, 700.0)]})
    row = [line for line in text.splitlines() if '| timer | Python |' in line][0]
    # Medians: 360 µs CPU per tick and 620 µs p99 compiled, 400 and 700 as Python.
    assert '0.90×, 0.89×' in row and '400.0 µs' in row
    assert '| sample |' not in text


def _rtps_frame(prefix: bytes, submessages: list[tuple[int, bytes]], sport=40000, dport=7410,
                proto=17) -> bytes:
    """An Ethernet frame as a packet socket on lo gives it: IPv4, UDP, then RTPS."""
    rtps = b'RTPS' + bytes([2, 3, 1, 15]) + prefix
    for sid, body in submessages:
        rtps += struct.pack('<BBH', sid, 1, len(body)) + body
    udp = struct.pack('!HHHH', sport, dport, 8 + len(rtps), 0) + rtps
    ip = bytes([0x45, 0]) + struct.pack('!H', 20 + len(udp)) + bytes(5) + bytes([proto]) + bytes(10)
    return bytes(12) + b'\x08\x00' + ip + udp


def test_rtps_frames_give_sender_ports_and_submessages_and_anything_else_none():
    from bench.investigations.rtps_sniff import parse_frame

    prefix = bytes(range(12))
    data_p = struct.pack('<HH', 0, 16) + bytes(4) + struct.pack('>I', 0x000100c2) + bytes(8)
    data_w = struct.pack('<HH', 0, 16) + bytes(4) + struct.pack('>I', 0x000003c2) + bytes(8)
    frame = _rtps_frame(prefix, [(0x09, bytes(8)), (0x15, data_p), (0x15, data_w),
                                 (0x07, bytes(28))])
    p = parse_frame(frame, 12.5)
    assert (p.t, p.sport, p.dport, p.prefix) == (12.5, 40000, 7410, prefix.hex())
    assert p.kinds == 'TS,DP,DW,HB'
    assert parse_frame(_rtps_frame(prefix, [(0x09, bytes(8))], proto=6), 0.0) is None  # TCP
    assert parse_frame(frame.replace(b'RTPS', b'XRCE'), 0.0) is None
    assert parse_frame(frame[:40], 0.0) is None


def test_youngest_sender_is_the_age_of_the_newest_participant_heard_just_before_a_stall():
    from bench.investigations.rtps_sniff import Discovery, Packet

    def pk(t, who):
        return Packet(t, 1, 2, who, 100, 'HB')
    d = Discovery([pk(0.0, 'old'), pk(5.0, 'old'), pk(9.97, 'old'), pk(9.0, 'new'),
                   pk(9.95, 'new')])  # out of order: sorted by time
    assert d.youngest_sender(10.0) == pytest.approx(1.0)  # 'new' joined at 9.0
    assert d.youngest_sender(5.05) == pytest.approx(5.05)  # only 'old' spoke
    assert d.youngest_sender(7.0) is None  # nothing in the 80 ms before
    assert d.share_young([5.05, 7.0, 9.96, 10.0], young=3.2) == 0.5


def test_the_stalls_report_names_the_environment_every_participant_ran_with():
    from bench.investigations.stalls import report

    r = {'seconds': 10.0, 'announcement': 3.0, 'visits': 2, 't0': 100.0, 'samples': 1,
         'voltages': 1, 'simulator': [(1.0, 0.334)], 'controller': [], 'observer': [],
         'faults': {}, 'trips': [], 'packets': None,
         'env': {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}}
    text = report(r)
    assert 'Every participant ran with `FASTDDS_BUILTIN_TRANSPORTS=UDPv4`' in text
    assert '| simulator | 1 | 334 | 1.000 |' in text
    assert 'Discovery traffic' not in text  # no --sniff


def test_the_stalls_report_names_the_transport_of_the_nodes_and_the_priority():
    from bench.investigations.stalls import report

    r = {'seconds': 10.0, 'announcement': 3.0, 'visits': 2, 't0': 100.0, 'samples': 1,
         'voltages': 1, 'simulator': [], 'controller': [], 'observer': [], 'faults': {},
         'trips': [], 'packets': None, 'env': {}, 'transport': 'shm', 'priority': 50,
         'chosen': "DDS transport: Fast DDS's; PTSS_DDS_DEFAULTS=0"}
    text = report(r)
    assert '`--transport shm`' in text and 'PTSS_DDS_DEFAULTS=0' in text
    assert 'SCHED_FIFO priority 50' in text


@pytest.mark.parametrize('trips, gaps, rss_mb, verdict', [
    (0, [0, 0], 0.5, 'met'),
    (1, [0, 0], 0.5, '**not met**'),
    (0, [0, 3], 0.5, '**not met**'),
    (0, [0, 0], 2.5, '**not met**'),
    (0, [None], 0.5, 'not shown (no loading test ended)'),
])
def test_the_soak_visitors_check_holds_its_targets(trips, gaps, rss_mb, verdict):
    from bench.soak import visitors_summary

    per_min = {0: {'windows': [{'trips': '0'}, {'trips': str(trips)}]}}
    rss = [(60.0, 100_000, 90_000), (600.0, 100_000 + int(rss_mb * 1024), 90_000)]
    text = visitors_summary({'list': 30, 'monitor': 29}, 10.0, per_min, gaps, rss,
                            'loading_test')[-1]
    assert 'every 10 s): 30 list, 29 monitor' in text
    assert f'trips (its /diagnostics count): {trips}' in text
    assert text.endswith(f'{verdict}.'), text


def test_soak_rss_growth_is_the_trend_not_two_readings():
    from bench.soak import rss_growth

    t = np.arange(60.0, 610.0, 10.0)
    # kB: a reading in five 3 MB up (the last one too), the others at the start: no trend
    swing = np.where(np.arange(len(t)) % 5 == 4, 3 * 1024, 0)
    leak = 3.0 * 1024 * (t - 60.0) / 540.0                  # kB: 3 MB from 60 s to 600 s
    flat = [(x, 500_000 + int(a), 400_000) for x, a in zip(t, swing)]
    grow = rss_growth(flat)
    assert abs(grow[0]) < 0.6 and abs(grow[1]) < 1e-9
    assert (flat[-1][1] - flat[0][1]) / 1024 == 3.0  # where the end readings say 3 MB
    leaking = [(x, 500_000 + int(a), 400_000 + int(b)) for x, a, b in zip(t, swing, leak)]
    assert rss_growth(leaking)[1] == pytest.approx(3.0, abs=0.05)
    assert rss_growth([(60.0, 1024, 0), (600.0, 3 * 1024, 0)]) == (2.0, 0.0)
    assert rss_growth([]) == (0.0, 0.0)


def _blocks_bag(path, lose_block=None):
    """A bag of the loop's own record only (as loading_test --player nodes writes it):
    2 s of ticks at 2 kHz each on a fresh sample; one block lost if asked."""
    from ptss_aftc.loading.bag_messages import FLOAT64_MULTI_ARRAY
    from ptss_aftc.loading.bag_writer import BagRecorder
    from ptss_aftc.loading.loop_record import BlockPacker

    t0, packer = 1_700_000_000_000_000_000, BlockPacker()
    with BagRecorder(path, scenario=None, parameters={}) as bag:
        bag.add_topic('aftc/loop_record', FLOAT64_MULTI_ARRAY)
        for k in range(4000):
            now = t0 + k * T_NS
            block = packer.add(k + 1, now, (now - 100_000, 1.0, 0.0, 0.0), 0.0, 0.0, 0.0, k + 1)
            if block is not None and packer.blocks - 1 != lose_block:
                bag.write_raw('aftc/loop_record', now, block)
        bag.annotate('signals', 'aftc/loop_record')
        bag.annotate('test_window', {'start_ns': t0 + 200_000_000, 'end_ns': t0 + 1_800_000_000})


def test_soak_counts_the_samples_missing_from_a_bag_of_the_loops_record(tmp_path):
    from bench.soak import missing_samples

    _blocks_bag(tmp_path / 'whole')
    assert missing_samples(tmp_path / 'whole') == 0
    _blocks_bag(tmp_path / 'lost', lose_block=20)      # ticks 801-840, inside the window
    assert missing_samples(tmp_path / 'lost') == 40
    _blocks_bag(tmp_path / 'early', lose_block=2)      # ticks 81-120, before the window
    assert missing_samples(tmp_path / 'early') == 0
    _blocks_bag(tmp_path / 'first', lose_block=10)     # ticks 401-440: the window's first
    assert missing_samples(tmp_path / 'first') == 40
