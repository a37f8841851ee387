"""Declaring ROS parameters from a parameter table (ptss_aftc.params.spec.ParamSpec).

Shared by the controller and the simulator node; this module is where the table
meets rclpy.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ptss_aftc.params.spec import ParameterError, ParamSpec, Value
from ptss_aftc.ros.rclpy_shim import parameter_overrides

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          tuple: ParameterType.PARAMETER_DOUBLE_ARRAY}
_INT_LIMIT = 2 ** 63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of a table entry: type, description with unit and allowed
    values, numeric range, read-only flag."""
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind],
                            description=spec.full_description(), read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif spec.validator is not None or spec.kind is tuple:
        d.additional_constraints = spec.allowed()  # what a numeric range cannot state
    if spec.kind is float:
        d.floating_point_range = [FloatingPointRange(from_value=spec.low, to_value=spec.high)]
    elif spec.kind is int:
        lo = -_INT_LIMIT if math.isinf(spec.low) else int(spec.low)
        hi = _INT_LIMIT if math.isinf(spec.high) else int(spec.high)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi)]
    return d


def ros_value(spec: ParamSpec, value: Value) -> Any:
    """A table value in the form ``declare_parameter`` takes (arrays as lists)."""
    return list(value) if spec.kind is tuple else str(value) if spec.kind is str else value


def integers_as_doubles(node: Node, params: list[Parameter]) -> list[Parameter]:
    """``params`` with a whole number given for a declared double (or double array)
    turned into that double: ``ros2 param set /n k1 -1`` sends an INTEGER, which rclpy
    would refuse as the wrong type before the range check (and a whole number for a
    string, such as ``aftc.loop_delay 3``, its text). For a pre-set callback."""
    out = []
    for p in params:
        want = node.describe_parameter(p.name).type if node.has_parameter(p.name) else None
        if want == ParameterType.PARAMETER_DOUBLE and p.type_ == Parameter.Type.INTEGER:
            p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        elif (want == ParameterType.PARAMETER_DOUBLE_ARRAY
              and p.type_ == Parameter.Type.INTEGER_ARRAY):
            p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
        elif want == ParameterType.PARAMETER_STRING and p.type_ == Parameter.Type.INTEGER:
            p = Parameter(p.name, Parameter.Type.STRING, str(p.value))  # aftc.loop_delay 3
        out.append(p)
    return out


def checked_set(table: Mapping[str, ParamSpec], params: list[Parameter]) -> SetParametersResult:
    """An on-set callback's answer: each of ``params`` in ``table`` checked against its
    entry (the exclusive bounds, validators and array rules a ROS descriptor cannot
    state); refused with the entry's reason, which names parameter, value and what is
    allowed. Names outside the table (``use_sim_time``) are left to rclpy."""
    for p in params:
        if p.name in table:
            try:
                table[p.name].check(p.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)


def _override_as_double(node: Node, name: str, spec: ParamSpec) -> None:
    """A startup override (``-p k1:=1``, a params file's ``1``) that is a whole number
    for a double parameter becomes that double before it is declared (and for a string
    parameter, its text)."""
    overrides = parameter_overrides(node)
    given = overrides.get(name)
    if given is None:
        return
    if spec.kind is float and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
    elif spec.kind is tuple and given.type_ == Parameter.Type.INTEGER_ARRAY:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                    [float(v) for v in given.value])
    elif spec.kind is str and given.type_ == Parameter.Type.INTEGER:
        # realtime.cpus:=1 (or a params file's 1) parses as an INTEGER
        overrides[name] = Parameter(name, Parameter.Type.STRING, str(given.value))


def declare_table(node: Node, table: Mapping[str, ParamSpec],
                  defaults: Mapping[str, Value] | None = None) -> dict[str, Value]:
    """Declare every table entry on ``node`` and return the resulting values, checked.

    ``defaults`` replaces table defaults (e.g. a preset's gains); ``--ros-args``
    overrides still win, a whole number accepted for a double.

    Raises:
        rclpy.exceptions.ParameterException: an override of the wrong type or out of
            the descriptor's range.
        ptss_aftc.params.controller_params.ParameterError: an override the table rejects.
    """
    values: dict[str, Value] = {}
    for name, spec in table.items():
        default = spec.default if defaults is None else defaults.get(name, spec.default)
        _override_as_double(node, name, spec)
        param = node.declare_parameter(name, ros_value(spec, default), descriptor(spec))
        values[name] = spec.check(param.value)
    return values
