"""Declaring ROS parameters from a parameter table (ptss_aftc.parameters.ParamSpec).

Shared by the controller and the simulator node; this module is where the table
meets rclpy.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.node import Node

from .parameters import ParamSpec, Value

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
    elif spec.kind is float:
        d.floating_point_range = [FloatingPointRange(from_value=spec.low, to_value=spec.high)]
    elif spec.kind is int:
        lo = -_INT_LIMIT if math.isinf(spec.low) else int(spec.low)
        hi = _INT_LIMIT if math.isinf(spec.high) else int(spec.high)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi)]
    return d


def ros_value(spec: ParamSpec, value: Value) -> Any:
    """A table value in the form ``declare_parameter`` takes (arrays as lists)."""
    return list(value) if spec.kind is tuple else value


def declare_table(node: Node, table: Mapping[str, ParamSpec],
                  defaults: Mapping[str, Value] | None = None) -> dict[str, Value]:
    """Declare every table entry on ``node`` and return the resulting values, checked.

    ``defaults`` replaces table defaults (e.g. a preset's gains); ``--ros-args``
    overrides still win.

    Raises:
        rclpy.exceptions.ParameterException: an override of the wrong type or out of
            the descriptor's range.
        ptss_aftc.parameters.ParameterError: an override the table rejects.
    """
    values: dict[str, Value] = {}
    for name, spec in table.items():
        default = spec.default if defaults is None else defaults.get(name, spec.default)
        param = node.declare_parameter(name, ros_value(spec, default), descriptor(spec))
        values[name] = spec.check(param.value)
    return values
