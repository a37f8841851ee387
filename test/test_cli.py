"""ptss_aftc.cli: a usage error is one line on stderr with exit status 2; CliError is a
PtssError; a node executable's --help lists its params files, the ROS arguments and every
parameter of its table, and refuses anything but ROS arguments after --ros-args."""
from __future__ import annotations

import pytest

from ptss_aftc.cli import (SOURCE_CONFIG, CliError, OneLineParser, installed_config, node_parser,
                           yaml_value)
from ptss_aftc.errors import PtssError
from ptss_aftc.params.spec import ParamSpec


def _parser() -> OneLineParser:
    p = OneLineParser(prog='tool', description='a test tool')
    p.add_argument('bag')
    p.add_argument('--rate', type=float, default=2000.0, help='Hz')
    return p


@pytest.mark.parametrize('argv, reason', [
    ([], 'the following arguments are required: bag'),
    (['b', '--rate', 'fast'], "argument --rate: invalid float value: 'fast'"),
    (['b', '--colour'], 'unrecognized arguments: --colour'),
])
def test_usage_error_is_one_line_naming_the_tool_and_exits_2(argv, reason, capsys):
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == f'tool: error: {reason} (see --help)\n'


def test_help_still_prints_the_usage_and_exits_0(capsys):
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(['--help'])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: tool') and '--rate RATE' in out


def test_good_arguments_parse():
    args = _parser().parse_args(['run1', '--rate', '5000'])
    assert (args.bag, args.rate) == ('run1', 5000.0)


def test_cli_error_is_a_ptss_error_with_its_message():
    with pytest.raises(PtssError, match='^no bag at x$'):
        raise CliError('no bag at x')


# --- a node executable's --help ------------------------------------------------------------

TABLE = {s.name: s for s in [
    ParamSpec('rate_hz', 2000.0, 'Hz', 'control rate', low=10.0, high=20000.0, read_only=True),
    ParamSpec('mode', 'topic', '', 'where the reference comes from', choices=('topic', 'grad')),
    ParamSpec('cpus', '', '', 'CPU affinity'),
    ParamSpec('adapt', True, '', 'adaptive laws on ' + 'and more words ' * 12),
    ParamSpec('model.den', (1.0, 108.0), '', 'denominator'),
]}


def _node_help(capsys) -> str:
    parser = node_parser('my_node', 'What my node does.', TABLE,
                         {'my_node.yaml': 'the defaults', 'my_node_slow.yaml': 'slow machines'})
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(['--help'])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_a_node_help_gives_usage_params_files_ros_arguments_and_every_parameter(capsys):
    out = _node_help(capsys)
    assert out.startswith('usage: my_node [-h] [--ros-args ROS_ARGUMENTS ...]\n')
    assert 'What my node does.' in out
    assert '  my_node.yaml: the defaults\n  my_node_slow.yaml: slow machines\n' in out
    assert '$(ros2 pkg prefix --share ptss_aftc)/config/ (share/ptss_aftc/config/' in out
    assert f'source tree: {SOURCE_CONFIG}/' in out
    assert (SOURCE_CONFIG / 'els_simulator.yaml').is_file()
    for line in ('--ros-args --params-file FILE', '--ros-args -p NAME:=VALUE',
                 '--ros-args -r __ns:=/rig1', 'keys, /**/my_node,',
                 '--params-file $(ros2 pkg prefix --share ptss_aftc)/config/my_node.yaml'):
        assert line in out
    assert 'parameters (5, as in docs/parameters.md)' in out
    assert '  rate_hz = 2000.0 Hz  ([10, 20000]) read-only\n      control rate\n' in out
    assert '  mode = topic  (one of topic, grad)\n' in out
    assert '  cpus = ""  (any string)\n' in out
    assert '  model.den = [1.0, 108.0]  (finite numbers)\n' in out
    # A long description is wrapped under its parameter.
    adapt = out.split('  adapt = true  (true or false)\n', 1)[1].split('\n  model.den', 1)[0]
    assert adapt.count('\n') >= 1 and all(line.startswith('      ')
                                          for line in adapt.splitlines())


def test_a_node_parser_refuses_other_arguments_in_one_line_pointing_to_ros_args(capsys):
    parser = node_parser('my_node', 'x', TABLE, {'my_node.yaml': 'the defaults'})
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(['-p', 'rate_hz:=100.0'])
    assert exc.value.code == 2
    assert capsys.readouterr().err == ('my_node: error: unrecognized arguments: -p '
                                       'rate_hz:=100.0 (ROS arguments go after --ros-args; '
                                       'see --help)\n')
    assert parser.parse_args([]) is not None


def test_the_installed_config_is_found_through_the_ament_index(monkeypatch, tmp_path):
    share = tmp_path / 'share'
    (share / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (share / 'ament_index' / 'resource_index' / 'packages' / 'ptss_aftc').write_text('')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert installed_config() is None  # a package without share/ptss_aftc/config
    (share / 'ptss_aftc' / 'config').mkdir(parents=True)
    assert installed_config() == share / 'ptss_aftc' / 'config'
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'elsewhere'))
    assert installed_config() is None
    monkeypatch.delenv('AMENT_PREFIX_PATH')
    assert installed_config() is None


@pytest.mark.parametrize('value, text', [(True, 'true'), (False, 'false'), (3, '3'),
                                         (0.005, '0.005'), ('', '""'), ('auto', 'auto'),
                                         ((7328.0,), '[7328.0]')])
def test_values_are_shown_as_they_are_written_after_p(value, text):
    assert yaml_value(value) == text
