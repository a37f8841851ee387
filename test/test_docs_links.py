"""Every relative link in README.md and docs/*.md resolves: the file exists and, for a
``#anchor``, the Markdown file it names has a heading with that GitHub-style slug.

Slugs as GitHub makes them: the heading's text (a link's target dropped) lowercased,
every character removed that is not a letter, a mark, a digit, a connector (``_``), a
space or ``-`` (so code ticks, emphasis and other punctuation go), each space turned
into ``-``; a repeated slug gets ``-1``, ``-2``, ... in
order. Links inside fenced code blocks and code spans are not links.

The commands they give exist too: every ``make <target>`` is a target of the Makefile,
every ``python -m <module>`` of this project a module in the tree, every ``python
<path>.py`` a file (in code blocks and code spans, where commands are). ROS-free and fast.
"""
from __future__ import annotations

from pathlib import Path
import re
import unicodedata

import pytest

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r'^\s*(```|~~~)')
HEADING = re.compile(r'^ {0,3}(#{1,6})\s+(.*?)\s*#*\s*$')
CODE_SPAN = re.compile(r'(`+)(.+?)\1')
CODE_SPAN_WRAPPED = re.compile(r'(`+)((?:(?!\n\s*\n).)+?)\1', re.DOTALL)  # not over a blank line
INLINE_LINK = re.compile(r'!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+"[^"]*")?\s*\)')
REFERENCE_DEF = re.compile(r'^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$')
EXTERNAL = re.compile(r'^[a-z][a-z0-9+.-]*:', re.IGNORECASE)  # http:, https:, mailto:
MAKE = re.compile(r'(?<![\w-])make\s+((?:[A-Z_]+=\S+\s+)*)([a-z][\w-]*)')
PYTHON_M = re.compile(r'python3?\s+-m\s+((?:ptss_aftc|ptss_sim|bench)(?:\.\w+)*)')
PYTHON_FILE = re.compile(r'python3?\s+((?:test|examples|bench)/[\w/]+\.py)')


def documents() -> list[Path]:
    return [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]


def _prose_lines(text: str):
    """(line number, line) outside fenced code blocks."""
    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, line


def slug(heading: str) -> str:
    """GitHub's anchor for a heading's text (before the -1, -2 of repeats)."""
    text = re.sub(r'!?\[([^\]]*)\]\([^)]*\)', r'\1', heading)   # a link: its text
    kept = ''.join(c for c in text.lower()
                   if c in ' -' or unicodedata.category(c)[0] in 'LMN'
                   or unicodedata.category(c) == 'Pc')
    return kept.replace(' ', '-')


def anchors(text: str) -> set[str]:
    """Every heading anchor of a Markdown text, repeats numbered as GitHub numbers them."""
    seen: dict[str, int] = {}
    out = set()
    for _, line in _prose_lines(text):
        m = HEADING.match(line)
        if not m:
            continue
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f'{base}-{n}')
    return out


def links(text: str):
    """(line number, target) of every inline link, image and reference definition."""
    for number, line in _prose_lines(text):
        m = REFERENCE_DEF.match(line)
        if m:
            yield number, m.group(1)
            continue
        for m in INLINE_LINK.finditer(CODE_SPAN.sub('', line)):
            yield number, m.group(1)


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    """What does not resolve among the relative links of one Markdown file under root."""
    problems = []
    text = path.read_text(encoding='utf8')
    for number, target in links(text):
        if not target or EXTERNAL.match(target):
            continue
        file_part, _, anchor = target.partition('#')
        dest = (path.parent / file_part).resolve() if file_part else path
        where = f'{path.relative_to(root)}:{number}: {target}'
        if not dest.exists():
            problems.append(f'{where}: no file {dest}')
        elif anchor:
            if dest.suffix != '.md':
                problems.append(f'{where}: an anchor into a file that is not Markdown')
            elif anchor not in anchors(dest.read_text(encoding='utf8')):
                problems.append(f'{where}: no heading with anchor #{anchor} in {dest.name}')
    return problems


@pytest.mark.parametrize('path', documents(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves_anchors_included(path):
    problems = broken_links(path)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('heading, expected', [
    ('Two commands on a fresh machine', 'two-commands-on-a-fresh-machine'),
    ('Real loop: `make real-loop` (extra-torque test, a third drives)',
     'real-loop-make-real-loop-extra-torque-test-a-third-drives'),
    ('Sampling rate: the `paper` preset at 2, 5, 10 and 20 kHz',
     'sampling-rate-the-paper-preset-at-2-5-10-and-20-khz'),
    ('The 0.33 s stalls — Fast DDS', 'the-033-s-stalls--fast-dds'),
    ('`ptss_aftc.control`', 'ptss_aftccontrol'),
    ('See [the docs](docs/x.md) first', 'see-the-docs-first'),
])
def test_slugs_are_githubs(heading, expected):
    assert slug(heading) == expected


def test_repeated_headings_get_numbered_anchors_and_code_blocks_hold_none():
    text = '# A\n## The step\n```\n# not a heading\n```\n### The step\n## The step\n'
    assert anchors(text) == {'a', 'the-step', 'the-step-1', 'the-step-2'}


def test_a_broken_file_or_anchor_is_reported_and_code_is_not_read_as_links(tmp_path):
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'other.md').write_text('# Other\n## Part two\n', encoding='utf8')
    (tmp_path / 'README.md').write_text(
        '# Top\n'
        '[ok](docs/other.md) [ok](docs/other.md#part-two) [ok](#top) [web](https://x.org/a)\n'
        '[gone](docs/missing.md) [bad anchor](docs/other.md#part-three) [self](#nowhere)\n'
        '![image](docs/img/none.png) `[code](docs/missing.md)`\n'
        '```\n[fenced](docs/missing.md)\n```\n'
        '[ref]: docs/also_missing.md\n', encoding='utf8')
    problems = broken_links(tmp_path / 'README.md', tmp_path)
    assert [p.split(': ')[1] for p in problems] == [
        'docs/missing.md', 'docs/other.md#part-three', '#nowhere', 'docs/img/none.png',
        'docs/also_missing.md'], problems


def makefile_targets(root: Path = ROOT) -> set[str]:
    text = (root / 'Makefile').read_text(encoding='utf8')
    return set(re.findall(r'^([a-z][\w-]*):', text, flags=re.MULTILINE))


def code_texts(text: str):
    """(line number, text) of every fenced code line and every code span (a span may
    wrap over lines: its whitespace is joined), the places a reader copies commands from;
    in the order of the lines."""
    fenced = False
    prose, found = [], []
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
        elif fenced:
            found.append((number, line))
        else:
            prose.append((number, line))
    joined = '\n'.join(line for _, line in prose)
    starts = [0]
    for _, line in prose:
        starts.append(starts[-1] + len(line) + 1)
    for m in CODE_SPAN_WRAPPED.finditer(joined):
        index = max(i for i, start in enumerate(starts) if start <= m.start())
        found.append((prose[index][0], ' '.join(m.group(2).split())))
    return sorted(found, key=lambda item: item[0])


def missing_commands(path: Path, root: Path = ROOT) -> list[str]:
    """The make targets, project modules and scripts named in a Markdown file's code (its
    code blocks and code spans) that do not exist."""
    targets = makefile_targets(root)
    problems = []
    for number, code in code_texts(path.read_text(encoding='utf8')):
        where = f'{path.relative_to(root)}:{number}'
        for m in MAKE.finditer(code):
            if m.group(2) not in targets:
                problems.append(f'{where}: make {m.group(2)}: no such target in the Makefile')
        for m in PYTHON_M.finditer(code):
            base = root.joinpath(*m.group(1).split('.'))
            if not (base.with_suffix('.py').is_file() or (base / '__main__.py').is_file()):
                problems.append(f'{where}: python -m {m.group(1)}: no such module')
        for m in PYTHON_FILE.finditer(code):
            if not (root / m.group(1)).is_file():
                problems.append(f'{where}: python {m.group(1)}: no such file')
    return problems


@pytest.mark.parametrize('path', documents(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_make_target_module_and_script_named_exists(path):
    problems = missing_commands(path)
    assert not problems, '\n'.join(problems)


def test_the_readme_gives_the_two_commands_and_the_fast_lane():
    readme = (ROOT / 'README.md').read_text(encoding='utf8')
    for command in ('make demo', 'make test', 'make test-fast'):
        assert f'{command} ' in readme, command
    assert {'demo', 'test', 'test-fast'} <= makefile_targets()


def test_a_missing_target_module_or_script_is_reported(tmp_path):
    (tmp_path / 'Makefile').write_text('demo: x\n\techo\ntest-fast:\n', encoding='utf8')
    (tmp_path / 'pkg').mkdir()
    (tmp_path / 'ptss_sim').mkdir()
    (tmp_path / 'ptss_sim' / 'batch.py').write_text('', encoding='utf8')
    (tmp_path / 'README.md').write_text(
        '`make demo`, `make test-fast`, `make SOAK_PROFILE=no_rt demo`; would make sense;\n'
        '`make\nsoak`\n```sh\npython -m ptss_sim.batch --paper; python -m ptss_sim.gone\n'
        'python -m numpy\n```\n`python test/none.py`\n', encoding='utf8')
    problems = missing_commands(tmp_path / 'README.md', tmp_path)
    assert [p.split(': ')[:2] for p in problems] == [
        ['README.md:2', 'make soak'], ['README.md:5', 'python -m ptss_sim.gone'],
        ['README.md:8', 'python test/none.py']], problems
