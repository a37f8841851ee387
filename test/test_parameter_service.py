"""The parameter tables' refusals through running nodes' parameter services (what
``ros2 param set`` does: rclpy's AsyncParameterClient from another node, real DDS):
the controller refuses each value that would divide by zero or flip a sign with the
table's reason and keeps ticking untripped; both nodes take a whole number for a
double; the simulator applies its one writable parameter live and refuses the rest."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64

from fake_rig import Probe, Rig
from test_parameter_table import BREAKING
from ptss_aftc.interface import MOTOR_VOLTAGE
from ptss_aftc.params.spec import ParameterError
from ptss_aftc.ros.controller_node import ControllerNode
from ptss_aftc.ros.qos import PUBLISHER_QOS
from ptss_sim.parameters import SIMULATOR_PARAMS
from ptss_sim.ros.simulator_node import SimulatorNode

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


def _ticking_untripped(rig: Rig) -> None:
    for _ in range(3):
        volts = rig.step(10.0, reference=20.0)
        assert volts != 0.0  # the law runs: 10 N·m below a 20 N·m reference
    assert rig.sup.trip is None and rig.sup.core_errors == 0


@pytest.mark.parametrize('values, words', [c for c in BREAKING
                                            if 'realtime.cpus' not in c[0]])  # read-only
def test_the_controller_refuses_each_breaking_value_and_keeps_ticking(rig, values, words):
    # Outside the descriptor's range rclpy answers before the table ('Parameter <name>
    # out of range Min: .., Max: .., value: ..'); otherwise the table's reason does.
    # Both name the parameter.
    params = [Parameter(n, value=list(v) if isinstance(v, tuple) else v)
              for n, v in values.items() if n != 'controller']
    rig.step(10.0, reference=20.0)
    before = {p.name: rig.ctl.get_parameter(p.name).value for p in params}
    result = rig.set_parameters(params, atomically=True)
    assert not result.successful and words[0] in result.reason, result.reason
    assert {n: rig.ctl.get_parameter(n).value for n in before} == before
    _ticking_untripped(rig)


def test_friction_smoothing_0_as_ros2_param_set_sends_it_is_refused_untripped(rig):
    # `ros2 param set /aftc_controller aftc.friction_smoothing 0` sends an INTEGER: the
    # pre-set callback makes it 0.0, the table refuses it (on main it was taken, and the
    # law raised ZeroDivisionError every tick: a controller_fault trip).
    rig.step(10.0, reference=20.0)
    (result,) = rig.set_parameters([Parameter('aftc.friction_smoothing', value=0)])
    assert not result.successful
    assert 'aftc.friction_smoothing out of range Min: 0.0001' in result.reason
    _ticking_untripped(rig)
    (result,) = rig.set_parameters([Parameter('aftc.friction_smoothing', value=1)])
    assert result.successful, result.reason
    param = rig.ctl.get_parameter('aftc.friction_smoothing')
    assert param.type_ == Parameter.Type.DOUBLE and param.value == 1.0
    rig.step(10.0, reference=20.0)  # applied from the next tick
    assert rig.sup.config.gains['aftc'].friction_smoothing == 1.0
    _ticking_untripped(rig)
    rig.set_parameters([Parameter('aftc.friction_smoothing', value=0.05)])


def test_a_controller_started_with_a_bad_cpu_list_is_refused_with_the_reason(rig):
    # realtime.cpus is read-only (applied once at start-up), so its validator acts there.
    with pytest.raises(ParameterError) as exc:
        ControllerNode(context=rig.context, namespace='/bad_cpus',
                       parameter_overrides=[Parameter('realtime.cpus', value='abc')])
    assert "realtime.cpus = 'abc' rejected: not a list of CPU numbers" in str(exc.value)


@pytest.fixture
def probe():
    with Probe('param_probe', '/param_service') as p:
        yield p


def _set(probe: Probe, params: list[Parameter]):
    client = AsyncParameterClient(probe.node, '/param_service/els_simulator')
    assert client.wait_for_services(5.0)
    future = client.set_parameters(params)
    assert probe.spin_until(future.done, 5.0)
    return future.result().results


def test_only_the_parameters_the_simulator_applies_live_are_writable():
    writable = {n for n, s in SIMULATOR_PARAMS.items() if not s.read_only}
    assert writable == {'lockstep_timeout'}, (
        f'{sorted(writable)}: a writable simulator parameter must be applied live '
        f'(SimulatorNode._apply_parameters, tested here) or read_only')


def test_a_running_simulator_takes_a_whole_number_timeout_and_applies_it_live(probe):
    sim = probe.add(SimulatorNode(autostart=False, context=probe.context,
                                  namespace='/param_service',
                                  parameter_overrides=[Parameter('lockstep', value=True),
                                                       Parameter('lockstep_timeout', value=30)]))
    assert sim.get_parameter('lockstep_timeout').value == 30.0  # a whole number at start
    voltage = probe.node.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
    assert probe.spin_until(lambda: voltage.get_subscription_count() >= 1)
    sim.start()
    voltage.publish(Float64(data=1.0))
    assert probe.spin_until(lambda: sim.steps == 1)
    (result,) = _set(probe, [Parameter('lockstep_timeout', value=3)])  # ros2 param set ... 3
    assert result.successful, result.reason
    param = sim.get_parameter('lockstep_timeout')
    assert param.type_ == Parameter.Type.DOUBLE and param.value == 3.0
    # Applied live: with no voltage coming, the step now times out after 0.1 s, not 30 s.
    (result,) = _set(probe, [Parameter('lockstep_timeout', value=0.1)])
    assert result.successful, result.reason
    assert probe.spin_until(lambda: sim.timeouts >= 1, 10.0)
    assert sim.steps >= 2


@pytest.mark.parametrize('name, value, words', [
    ('lockstep_timeout', 0.0, ['lockstep_timeout = 0.0 rejected', '(0, 3600]']),  # ROS allows 0
    ('lockstep_timeout', -1, ['lockstep_timeout']),
    ('plant.Ks', 1.0, ['read-only']),
])
def test_the_simulator_refuses_what_its_table_refuses(probe, name, value, words):
    sim = probe.add(SimulatorNode(autostart=False, context=probe.context,
                                  namespace='/param_service',
                                  parameter_overrides=[Parameter('lockstep', value=True)]))
    (result,) = _set(probe, [Parameter(name, value=value)])
    assert not result.successful
    for w in words:
        assert w in result.reason, f'{w!r} not in {result.reason!r}'
    assert sim.get_parameter('lockstep_timeout').value == 1.0
