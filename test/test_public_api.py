"""The public modules declare their API in ``__all__``: every name listed exists, every
public name the module defines is listed (a helper that is not API gets a leading
underscore), ``from module import *`` gives every name the repository imports from it,
and nothing private is imported from it across modules. No ROS.
"""
from __future__ import annotations

import ast
from functools import cache
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# The API docs/architecture.md and the README name, and each subpackage's main modules.
PUBLIC_MODULES = (
    'ptss_aftc.interface', 'ptss_aftc.errors',
    'ptss_aftc.control.contract', 'ptss_aftc.control.control_input',
    'ptss_aftc.control.aftc', 'ptss_aftc.control.aftc_kernel', 'ptss_aftc.control.lti',
    'ptss_aftc.control.registry', 'ptss_aftc.control.aftc_gains',
    'ptss_aftc.control.baselines', 'ptss_aftc.control.fuzzy', 'ptss_aftc.control.margins',
    'ptss_aftc.control.adrc', 'ptss_aftc.control.dob', 'ptss_aftc.control.loop_parts',
    'ptss_aftc.control.supervisor', 'ptss_aftc.control.loss_of_control',
    'ptss_aftc.params.spec', 'ptss_aftc.params.controller_params',
    'ptss_aftc.loading.scenarios', 'ptss_aftc.loading.metrics', 'ptss_aftc.loading.analysis',
    'ptss_aftc.loading.bag_reader', 'ptss_aftc.loading.bag_writer',
    'ptss_aftc.lab.frequency_response', 'ptss_aftc.lab.tf_fit', 'ptss_aftc.lab.bandwidth',
    'ptss_sim.parameters', 'ptss_sim.batch', 'ptss_sim.plant', 'ptss_sim.actuator',
    'ptss_sim.closed_loop.studies', 'ptss_sim.closed_loop.study_runs',
    'ptss_sim.closed_loop.tune_baselines', 'ptss_sim.closed_loop.lab_baselines',
    'ptss_sim.closed_loop.robustness_study', 'ptss_sim.closed_loop.study_spec',
)


def source_of(module: str) -> str:
    return (ROOT / (module.replace('.', '/') + '.py')).read_text(encoding='utf8')


def defined_public_names(source: str) -> list[str]:
    """The names a module's top level defines (def, class, assignment), without a leading
    underscore, in order."""
    names = []
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.append(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                names += [n.id for n in ast.walk(t) if isinstance(n, ast.Name)]
    return [n for n in dict.fromkeys(names) if not n.startswith('_')]


def unlisted(source: str, listed: list[str]) -> list[str]:
    """Public names ``source`` defines that ``listed`` (its __all__) leaves out."""
    return [n for n in defined_public_names(source) if n not in listed]


@cache
def imported_names() -> dict[str, set[str]]:
    """module -> the names any file of the repository imports from it with ``from``."""
    out: dict[str, set[str]] = {}
    files = [p for d in ('ptss_aftc', 'ptss_sim', 'test', 'bench', 'examples')
             for p in (ROOT / d).rglob('*.py')]
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf8'))):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                out.setdefault(node.module, set()).update(a.name for a in node.names)
    return out


@pytest.mark.parametrize('module', PUBLIC_MODULES)
def test_public_module_declares_all_and_every_listed_name_exists(module):
    mod = importlib.import_module(module)
    listed = getattr(mod, '__all__', None)
    assert isinstance(listed, list) and listed, f'{module} has no __all__ list'
    assert all(isinstance(n, str) for n in listed)
    assert len(set(listed)) == len(listed), f'{module}.__all__ lists a name twice'
    missing = [n for n in listed if not hasattr(mod, n)]
    assert not missing, f'{module}.__all__ lists names it does not have: {missing}'


@pytest.mark.parametrize('module', PUBLIC_MODULES)
def test_every_public_name_a_module_defines_is_in_its_all(module):
    left_out = unlisted(source_of(module), importlib.import_module(module).__all__)
    assert not left_out, (f'{module} defines {left_out} without a leading underscore but '
                          'leaves them out of __all__: list them, or make them private')


@pytest.mark.parametrize('module', PUBLIC_MODULES)
def test_star_import_gives_what_the_repository_imports(module):
    namespace: dict[str, object] = {}
    exec(f"from {module} import *", namespace)
    used = imported_names().get(module, set())
    private = sorted(n for n in used if n.startswith('_'))
    assert not private, f'private names imported from {module}: {private}'
    assert used <= namespace.keys(), f'not in {module}.__all__: {sorted(used - namespace.keys())}'


def test_the_check_catches_a_public_name_left_out_of_all():
    source = ('import os\n__all__ = ["f"]\nLIMIT = 1.0\n_SCALE = 2\n'
              'def f(): pass\nclass Box: pass\n')
    assert unlisted(source, ['f']) == ['LIMIT', 'Box']
    assert unlisted(source, ['LIMIT', 'f', 'Box']) == []


def test_the_repository_imports_are_read_from_every_tree():
    used = imported_names()
    assert 'make_controller' in used['ptss_aftc.control.registry']   # from ptss_sim and test
    assert 'Condition' in used['ptss_sim.closed_loop.study_runs']
