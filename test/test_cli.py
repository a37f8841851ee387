"""ptss_aftc.cli: a usage error is one line on stderr with exit status 2; CliError is a
PtssError."""
from __future__ import annotations

import pytest

from ptss_aftc.cli import CliError, OneLineParser
from ptss_aftc.errors import PtssError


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
