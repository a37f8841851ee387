"""Comments say why, not when: no comment or docstring of the product (ptss_aftc, ptss_sim,
config/) carries a date, a time stamp, a commit hash or an A/B comparison of figures.

History belongs in commit messages and docs/benchmarks.md; a comment or a constant's
docstring keeps the reason in words and its unit. The scan reads only what is prose:
comments (``tokenize``) and docstrings, i.e. every string that is a statement of its
own (``ast``: module, class, function and attribute docstrings), and the comments of the
YAML files in config/. String literals the code uses are not scanned.
"""
from __future__ import annotations

import ast
from functools import cache
import io
from pathlib import Path
import re
import tokenize

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ('ptss_aftc', 'ptss_sim')

_MONTH = (r'(?:Jan(?:uary)?|Feb(?:ruary)?|Mar(?:ch)?|Apr(?:il)?|May|June?|July?|Aug(?:ust)?'
          r'|Sep(?:t(?:ember)?)?|Oct(?:ober)?|Nov(?:ember)?|Dec(?:ember)?)\.?')
RULES: dict[str, re.Pattern[str]] = {
    'a date': re.compile(
        r'\b(?:19|20)\d\d-(?:0[1-9]|1[0-2])-(?:0[1-9]|[12]\d|3[01])\b'     # 2026-12-19
        rf'|\b{_MONTH} \d{{1,2}}(?:st|nd|rd|th)?,? (?:19|20)\d\d\b'           # Dec 19, 2026
        rf'|\b\d{{1,2}} {_MONTH},? (?:19|20)\d\d\b'                           # 19 December 2026
        rf'|\b{_MONTH} (?:19|20)\d\d\b'),                                     # December 2026
    'a time stamp': re.compile(
        r'\b(?:[01]?\d|2[0-3]):[0-5]\d(?::[0-5]\d)?\s?(?:UTC|GMT|CET|CEST)\b'),
    'an A/B comparison': re.compile(
        r'\bA/B\b'
        r'|\d+(?:[.,]\d+)?\s?(?:[µu]s|ms|s|%|×)?\s(?:against|vs\.?|versus|compared with)\s\d[\d.,]*'),
}
# A commit hash: 7 to 40 lower-case hex digits with at least one digit and one letter, as
# a word of its own, after a word that introduces a revision or set off by brackets,
# backticks or quotes (a bare hex word is too rare in prose to risk flagging code); an
# all-digit one only right after "commit", "hash", "sha" or "rev".
_HEX = re.compile(r'(?<![\w.@/-])([0-9a-f]{7,40})(?![\w/-])')
_REVISION_WORD = re.compile(
    r'\b(?:commits?|hash|sha1?|rev(?:ision)?|main|master|HEAD|branch|merge[ds]?|tag'
    r'|cherry-picked|reverted|fixed|since|before|after|at|on|in|of)\W{0,3}$', re.I)
_COMMIT_WORD = re.compile(r'\b(?:commits?|hash|sha1?|rev(?:ision)?)\W{0,3}$', re.I)
_OPENERS, _CLOSERS = '(`[\'"', ')`]\'",;:'


def _hashes(text: str) -> list[str]:
    found = []
    for m in _HEX.finditer(text):
        word = m.group(1)
        before, after = text[max(0, m.start() - 30):m.start()], text[m.end():m.end() + 1]
        if not re.search(r'[a-f]', word):
            if _COMMIT_WORD.search(before):
                found.append(word)
            continue
        if not re.search(r'\d', word):
            continue
        if (_REVISION_WORD.search(before) or (before[-1:] and before[-1] in _OPENERS)
                or (after and after in _CLOSERS)):
            found.append(word)
    return found


def problems(text: str) -> list[str]:
    """What ``text`` (one comment or docstring line) carries that belongs in history."""
    out = [f'{what} {m.group(0)!r}' for what, rule in RULES.items()
           for m in rule.finditer(text)]
    return out + [f'a commit hash {h!r}' for h in _hashes(text)]


def prose(source: str) -> list[tuple[int, str]]:
    """(line, text) of every comment and every docstring line of Python ``source``."""
    out = [(tok.start[0], tok.string) for tok in
           tokenize.generate_tokens(io.StringIO(source).readline)
           if tok.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            out += [(node.lineno + i, line)
                    for i, line in enumerate(node.value.value.splitlines())]
    return sorted(out)


def yaml_comments(text: str) -> list[tuple[int, str]]:
    """(line, text) of the comments of a YAML file (``#`` at a line's start or after a
    blank; the config files quote no ``#``)."""
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        m = re.search(r'(?:^|\s)(#.*)$', line)
        if m:
            out.append((i, m.group(1)))
    return out


def scan_python(source: str) -> list[tuple[int, str]]:
    return [(line, p) for line, text in prose(source) for p in problems(text)]


def scan_yaml(text: str) -> list[tuple[int, str]]:
    return [(line, p) for line, text in yaml_comments(text) for p in problems(text)]


@cache
def file_prose(path: Path) -> tuple[tuple[int, str], ...]:
    text = path.read_text(encoding='utf8')
    return tuple(yaml_comments(text) if path.suffix == '.yaml' else prose(text))


def product_files() -> list[Path]:
    py = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob('*.py'))]
    return py + sorted((ROOT / 'config').rglob('*.yaml'))


def test_no_product_comment_or_docstring_carries_history():
    found = []
    for path in product_files():
        found += [f'{path.relative_to(ROOT)}:{line}: {what}'
                  for line, text in file_prose(path) for what in problems(text)]
    assert not found, ('history in comments or docstrings (it belongs in the commit message '
                       'and docs/benchmarks.md; keep the reason in words):\n'
                       + '\n'.join(found))


def test_the_scan_reads_the_whole_product():
    files = product_files()
    names = {p.relative_to(ROOT).as_posix() for p in files}
    assert {'ptss_aftc/control/registry.py', 'ptss_sim/batch.py',
            'config/aftc_controller.yaml'} <= names
    assert sum(len(file_prose(p)) for p in files if p.suffix == '.py') > 1000
    assert sum(len(file_prose(p)) for p in files if p.suffix == '.yaml') > 10


INJECTED = {
    'dated comment': 'X = 1  # seen on CI, 2026-12-19\n',
    'dated attribute docstring': 'X = 1\n"""Pause (s); chosen 2026-12-20."""\n',
    'month-name date': 'def f():\n    """Measured on Dec 19, 2026."""\n',
    'day-month date': '# run of 19 December 2026\n',
    'month and year': 'class C:\n    """Since March 2026 the default."""\n',
    'time stamp': '"""Module: the soak at 09:19 UTC took the whole CPU."""\n',
    'commit in a comment': '# regressed in commit cad2ed8\n',
    'commit in parentheses': '# the node as it was (c0226cd)\n',
    'all-digit commit': '# reverted by commit 0974136\n',
    'commit in backticks': 'def f():\n    """As in `c0226cd`."""\n',
    'A/B figures': '# polled: 0.58 against 0.72 sim s per wall s\n',
    'A/B in µs': '"""Takes 4.9 µs vs 1.9 µs."""\n',
    'A/B named': '# interleaved A/B runs\n',
}


@pytest.mark.parametrize('source', INJECTED.values(), ids=INJECTED.keys())
def test_the_scan_finds_injected_history(source):
    assert scan_python(source), source


def test_the_scan_finds_history_in_a_yaml_comment():
    assert scan_yaml('a: 1  # measured 2026-12-19\n') == [(1, "a date '2026-12-19'")]
    assert scan_yaml('# at commit 05bed93\nb: 2\n')


CLEAN = {
    'hex in code': 'MASK = 0x7fffffff  # all but the sign bit\nSEED = "deadbee1"\n',
    'dated string literal': 'STAMP = "2026-12-19"\n',
    'ranges and figures': '# Figs. 8-9, Eq. 8-11, D1-D10, 0.2 → 15 Hz, a 5×5 matrix, 1-7 ticks\n',
    'a version': '"""Checked against rclpy 7.1.5 (Jazzy) and rosbags 0.11.9."""\n',
    'an address': '# e.g. tcp://HOST:8786 (default: a LocalCluster)\n',
    'a physical reason': ('"""Fast DDS\'s shared-memory health check sleeps 333 ms while '
                          'holding a lock."""\n'),
    'words against words': '# Tl against xd; the adaptive-vs-frozen table; a measured angle\n',
    'a time of day without zone': '# a 12:30 ratio\n',
    'hex words': '# decade, defaced, 1234567 samples, 2e-5 s, a cafe\n',
}


@pytest.mark.parametrize('source', CLEAN.values(), ids=CLEAN.keys())
def test_the_scan_passes_what_is_not_history(source):
    assert scan_python(source) == []
