"""What the command-line tools share: the argparse base, a node executable's --help.

A node's ``--help`` lists its parameters (from their table), the params files that ship
and the ROS arguments; the node executables parse it before any ROS participant exists
(``ptss_aftc.ros.spinning.run_node``)."""
from __future__ import annotations

import argparse
from collections.abc import Mapping
import os
from pathlib import Path
import textwrap

from ptss_aftc.errors import PtssError
from ptss_aftc.params.spec import NO_UNIT, ParamSpec, Value

PACKAGE = 'ptss_aftc'
SOURCE_CONFIG = Path(__file__).resolve().parent.parent / 'config'
"""config/ of the source tree, when this module runs from one."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit status 2),
    without the usage block."""

    def error(self, message: str):
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


class NodeParser(OneLineParser):
    """The parser of a node executable: ``-h``/``--help`` only, the rest belongs to ROS
    after ``--ros-args``; a usage error says so (a ``-p`` without ``--ros-args`` is the
    usual slip)."""

    def error(self, message: str):
        self.exit(2, f'{self.prog}: error: {message} (ROS arguments go after --ros-args; '
                     'see --help)\n')


class CliError(PtssError):
    """A bad input or option of a command-line tool; the message is one line."""


def yaml_value(value: Value) -> str:
    """``value`` as it is written after ``-p name:=`` or in a params file."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, tuple):
        return '[' + ', '.join(repr(v) for v in value) + ']'
    if isinstance(value, str):
        return value or '""'
    return repr(value)


def parameter_listing(table: Mapping[str, ParamSpec], width: int = 92) -> str:
    """Every parameter of ``table``: ``name = default unit  (allowed)`` and ``read-only``
    on one line, its description indented below it (a bool or string shows no unit: its
    :data:`~ptss_aftc.params.spec.NO_UNIT` says only that it is not a quantity)."""
    lines = []
    for spec in table.values():
        unit = f' {spec.unit}' if spec.unit and spec.unit != NO_UNIT else ''
        allowed = 'any string' if spec.kind is str and not spec.choices else spec.allowed()
        ro = ' read-only' if spec.read_only else ''
        lines.append(f'  {spec.name} = {yaml_value(spec.default)}{unit}  ({allowed}){ro}')
        lines += textwrap.wrap(spec.description, width, initial_indent=' ' * 6,
                               subsequent_indent=' ' * 6)
    return '\n'.join(lines)


def installed_config() -> Path | None:
    """share/ptss_aftc/config of the first install prefix of ``AMENT_PREFIX_PATH`` (set by
    sourcing an install's setup.bash) whose ament index has the package, or None (none,
    or without that directory): the look-up of ament_index_python, without needing it."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        share = Path(prefix) / 'share'
        if prefix and (share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file():
            config = share / PACKAGE / 'config'
            return config if config.is_dir() else None
    return None


def node_parser(prog: str, description: str, table: Mapping[str, ParamSpec],
                params_files: Mapping[str, str]) -> NodeParser:
    """The ``--help`` parser of node executable ``prog``: its ``description``, the
    params files that ship for it (file name → what it is for), where they are, how to
    pass them, a namespace and single parameters, and every parameter of ``table``."""
    share = f'$(ros2 pkg prefix --share {PACKAGE})/config'
    places = [f'installed: {share}/ (share/{PACKAGE}/config/ of the install prefix)']
    found = installed_config()
    if found is not None:
        places.append(f'installed, found here: {found}/')
    if SOURCE_CONFIG.is_dir():
        places.append(f'source tree: {SOURCE_CONFIG}/')
    files = [f'  {name}: {purpose}' for name, purpose in params_files.items()]
    epilog = '\n'.join([
        f'params files (their keys, /**/{prog}, match the node in any namespace):', *files,
        *(f'  {p}' for p in places),
        '',
        'ROS arguments (everything after --ros-args goes to ROS; a later one wins):',
        '  --ros-args --params-file FILE   parameters from a YAML file',
        '  --ros-args -p NAME:=VALUE       one parameter',
        '  --ros-args -r __ns:=/rig1       the node, its topics and services in namespace /rig1',
        '  --ros-args -r __node:=NAME      another node name',
        f'  e.g. ros2 run {PACKAGE} {prog} --ros-args -r __ns:=/rig1 \\',
        f'           --params-file {share}/{next(iter(params_files))}',
        '',
        f'parameters ({len(table)}, as in docs/parameters.md): name = default unit  (allowed)',
        parameter_listing(table), ''])
    return NodeParser(prog=prog, usage='%(prog)s [-h] [--ros-args ROS_ARGUMENTS ...]',
                      description=textwrap.fill(description, 96), epilog=epilog,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
