"""The supervisor without ROS: each trip condition, the input checks, the stale-reference
rule, latching and reset, fed plain numbers and nanosecond stamps.

A scripted core stands in for the law where a test needs a given output (a voltage, an
exception, a NaN); the real default core where the test is about what the law is fed.
Times are node-clock nanoseconds at 2 kHz; the limits are the table defaults
(sensor_timeout 5 ms, command_timeout and reference_timeout 0.1 s, torque_limit
250 N·m, voltage_limit 10 V).
"""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput
from ptss_aftc.control.supervisor import Supervisor
from ptss_aftc.params.controller_params import ControllerConfig, retune

T_NS = 500_000
DT = T_NS * 1e-9
DEFAULTS = ControllerConfig.from_values({})


class ScriptedCore:
    """Returns ``u`` (or raises ``error``) and remembers every input and reset."""

    def __init__(self, u: float = 1.0) -> None:
        self.u, self.error, self.inputs, self.resets = u, None, [], 0
        self.internal = dict.fromkeys(INTERNAL_LABELS, 0.0)

    def step(self, inp: ControlInput, dt: float) -> float:
        if self.error is not None:
            raise self.error
        self.inputs.append((inp, dt))
        self.internal['u'] = self.u
        return self.u

    def internals(self) -> dict[str, float]:
        return dict(self.internal)

    def reset(self) -> None:
        self.resets += 1


def make(u: float = 1.0, **values) -> tuple[Supervisor, ScriptedCore]:
    core = ScriptedCore(u)
    sup = Supervisor(ControllerConfig.from_values(values), core, 0.5)
    sup.start(0)
    return sup, core


def feed(sup: Supervisor, k: int, torque: float = 10.0, stamp_k: int | None = None) -> bool:
    """A sample of period ``stamp_k`` (default k) arriving at period k."""
    ns = (k if stamp_k is None else stamp_k) * T_NS
    return sup.joint_states(['load_motor'], [0.1], [0.2], [torque], ns, k * T_NS)


def run(sup: Supervisor, first: int, last: int, **kw) -> list[float]:
    """A sample and a tick in each period first..last; the voltages."""
    out = []
    for k in range(first, last + 1):
        feed(sup, k, **kw)
        out.append(sup.tick(k * T_NS))
    return out


def test_before_any_sample_it_waits_at_0_V_without_a_trip_or_a_step():
    sup, core = make()
    assert [sup.tick(k * T_NS) for k in range(1, 50)] == [0.0] * 49
    assert sup.waiting_ticks == 49 and sup.trip is None and core.inputs == []


def test_a_trusted_tick_gives_the_laws_voltage_for_the_newest_inputs():
    sup, core = make(u=2.5)
    assert sup.command(0.01, 0) and sup.reference(20.0, 0)
    feed(sup, 1, torque=12.0)
    assert sup.tick(T_NS) == 2.5
    inp, dt = core.inputs[-1]
    assert (inp.torque, inp.theta_m, inp.omega_m, inp.theta_d, inp.xd) == (
        12.0, 0.1, 0.2, 0.01, 20.0)
    assert dt == pytest.approx(1.0 / DEFAULTS.rate_hz)
    assert sup.internals[-1] == 2.5


def test_a_sample_older_than_sensor_timeout_trips_and_one_at_it_does_not():
    sup, core = make()
    feed(sup, 1)
    assert [sup.tick(k * T_NS) for k in range(2, 12)] == [1.0] * 10  # 10 periods = 5 ms old
    assert sup.trip is None
    assert sup.tick(12 * T_NS) == 0.0
    cause, detail = sup.trip
    assert cause == 'sensor_timeout' and '0.005500 s old > sensor_timeout 0.005 s' in detail
    assert sup.stale_ticks == 1


def test_a_tick_late_by_more_than_half_sensor_timeout_gives_0_V_but_trips_only_on_the_next():
    sup, _ = make()
    run(sup, 1, 5)
    assert sup.tick(20 * T_NS) == 0.0 and sup.trip is None  # held up 7.5 ms: stalled
    assert sup.tick(21 * T_NS) == 0.0 and sup.trip[0] == 'sensor_timeout'


def test_torque_above_torque_limit_trips_and_at_it_does_not():
    sup, _ = make()
    assert run(sup, 1, 3, torque=250.0) == [1.0] * 3
    assert run(sup, 4, 4, torque=-250.5) == [0.0]
    assert sup.trip == ('torque_limit', '|Tl| = 250.500 N·m > torque_limit 250 N·m')


def test_command_timeout_trips_once_a_command_went_silent_and_never_before_one():
    sup, _ = make(command_timeout=0.01)
    run(sup, 1, 100)  # no command at all: no watchdog
    assert sup.trip is None
    sup.command(0.0, 100 * T_NS)
    run(sup, 101, 120)  # 20 periods = 10 ms: not older than it
    assert sup.trip is None
    assert run(sup, 121, 121) == [0.0] and sup.trip[0] == 'command_timeout'


def test_an_orderly_end_disarms_the_command_watchdog_and_true_arms_it_again():
    sup, _ = make(command_timeout=0.01)
    sup.command(0.0, 0)
    sup.command_active(False, T_NS)
    run(sup, 1, 200)
    assert sup.trip is None and not sup.command_armed
    sup.command_active(True, 200 * T_NS)
    run(sup, 201, 260)  # armed, but no command of the new test yet
    assert sup.trip is None
    sup.command(0.0, 260 * T_NS)
    run(sup, 261, 282)
    assert sup.trip is not None and sup.trip[0] == 'command_timeout'


def test_a_command_later_than_command_timeout_after_the_end_rearms_the_watchdog():
    sup, _ = make(command_timeout=0.01)
    sup.command_active(False, 0)
    sup.command(0.0, 10 * T_NS)  # 5 ms after the end: a queued one, still disarmed
    assert not sup.command_armed
    sup.command(0.0, 30 * T_NS)  # 15 ms after it: a new source
    assert sup.command_armed


@pytest.mark.parametrize('reason, args', [
    ('joint_states.wrong_joint', (['actuator'], [0.0], [0.0], [1.0])),
    ('joint_states.wrong_joint', ([], [], [], [])),
    ('joint_states.array_length', (['load_motor'], [0.0], [0.0], [])),
    ('joint_states.array_length', (['load_motor'], [0.0, 0.0], [0.0], [1.0])),
    ('joint_states.non_finite', (['load_motor'], [math.inf], [0.0], [1.0])),
    ('joint_states.non_finite', (['load_motor'], [0.0], [-math.inf], [1.0])),
    ('joint_states.non_finite', (['load_motor'], [0.0], [0.0], [math.nan])),
])
def test_a_bad_sample_is_counted_and_dropped(reason, args):
    sup, _ = make()
    feed(sup, 5)
    assert not sup.joint_states(*args, 6 * T_NS, 6 * T_NS)
    assert sup.rejected[reason] == 1 and sum(sup.rejected.values()) == 1
    assert sup.sample == (5 * T_NS, 10.0, 0.1, 0.2)


@pytest.mark.parametrize('topic', ['joint_states', 'command', 'reference'])
def test_malformed_bytes_are_counted_by_topic_and_change_nothing(topic):
    sup, _ = make()
    feed(sup, 5)
    before = (sup.sample, sup.theta_d)
    assert not sup.malformed(topic)
    assert sup.rejected[f'{topic}.malformed'] == 1 and sum(sup.rejected.values()) == 1
    assert (sup.sample, sup.theta_d) == before


def test_the_load_motor_joint_is_found_among_others():
    sup, _ = make()
    assert sup.joint_states(['actuator', 'load_motor'], [9.0, 0.1], [9.0, 0.2], [9.0, 3.0],
                            T_NS, T_NS)
    assert sup.sample == (T_NS, 3.0, 0.1, 0.2)


def test_stamps_going_backwards_or_ahead_of_the_clock_are_dropped():
    sup, _ = make()
    feed(sup, 10)
    assert not feed(sup, 11, stamp_k=9)
    assert sup.rejected['joint_states.stamp_backwards'] == 1
    assert feed(sup, 11, stamp_k=21)      # 5 ms ahead: not more than sensor_timeout
    assert not feed(sup, 12, stamp_k=23)  # 5.5 ms ahead
    assert sup.rejected['joint_states.stamp_future'] == 1


@pytest.mark.parametrize('value, reason', [(math.nan, 'command.non_finite'),
                                           (math.inf, 'command.non_finite')])
def test_a_non_finite_command_is_dropped_and_theta_d_kept(value, reason):
    sup, _ = make()
    sup.command(0.02, 0)
    assert not sup.command(value, T_NS)
    assert sup.rejected[reason] == 1 and sup.theta_d == 0.02 and sup.command_ns == 0


@pytest.mark.parametrize('value, reason', [(math.nan, 'reference.non_finite'),
                                           (-math.inf, 'reference.non_finite'),
                                           (250.1, 'reference.out_of_range')])
def test_a_bad_reference_is_dropped_and_xd_kept(value, reason):
    sup, _ = make()
    sup.reference(20.0, 0)
    assert not sup.reference(value, T_NS)
    assert sup.rejected[reason] == 1 and sup.xd == 20.0
    assert sup.reference(-250.0, T_NS)


def test_a_stale_reference_unloads_to_xd_0_without_a_trip_and_returns():
    sup, core = make(reference_timeout=0.01)
    sup.reference(20.0, 0)
    run(sup, 1, 20)
    assert core.inputs[-1][0].xd == 20.0 and sup.reference_stale_ticks == 0
    run(sup, 21, 30)
    assert core.inputs[-1][0].xd == 0.0 and sup.trip is None
    assert sup.reference_stale_ticks == 10
    sup.reference(20.0, 30 * T_NS)
    run(sup, 31, 31)
    assert core.inputs[-1][0].xd == 20.0


def test_after_an_orderly_end_a_stale_reference_is_not_counted():
    sup, core = make(reference_timeout=0.01)
    sup.reference(0.0, 0)
    sup.command_active(False, 0)
    run(sup, 1, 100)
    assert core.inputs[-1][0].xd == 0.0 and sup.reference_stale_ticks == 0


def test_gradient_mode_takes_xd_from_the_command():
    sup, core = make(**{'reference.mode': 'gradient', 'reference.gradient': 300.0})
    sup.command(0.05, 0)
    sup.reference(99.0, 0)
    run(sup, 1, 1)
    assert core.inputs[-1][0].xd == 300.0 * 0.05


def test_scenario_mode_takes_the_played_xd_and_ignores_the_topic():
    sup, core = make(**{'reference.mode': 'scenario'})
    sup.reference(99.0, 0)
    run(sup, 1, 1)
    assert core.inputs[-1][0].xd == 0.0  # nothing plays: unloaded
    sup.played_xd = 12.5
    run(sup, 2, 2)
    assert core.inputs[-1][0].xd == 12.5
    # Never stale: the node sets it each tick (a topic reference would be by now).
    run(sup, 3, 400)
    assert core.inputs[-1][0].xd == 12.5 and sup.reference_stale_ticks == 0


@pytest.mark.parametrize('fault', ['raises', 'nan', 'beyond_limit', 'nan_internal'])
def test_a_core_failure_trips_controller_fault_at_0_V_and_latches(fault):
    sup, core = make()
    run(sup, 1, 3)
    if fault == 'raises':
        core.error = ZeroDivisionError('injected')
    elif fault == 'nan_internal':
        core.internal['lambda1_hat'] = math.nan
    else:
        core.u = math.nan if fault == 'nan' else 10.5
    assert run(sup, 4, 4) == [0.0]
    assert sup.trip[0] == 'controller_fault' and sup.core_errors == 1
    assert sup.internals[-1] == 0.0
    core.error, core.u = None, 1.0
    core.internal['lambda1_hat'] = 0.0
    assert run(sup, 5, 10) == [0.0] * 6 and sup.tripped_ticks == 6 and sup.trips == 1


def test_a_voltage_held_at_the_limit_trips_loss_of_control_after_saturation_time():
    sup, _ = make(u=10.0)
    assert run(sup, 1, 100) == [10.0] * 100  # 50 ms: not longer than saturation_time
    assert sup.saturated_ticks == 100
    assert run(sup, 101, 101) == [0.0] and sup.trip[0] == 'loss_of_control'


def test_the_first_cause_is_kept_until_a_reset():
    sup, _ = make()
    run(sup, 1, 1, torque=300.0)
    sup.retune(DEFAULTS, lambda c, old, cfg: 1 / 0)  # a fault while tripped
    sup.apply_retune()
    assert sup.trip[0] == 'torque_limit' and sup.trips == 1 and sup.core_errors == 1


def test_reset_is_refused_while_the_cause_persists_and_restarts_the_core_once_it_is_gone():
    sup, core = make()
    run(sup, 1, 1, torque=300.0)
    done, message = sup.reset(T_NS, False)
    assert not done and message.startswith('refused, cause persists: torque_limit: |Tl| = 300')
    feed(sup, 2)
    resets = core.resets
    done, message = sup.reset(2 * T_NS, False)
    assert done and message.startswith('reset; was tripped by torque_limit: |Tl| = 300')
    assert sup.trip is None and core.resets == resets + 1
    assert run(sup, 3, 3) == [1.0]
    assert sup.reset(3 * T_NS, False) == (True, 'reset (was not tripped)')


def test_reset_is_refused_without_a_fresh_sample():
    sup, _ = make()
    done, message = sup.reset(0, False)
    assert not done and 'sensor_timeout' in message
    feed(sup, 1)
    done, message = sup.reset(12 * T_NS, False)
    assert not done and 'sensor_timeout: newest valid els/joint_states sample 0.005500 s' in message


def test_a_stale_command_refuses_a_reset_only_while_it_has_a_publisher_then_is_forgotten():
    sup, _ = make(command_timeout=0.01)
    sup.command(0.0, 0)
    run(sup, 1, 21)
    assert sup.trip[0] == 'command_timeout'
    done, message = sup.reset(21 * T_NS, True)
    assert not done and 'command_timeout' in message and 'publisher' in message
    assert sup.reset(21 * T_NS, False)[0]
    assert sup.command_ns is None  # the watchdog waits for the next command
    assert run(sup, 22, 100) == [1.0] * 79


def test_loss_of_control_does_not_refuse_a_reset_and_the_monitor_starts_over():
    sup, _ = make(u=10.0)
    run(sup, 1, 101)
    assert sup.trip[0] == 'loss_of_control'
    assert sup.reset(101 * T_NS, True)[0]
    assert run(sup, 102, 201) == [10.0] * 100  # a whole saturation_time again
    assert run(sup, 202, 202) == [0.0]


def test_start_forgets_the_inputs_and_restarts_from_rest():
    sup, core = make()
    sup.command(0.03, 0)
    sup.reference(20.0, 0)
    run(sup, 1, 1, torque=300.0)
    sup.start(10 * T_NS)
    assert sup.trip is None and sup.sample is None and sup.xd == 0.0
    assert sup.command_ns is None and sup.reference_ns is None and sup.theta_d == 0.03
    assert sup.tick(11 * T_NS) == 0.0 and sup.waiting_ticks == 1
    feed(sup, 9)  # a stamp before the last one seen before the start: taken
    assert sup.sample[0] == 9 * T_NS


def test_a_retune_applies_whole_at_the_next_apply_and_a_failing_move_trips():
    sup, core = make()
    new = ControllerConfig.from_values({'torque_limit': 100.0})
    sup.retune(new, lambda c, old, cfg: c)
    assert sup.config.torque_limit == 250.0
    sup.apply_retune()
    assert sup.config is new and run(sup, 1, 1, torque=150.0) == [0.0]

    sup, core = make()

    def broken(c, old, cfg):
        raise RuntimeError('no')

    sup.retune(new, broken)
    sup.apply_retune()
    assert sup.trip == ('controller_fault', 'RuntimeError: no') and sup.config is not new


def test_the_real_core_moved_by_retune_keeps_its_state():
    core = DEFAULTS.build()
    sup = Supervisor(DEFAULTS, core, 0.5)
    sup.start(0)
    sup.reference(20.0, 0)
    run(sup, 1, 200)
    lam = core.internals()['lambda1_hat']
    sup.retune(ControllerConfig.from_values({'aftc.k1': 0.12}), retune)
    sup.apply_retune()
    assert sup.core is core and core.gains.k1 == 0.12 and core.internals()['lambda1_hat'] == lam


def test_the_window_gets_each_ticks_sample_age_in_periods():
    sup, _ = make()
    for k in range(3, 13):
        feed(sup, k, stamp_k=k - 2)
        sup.tick(k * T_NS)
    w = sup.window.close(13 * T_NS, sup.counts(), True)
    assert w.ages == (2.0,) * 10 and w.increases['ticks'] == 9  # opened at the first tick
    assert sup.max_sample_age == pytest.approx(2 * DT)


def test_the_supervisor_imports_no_rclpy():
    code = 'import sys, ptss_aftc.control.supervisor; sys.exit(1 if "rclpy" in sys.modules else 0)'
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
