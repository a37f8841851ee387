"""The floor plan, read from the import graph (every import, deferred ones included).

- ptss_sim may import ptss_aftc, never the reverse;
- rclpy and the ROS message packages are imported only by modules under a ``ros``
  subpackage, and no module outside ``ros`` imports one inside;
- no import cycle between modules;
- no product module over 400 lines;
- every module has its own test file, ``test/test_<module>.py``;
- bench/ (not installed) may import both packages, ROS modules included; neither imports
  bench, and bench imports no test module (tests may import bench: test/node_procs.py
  starts nodes as bench.nodes does). The cycle and size rules cover bench too; its
  tests are test/test_bench.py and test/test_lockstep_floor.py, not one file per module;
- docs/architecture.md is generated from this graph (``python test/test_architecture.py``).
"""
from __future__ import annotations

import ast
from functools import cache
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ('ptss_aftc', 'ptss_sim')
BENCH = 'bench'
EVERYTHING = (*PACKAGES, BENCH)
ROS = ('rclpy', 'rcl_interfaces', 'sensor_msgs', 'std_msgs', 'std_srvs', 'diagnostic_msgs',
       'builtin_interfaces', 'rosgraph_msgs', 'lifecycle_msgs', 'rosidl_runtime_py')
MAX_LINES = 400


def modules(packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Module name -> file of every module of ``packages`` (default: the product's)."""
    out = {}
    for pkg in packages:
        for p in sorted((ROOT / pkg).rglob('*.py')):
            parts = p.relative_to(ROOT).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            out[name] = p
    return out


@cache  # a module is parsed once for all the tests
def imports(name: str, path: Path) -> frozenset[str]:
    """Every module ``name`` imports (absolute names; relative ones resolved)."""
    is_pkg = path.name == '__init__.py'
    package = name if is_pkg else name.rpartition('.')[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf8'))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - (node.level - 1)]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ''
            found.add(mod)
            found.update(f'{mod}.{a.name}' for a in node.names)  # `from pkg import module`
    return frozenset(found)


def project_edges(packages: tuple[str, ...] = PACKAGES) -> dict[str, set[str]]:
    mods = modules(packages)
    return {name: {m for m in imports(name, p) if m in mods and m != name}
            for name, p in mods.items()}


def in_ros(name: str) -> bool:
    return 'ros' in name.split('.')[1:]


def test_ptss_aftc_never_imports_ptss_sim():
    bad = {a: sorted(b for b in bs if b.startswith('ptss_sim'))
           for a, bs in project_edges().items() if a.startswith('ptss_aftc')}
    assert not {a: b for a, b in bad.items() if b}


def test_rclpy_only_under_ros():
    mods = modules()
    bad = {}
    for name, p in mods.items():
        ros = sorted(m for m in imports(name, p) if m.split('.')[0] in ROS)
        if ros and not in_ros(name):
            bad[name] = ros
    assert not bad, f'ROS imported outside a ros/ subpackage: {bad}'


def test_no_module_outside_ros_imports_one_inside():
    bad = {a: sorted(b for b in bs if in_ros(b)) for a, bs in project_edges().items()
           if not in_ros(a)}
    assert not {a: b for a, b in bad.items() if b}


def test_the_product_never_imports_bench():
    bad = {name: sorted(m for m in imports(name, p) if m.split('.')[0] == BENCH)
           for name, p in modules().items()}
    assert not {a: b for a, b in bad.items() if b}


def test_bench_imports_no_test_module():
    helpers = {p.stem for p in (ROOT / 'test').glob('*.py')} | {'test'}
    bad = {name: sorted(m for m in imports(name, p) if m.split('.')[0] in helpers)
           for name, p in modules((BENCH,)).items()}
    assert not {a: b for a, b in bad.items() if b}


def test_no_import_cycle():
    edges = project_edges(EVERYTHING)
    # A package's __init__ importing nothing, edges to a package mean its __init__.
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(edges[n]):
            if state.get(m) == 1:
                raise AssertionError('import cycle: ' + ' -> '.join(stack[stack.index(m):] + [m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(edges):
        if n not in state:
            visit(n)


@pytest.mark.parametrize('name', sorted(modules(EVERYTHING)))
def test_module_size(name):
    lines = len(modules(EVERYTHING)[name].read_text(encoding='utf8').splitlines())
    assert lines <= MAX_LINES, f'{name}: {lines} lines (at most {MAX_LINES})'


def test_every_module_has_its_own_test_file():
    missing = sorted(f'test/test_{p.stem}.py' for p in modules().values()
                     if p.name != '__init__.py' and not (ROOT / 'test' / f'test_{p.stem}.py').exists())
    assert not missing, f'no test file: {missing}'


def first_line(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding='utf8'))) or ''
    para = ' '.join(doc.split('\n\n')[0].split())
    return para.replace('|', '\\|')


def architecture_markdown() -> str:
    """docs/architecture.md: the layers, then each subpackage's modules (their docstring's
    first sentence) and what the subpackage imports, read from the import graph; bench
    and its investigations last."""
    mods, edges = modules(EVERYTHING), project_edges(EVERYTHING)
    groups: dict[str, list[str]] = {}
    for name in mods:
        pkg = name if mods[name].name == '__init__.py' else name.rpartition('.')[0]
        groups.setdefault(pkg, [])
        if mods[name].name != '__init__.py':
            groups[pkg].append(name)
    out = [(ROOT / 'docs' / 'architecture.head.md').read_text(encoding='utf8').rstrip(), '']
    for pkg in sorted(groups, key=lambda g: (g.split('.')[0] == BENCH, g)):
        deps = sorted({m.rpartition('.')[0] if mods[m].name != '__init__.py' else m
                       for n in groups[pkg] for m in edges[n]} - {pkg})
        out += [f'## `{pkg}`', '', first_line(mods[pkg]), '',
                'imports from: ' + (', '.join(f'`{d}`' for d in deps) or 'nothing of the project'), '',
                '| module | what |', '|---|---|']
        out += [f'| `{mods[n].relative_to(ROOT).as_posix()}` | {first_line(mods[n])} |'
                for n in groups[pkg]]
        out.append('')
    return '\n'.join(out)


def test_readme_map_of_the_code_matches_the_tree():
    """The README's "Where to start reading": every package directory has a row, every
    file a row names exists in it, and every file its reading path names exists."""
    readme = (ROOT / 'README.md').read_text(encoding='utf8')
    section = readme.split('## Where to start reading', 1)[1].split('\n## ', 1)[0]
    for path in re.findall(r'`((?:ptss_aftc|ptss_sim|test)/[\w/]+\.py)`', section):
        assert (ROOT / path).is_file(), f'README says to read {path}, not in the tree'
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip('|').split('|')]
        if line.startswith('| `') and len(cells) == 2:
            rows[cells[0].strip('`')] = cells[1]
    packages = {p.parent.relative_to(ROOT).as_posix() + '/' for p in modules().values()
                if p.name == '__init__.py'}
    assert packages <= set(rows), f'no row for {sorted(packages - set(rows))}'
    for path, what in rows.items():
        assert (ROOT / path).is_dir(), path
        for name in re.findall(r'`([\w.]+\.py)`', what):
            assert (ROOT / path / name).exists(), f'README names {path}{name}, not in the tree'
        if path.rstrip('/') in PACKAGES or path.startswith(PACKAGES):
            here = {p.name for p in (ROOT / path).glob('*.py') if p.name != '__init__.py'}
            named = set(re.findall(r'`([\w.]+\.py)`', what))
            assert named <= here


def test_architecture_doc_is_generated_from_the_graph():
    doc = (ROOT / 'docs' / 'architecture.md').read_text(encoding='utf8')
    assert doc == architecture_markdown(), 'regenerate: python test/test_architecture.py'


if __name__ == '__main__':
    (ROOT / 'docs' / 'architecture.md').write_text(architecture_markdown(), encoding='utf8')
