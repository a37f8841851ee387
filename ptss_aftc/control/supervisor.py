"""The torque loop's supervisor: every trip condition, the input checks, latching and
reset. Plain Python; no ROS.

:class:`Supervisor` stands between a node's inputs (plain numbers, ns stamps of the node
clock) and the core controller; each tick gives the voltage (V) to publish: the law's
when every input can be trusted, else 0 V (docs/safety.md is the
specification). An input is checked on arrival (finite, array lengths,
the ``load_motor`` joint, stamps in order and not ahead of the clock by more than
``sensor_timeout``, |xd| within ``torque_limit``); a bad one is counted by reason
(``REJECT_REASONS``) and dropped. A trip latches 0 V until :meth:`Supervisor.reset`,
refused while its cause persists: ``sensor_timeout``, ``torque_limit``,
``command_timeout`` (armed by a command, disarmed by :meth:`Supervisor.command_active`
at an orderly end), ``controller_fault`` (an exception or a non-finite output or
internal of the core), ``loss_of_control`` (ptss_aftc.control.loss_of_control) and
``input_conflict``: an input with more than one publisher (ptss_aftc.control.
input_conflict) reaches no law; ``hold`` gives 0 V until one is left instead. A stamp
out of order gives 0 V until one in order; a reference older than
``reference_timeout`` gives xd = 0 without a trip; with ``reference_mode`` scenario, xd
is :attr:`Supervisor.played_xd`, set by the node before each tick.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

from ptss_aftc.control.adaptive_state import adaptive_state, format_state
from ptss_aftc.control.clock_check import ClockSource
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput
from ptss_aftc.control.input_conflict import InputConflict
from ptss_aftc.control.loop_window import LoopWindow
from ptss_aftc.control.loss_of_control import LossOfControlMonitor
from ptss_aftc.control.loop_types import Core, LoopConfig, Mover
from ptss_aftc.interface import LOAD_MOTOR_JOINT

__all__ = ['REJECT_REASONS', 'MALFORMED_TOPICS', 'Supervisor']

# Why an input was dropped, by topic.
REJECT_REASONS: tuple[str, ...] = (
    'joint_states.malformed', 'joint_states.wrong_joint', 'joint_states.array_length',
    'joint_states.non_finite', 'joint_states.stamp_backwards', 'joint_states.stamp_repeated',
    'joint_states.stamp_future', 'joint_states.conflict', 'command.malformed',
    'command.non_finite', 'command.conflict', 'reference.malformed', 'reference.non_finite',
    'reference.out_of_range', 'reference.conflict')
MALFORMED_TOPICS = ('joint_states', 'command', 'reference')


def _age(stamp_ns: int, now_ns: int) -> float:
    return (now_ns - stamp_ns) * 1e-9


class Supervisor:
    """The loop's inputs, trips and counts around ``core`` (module docstring).

    ``report_period`` (s) sizes the sample-age buffer of :attr:`window`. The counts
    (``ticks``, ``waiting_ticks``, ``stale_ticks``, ``tripped_ticks``,
    ``saturated_ticks``, ``reference_stale_ticks``, ``conflict_ticks``, ``core_errors``,
    ``trips``, ``rejected`` by reason) are cumulative. ``trip`` is None or (cause,
    detail). The node keeps :attr:`conflict` and :attr:`clock` up to date.
    """

    def __init__(self, config: LoopConfig, core: Core, report_period: float) -> None:
        self.config, self.core = config, core
        self._dt = 1.0 / config.rate_hz
        self._monitor = LossOfControlMonitor(config.loss_of_control)
        self.window = LoopWindow(int(config.rate_hz * report_period) * 4 + 64)
        self.sample: tuple[int, float, float, float] | None = None  # stamp ns, Tl, θm, ωm
        self._last_stamp_ns: int | None = None
        self.theta_d = self.xd = 0.0
        self.command_ns: int | None = None
        self.reference_ns: int | None = None
        # The command watchdog: armed by a command, or by command_active(True); disarmed
        # by command_active(False) (the source ended the test orderly). A command later
        # than command_timeout after that re-arms it (a source that does not announce
        # its end); one queued before does not.
        self.command_armed = True
        self._command_ended_ns: int | None = None
        self.ticks = self.waiting_ticks = self.stale_ticks = self.tripped_ticks = 0
        self.saturated_ticks = self.reference_stale_ticks = self.core_errors = self.trips = 0
        self.conflict_ticks = 0  # ticks at 0 V for a second publisher or a stamp out of order
        self.conflict, self.clock = InputConflict(), ClockSource()
        self._suspect = self._holding = False
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.max_sample_age = self.last_age = 0.0  # s; last_age: the last finite sample's
        self.trip: tuple[str, str] | None = None
        self.running = False
        self._last_tick_ns: int | None = None
        self.internals = [0.0] * len(INTERNAL_LABELS)  # this tick's, in INTERNAL_LABELS order
        self._pending: tuple[LoopConfig, Mover] | None = None
        self._swap: Callable[[], object] | None = None
        # reference.mode scenario: the xd (N·m) the node's scenario player gives this
        # tick (ptss_aftc.loading.play), 0 while none plays.
        self.played_xd = 0.0
        self.used_xd = 0.0  # N·m, the xd of the last tick that stepped the core

    def retune(self, config: LoopConfig, move: Mover) -> None:
        """Run with ``config`` from the next :meth:`apply_retune` on, the core moved to it
        by ``move(core, old, new)`` (ptss_aftc.params.controller_params.retune)."""
        self._pending = (config, move)

    def between_ticks(self, swap: Callable[[], object]) -> None:
        """Call ``swap()`` at the next :meth:`apply_retune`, after a pending configuration
        (a design prepared off the tick path swapped into the core: delay_design.py)."""
        self._swap = swap

    def apply_retune(self) -> None:
        """Swap in a pending configuration, then a pending swap (at the start of a tick, so
        that no tick sees half a set); either raising trips ``controller_fault``."""
        if self._pending is None and self._swap is None:
            return
        pending, swap, self._pending, self._swap = self._pending, self._swap, None, None
        try:
            if pending is not None:
                config, move = pending
                self.core = move(self.core, self.config, config)
                self.config = config
                self._monitor.limits = config.loss_of_control
            if swap is not None:
                swap()
        except Exception as exc:  # noqa: BLE001 - the loop must outlive any core failure
            self._core_fault(f'{type(exc).__name__}: {exc}')

    def counts(self) -> dict[str, int]:
        """The cumulative counts by name (``rejected.<reason>`` for rejections)."""
        return {'ticks': self.ticks, 'stale_ticks': self.stale_ticks,
                'saturated_ticks': self.saturated_ticks,
                'reference_stale_ticks': self.reference_stale_ticks,
                'conflict_ticks': self.conflict_ticks, 'core_errors': self.core_errors,
                'trips': self.trips,
                **{f'rejected.{k}': v for k, v in self.rejected.items()}}

    # Inputs: a bad one is counted and dropped ----------------------------------------------

    def _reject(self, reason: str) -> bool:
        self.rejected[reason] += 1
        return False

    def malformed(self, topic: str) -> bool:
        """Bytes on ``topic`` (one of MALFORMED_TOPICS) that are not a message of its type
        (ros/cdr.py could not parse them): counted, dropped; False."""
        return self._reject(f'{topic}.malformed')

    def joint_states(self, names: Sequence[str], position: Sequence[float],
                     velocity: Sequence[float], effort: Sequence[float], stamp_ns: int,
                     now_ns: int, publishers: int = 1) -> bool:
        """An els/joint_states sample (rad, rad/s, N·m; header stamp ns) that arrived
        while ``publishers`` were matched: whether it was kept as the newest valid one."""
        if not self.conflict.arrival('joint_states', publishers):
            return self._reject('joint_states.conflict')
        if LOAD_MOTOR_JOINT not in names:
            return self._reject('joint_states.wrong_joint')
        n = len(names)
        if len(position) != n or len(velocity) != n or len(effort) != n:
            return self._reject('joint_states.array_length')
        i = names.index(LOAD_MOTOR_JOINT)
        tl, theta, omega = effort[i], position[i], velocity[i]
        if not (math.isfinite(tl) and math.isfinite(theta) and math.isfinite(omega)):
            return self._reject('joint_states.non_finite')
        self.last_age = _age(stamp_ns, now_ns)
        last = self._last_stamp_ns
        if last is not None and stamp_ns <= last:
            if stamp_ns == last and (tl, theta, omega) == self.sample[1:]:
                return self._reject('joint_states.stamp_repeated')  # the same sample again
            self._suspect = True  # two streams interleaved? the newest may be the other's
            return self._reject('joint_states.stamp_backwards' if stamp_ns < last
                                else 'joint_states.stamp_repeated')
        if -self.last_age > self.config.sensor_timeout:
            # Ahead of the clock: accepting it would make every true sample after it
            # "go backwards" until the clock caught up.
            return self._reject('joint_states.stamp_future')
        self._last_stamp_ns = stamp_ns
        self.sample = (stamp_ns, tl, theta, omega)
        self._suspect = False
        return True

    def command(self, theta_d: float, now_ns: int, publishers: int = 1) -> bool:
        """An actuator/command θd (rad) at ``now_ns``, ``publishers`` matched: whether kept."""
        if not self.conflict.arrival('command', publishers):
            return self._reject('command.conflict')
        if not math.isfinite(theta_d):
            return self._reject('command.non_finite')
        self.theta_d, self.command_ns = theta_d, now_ns
        if not self.command_armed and _age(self._command_ended_ns, now_ns) > \
                self.config.command_timeout:
            self.command_armed = True
        return True

    def command_active(self, active: bool, now_ns: int) -> None:
        """actuator/command_active: true arms the command watchdog (from the first command
        of the new test on), false disarms it."""
        self.command_armed = active
        self.command_ns, self._command_ended_ns = (None, None) if active else (
            self.command_ns, now_ns)

    def reference(self, xd: float, now_ns: int, publishers: int = 1) -> bool:
        """A load/torque_reference xd (N·m) at ``now_ns``, ``publishers`` matched: whether kept."""
        if not self.conflict.arrival('reference', publishers):
            return self._reject('reference.conflict')
        if not math.isfinite(xd):
            return self._reject('reference.non_finite')
        if abs(xd) > self.config.torque_limit:
            return self._reject('reference.out_of_range')
        self.xd, self.reference_ns = xd, now_ns
        return True

    # Trip conditions, each written once ---------------------------------------------------

    def _sensor_timeout(self, now_ns: int) -> str | None:
        if self.sample is None:
            return 'no valid els/joint_states sample since the start'
        age, limit = _age(self.sample[0], now_ns), self.config.sensor_timeout
        if age > limit:
            return (f'newest valid els/joint_states sample {age:.6f} s old > sensor_timeout '
                    f'{limit:g} s{self.clock.hint(age)}')
        return None

    def _torque_limit(self) -> str | None:
        tl, limit = abs(self.sample[1]), self.config.torque_limit
        return f'|Tl| = {tl:.3f} N·m > torque_limit {limit:g} N·m' if tl > limit else None

    def _command_timeout(self, now_ns: int) -> str | None:
        if not self.command_armed or self.command_ns is None:
            return None
        age, limit = _age(self.command_ns, now_ns), self.config.command_timeout
        return f'actuator/command {age:.6f} s old > command_timeout {limit:g} s' \
            if age > limit else None

    def _trip(self, cause: str, detail: str) -> float:
        """Latch 0 V with ``cause`` (the first cause is kept until a reset); 0 V."""
        if self.trip is None:
            self.trip = (cause, detail)
            self.trips += 1
        return 0.0

    def _core_fault(self, detail: str) -> float:
        """A failure of the core: counted, tripped as ``controller_fault``; 0 V."""
        self.core_errors += 1
        return self._trip('controller_fault', detail)

    # Start, stop, reset -------------------------------------------------------------------

    def start(self, now_ns: int) -> None:
        """The loop starts from rest: core reset, no trip, fresh inputs needed."""
        self._restart(now_ns)
        self.sample = self._last_stamp_ns = self.command_ns = self.reference_ns = None
        self.xd, self._last_tick_ns = 0.0, None
        self.window.restart()
        self.running = True

    def stop(self) -> None:
        """The loop stops (the window's span ends at the next report)."""
        self.running = False

    def persisting_causes(self, now_ns: int, command_has_publisher: bool) -> list[str]:
        """'cause: detail' of each trip that would come back at once (a command timeout
        only while actuator/command still has a publisher); empty: a reset may go ahead."""
        detail = self._sensor_timeout(now_ns)
        causes = [f'sensor_timeout: {detail}'] if detail is not None else []
        if detail is None and (detail := self._torque_limit()) is not None:
            causes.append(f'torque_limit: {detail}')
        if command_has_publisher and (detail := self._command_timeout(now_ns)) is not None:
            causes.append(f'command_timeout: {detail}; actuator/command still has a publisher')
        if self.conflict.active and self.config.input_conflict == 'trip':
            causes.append(f'input_conflict: {self.conflict.describe()}')
        return causes

    def input_publishers(self, topic: str, resolved: str, publishers: Sequence[str],
                         count: int = 0) -> None:
        """The graph check's publishers of ``topic`` (InputConflict.graph); a trip names them."""
        self.conflict.graph(topic, resolved, publishers, count)
        if self.trip is not None and self.trip[0] == 'input_conflict' and self.conflict.active:
            self.trip = ('input_conflict', self.conflict.describe())

    def reset(self, now_ns: int, command_has_publisher: bool) -> tuple[bool, str]:
        """Clear a trip and reset the core, unless a cause persists: (done, what happened)."""
        causes = self.persisting_causes(now_ns, command_has_publisher)
        if causes:
            return False, 'refused, cause persists: ' + '; '.join(causes)
        was = self.trip
        self._restart(now_ns)
        return True, 'reset; was tripped by ' + ': '.join(was) if was else 'reset (was not tripped)'

    def reset_adaptation(self) -> str:
        """The core back to its initial state (estimates, filters, integrals: its
        ``reset``), between ticks; a trip stays latched, the counts and the loss-of-control
        monitor are kept. What happened, with the estimates after and before."""
        was = adaptive_state(self.core)
        self.core.reset()
        kept = f'; still tripped by {self.trip[0]}' if self.trip is not None else ''
        return (f'adaptation reset to {format_state(adaptive_state(self.core))} '
                f'(was {format_state(was)}){kept}')

    def _restart(self, now_ns: int) -> None:
        """Core back to rest, trip cleared; a command watchdog whose source is gone
        (stale, no publisher) is disarmed until the next command."""
        self.core.reset()
        self._monitor.reset()
        self.trip = None
        if self.command_ns is not None and _age(self.command_ns, now_ns) > \
                self.config.command_timeout:
            self.command_ns = None

    # The loop -----------------------------------------------------------------------------

    def sample_stale(self, now_ns: int) -> bool:
        """No sample, or the newest valid one older than sensor_timeout (a tick is due
        when the loop is triggered by samples)."""
        return self.sample is None or _age(self.sample[0], now_ns) > self.config.sensor_timeout

    def tick(self, now_ns: int) -> float:
        """One control period at ``now_ns``: the voltage (V, finite, within
        ±voltage_limit) and :attr:`internals`. Never raises: a core failure trips."""
        self.ticks += 1
        if self.window.start_ns is None:  # the loop-rate window opens at the first tick
            self.window.open(now_ns, self.counts())
        # The loop itself was held up (the executor, the machine): the samples that came
        # meanwhile may still be queued behind this tick. This tick gives 0 V on a stale
        # sample but does not trip; the next one does if the sample is still stale.
        stalled = self._last_tick_ns is not None and (
            _age(self._last_tick_ns, now_ns) > 0.5 * self.config.sensor_timeout)
        self._last_tick_ns = now_ns
        try:
            u, internals = self._checked_step(now_ns, stalled)
            if internals is None:  # not stepped: the core's last internals, with this u
                internals = self._core_internals()
                internals[-1] = u
            self.internals = internals
        except Exception as exc:  # noqa: BLE001 - the loop must outlive any core failure
            u = self._core_fault(f'{type(exc).__name__}: {exc}')
            self.internals[-1] = u
        return u

    def _checked_step(self, now_ns: int, stalled: bool) -> tuple[float, list[float] | None]:
        """The core's voltage and internals when every input can be trusted; else 0 V
        and None (and a trip when the cause is a fault)."""
        cfg = self.config
        if self.trip is not None:
            self.tripped_ticks += 1
            return 0.0, None
        if self.conflict.active:
            if cfg.input_conflict == 'trip':
                return self._trip('input_conflict', self.conflict.describe()), None
            self.conflict_ticks, self._holding = self.conflict_ticks + 1, True
            return 0.0, None
        if self._holding:  # one publisher left: from rest, on samples that come from now on
            self._holding = False
            self._restart(now_ns)
            self.sample = self._last_stamp_ns = None
        sample = self.sample
        if sample is None:
            self.waiting_ticks += 1
            return 0.0, None
        detail = self._sensor_timeout(now_ns)
        if detail is not None:
            self.stale_ticks += 1
            return (0.0 if stalled else self._trip('sensor_timeout', detail)), None
        if self._suspect:
            self.conflict_ticks += 1
            return 0.0, None
        age = _age(sample[0], now_ns)
        self.max_sample_age = max(self.max_sample_age, age)
        self.window.add_age(age * cfg.rate_hz if age > 0.0 else 0.0)  # ahead: 0 periods
        detail = self._torque_limit()
        if detail is not None:
            return self._trip('torque_limit', detail), None
        detail = self._command_timeout(now_ns)
        if detail is not None:
            return self._trip('command_timeout', detail), None
        theta_d = self.theta_d
        if cfg.reference_mode == 'gradient':
            xd = cfg.reference_gradient * theta_d
        elif cfg.reference_mode == 'scenario':
            xd = self.played_xd
        elif self.reference_ns is not None and _age(self.reference_ns, now_ns) > \
                cfg.reference_timeout:
            if self.command_armed:  # after an orderly end xd = 0 is the plan, not a fault
                self.reference_stale_ticks += 1
            xd = 0.0
        else:
            xd = self.xd
        self.used_xd = xd
        u = self.core.step(ControlInput(sample[1], sample[2], sample[3], theta_d, xd), self._dt)
        internals = self._core_internals()
        if not (-cfg.voltage_limit <= u <= cfg.voltage_limit) or not math.isfinite(sum(internals)):
            return self._core_fault(f'core output u = {u!r} V or an internal not finite or '
                                    f'beyond ±voltage_limit'), None
        # Not among the causes a reset checks: after a reset the law starts from rest.
        trip = self._monitor.step(u, sample[1] - xd, self._dt)
        if trip is not None:
            return self._trip(*trip), None
        if abs(u) >= cfg.voltage_limit:
            self.saturated_ticks += 1
        return u, internals

    def _core_internals(self) -> list[float]:
        values = self.core.internals()
        return [float(values[k]) for k in INTERNAL_LABELS]
