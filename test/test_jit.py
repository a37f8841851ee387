"""ptss_aftc.jit: the PTSS_NO_JIT switch and register_jitable's plain-Python behaviour."""
from __future__ import annotations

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
