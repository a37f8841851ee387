"""ptss_sim.plant_kernel: the compiled inner loops against their Python versions (the
same bits), the actuator's generated code against the compiled state update, and the
PTSS_NO_JIT switch. Whole runs of the plant in both modes: test_plant_speed.py."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from ptss_sim import plant_kernel
from ptss_sim.actuator import Actuator

needs_numba = pytest.mark.skipif(plant_kernel.compiled is None,
                                 reason='numba is not installed (or PTSS_NO_JIT is set)')


def test_friction_is_the_stribeck_curve_at_a_few_velocities():
    tc, dts, ws, eps = 3.3, 1.3, 0.05, 0.01
    assert plant_kernel.stribeck_torque(0.0, tc, dts, ws, eps) == 0.0
    # Far above ε and ωs: Coulomb; at ω = ωs the Stribeck bump is e^-1 of Ts - Tc.
    assert plant_kernel.stribeck_torque(5.0, tc, dts, ws, eps) == pytest.approx(3.3, abs=1e-12)
    assert plant_kernel.stribeck_torque(-0.05, tc, dts, ws, eps) == pytest.approx(
        -(3.3 + 1.3 * np.exp(-1.0)) * np.tanh(5.0), abs=1e-12)


def test_rk4_held_integrates_a_free_motor_as_the_closed_form():
    # No shaft (Ks = 0), no friction: Jm ω' = Tm - Bm ω, ω(t) = Tm/Bm (1 - e^{-Bm t/Jm}).
    path = [0.0] * 21
    th, om = plant_kernel.rk4_held(0.0, 0.0, path, 10.0, 2.0, 0.0, 0.05, 0.0, 0.0, 0.05, 0.01,
                                   5e-5)
    t = 10 * 5e-5
    assert om == pytest.approx(5.0 * (1.0 - np.exp(-40.0 * t)), rel=1e-10)
    assert th == pytest.approx(5.0 * (t - (1.0 - np.exp(-40.0 * t)) / 40.0), rel=1e-8)


@needs_numba
def test_compiled_rk4_gives_the_same_bits_as_the_python_version():
    rng = np.random.default_rng(11)
    fast = plant_kernel.compiled['rk4_held']
    for _ in range(300):
        path = rng.normal(0.0, 0.05, 2 * int(rng.integers(1, 12)) + 1)
        args = (float(rng.normal(0.0, 0.01)), float(rng.normal(0.0, 2.0)), path,
                float(rng.uniform(-400, 400)), 2.16, 1964.7, 0.045, 3.3, 1.3, 0.05, 0.01,
                float(rng.uniform(1e-5, 1e-4)))
        assert fast(*args) == plant_kernel.rk4_held(*args)
        assert fast(*args) == plant_kernel.rk4_held(args[0], args[1], list(path), *args[3:])


@needs_numba
def test_compiled_actuator_update_equals_its_generated_python_code(monkeypatch):
    compiled, python = Actuator.fifth_order(), Actuator.fifth_order()
    rng = np.random.default_rng(2)
    for k in range(2000):
        u, points = float(rng.normal(0.0, 0.1)), (21 if k % 3 else 9)
        a = compiled.advance(u, 5e-4, points)
        monkeypatch.setattr(plant_kernel, 'compiled', None)
        b = python.advance(u, 5e-4, points)
        monkeypatch.undo()
        assert isinstance(a[0], np.ndarray) and isinstance(b[0], list)
        assert list(a[0]) == b[0] and a[1:] == b[1:]
        assert type(a[1]) is float and type(a[2]) is float


def test_ptss_no_jit_selects_the_python_versions():
    code = 'from ptss_sim import plant_kernel; print(plant_kernel.compiled is None)'
    env = dict(os.environ, PTSS_NO_JIT='1')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == 'True'
