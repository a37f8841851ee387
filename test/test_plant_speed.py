"""The fast plant step (RK4 stages written out, generated actuator maps) against the
same step written plainly, with the inner loops compiled (plant_kernel, numba) and as
Python.

``_ReferencePlant`` below is ``ElsPlant.step`` and ``Actuator.advance`` in their plain
form (an acceleration function per RK4 stage, the actuator's stage values as sums
over lists); the fast code must give the same numbers to 1e-12 N·m (it is written to
give the same bits: the same operations in the same order).
"""
from __future__ import annotations

import math
from operator import mul

import numpy as np
import pytest

from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim import plant_kernel
from ptss_sim.actuator import Actuator
from ptss_sim.batch import simulate
from ptss_sim.plant import ElsPlant, FrictionParams, PlantParams

TOL = 1e-12  # N·m, rad


@pytest.fixture(params=['compiled', 'python'])
def kernel(request, monkeypatch):
    """Each test twice: the plant's inner loops compiled by numba, and as Python."""
    if request.param == 'compiled' and plant_kernel.compiled is None:
        pytest.skip('numba is not installed (or PTSS_NO_JIT is set)')
    if request.param == 'python':
        monkeypatch.setattr(plant_kernel, 'compiled', None)
    return request.param


def _reference_advance(act: Actuator, theta_d: float, dt: float, points: int):
    """Actuator.advance in its plain form: a sum over each stage map's row."""
    if act.fixed_shaft:
        return [0.0] * points, 0.0, 0.0
    sys = act._system(dt, points)
    x, u = sys.x, float(theta_d)
    path = [sum(map(mul, row, x)) + g * u for row, g in act._maps]
    y, yd, _ = sys.step(u)
    act.theta_a, act.omega_a = y, yd
    return path, y, yd


class _ReferencePlant(ElsPlant):
    """ElsPlant with the step in its plain form."""

    def step(self, volts: float, theta_d: float, dt: float):
        p = self.p
        u = max(-p.voltage_limit, min(p.voltage_limit, volts))
        n = p.substeps(dt)
        h = dt / n
        tm = p.Km * u + p.disturbance
        ks, jm, bm = p.Ks, p.Jm, p.Bm
        tc, dts, ws, eps = (p.friction.Tc, p.friction.Ts - p.friction.Tc,
                            p.friction.omega_s, p.friction.epsilon)
        exp, tanh = math.exp, math.tanh
        path, _, _ = _reference_advance(self.actuator, theta_d, dt, 2 * n + 1)
        th, om = self.theta_m, self.omega_m

        def accel(theta_m, omega_m, theta_a):
            w = omega_m / ws
            friction = (tc + dts * exp(-w * w)) * tanh(omega_m / eps)
            return (tm - bm * omega_m - ks * (theta_m - theta_a) - friction) / jm

        half = 0.5 * h
        for i in range(n):
            a0, am, a1 = path[2 * i], path[2 * i + 1], path[2 * i + 2]
            k1w = accel(th, om, a0)
            k2t = om + half * k1w
            k2w = accel(th + half * om, k2t, am)
            k3t = om + half * k2w
            k3w = accel(th + half * k2t, k3t, am)
            k4t = om + h * k3w
            k4w = accel(th + h * k3t, k4t, a1)
            th += h * (om + 2.0 * k2t + 2.0 * k3t + k4t) / 6.0
            om += h * (k1w + 2.0 * k2w + 2.0 * k3w + k4w) / 6.0
        self.theta_m, self.omega_m = th, om
        self.t += dt
        self._last = self._measure(dt)
        return self._last


PLANTS = {
    'nominal': PlantParams(),
    'noisy, heavy friction, short sub-step': PlantParams(
        torque_noise_std=0.3, substep=20e-6, friction=FrictionParams(Tc=6.6, Ts=9.2)),
    'light, ideal sensors, disturbance': PlantParams(
        Jm=0.02, Bm=1.0, torque_bits=0, encoder_counts=0, disturbance=5.0),
}


@pytest.mark.parametrize('fixed', [False, True], ids=['fifth_order', 'fixed_shaft'])
@pytest.mark.parametrize('name', sorted(PLANTS))
def test_fast_step_equals_the_reference_step_for_any_voltage_and_command(name, fixed, kernel):
    p = PLANTS[name]
    act = (lambda: Actuator.shaft_fixed()) if fixed else (lambda: Actuator.fifth_order())
    fast, ref = ElsPlant(p, act(), seed=3), _ReferencePlant(p, act(), seed=3)
    rng = np.random.default_rng(7)
    for k in range(3000):
        # Voltages over and beyond the rails, commands up to 0.3 rad, two step lengths.
        u = float(rng.uniform(-14.0, 14.0)) if k % 7 else 0.0
        th = 0.3 * math.sin(0.004 * k) + float(rng.normal(0.0, 0.01))
        dt = 5e-4 if k < 2000 else 2e-4
        a, b = fast.step(u, th, dt), ref.step(u, th, dt)
        assert abs(a.torque - b.torque) <= TOL and abs(a.torque_true - b.torque_true) <= TOL
        assert abs(a.theta_m - b.theta_m) <= TOL and abs(a.omega_m - b.omega_m) <= 1e-9
        assert abs(a.theta_a - b.theta_a) <= TOL and abs(a.omega_a - b.omega_a) <= 1e-9


def test_closed_loop_aftc_extra_torque_run_is_unchanged_to_1e_12_nm(monkeypatch, kernel):
    sc = get_scenario('extra_torque').with_duration(1.0)
    p = PlantParams(torque_noise_std=0.2)
    fast = simulate(make_controller('aftc'), sc, plant_params=p, seed=5, delay_samples=1)
    monkeypatch.setattr('ptss_sim.batch.ElsPlant', _ReferencePlant)
    ref = simulate(make_controller('aftc'), sc, plant_params=p, seed=5, delay_samples=1)
    assert np.max(np.abs(fast.torque_true - ref.torque_true)) <= TOL
    assert np.max(np.abs(fast.torque - ref.torque)) <= TOL
    assert np.max(np.abs(fast.voltage - ref.voltage)) <= TOL
