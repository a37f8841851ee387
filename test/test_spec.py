"""The declarative parameter tables (ptss_aftc.params.spec): checks that refuse a bad
value naming parameter, value and range; groups read from dataclass field metadata and
back; the params-file YAML round trip; the Markdown table."""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import pytest

from ptss_aftc.params.spec import (ParameterError, ParamSpec, checked, defaults,
                                   flatten_ros_yaml, from_group, group, markdown_table,
                                   ros_yaml, table)


@dataclass(frozen=True)
class Motor:
    """A dataclass as the core writes them: parameter metadata on its fields."""

    Jm: float = field(default=0.045, metadata=dict(
        unit='kg·m²', low=0.0, low_open=True, description='inertia'))
    poles: int = field(default=2, metadata=dict(low=1, high=8, description='pole pairs'))
    den: tuple[float, ...] = field(default=(1.0, 2.0), metadata=dict(
        parameter='model.den', description='denominator'))
    on: bool = True
    note: str = field(default='x', metadata=dict(description='skipped'))


def test_group_reads_unit_range_and_description_from_the_field_metadata():
    specs = table(group('motor', Motor(), skip=('note',), read_only=True))
    assert list(specs) == ['motor.Jm', 'motor.poles', 'model.den', 'motor.on']
    jm = specs['motor.Jm']
    assert (jm.default, jm.unit, jm.low, jm.low_open, jm.description) == (
        0.045, 'kg·m²', 0.0, True, 'inertia')
    assert jm.read_only and specs['motor.poles'].kind is int
    # A field without metadata gets no description, and a bool the unit "-" (not a
    # quantity); test_parameter_table.py names what such an entry lacks.
    assert (specs['motor.on'].description, specs['motor.on'].unit) == ('', '-')


def test_from_group_sets_the_fields_whose_parameters_are_given():
    m = from_group('motor', Motor(), {'motor.Jm': 0.05, 'model.den': (1.0, 3.0), 'other': 1})
    assert m == Motor(Jm=0.05, den=(1.0, 3.0))
    assert from_group('motor', Motor(), {}) == Motor()


@pytest.mark.parametrize('value, words', [
    (0.0, ['motor.Jm', '0.0', '(0, inf]', 'kg·m²']),
    (-1.0, ['motor.Jm', '-1.0']),
    (math.nan, ['motor.Jm', 'nan']),
    ('heavy', ['motor.Jm', 'float', 'heavy']),
    (True, ['motor.Jm', 'float']),
])
def test_a_bad_value_is_refused_naming_parameter_value_and_range(value, words):
    spec = table(group('motor', Motor()))['motor.Jm']
    with pytest.raises(ParameterError) as exc:
        spec.check(value)
    for w in words:
        assert w in str(exc.value)


def test_integers_become_doubles_and_arrays_must_be_finite():
    specs = table(group('motor', Motor()))
    assert specs['motor.Jm'].check(1) == 1.0 and type(specs['motor.Jm'].check(1)) is float
    assert specs['model.den'].check([1, 2]) == (1.0, 2.0)
    with pytest.raises(ParameterError, match='model.den'):
        specs['model.den'].check([1.0, math.inf])
    with pytest.raises(ParameterError, match='motor.poles'):
        specs['motor.poles'].check(9)
    with pytest.raises(ParameterError, match='one of a, b'):
        ParamSpec('mode', 'a', '', 'mode', choices=('a', 'b')).check('c')


def test_checked_fills_defaults_and_refuses_unknown_names():
    specs = table(group('motor', Motor()))
    assert checked(specs, {'motor.poles': 3}) == {**defaults(specs), 'motor.poles': 3}
    with pytest.raises(ParameterError, match="unknown parameter 'motor.Km'"):
        checked(specs, {'motor.Km': 1.0})


def test_params_file_round_trips_under_the_any_namespace_key():
    specs = table(group('motor', Motor()))
    values = {**defaults(specs), 'motor.Jm': 0.06, 'model.den': (1.0, 5.0)}
    text = ros_yaml('node', specs, values, header='# made here\n')
    assert text.startswith('# made here\n/**/node:\n  ros__parameters:\n')
    assert flatten_ros_yaml(text, 'node') == values
    with pytest.raises(ParameterError, match='motor.poles'):
        ros_yaml('node', specs, {'motor.poles': 0})


def test_markdown_table_has_one_row_per_parameter_and_escapes_pipes():
    specs = table([ParamSpec('a', 1.5, 'V', 'x | y', low=0.0, read_only=True),
                   ParamSpec('b', (1.0, 2.0), '', 'array')])
    rows = markdown_table(specs).splitlines()
    assert rows[2] == '| `a` | 1.5 | V | [0, inf] | yes | x \\| y |'
    assert rows[3] == '| `b` | 1, 2 |  | finite numbers |  | array |'
    assert len(rows) == 4
