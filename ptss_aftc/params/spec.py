"""Declarative ROS parameter tables: one :class:`ParamSpec` per parameter (name,
default, unit, range or choices, description, read-only), checks, and the YAML and
Markdown generated from a table. ROS-free; ``ptss_aftc.ros.params`` declares a table
on a node.

A string or an array may carry a :class:`Validator` (a rule a range cannot state, such
as ``realtime.cpus``'s CPU list) and an array a length rule.

Units (:data:`UNIT_CONVENTION`): SI as in the paper; ``1`` for a dimensionless number;
``-`` for a value that is not a quantity (a switch, a choice, a text), which is what
an empty unit of a bool or string parameter becomes.
"""
from __future__ import annotations

from dataclasses import Field, dataclass, fields, replace
import math
from typing import Any, Callable, Mapping, Sequence

import yaml

from ptss_aftc.errors import PtssError

__all__ = ['Value', 'ParameterError', 'NO_UNIT', 'UNIT_CONVENTION', 'Validator',
           'ParamSpec', 'POSITIVE', 'NON_NEGATIVE', 'CPU_SETSIZE', 'parse_cpus', 'CPUS',
           'parameter_name', 'group', 'from_group', 'table', 'REALTIME_PARAMS', 'defaults',
           'checked', 'yaml_key', 'ros_yaml', 'flatten_ros_yaml', 'markdown_table']

Value = bool | int | float | str | tuple[float, ...]


class ParameterError(PtssError, ValueError):
    """A parameter value outside what its table entry allows."""


NO_UNIT = '-'
UNIT_CONVENTION = ('Units are SI, as in the paper; `1` marks a dimensionless number and `-` a '
                   'value that is not a quantity (a switch, a choice, a text).')


@dataclass(frozen=True)
class Validator:
    """A rule a range cannot state: ``text`` says what is allowed (it follows
    "allowed"), ``problem(value)`` what is wrong with a value of the right type, or
    None when it is allowed."""

    text: str
    problem: Callable[[Any], str | None]


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    ``low``/``high`` bound numbers and the elements of arrays (inclusive; ``low_open``
    makes the lower bound exclusive); ``choices`` lists the allowed strings; ``length``
    the (fewest, most) elements of an array; ``validator`` a rule beyond these (checked
    after them). A bool or string parameter given no unit has :data:`NO_UNIT`.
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
    length: tuple[int, int] | None = None
    validator: Validator | None = None

    def __post_init__(self) -> None:
        if not self.unit and self.kind in (bool, str):
            object.__setattr__(self, 'unit', NO_UNIT)

    @property
    def kind(self) -> type:
        """bool, int, float, str or tuple (a double array)."""
        return type(self.default)

    def allowed(self) -> str:
        """The allowed values, in words."""
        rule = f'; {self.validator.text}' if self.validator else ''
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.kind is bool:
            return 'true or false'
        if self.kind is str:
            return self.validator.text if self.validator else 'any text'
        lo = '(' if self.low_open else '['
        rng = f'{lo}{self.low:g}, {self.high:g}]'
        if self.kind is not tuple:
            return rng + rule
        n = '' if self.length is None else (
            f'{self.length[0]} to {self.length[1]} ' if self.length[0] != self.length[1]
            else f'{self.length[0]} ')
        within = '' if math.isinf(self.low) and math.isinf(self.high) else f' in {rng}'
        return f'{n}finite numbers{within}{rule}'

    def full_description(self) -> str:
        unit = f' [{self.unit}]' if self.unit and self.unit != NO_UNIT else ''
        return f'{self.description}{unit}; allowed: {self.allowed()}'

    def coerce(self, value: Any) -> Value:
        """``value`` in this parameter's type (ints accepted for doubles, a whole
        number's text for strings, sequences for arrays).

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
            if isinstance(value, int) and not isinstance(value, bool):
                value = str(value)  # a params file's 3 for a text parameter (aftc.loop_delay)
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
            lo, hi = self.length or (1, math.inf)
            bad = not (lo <= len(value) <= hi
                       and all(math.isfinite(v) and self._in_range(v) for v in value))
        reason = None if bad or self.validator is None else self.validator.problem(value)
        if bad or reason:
            unit = f' {self.unit}' if self.unit not in ('', '1', NO_UNIT) else ''
            raise ParameterError(
                f'parameter {self.name} = {value!r} rejected: {reason + "; " if reason else ""}'
                f'allowed {self.allowed()}{unit}')
        return value

    def _in_range(self, v: float) -> bool:
        if math.isnan(v):
            return False
        return (v > self.low if self.low_open else v >= self.low) and v <= self.high


POSITIVE = dict(low=0.0, low_open=True)
NON_NEGATIVE = dict(low=0.0)
CPU_SETSIZE = 1024  # CPUs a Linux affinity mask (glibc's cpu_set_t) can name


def parse_cpus(text: str) -> tuple[int, ...]:
    """``'1'``, ``'0,1'``, ``'2-3'`` → CPU numbers; ``''`` → () (affinity unchanged).

    Raises:
        ParameterError: not a list of CPU numbers (below :data:`CPU_SETSIZE`) and ranges.
    """
    cpus: set[int] = set()
    try:
        for part in filter(None, (p.strip() for p in text.split(','))):
            lo, dash, hi = part.partition('-')
            first, last = int(lo), int(hi if dash else lo)
            if first < 0 or last < first or last >= CPU_SETSIZE:
                raise ValueError(part)
            cpus.update(range(first, last + 1))
    except ValueError:
        raise ParameterError(f'parameter realtime.cpus = {text!r} rejected: allowed {CPUS.text}'
                             ) from None
    return tuple(sorted(cpus))


def _cpus_problem(text: str) -> str | None:
    try:
        parse_cpus(text)
    except ParameterError:
        return 'not a list of CPU numbers and ranges'
    return None


CPUS = Validator(f'CPU numbers 0-{CPU_SETSIZE - 1} and ranges separated by commas (e.g. "1" or '
                 f'"0,2-3"), or "" for no change', _cpus_problem)


def parameter_name(prefix: str, f: Field) -> str:
    """The parameter of dataclass field ``f`` in group ``prefix``: ``prefix.<field>``, or
    the name its metadata gives (``parameter``)."""
    return f.metadata.get('parameter', f'{prefix}.{f.name}')


def group(prefix: str, obj: Any, skip: Sequence[str] = (),
          read_only: bool = False) -> list[ParamSpec]:
    """One parameter per field of the dataclass instance ``obj`` (see
    :func:`parameter_name`; default: the field's value), with the unit, range
    (``low``, ``high``, ``low_open``), ``length`` and ``validator`` and description of
    the field's metadata (a field without a unit or description gets none:
    test_parameter_table.py names it); fields in ``skip`` are left out."""
    specs = []
    for f in fields(obj):
        if f.name in skip:
            continue
        m = f.metadata
        desc = m.get('description', '')
        bounds = {k: m[k] for k in ('low', 'high', 'low_open', 'length', 'validator') if k in m}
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
    ParamSpec('realtime.priority', 0, '1', 'SCHED_FIFO priority of every thread of the process '
              '(1-99; 0: the default scheduler); not permitted: a WARN on /diagnostics',
              low=0, high=99, read_only=True),
    ParamSpec('realtime.cpus', '', '', 'CPU affinity of the process, CPU numbers and ranges '
              '("1", "0,2-3"; "": unchanged)', read_only=True, validator=CPUS),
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
