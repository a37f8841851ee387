"""What the records of a real-time run say: controller period, rate, latency, law share.

The records are the messages bench.realtime's observer took, each with its DDS
MessageInfo. What is measured, and from where (the nodes are not instrumented):

* controller period: differences of the DDS *source timestamps* of consecutive
  aftc/internal messages (one per tick, published right after els/motor_voltage),
  i.e. stamped in the controller process at publication, free of the observer's own
  delivery jitter; publication sequence numbers make lost messages visible;
* rate: ticks (by sequence number) per second of source time;
* command latency, sample to voltage: the tick's publication time minus the header
  stamp of the els/joint_states sample it used. That sample is the one, among those
  stamped in the 5 ms before the tick, whose torque equals the tick's x1 (from
  aftc/internal); ticks whose x1 matches no or several samples are left out (the
  share kept is reported);
* CPU per process (bench.realtime): utime + stime from /proc/<pid>/stat over the
  window;
* whether the ticks ran the law: the controller's /diagnostics counters (ticks,
  tripped, waiting, stale) at the first and last report of the window. A tripped
  controller publishes 0 V without computing, so its timing flatters the stack.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from bench.offline import PERIOD, Stats

LATE_FACTOR = 1.5       # a period longer than 1.5 T counts as late
MATCH_WINDOW_NS = 5_000_000
RATE_WINDOW_NS = 1_000_000_000


@dataclass(frozen=True)
class RealtimeResult:
    """One real-time run. Periods and latencies in µs; CPU as a fraction of one core
    per child process (controller first in two_processes)."""

    mode: str
    executor: str
    seconds: float
    rate_hz: float
    rate_p1_hz: float | None  # 1st percentile of the rates of 1 s windows: the slow tail
    period: Stats
    late_share: float
    latency: Stats | None
    latency_kept: float
    cpu: tuple[float, ...]
    lost_messages: int
    law_share: float | None   # ticks that ran the control law (not tripped/waiting/stale)
    trip_cause: str           # the controller's trip_cause at the end ('none': no trip)
    cpu_harness: tuple[float, float] = (math.nan, math.nan)  # driver, observer (cores)
    load: float = math.nan    # 1-minute load average at the end of the run


@dataclass(frozen=True)
class LoopTiming:
    """What the records of one run say: rate (Hz), periods and latencies (µs), the
    share of ticks whose sample was identified, and messages the observer never saw."""

    rate_hz: float
    window_rates_hz: np.ndarray
    periods_us: np.ndarray
    latencies_us: np.ndarray
    matched_share: float
    lost: int


def loop_timing(tick_ns, tick_seq, tick_x1, sample_ns, sample_torque) -> LoopTiming:
    """Controller timing from the ticks' publication times (ns) and sequence numbers,
    the torque x1 each tick used, and the samples' stamps (ns) and torques.

    Periods are taken only between consecutive sequence numbers; the rate also per
    RATE_WINDOW_NS window of publication time (full windows only). A tick's sample is
    the one stamped at most MATCH_WINDOW_NS before it whose torque equals x1; ticks
    with no such sample, or with several, get no latency.
    """
    tick_ns = np.asarray(tick_ns, dtype=np.int64)
    tick_seq = np.asarray(tick_seq, dtype=np.int64)
    gaps = np.diff(tick_seq)
    periods = np.diff(tick_ns)[gaps == 1] * 1e-3
    rate = (tick_seq[-1] - tick_seq[0]) / ((tick_ns[-1] - tick_ns[0]) * 1e-9)
    edges = np.searchsorted(tick_ns, np.arange(tick_ns[0], tick_ns[-1], RATE_WINDOW_NS))
    window_rates = [(tick_seq[b] - tick_seq[a]) / ((tick_ns[b] - tick_ns[a]) * 1e-9)
                    for a, b in zip(edges[:-1], edges[1:])]
    order = np.argsort(sample_ns)
    stamp = np.asarray(sample_ns, dtype=np.int64)[order]
    torque = np.asarray(sample_torque, dtype=float)[order]
    lo = np.searchsorted(stamp, tick_ns - MATCH_WINDOW_NS)
    hi = np.searchsorted(stamp, tick_ns, side='right')
    latencies = []
    for t, x, a, b in zip(tick_ns, tick_x1, lo, hi):
        hits = np.flatnonzero(torque[a:b] == x)
        if hits.size == 1:
            latencies.append((t - stamp[a + hits[0]]) * 1e-3)
    return LoopTiming(float(rate), np.asarray(window_rates), periods, np.asarray(latencies),
                      len(latencies) / len(tick_ns), int(np.sum(gaps - 1)))


def controller_counts(raw: bytes) -> dict[str, str]:
    """The key-value pairs of the controller's status in a /diagnostics message."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    msg = deserialize_message(raw, DiagnosticArray)
    for status in msg.status:
        if status.name == 'aftc_controller: torque loop':
            return {kv.key: kv.value for kv in status.values}
    return {}


def _law_share(first: dict[str, str], last: dict[str, str]) -> float | None:
    """Share of the ticks between two /diagnostics reports that ran the control law."""
    def delta(key: str) -> int:
        return int(last.get(key, 0)) - int(first.get(key, 0))
    ticks = delta('ticks')
    if ticks <= 0:
        return None
    skipped = delta('tripped_ticks') + delta('waiting_ticks') + delta('stale_ticks')
    return 1.0 - skipped / ticks


def analyse(mode: str, executor: str, seconds: float, internals: list, samples: list,
             diagnostics: list, cpu: tuple[float, ...]) -> RealtimeResult:
    """Deserialize the recorded messages and summarize them (:func:`loop_timing`)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ptss_aftc.control.control_input import INTERNAL_LABELS

    if not internals or not samples:
        raise RuntimeError(f'{mode}: nothing recorded ({len(internals)} ticks, '
                           f'{len(samples)} samples)')
    ix1 = INTERNAL_LABELS.index('x1')
    x1 = [deserialize_message(b, Float64MultiArray).data[ix1] for _, _, b in internals]
    msgs = [deserialize_message(b, JointState) for _, _, b in samples]
    timing = loop_timing(
        [s for s, _, _ in internals], [q for _, q, _ in internals], x1,
        [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs],
        [m.effort[0] for m in msgs])
    periods = timing.periods_us
    reports = [controller_counts(b) for _, _, b in diagnostics]
    reports = [r for r in reports if r]
    law = _law_share(reports[0], reports[-1]) if len(reports) > 1 else None
    return RealtimeResult(
        mode, executor, seconds, timing.rate_hz,
        float(np.percentile(timing.window_rates_hz, 1)) if timing.window_rates_hz.size else None,
        Stats.of(periods),
        float(np.mean(periods > LATE_FACTOR * PERIOD * 1e6)),
        Stats.of(timing.latencies_us) if timing.latencies_us.size else None,
        timing.matched_share, cpu, timing.lost, law,
        reports[-1].get('trip_cause', 'unknown') if reports
        else ('n/a' if mode == 'floor' else 'unknown'))
