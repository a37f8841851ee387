"""What /diagnostics says, built from a supervisor fed plain numbers (no DDS): level and
reason for each state, the keys docs/interface.md lists, when a line is logged, and
the message both nodes publish."""
from __future__ import annotations

from dataclasses import replace

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rclpy.clock import Clock, ClockType

from ptss_aftc.control.supervisor import REJECT_REASONS, Supervisor
from ptss_aftc.params.controller_params import ControllerConfig
from ptss_aftc.ros.diagnostics import LoopReport, publish, realtime_problems, status

T_NS = 500_000
WINDOW = 1000  # ticks in one 0.5 s report period at 2 kHz


def running(**values) -> Supervisor:
    """A supervisor started at 0, a fresh sample each tick for one report period."""
    config = ControllerConfig.from_values(values)
    sup = Supervisor(config, config.build(), 0.5)
    sup.start(0)
    for k in range(1, WINDOW + 1):  # Tl = xd: no saturation, reference fresh
        sup.reference(20.0, k * T_NS)
        sup.joint_states(['load_motor'], [0.0], [0.0], [20.0], k * T_NS, k * T_NS)
        sup.tick(k * T_NS)
    return sup


def build(sup: Supervisor, report: LoopReport | None = None, state: str = 'active',
          refused=(), now_ns: int = (WINDOW + 1) * T_NS):
    one, log = (report or LoopReport('aftc_controller: torque loop')).build(
        sup, now_ns, state, 'timer', list(refused))
    return one, {kv.key: kv.value for kv in one.values}, log


def test_a_loop_that_keeps_up_is_ok_with_every_documented_key():
    one, values, log = build(running())
    assert one.level == DiagnosticStatus.OK and one.message == 'running', one.message
    assert one.name == 'aftc_controller: torque loop' and one.hardware_id == 'els'
    assert log is None
    documented = ['state', 'trip_cause', 'trip_detail', 'loop_rate_hz', 'joint_states_age_s',
                  'command_age_s', 'reference_age_s', 'ticks', 'waiting_ticks', 'stale_ticks',
                  'tripped_ticks', 'saturated_ticks', 'core_errors', 'lambda1_hat',
                  'lambda2_hat', 'trigger', 'sample_age_p50_periods', 'sample_age_p99_periods',
                  'sample_age_max_periods', 'sample_age_count', 'realtime', 'dds_transport',
                  *(f'rejected.{r}' for r in REJECT_REASONS)]
    assert not [k for k in documented if k not in values]
    assert values['state'] == 'active' and values['trip_cause'] == 'none'
    assert values['ticks'] == str(WINDOW) and values['command_age_s'] == 'never'
    assert values['reference_age_s'] == f'{T_NS * 1e-9:.6f}'
    assert values['joint_states_age_s'] == f'{T_NS * 1e-9:.6f}'
    # 999 ticks after the one that opened the window, over the 1000 periods to the report.
    assert values['loop_rate_hz'] == '1998.0' and values['sample_age_count'] == str(WINDOW)
    assert values['realtime'] == 'applied' and values['trigger'] == 'timer'


def test_a_trip_is_an_error_naming_cause_and_detail_and_is_logged_once():
    sup = running()
    sup.joint_states(['load_motor'], [0.0], [0.0], [300.0], (WINDOW + 1) * T_NS,
                     (WINDOW + 1) * T_NS)
    sup.tick((WINDOW + 1) * T_NS)
    report = LoopReport('c')
    one, values, log = build(sup, report)
    assert one.level == DiagnosticStatus.ERROR
    assert one.message.startswith('TRIPPED at 0 V by torque_limit: |Tl| = 300.000 N·m')
    assert values['trip_cause'] == 'torque_limit' and '300.000' in values['trip_detail']
    assert log is not None and 'TRIPPED' in log
    assert build(sup, report)[2] is None  # the same trip is not logged again


def test_before_the_first_sample_it_warns_waiting():
    config = ControllerConfig.from_values({})
    sup = Supervisor(config, config.build(), 0.5)
    sup.start(0)
    sup.tick(T_NS)
    one, values, _ = build(sup)
    assert one.level == DiagnosticStatus.WARN
    assert one.message.startswith('waiting for els/joint_states (0 V)')
    assert values['joint_states_age_s'] == 'inf' and values['sample_age_count'] == '0'


def test_an_inactive_node_is_ok_and_says_it_does_not_publish():
    sup = running()
    sup.stop()
    one, values, _ = build(sup, state='inactive')
    assert one.level == DiagnosticStatus.OK and one.message == 'inactive: not publishing'
    assert values['loop_rate_hz'] == 'n/a'


def test_rejected_inputs_warn_with_their_count_in_the_window_and_are_logged():
    sup = running()
    report = LoopReport('c')
    build(sup, report)
    for _ in range(3):
        sup.command(float('nan'), 0)
    sup.reference(1e4, 0)
    one, values, log = build(sup, report, now_ns=(WINDOW + 2) * T_NS)
    assert one.level == DiagnosticStatus.WARN
    assert 'rejected inputs command.non_finite 3, reference.out_of_range 1' in one.message
    assert values['rejected.command.non_finite'] == '3' and log is not None


@pytest.mark.parametrize('values, latency, designed', [({'aftc.loop_delay': 3}, 0, 3),
                                                       ({}, 4, 4), ({}, 5, None)])
def test_sample_ages_above_loop_delay_warn(values, latency, designed):
    # The warning names the delay in use: the explicit one, or the one auto found.
    config = replace(ControllerConfig.from_values(values), latency=latency)
    sup = Supervisor(config, config.build(), 0.5)
    sup.start(0)
    for k in range(10, 110):
        sup.joint_states(['load_motor'], [0.0], [0.0], [10.0], (k - 5) * T_NS, k * T_NS)
        sup.tick(k * T_NS)
    one, values, _ = build(sup, now_ns=110 * T_NS)
    assert values['sample_age_p99_periods'] == '5.000'
    if designed is None:  # 5 periods old with a law designed for 5: no warning
        assert 'sample age p99' not in one.message
        return
    assert f'sample age p99 5.00 periods > aftc.loop_delay {designed}' in one.message
    assert one.level == DiagnosticStatus.WARN


def test_a_slow_loop_warns_with_its_rate():
    sup = running()
    one, _, _ = build(sup, now_ns=2 * WINDOW * T_NS)  # 999 ticks in about twice the time
    rate = (WINDOW - 1) / ((2 * WINDOW - 1) * T_NS * 1e-9)
    assert f'loop rate {rate:.1f} Hz < 0.95 · rate_hz' in one.message and rate < 1000.0


def test_refused_realtime_settings_warn_in_both_message_and_key():
    one, values, _ = build(running(), refused=['realtime.priority 80: not permitted'])
    assert one.level == DiagnosticStatus.WARN
    assert 'real-time settings not applied: realtime.priority 80: not permitted' in one.message
    assert values['realtime'] == 'realtime.priority 80: not permitted'
    assert realtime_problems([]) == []


class Collect:
    """A publisher's publish(), collecting."""

    def __init__(self) -> None:
        self.msgs: list = []

    def publish(self, msg) -> None:
        self.msgs.append(msg)


@pytest.mark.parametrize('values', [{'steps': 3, 'ok': True}, {}])
def test_status_and_publish_make_one_stamped_array_of_string_values(values):
    pub = Collect()
    publish(pub, Clock(clock_type=ClockType.SYSTEM_TIME),
            status(DiagnosticStatus.WARN, 'n: rig', 'hw', 'msg', values))
    (msg,) = pub.msgs
    assert isinstance(msg, DiagnosticArray) and msg.header.stamp.sec > 0
    (one,) = msg.status
    assert (one.level, one.name, one.hardware_id, one.message) == (
        DiagnosticStatus.WARN, 'n: rig', 'hw', 'msg')
    assert {kv.key: kv.value for kv in one.values} == {k: str(v) for k, v in values.items()}


def test_the_input_publishers_are_keys_and_a_hold_is_an_error_naming_them_logged_once():
    sup = running(input_conflict='hold')
    one, values, log = build(sup)
    assert values['input_conflict'] == 'hold' and values['input_conflicts'] == '0'
    assert values['publishers.els/joint_states'] == '' and values['conflict_ticks'] == '0'
    report = LoopReport('aftc_controller: torque loop')
    sup.input_publishers('joint_states', '/els/joint_states', ['/sim (gid 0a)', '/rogue (gid 0b)'])
    sup.tick((WINDOW + 1) * T_NS)
    one, values, log = build(sup, report, now_ns=(WINDOW + 2) * T_NS)
    assert one.level == DiagnosticStatus.ERROR
    assert one.message.startswith('holding 0 V (input_conflict hold): 2 publishers on '
                                  '/els/joint_states: /sim (gid 0a), /rogue (gid 0b)')
    assert values['publishers./els/joint_states'] == '/sim (gid 0a), /rogue (gid 0b)'
    assert values['input_conflicts'] == '1' and values['conflict_ticks'] == '1'
    assert log is not None and '/rogue (gid 0b)' in log
    assert build(sup, report, now_ns=(WINDOW + 3) * T_NS)[2] is None  # the same episode


def test_a_count_at_arrival_not_yet_named_says_so():
    sup = running()
    sup.command(0.0, (WINDOW + 1) * T_NS, 2)
    values = build(sup)[1]
    assert values['publishers.actuator/command'] == '2 (not yet named)'


def test_samples_from_another_clock_name_the_cause_without_a_trip():
    # use_sim_time true, samples stamped with wall time: refused as ahead of the clock.
    sup = running()
    sup.clock.sim_time, sup.clock.clock_publishers = True, 1
    now = (WINDOW + 1) * T_NS
    assert not sup.joint_states(['load_motor'], [0.0], [0.0], [0.0], now + 1797922080 * 10**9,
                                now)
    one, values, log = build(sup)
    assert one.level == DiagnosticStatus.WARN and sup.trip is None
    assert 'joint_states.stamp_future 1' in one.message
    assert 'use_sim_time is true' in one.message and 'use_sim_time:=false' in one.message


def test_the_clock_wait_status_is_a_warning_naming_use_sim_time():
    from ptss_aftc.ros.diagnostics import clock_wait_status
    one = clock_wait_status('aftc_controller: torque loop', 'active', 0)
    values = {kv.key: kv.value for kv in one.values}
    assert one.level == DiagnosticStatus.WARN
    assert one.message.startswith('waiting for /clock (use_sim_time is true)')
    assert values == {'state': 'active', 'clock': 'waiting for /clock', 'clock_publishers': '0'}


def test_the_loop_delay_keys_of_the_node_are_added_and_the_window_kept():
    # The node adds its loop-delay keys (delay_design.AutoLoopDelay.values) and reads
    # the closed window's sample-age p99 back for the next choice.
    report = LoopReport('aftc_controller: torque loop')
    one, _ = report.build(running(), (WINDOW + 1) * T_NS, 'active', 'timer', [],
                          {'loop_delay': '2', 'loop_delay_reason': 'auto: measured'})
    values = {kv.key: kv.value for kv in one.values}
    assert values['loop_delay'] == '2' and values['loop_delay_reason'] == 'auto: measured'
    assert report.window is not None and len(report.window.ages) > 0
