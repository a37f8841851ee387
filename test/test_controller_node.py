"""The controller node's own part on real DDS (test/fake_rig.py's rig on a test-owned
/clock): messages reach the supervisor as numbers, the tick publishes its voltage and
aftc/internal, a trip reaches /diagnostics and gives 0 V, the lifecycle gates ~/reset,
presets load through the parameter service, and a bad startup parameter ends the
process. The safety behaviour itself: test_supervisor.py and test_faults.py."""
from __future__ import annotations


from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, Float64MultiArray

from fake_rig import Probe, Rig, controller_process
from node_procs import stop
from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.interface import AFTC_INTERNAL, COMMAND_ACTIVE
from ptss_aftc.params.controller_params import preset_values
from ptss_aftc.ros.qos import LATCHED_QOS
from ptss_aftc.ros.controller_node import ControllerNode

pytestmark = pytest.mark.ros


@pytest.fixture
def rig():
    r = Rig({'internal_decimation': 2})
    yield r
    r.close()


def test_inputs_reach_the_supervisor_as_numbers_with_nanosecond_stamps(rig):
    rig.k = 2_000_000
    rig.tick_at(rig.now_ns)  # the clock at 1000 s first: no stamp ahead of it
    rig.step(12.5, command=0.02, reference=15.0)  # 1000.0005 s: seconds and nanoseconds
    assert rig.sup.sample == (rig.now_ns, 12.5, 0.0, 0.0)
    assert (rig.sup.theta_d, rig.sup.xd) == (0.02, 15.0)
    assert rig.sup.command_ns == rig.sup.reference_ns  # both at the clock of their arrival
    active = rig.node.create_publisher(Bool, COMMAND_ACTIVE, LATCHED_QOS)
    active.publish(Bool(data=False))
    assert rig.spin_until(lambda: not rig.sup.command_armed)


def test_the_tick_publishes_the_voltage_and_every_decimation_ticks_the_internals(rig):
    internals = rig.record(AFTC_INTERNAL, Float64MultiArray, 'data')
    layouts = rig.record(AFTC_INTERNAL, Float64MultiArray, 'layout')
    volts = [rig.step(10.0, reference=20.0) for _ in range(10)]
    assert rig.spin_until(lambda: len(internals) == 5)
    assert rig.sup.ticks == 10 and volts[-1] != 0.0
    last = list(internals[-1])
    assert last == rig.sup.internals and last[-1] == volts[-1]  # tick 10, the newest
    assert last[INTERNAL_LABELS.index('x1')] == 10.0 and last[INTERNAL_LABELS.index('xd')] == 20.0
    assert layouts[-1].dim[0].label == ','.join(INTERNAL_LABELS)


def test_a_trip_gives_0_V_and_an_error_on_diagnostics(rig):
    rig.step(10.0, reference=20.0)
    assert rig.step(300.0, reference=20.0) == 0.0
    while not rig.diagnostics and rig.k < 1100:  # 2 Hz of node time
        assert rig.step(10.0, reference=20.0) == 0.0
    status = next(s for s in rig.diagnostics if s.name.endswith('torque loop'))
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.ERROR and 'torque_limit' in status.message
    assert values['trip_cause'] == 'torque_limit' and values['state'] == 'active'
    assert 0 < int(values['tripped_ticks']) <= rig.sup.tripped_ticks


def test_reset_is_refused_unless_active_and_answered_when_active(rig):
    rig.step(10.0)
    assert rig.transition(Transition.TRANSITION_DEACTIVATE)
    answer = rig.reset()
    assert not answer.success and answer.message == 'refused: node is inactive, not active'
    assert rig.transition(Transition.TRANSITION_ACTIVATE)
    rig.wait_inputs_matched()
    rig.step(10.0)
    answer = rig.reset()
    assert answer.success and answer.message == 'reset (was not tripped)'


def test_a_preset_loads_its_gains_unless_given_in_the_same_call_from_the_next_tick(rig):
    rig.step(10.0)
    preset = preset_values('latency_tolerant')
    assert preset['aftc.loop_delay'] != rig.sup.config.gains['aftc'].loop_delay
    (res,) = rig.set_parameters([Parameter('aftc.preset', value='latency_tolerant')])
    assert res.successful, res.reason
    # A string parameter ('auto' or samples): the preset's 6 is declared as its text.
    assert rig.ctl.get_parameter('aftc.loop_delay').value == str(preset['aftc.loop_delay'])
    assert rig.sup.config.gains['aftc'].loop_delay != preset['aftc.loop_delay']  # not yet
    rig.step(10.0)
    assert rig.sup.config.gains['aftc'].loop_delay == preset['aftc.loop_delay']
    assert rig.sup.core.loop_delay == preset['aftc.loop_delay'] == 6  # explicit wins
    paper = preset_values('paper')
    res = rig.set_parameters([Parameter('aftc.preset', value='paper'),
                              Parameter('aftc.k1', value=0.07)], atomically=True)
    assert res.successful, res.reason
    assert rig.ctl.get_parameter('aftc.k1').value == 0.07 != paper['aftc.k1']
    assert rig.ctl.get_parameter('aftc.k2').value == paper['aftc.k2'] != preset['aftc.k2']
    (res,) = rig.set_parameters([Parameter('aftc.preset', value='bogus')])
    assert not res.successful and 'aftc.preset' in res.reason


def test_a_bad_startup_parameter_ends_the_process_with_exit_code_1():
    proc = controller_process('-p', 'voltage_limit:=-1.0')
    try:
        assert proc.wait(timeout=60.0) == 1
        out = proc.stdout.read()
        assert 'aftc_controller: bad parameter' in out and 'voltage_limit' in out
        assert 'Traceback' not in out
    finally:
        stop([proc])



def test_loop_delay_auto_is_zero_on_sim_time_and_a_number_set_live_wins(rig):
    assert rig.sup.core.loop_delay == 0  # the rig runs the controller on sim time
    assert 'sim time' in rig.ctl.loop_delay.values(rig.sup)['loop_delay_reason']
    # ros2 param set ... aftc.loop_delay 3 sends an INTEGER: taken as the string '3'.
    (res,) = rig.set_parameters([Parameter('aftc.loop_delay', value=3)])
    assert res.successful, res.reason
    rig.step(10.0)
    assert rig.sup.core.loop_delay == 3 and rig.ctl.get_parameter('aftc.loop_delay').value == '3'
    (res,) = rig.set_parameters([Parameter('aftc.loop_delay', value='auto')])
    assert res.successful, res.reason
    rig.step(10.0)
    assert rig.sup.core.loop_delay == 0
    for bad in ('fast', 21):
        (res,) = rig.set_parameters([Parameter('aftc.loop_delay', value=bad)])
        assert not res.successful and 'aftc.loop_delay' in res.reason, res.reason
    assert rig.sup.core.loop_delay == 0


def test_on_the_wall_clock_auto_starts_at_six_samples_until_the_latency_is_measured():
    probe = Probe('rt_delay', '/rt_delay')
    try:
        ctl = probe.add(ControllerNode(context=probe.context, namespace='/rt_delay',
                                       parameter_overrides=[Parameter('autostart', value=False)]))
        assert ctl.supervisor.core.loop_delay == 6 and ctl.loop_delay.resolver.measuring
        assert 'measured' in ctl.loop_delay.values(ctl.supervisor)['loop_delay_reason']
    finally:
        probe.close()
