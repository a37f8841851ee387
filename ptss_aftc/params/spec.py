"""Declarative ROS parameter tables: one :class:`ParamSpec` per parameter (name,
default, unit, range or choices, description, read-only), checks, and the YAML and
Markdown generated from a table. ROS-free; ``ptss_aftc.ros.params`` declares a table
on a node.
"""
from __future__ import annotations

from dataclasses import Field, dataclass, fields, replace
import math
from typing import Any, Mapping, Sequence

import yaml

from ptss_aftc.errors import PtssError

Value = bool | int | float | str | tuple[float, ...]


class ParameterError(PtssError, ValueError):
    """A parameter value outside what its table entry allows."""


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    ``low``/``high`` bound numbers (inclusive; ``low_open`` makes the lower bound
    exclusive, for divisors); ``choices`` lists the allowed strings.
    """

    name: str
    default: Value
    unit: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = False

    @property
    def kind(self) -> type:
        """bool, int, float, str or tuple (a double array)."""
        return type(self.default)

    def allowed(self) -> str:
        """The allowed values, in words."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.kind is bool:
            return 'true or false'
        lo = '(' if self.low_open else '['
        rng = f'{lo}{self.low:g}, {self.high:g}]'
        return f'finite numbers in {rng}' if self.kind is tuple else f'{rng}'

    def full_description(self) -> str:
        unit = f' [{self.unit}]' if self.unit else ''
        return f'{self.description}{unit}; allowed: {self.allowed()}'

    def coerce(self, value: Any) -> Value:
        """``value`` in this parameter's type (ints accepted for doubles, sequences
        for arrays).

        Raises:
            ParameterError: the value has the wrong type.
        """
        kind = self.kind
        ok = True
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            value = float(value) if ok else value
        elif kind is str:
            ok = isinstance(value, str)
        else:
            try:
                value = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                ok = False
        if not ok:
            raise ParameterError(
                f'parameter {self.name} must be {kind.__name__ if kind is not tuple else "a double array"}, '
                f'got {value!r}')
        return value

    def check(self, value: Any) -> Value:
        """``value`` coerced and checked against the range or choices.

        Raises:
            ParameterError: naming the parameter, the value and what is allowed.
        """
        value = self.coerce(value)
        bad = False
        if self.choices:
            bad = value not in self.choices
        elif self.kind in (int, float):
            bad = not self._in_range(value)
        elif self.kind is tuple:
            bad = not value or not all(math.isfinite(v) and self._in_range(v) for v in value)
        if bad:
            raise ParameterError(
                f'parameter {self.name} = {value!r} rejected: allowed {self.allowed()}'
                + (f' {self.unit}' if self.unit and not self.choices else ''))
        return value

    def _in_range(self, v: float) -> bool:
        if math.isnan(v):
            return False
        return (v > self.low if self.low_open else v >= self.low) and v <= self.high


POSITIVE = dict(low=0.0, low_open=True)
NON_NEGATIVE = dict(low=0.0)


def parameter_name(prefix: str, f: Field) -> str:
    """The parameter of dataclass field ``f`` in group ``prefix``: ``prefix.<field>``, or
    the name its metadata gives (``parameter``)."""
    return f.metadata.get('parameter', f'{prefix}.{f.name}')


def group(prefix: str, obj: Any, skip: Sequence[str] = (),
          read_only: bool = False) -> list[ParamSpec]:
    """One parameter per field of the dataclass instance ``obj`` (see
    :func:`parameter_name`; default: the field's value), with the unit, range
    (``low``, ``high``, ``low_open``) and description of the field's metadata (a field
    without a description gets a generic one); fields in ``skip`` are left out."""
    specs = []
    for f in fields(obj):
        if f.name in skip:
            continue
        m = f.metadata
        desc = m.get('description', f'{type(obj).__name__}.{f.name} (see the core dataclass)')
        bounds = {k: m[k] for k in ('low', 'high', 'low_open') if k in m}
        specs.append(ParamSpec(parameter_name(prefix, f), getattr(obj, f.name), m.get('unit', ''),
                               desc, read_only=read_only, **bounds))
    return specs


def from_group(prefix: str, obj: Any, values: Mapping[str, Any]) -> Any:
    """The dataclass instance ``obj`` with every field whose parameter (see
    :func:`group`) is in ``values`` set to that value."""
    return replace(obj, **{f.name: values[parameter_name(prefix, f)] for f in fields(obj)
                           if parameter_name(prefix, f) in values})


def table(specs: Sequence[ParamSpec]) -> dict[str, ParamSpec]:
    """A parameter table, by name."""
    return {s.name: s for s in specs}


# Both nodes: applied once at start-up (ptss_aftc.ros.realtime), so read-only.
REALTIME_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('realtime.priority', 0, '', 'SCHED_FIFO priority of every thread of the process '
              '(1-99; 0: the default scheduler); not permitted: a WARN on /diagnostics',
              low=0, high=99, read_only=True),
    ParamSpec('realtime.cpus', '', '', 'CPU affinity of the process, CPU numbers and ranges '
              '("1", "0,2-3"; "": unchanged)', read_only=True),
    ParamSpec('realtime.lock_memory', False, '', 'mlockall(MCL_CURRENT | MCL_FUTURE): no page '
              'faults in the loop; not permitted: a WARN on /diagnostics', read_only=True),
    ParamSpec('realtime.gc', 'manual', '', 'garbage collector: manual = start-up heap frozen, '
              'no automatic collection (none inside a tick), collected from the 2 Hz timer; '
              'auto = Python\'s default', choices=('manual', 'auto'), read_only=True),
)


def defaults(table: Mapping[str, ParamSpec]) -> dict[str, Value]:
    """Every parameter's default, by name."""
    return {name: spec.default for name, spec in table.items()}


def checked(table: Mapping[str, ParamSpec], values: Mapping[str, Any]) -> dict[str, Value]:
    """The table's defaults updated with ``values``, each checked.

    Raises:
        ParameterError: an unknown name or a value its entry does not allow.
    """
    out = defaults(table)
    for name, value in values.items():
        if name not in table:
            raise ParameterError(f'unknown parameter {name!r}')
        out[name] = table[name].check(value)
    return out


def yaml_key(node_name: str) -> str:
    """The params-file key of ``node_name`` in any namespace (``/**/aftc_controller``):
    a bare ``aftc_controller:`` key matches only the node in the root namespace, so
    under ``-r __ns:=/rig1`` the file would be ignored without a word."""
    return f'/**/{node_name}'


def ros_yaml(node_name: str, table: Mapping[str, ParamSpec],
             values: Mapping[str, Value] | None = None, header: str = '') -> str:
    """The table's defaults (or ``values``, checked, where given) as a ``--params-file``
    YAML document for ``node_name`` in any namespace (dotted names nested), after
    ``header`` (comment lines)."""
    root: dict[str, Any] = {}
    for name, spec in table.items():
        d = root
        *parents, leaf = name.split('.')
        for p in parents:
            d = d.setdefault(p, {})
        value = spec.default if values is None else spec.check(values.get(name, spec.default))
        d[leaf] = list(value) if spec.kind is tuple else value
    return header + yaml.safe_dump({yaml_key(node_name): {'ros__parameters': root}},
                                   sort_keys=False, allow_unicode=True)


def flatten_ros_yaml(text: str, node_name: str) -> dict[str, Any]:
    """The parameters of ``node_name`` in a ``--params-file`` YAML text, dotted names
    (under its ``/**/node_name`` key, or a bare ``node_name`` key)."""
    doc = yaml.safe_load(text)
    doc = doc[yaml_key(node_name) if yaml_key(node_name) in doc else node_name]['ros__parameters']
    out: dict[str, Any] = {}

    def walk(prefix: str, d: Mapping[str, Any]) -> None:
        for k, val in d.items():
            name = f'{prefix}{k}'
            if isinstance(val, dict):
                walk(name + '.', val)
            else:
                out[name] = tuple(val) if isinstance(val, list) else val
    walk('', doc)
    return out


def markdown_table(table: Mapping[str, ParamSpec]) -> str:
    """The table as Markdown: name, default, unit, allowed values, read-only, description."""
    def fmt(v: Value) -> str:
        return ', '.join(f'{x:g}' for x in v) if isinstance(v, tuple) else (
            str(v).lower() if isinstance(v, bool) else f'{v:g}' if isinstance(v, float) else str(v))
    rows = ['| parameter | default | unit | allowed | read-only | description |',
            '|---|---|---|---|---|---|']
    for spec in table.values():
        rows.append(f'| `{spec.name}` | {fmt(spec.default)} | {spec.unit} | {spec.allowed()} | '
                    f'{"yes" if spec.read_only else ""} | {spec.description.replace("|", chr(92) + "|")} |')
    return '\n'.join(rows) + '\n'
