"""ptss_sim.loop_kernel: the AFTC closed loop compiled whole leaves the plant, its
generator and the controller where batch's Python loop leaves them, runs without
internals, and declines what it cannot compile. Its numbers against the Python loop's,
over the plant's options: test_aftc_kernel.py's equality test."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ptss_aftc import jit
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim import loop_kernel
from ptss_sim.batch import actuator_for, simulate
from ptss_sim.plant import ElsPlant, PlantError, PlantParams

needs_numba = pytest.mark.skipif(not jit.enabled(),
                                 reason='numba is not installed (or PTSS_NO_JIT is set)')


class Reference(AftcController):
    """Not exactly an AftcController: its step may differ, so nothing compiles it."""


@needs_numba
def test_plant_generator_and_controller_are_left_where_the_python_loop_leaves_them(monkeypatch):
    sc = get_scenario('extra_torque').with_duration(0.5)
    params = PlantParams(torque_noise_std=0.3)
    plants, ctls = [], []

    class Kept(ElsPlant):
        """The plant simulate builds, kept for the comparison."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            plants.append(self)

    monkeypatch.setattr('ptss_sim.batch.ElsPlant', Kept)
    for backend in ('compiled', 'python'):  # the loop compiled whole, or batch's in Python
        ctl = AftcController(backend=backend)
        simulate(ctl, sc, plant_params=params, seed=3, delay_samples=1, backend=backend)
        ctls.append(ctl)
    a, b = plants
    assert np.array_equal(a.pack(), b.pack()) and a.measurement == b.measurement
    assert list(a.actuator.pack(5e-4, 21)[0]) == list(b.actuator.pack(5e-4, 21)[0])
    assert a.draw_noise(3).tolist() == b.draw_noise(3).tolist()  # the same draws were taken
    assert ctls[0].state == ctls[1].state
    # And all go on stepping alike.
    assert a.step(1.0, 0.05, 5e-4) == b.step(1.0, 0.05, 5e-4)
    inp = ControlInput(1.0, 1e-3, 0.1, 0.02, 2.0, None)
    assert ctls[0].step(inp, 5e-4) == ctls[1].step(inp, 5e-4)


@pytest.mark.parametrize('backend', ['auto', 'python'])  # the loop compiled whole, or not
def test_a_run_without_internals_gives_the_same_numbers_and_leaves_the_same_state(backend):
    # A study's runs (robustness_study) record no internals.
    sc = get_scenario('extra_torque').with_duration(0.6)
    params = PlantParams(torque_noise_std=0.2)
    ctls = [AftcController(backend=backend), AftcController(backend=backend)]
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
    for ctl, dt, why in [(make_controller('pid'), 5e-4, 'not an AftcController'),
                         (Reference(), 5e-4, 'not an AftcController'),
                         (AftcController(backend='python'), 5e-4, "'python' backend"),
                         (AftcController(), 1e-3, 'discretized for 0.0005 s')]:
        assert why in loop_kernel.refusal(ctl, dt)
        assert loop_kernel.run(ctl, plant, th, xd, None, 0, dt) is None
        with pytest.raises(ValueError, match='cannot be compiled'):
            simulate(ctl, sc, rate_hz=1.0 / dt, backend='compiled')
    assert loop_kernel.refusal(AftcController(), 5e-4) is None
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
