"""ptss_sim.loop_kernel: the AFTC closed loop compiled whole against batch's Python loop
(the same bits) over the plant's options (noise, AD and encoder resolution, a fixed
shaft, a disturbance, mismatched parameters, delay), the plant and its generator left
where the Python loop leaves them, and where it declines."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim import loop_kernel
from ptss_sim.batch import actuator_for, simulate
from ptss_sim.plant import ElsPlant, FrictionParams, PlantError, PlantParams

needs_numba = pytest.mark.skipif(loop_kernel.compiled() is None,
                                 reason='numba is not installed (or PTSS_NO_JIT is set)')


class Reference(AftcController):
    """Not exactly an AftcController: batch runs it in its Python loop."""


def _both(params: PlantParams, scenario: str = 'extra_torque', preset: str = 'default',
          **kw):
    sc = get_scenario(scenario)
    sc = sc.with_duration(max(0.4, 2 * sc.period))
    return (simulate(AftcController(PRESETS[preset]), sc, plant_params=params, **kw),
            simulate(Reference(PRESETS[preset]), sc, plant_params=params, **kw))


def _same_bits(a, b) -> None:
    for name in ('voltage', 'torque', 'torque_true', 'theta_a', 't', 'xd', 'theta_d'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert list(a.internals) == list(b.internals)
    for key in a.internals:
        assert np.array_equal(a.internals[key], b.internals[key]), key


@needs_numba
@pytest.mark.parametrize('params,scenario,kw', [
    (PlantParams(), 'extra_torque', {}),
    (PlantParams(torque_noise_std=0.2), 'extra_torque', dict(seed=7, delay_samples=2)),
    (PlantParams(torque_bits=0, encoder_counts=0), 'extra_torque', {}),
    (PlantParams(torque_noise_std=0.2, torque_bits=0), 'extra_torque', {}),  # noise unquantized
    (PlantParams(disturbance=1.5, Km=30.0, Jm=0.06, Bm=1.0, Ks=1700.0,
                 friction=FrictionParams(Tc=5.0, Ts=6.0)), 'gradient', {}),
    (PlantParams(torque_noise_std=0.5, torque_bits=12), 'static_6hz', dict(delay_samples=4)),
    (PlantParams(voltage_limit=2.0, substep=1e-4), 'static_1hz', dict(analytic_xd_dot=True)),
])
def test_the_compiled_loop_gives_the_python_loops_bits(params, scenario, kw):
    _same_bits(*_both(params, scenario, **kw))


@needs_numba
def test_the_paper_preset_saturating_gives_the_same_bits():
    a, b = _both(PlantParams(torque_noise_std=0.2), 'static_6hz', 'paper', delay_samples=3)
    assert np.mean(np.abs(a.voltage) >= 10.0) > 0.3  # it saturates: the clamp and the freeze
    _same_bits(a, b)


@needs_numba
def test_plant_and_generator_are_left_where_the_python_loop_leaves_them():
    sc = get_scenario('extra_torque').with_duration(0.5)
    params = PlantParams(torque_noise_std=0.3)
    plants = []
    for ctl in (AftcController(), Reference()):
        plant = ElsPlant(params, actuator_for(sc), seed=3)
        ctl.reset()
        n = int(round(sc.duration * 2000))
        t = np.arange(n + 1) * 5e-4
        th, xd = sc.theta_d(t), np.asarray(sc.xd(t), dtype=float)
        th[0] = xd[0] = 0.0
        if type(ctl) is AftcController:
            assert loop_kernel.run(ctl, plant, th, xd, None, 1, 5e-4) is not None
        else:
            from ptss_sim.batch import _stepped
            _stepped(ctl, plant, th, xd, None, 1, 5e-4, None)
        plants.append(plant)
    a, b = plants
    assert (a.theta_m, a.omega_m, a.t, a._enc_prev) == (b.theta_m, b.omega_m, b.t, b._enc_prev)
    assert a.measurement == b.measurement
    assert list(a.actuator._sys.x) == list(b.actuator._sys.x)
    assert a._rng.normal() == b._rng.normal()   # the same draws were taken
    # And both go on stepping alike.
    assert a.step(1.0, 0.05, 5e-4) == b.step(1.0, 0.05, 5e-4)


@pytest.mark.parametrize('cls', [AftcController, Reference])  # compiled loop, Python loop
def test_a_run_without_internals_gives_the_same_numbers_and_leaves_the_same_state(cls):
    # A study's runs (robustness_study) record no internals.
    sc = get_scenario('extra_torque').with_duration(0.6)
    params = PlantParams(torque_noise_std=0.2)
    ctls = [cls(), cls()]
    full, lean = (simulate(c, sc, plant_params=params, seed=5, delay_samples=2, internals=keep)
                  for c, keep in zip(ctls, (True, False)))
    assert lean.internals == {} and len(full.internals) >= 24
    for name in ('voltage', 'torque', 'torque_true', 'theta_a'):
        assert np.array_equal(getattr(full, name), getattr(lean, name)), name
    assert full.metrics == lean.metrics
    # The controller was handed back the state of the last sample: it steps on alike.
    assert ctls[0].state == ctls[1].state
    inp = ControlInput(1.0, 1e-3, 0.1, 0.02, 2.0, None)
    assert ctls[0].step(inp, 5e-4) == ctls[1].step(inp, 5e-4)


@needs_numba
def test_it_declines_what_it_does_not_compile_and_changes_nothing():
    sc = get_scenario('extra_torque').with_duration(0.5)
    th = np.zeros(1001)
    xd = np.zeros(1001)
    plant = ElsPlant(PlantParams(), actuator_for(sc))
    before = plant.measurement
    assert loop_kernel.run(make_controller('pid'), plant, th, xd, None, 0, 5e-4) is None
    assert loop_kernel.run(Reference(), plant, th, xd, None, 0, 5e-4) is None
    assert loop_kernel.run(AftcController(), plant, th, xd, None, 0, 1e-3) is None  # rate
    bad = th.copy()
    bad[10] = np.nan
    assert loop_kernel.run(AftcController(), plant, bad, xd, None, 0, 5e-4) is None
    assert plant.measurement == before and plant.t == 0.0


def test_a_non_finite_command_still_raises_the_plants_error():
    sc = get_scenario('extra_torque').with_duration(0.5)

    class Broken(type(sc.theta_d_signal)):
        def value(self, t):
            out = np.array(super().value(t), dtype=float)
            out[100] = np.inf
            return out

    broken = replace(sc, theta_d_signal=Broken(**vars(sc.theta_d_signal)))
    with pytest.raises(PlantError, match='actuator command'):
        simulate(AftcController(), broken)
