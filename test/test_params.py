"""Declaring a node's ROS parameters from a table (ptss_aftc.ros.params) on a real node:
types, ranges and read-only in the descriptors, what the node then refuses, overrides
and whole numbers for doubles."""
from __future__ import annotations


from rcl_interfaces.msg import ParameterType
import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from fake_rig import Probe
from ptss_aftc.params.spec import ParameterError, ParamSpec, Validator
from ptss_aftc.ros.params import declare_table, descriptor, integers_as_doubles

pytestmark = pytest.mark.ros

TABLE = {s.name: s for s in (
    ParamSpec('gain', 0.5, '1/s', 'a gain', low=0.0, high=2.0),
    ParamSpec('count', 3, '', 'a count', low=1, high=10),
    ParamSpec('big', 7, '', 'no upper bound', low=0),
    ParamSpec('mode', 'a', '', 'a mode', choices=('a', 'b')),
    ParamSpec('den', (1.0, -0.5), '', 'polynomial'),
    ParamSpec('rate', 2000.0, 'Hz', 'loop rate', low=1.0, high=1e4, read_only=True),
    ParamSpec('on', True, '', 'a switch'),
    ParamSpec('cpus', '', '', 'CPU list'),
)}


@pytest.fixture
def probe():
    with Probe('params_probe', '/params') as p:
        yield p


def _node(probe: Probe, overrides=()) -> Node:
    return probe.add(Node('declared', context=probe.context, namespace='/params',
                          parameter_overrides=list(overrides)))


def test_every_entry_is_declared_with_its_default_and_a_described_range(probe):
    node = _node(probe)
    values = declare_table(node, TABLE)
    assert values == {k: s.default for k, s in TABLE.items()}
    gain = node.describe_parameter('gain')
    assert gain.type == ParameterType.PARAMETER_DOUBLE
    (fp,) = gain.floating_point_range
    assert (fp.from_value, fp.to_value) == (0.0, 2.0)
    assert '[1/s]' in gain.description and 'allowed: [0, 2]' in gain.description
    count = node.describe_parameter('count')
    assert (count.integer_range[0].from_value, count.integer_range[0].to_value) == (1, 10)
    assert node.describe_parameter('big').integer_range[0].to_value == 2 ** 63 - 1
    assert node.describe_parameter('mode').additional_constraints == 'one of: a, b'
    assert node.describe_parameter('den').type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(node.get_parameter('den').value) == [1.0, -0.5]
    assert node.describe_parameter('rate').read_only


def test_the_node_then_refuses_out_of_range_and_read_only_sets(probe):
    node = _node(probe)
    declare_table(node, TABLE)
    assert not node.set_parameters([Parameter('gain', value=2.5)])[0].successful
    assert not node.set_parameters([Parameter('count', value=0)])[0].successful
    assert not node.set_parameters([Parameter('rate', value=1000.0)])[0].successful
    assert node.set_parameters([Parameter('gain', value=1.5)])[0].successful


def test_defaults_replace_the_tables_and_overrides_win_whole_numbers_for_doubles(probe):
    node = _node(probe, [Parameter('gain', value=1), Parameter('den', value=[1, 0]),
                         Parameter('cpus', value=1)])
    values = declare_table(node, TABLE, {'gain': 0.25, 'count': 5})
    assert values['gain'] == 1.0 and node.get_parameter('gain').type_ == Parameter.Type.DOUBLE
    assert values['count'] == 5 and values['den'] == (1.0, 0.0) and values['cpus'] == '1'


def test_an_override_out_of_range_or_the_table_refuses_raises(probe):
    with pytest.raises(ParameterException):
        declare_table(_node(probe, [Parameter('gain', value=3.0)]), TABLE)
    table = {'den': ParamSpec('den', (1.0, -0.5), '', 'polynomial')}
    node = probe.add(Node('other', context=probe.context, namespace='/params',
                          parameter_overrides=[Parameter('den', value=[float('nan')])]))
    with pytest.raises(ParameterError):
        declare_table(node, table)


def test_integers_as_doubles_turns_whole_numbers_for_declared_doubles_only(probe):
    node = _node(probe)
    declare_table(node, TABLE)
    given = [Parameter('gain', value=1), Parameter('den', value=[2, 3]),
             Parameter('count', value=4), Parameter('undeclared', value=5)]
    out = integers_as_doubles(node, given)
    assert [(p.type_, p.value) for p in out[:2]] == [
        (Parameter.Type.DOUBLE, 1.0), (Parameter.Type.DOUBLE_ARRAY, [2.0, 3.0])]
    assert out[2].type_ == out[3].type_ == Parameter.Type.INTEGER


def test_descriptor_of_a_choice_has_no_numeric_range():
    d = descriptor(TABLE['mode'])
    assert d.type == ParameterType.PARAMETER_STRING
    assert not d.floating_point_range and not d.integer_range


def test_descriptor_states_a_validator_or_array_rule_beside_the_numeric_range():
    rule = Validator('odd whole numbers', lambda v: None if v % 2 == 1 else 'even')
    odd = ParamSpec('odd', 1.0, '1', 'an odd whole number', low=0.0, high=9.0, validator=rule)
    d = descriptor(odd)
    assert d.additional_constraints == '[0, 9]; odd whole numbers'
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 9.0)
    den = descriptor(ParamSpec('den', (1.0, 2.0), 's^k', 'a polynomial', length=(2, 4)))
    assert den.additional_constraints == '2 to 4 finite numbers'
    with pytest.raises(ParameterError, match='odd = 2.0 rejected: even; allowed'):
        odd.check(2.0)
