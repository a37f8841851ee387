"""/diagnostics of both nodes: the controller's torque-loop status built from its
supervisor, and the message both publish.

:class:`LoopReport` turns the supervisor's state and one closed window
(ptss_aftc.control.loop_window) into the controller's DiagnosticStatus: level OK /
WARN / ERROR, a message giving the reason, and the keys docs/interface.md lists
(lifecycle state, trip cause and detail, loop rate, input ages, sample-age
percentiles in periods, counts, λ̂1, λ̂2, the whole adaptive state, the publishers of
each input when there is more than one). :func:`clock_wait_status` is the one status of
a node on simulated time that has no /clock yet. :func:`status` and :func:`publish` are
the parts the simulator's status shares.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.publisher import Publisher

from ptss_aftc.control.adaptive_state import adaptive_state, format_state
from ptss_aftc.control.input_conflict import TOPICS
from ptss_aftc.control.loop_window import WindowSummary
from ptss_aftc.control.supervisor import REJECT_REASONS, Supervisor
from ptss_aftc.params.controller_params import ControllerConfig
from ptss_aftc.ros.dds import transport as dds_transport

LOOP_RATE_WARN = 0.95  # the status warns below this fraction of rate_hz


def realtime_problems(refused: Sequence[str]) -> list[str]:
    """The WARN reason for real-time settings the OS refused (none if all applied)."""
    return ['real-time settings not applied: ' + '; '.join(refused)] if refused else []


def realtime_value(refused: Sequence[str]) -> str:
    """The ``realtime`` key: 'applied', or what the OS refused."""
    return '; '.join(refused) or 'applied'


def status(level: bytes, name: str, hardware_id: str, message: str,
           values: Mapping[str, Any]) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as key-value strings."""
    return DiagnosticStatus(level=level, name=name, hardware_id=hardware_id, message=message,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def publish(publisher: Publisher, clock: Clock, one: DiagnosticStatus) -> None:
    """Publish ``one`` as a DiagnosticArray stamped with ``clock``'s time."""
    msg = DiagnosticArray(status=[one])
    msg.header.stamp = clock.now().to_msg()
    publisher.publish(msg)


def clock_wait_status(name: str, state: str, clock_publishers: int) -> DiagnosticStatus:
    """The status of a controller on simulated time before its first /clock message
    (its loop and its 2 Hz report run on that clock: neither has run yet)."""
    return status(DiagnosticStatus.WARN, name, 'els',
                  f'waiting for /clock (use_sim_time is true): {state}, nothing published on '
                  f'els/motor_voltage; /clock has {clock_publishers} publisher(s)',
                  {'state': state, 'clock': 'waiting for /clock',
                   'clock_publishers': clock_publishers})


def _age(stamp_ns: int | None, now_ns: int) -> str:
    return 'never' if stamp_ns is None else f'{(now_ns - stamp_ns) * 1e-9:.6f}'


def _publishers(sup: Supervisor, topic: str) -> str:
    """The publishers of input ``topic`` as the graph check named them (their count
    when only the arrivals showed more than one)."""
    listed, matched = sup.conflict.listed[topic], sup.conflict.matched[topic]
    return ', '.join(listed) if len(listed) >= matched else f'{matched} (not yet named)'


def _fixed(value: float, digits: int) -> str:
    return f'{value:.{digits}f}' if math.isfinite(value) else 'n/a'


class LoopReport:
    """The controller's status, one per report: :meth:`build` closes the supervisor's
    window. ``name`` is the status name."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._reported_trips = self._reported_conflicts = 0
        self.window: WindowSummary | None = None  # the last window a report closed

    def build(self, sup: Supervisor, now_ns: int, state: str, trigger: str,
              realtime_refused: Sequence[str],
              extra: Mapping[str, Any] | None = None) -> tuple[DiagnosticStatus, str | None]:
        """The status at ``now_ns`` (ns) in lifecycle ``state``, the loop triggered by
        ``trigger`` ('timer' or 'sample'), and the line to log
        (None unless inputs were rejected, the reference went stale or a trip came
        since the last report); ``extra`` keys are added (the loop delay's). The
        sample-age p99 warns above the AFTC's loop delay in use, the periods of latency
        its gains are designed for."""
        cfg: ControllerConfig = sup.config
        loop_delay = getattr(sup.core, 'loop_delay', None)
        w = self.window = sup.window.close(now_ns, sup.counts(), sup.running)
        d = w.increases
        rejected_now = {k: d[f'rejected.{k}'] for k in REJECT_REASONS if d[f'rejected.{k}']}
        problems = []
        if rejected_now:
            problems.append('rejected inputs '
                            + ', '.join(f'{k} {v}' for k, v in rejected_now.items()))
        if d['saturated_ticks']:
            problems.append(f'saturated {d["saturated_ticks"]} of {d["ticks"]} ticks')
        if d['conflict_ticks'] and not sup.conflict.active:
            problems.append(f'0 V for {d["conflict_ticks"]} ticks: a second publisher, or '
                            'els/joint_states stamps out of order (two interleaved streams?)')
        clock_hint = sup.clock.hint(sup.last_age)
        if clock_hint and (sup.trip is None or sup.trip[0] != 'sensor_timeout'):  # not twice
            problems.append(f'last els/joint_states sample {sup.last_age:.6f} s old by the '
                            f'node clock{clock_hint}')
        if d['reference_stale_ticks']:
            problems.append(f'load/torque_reference stale: xd = 0 for '
                            f'{d["reference_stale_ticks"]} ticks')
        if w.rate < LOOP_RATE_WARN * cfg.rate_hz:
            problems.append(f'loop rate {w.rate:.1f} Hz < {LOOP_RATE_WARN:g} · rate_hz')
        if loop_delay is not None and w.age_p99 > loop_delay:
            problems.append(f'sample age p99 {w.age_p99:.2f} periods > aftc.loop_delay '
                            f'{loop_delay} the loop gains are designed for')
        problems += realtime_problems(realtime_refused)
        if not sup.running:
            level, message = DiagnosticStatus.OK, f'{state}: not publishing'
        elif sup.trip is not None:
            level = DiagnosticStatus.ERROR
            message = f'TRIPPED at 0 V by {sup.trip[0]}: {sup.trip[1]}; call ~/reset'
        elif sup.conflict.active:
            level = DiagnosticStatus.ERROR
            message = (f'holding 0 V (input_conflict {cfg.input_conflict}): '
                       f'{sup.conflict.describe()}')
        elif sup.sample is None:
            level, message = DiagnosticStatus.WARN, 'waiting for els/joint_states (0 V)'
        else:
            level, message = (DiagnosticStatus.WARN if problems else DiagnosticStatus.OK), 'running'
        if problems:
            message += '; ' + '; '.join(problems)
        log = None
        if (rejected_now or d['reference_stale_ticks'] or sup.trips != self._reported_trips
                or sup.conflict.episodes != self._reported_conflicts):
            log = f'last {w.span:.2f} s: {message}'
        self._reported_trips, self._reported_conflicts = sup.trips, sup.conflict.episodes
        sample_age = (now_ns - sup.sample[0]) * 1e-9 if sup.sample else math.inf
        internals = sup.core.internals()
        values = {
            'state': state, 'controller': cfg.controller,
            'trip_cause': sup.trip[0] if sup.trip else 'none',
            'trip_detail': sup.trip[1] if sup.trip else '',
            'trips': sup.trips,
            'loop_rate_hz': f'{w.rate:.1f}' if w.span > 0.0 else 'n/a',
            'joint_states_age_s': f'{sample_age:.6f}',
            'max_joint_states_age_s': f'{sup.max_sample_age:.6f}',
            'trigger': trigger,
            'sample_age_count': len(w.ages),
            'sample_age_p50_periods': _fixed(w.age_p50, 3),
            'sample_age_p99_periods': _fixed(w.age_p99, 3),
            'sample_age_max_periods': _fixed(w.age_max, 3),
            'realtime': realtime_value(realtime_refused),
            'dds_transport': dds_transport(),
            'command_age_s': _age(sup.command_ns, now_ns),
            'command_watchdog': 'armed' if sup.command_armed else 'disarmed (test ended)',
            'reference_age_s': _age(sup.reference_ns, now_ns),
            'ticks': sup.ticks, 'waiting_ticks': sup.waiting_ticks,
            'stale_ticks': sup.stale_ticks, 'tripped_ticks': sup.tripped_ticks,
            'saturated_ticks': sup.saturated_ticks,
            'reference_stale_ticks': sup.reference_stale_ticks,
            'conflict_ticks': sup.conflict_ticks, 'input_conflict': cfg.input_conflict,
            'input_conflicts': sup.conflict.episodes,
            **{f'publishers.{sup.conflict.topic_names[t]}': _publishers(sup, t) for t in TOPICS},
            'core_errors': sup.core_errors,
            **{f'rejected.{k}': v for k, v in sup.rejected.items()},
            'lambda1_hat': f'{internals["lambda1_hat"]:.6g}',
            'lambda2_hat': f'{internals["lambda2_hat"]:.6g}',
            'adaptive_state': format_state(adaptive_state(sup.core)),
            **(extra or {}),
        }
        return status(level, self.name, 'els', message, values), log
