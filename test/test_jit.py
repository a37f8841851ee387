"""ptss_aftc.jit: the PTSS_NO_JIT switch, the backend choice, register_jitable's
plain-Python behaviour, layouts and the cache guard."""
from __future__ import annotations

import os
import time

import pytest

from ptss_aftc import jit


@pytest.mark.parametrize('value,on', [('', True), ('0', True), ('1', False), ('yes', False)])
def test_ptss_no_jit_selects_the_python_versions(monkeypatch, value, on):
    monkeypatch.setenv('PTSS_NO_JIT', value)
    assert jit.enabled() == (on and jit.njit is not None)


def test_enabled_without_the_variable_is_whether_numba_is_there(monkeypatch):
    monkeypatch.delenv('PTSS_NO_JIT', raising=False)
    assert jit.enabled() == (jit.njit is not None)


def test_a_registered_function_still_runs_as_python():
    def twice(x):
        return 2 * x

    assert jit.register_jitable(twice)(21) == 42
    assert twice(1.5) == 3.0


@pytest.mark.parametrize('value', ['', '1'])
def test_auto_is_compiled_where_enabled_and_the_explicit_choices_stand(monkeypatch, value):
    monkeypatch.setenv('PTSS_NO_JIT', value)
    assert jit.backend('auto') == ('compiled' if jit.enabled() else 'python')
    assert jit.backend('python') == 'python'
    if jit.njit is not None:  # PTSS_NO_JIT is the switch of 'auto' only
        assert jit.backend('compiled') == 'compiled'


def test_a_backend_that_is_not_there_is_refused(monkeypatch):
    with pytest.raises(ValueError, match='one of auto, compiled, python'):
        jit.backend('numba')
    monkeypatch.setattr(jit, 'njit', None)
    with pytest.raises(ValueError, match='needs numba'):
        jit.backend('compiled')
    assert jit.backend('auto') == 'python'


def test_a_layout_numbers_its_names_in_order():
    p = jit.layout('P', ('k1', 'k2', 'span'))
    assert (p.k1, p.k2, p.span) == (0, 1, 2) and len(p) == 3
    with pytest.raises(ValueError):
        jit.layout('P', ('k1', 'k1'))


def test_the_cache_is_used_only_while_no_helper_is_newer_than_the_kernel(tmp_path):
    kernel, newer = tmp_path / 'kernel.py', tmp_path / 'helper.py'
    kernel.write_text('')
    newer.write_text('')

    class Module:
        def __init__(self, path):
            self.__file__ = str(path)

    later = os.stat(kernel).st_mtime + 10.0
    os.utime(newer, (later, later))
    assert not jit.cacheable(Module(kernel), [Module(newer)])
    os.utime(newer, (time.time() - 1e6, time.time() - 1e6))
    assert jit.cacheable(Module(kernel), [Module(newer)])
    # As checked out: files written a moment apart still cache.
    os.utime(newer, (later - 9.0, later - 9.0))
    assert jit.cacheable(Module(kernel), [Module(newer)])
