"""ptss_aftc.control.aftc_compiled: the compiled controller stepped beside the Python
AftcController (retune, reset, a changed period, refused inputs, state read back), and
the registry building it only where numba is."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ptss_aftc.control import aftc_compiled, aftc_kernel
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, NominalModel
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import ControlInput, ControllerInputError

needs_numba = pytest.mark.skipif(aftc_kernel.available() is None,
                                 reason='numba is not installed (or PTSS_NO_JIT is set)')


class Reference(AftcController):
    """Another subclass: not the compiled law's."""


def _inputs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        yield ControlInput(30.0 * np.sin(0.01 * k) + rng.normal(0.0, 0.2), 1e-3 * np.sin(0.02 * k),
                           0.3 * np.cos(0.02 * k), 0.1 * np.sin(0.0125 * k), 25.0 * np.sin(0.01 * k))


@needs_numba
def test_the_compiled_controller_steps_as_the_python_one_through_retune_reset_and_dt():
    fast = aftc_compiled.make(DEFAULT_GAINS, NominalModel(), voltage_limit=10.0, rate_hz=2000.0,
                            adapt=True)
    ref = AftcController(DEFAULT_GAINS)
    assert type(fast) is aftc_compiled.CompiledAftcController
    for k, inp in enumerate(_inputs(1200)):
        dt = 1e-3 if 700 <= k < 720 else 5e-4      # a changed period: rediscretized
        if k == 400:                               # new gains in place, λ̂ kept
            for c in (fast, ref):
                c.retune(replace(DEFAULT_GAINS, k2=0.2, Gamma2=0.9),
                         LoopSettings(2000.0, 8.0, NominalModel(), True))
        if k == 900:
            fast.reset(), ref.reset()
        assert fast.step(inp, dt) == ref.step(inp, dt), k
        assert fast.internals() == ref.internals(), k
        if k % 97 == 0:                            # reading the state writes it back
            assert fast.state == ref.state, k
    assert fast.state == ref.state
    with pytest.raises(ControllerInputError, match='omega_m'):
        fast.step(ControlInput(1.0, 0.0, float('inf'), 0.0, 0.0), 5e-4)
    with pytest.raises(ControllerInputError):
        fast.step(ControlInput(1.0, 0.0, None, 0.0, 0.0), 5e-4)
    inp = ControlInput(2.0, 0.0, 0.1, 0.0, 1.0)
    assert fast.step(inp, 5e-4) == ref.step(inp, 5e-4)   # the refused samples changed nothing


def test_the_registry_builds_the_compiled_aftc_only_with_numba(monkeypatch):
    from ptss_aftc.control.registry import make_controller
    c = make_controller('aftc')
    assert type(c) is (AftcController if aftc_kernel.available() is None
                       else aftc_compiled.CompiledAftcController)
    monkeypatch.setattr(aftc_kernel, '_compiled', [None])
    assert type(make_controller('aftc')) is AftcController
    assert aftc_compiled.is_law(c) and not aftc_compiled.is_law(Reference())


def test_packing_refuses_a_subclass_that_may_change_the_law():
    with pytest.raises(TypeError, match='AftcController'):
        aftc_compiled.Packed(Reference())


def test_describe_names_how_the_law_runs():
    assert aftc_compiled.describe(AftcController()) == 'Python'
    fast = aftc_compiled.make(DEFAULT_GAINS, NominalModel(), voltage_limit=10.0, rate_hz=2000.0,
                              adapt=True)
    if fast is not None:
        assert aftc_compiled.describe(fast) == 'compiled (numba)'


@needs_numba
@pytest.mark.parametrize('schedule', [False, True])
def test_after_a_batch_run_the_compiled_controller_steps_on_from_where_the_run_left_it(
        schedule):
    # simulate runs a CompiledAftcController on its own arrays (the whole loop compiled, or
    # with a plant schedule the law in batch's loop); its next step must go on from there.
    from ptss_aftc.loading.scenarios import get_scenario
    from ptss_sim.batch import simulate
    from ptss_sim.plant import PlantParams

    class Ref(AftcController):
        pass

    fast = aftc_compiled.make(DEFAULT_GAINS, NominalModel(), voltage_limit=10.0,
                              rate_hz=2000.0, adapt=True)
    ref = Ref(DEFAULT_GAINS)
    sc = get_scenario('extra_torque').with_duration(0.5)
    kw = dict(schedule=lambda t: PlantParams()) if schedule else {}
    simulate(fast, sc, **kw), simulate(ref, sc, **kw)
    assert fast.state == ref.state and fast.internals() == ref.internals()
    for inp in _inputs(50, seed=3):
        assert fast.step(inp, 5e-4) == ref.step(inp, 5e-4)
        assert fast.internals() == ref.internals()
