"""ptss_aftc.control.aftc_kernel: the compiled AFTC law against AftcController.step over
whole batch runs (every preset, switch and gain), alone in batch's Python loop and
inside the loop compiled whole (ptss_sim.loop_kernel), its state written back, a bad
input, and the cache guard. The speed is measured by make bench, not here."""
from __future__ import annotations

from dataclasses import fields, replace
import os
import time

import numpy as np
import pytest

from ptss_aftc import jit
from ptss_aftc.control import aftc_compiled, aftc_kernel
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, PRESETS, AftcGains
from ptss_aftc.control.control_input import ControlInput, ControllerInputError
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim import batch
from ptss_sim.batch import simulate
from ptss_sim.plant import PlantParams

needs_numba = pytest.mark.skipif(aftc_kernel.available() is None,
                                 reason='numba is not installed (or PTSS_NO_JIT is set)')


class Reference(AftcController):
    """The law's own Python step: batch.simulate compiles only an exact AftcController."""


def _pair(gains: AftcGains, scenario: str = 'extra_torque', duration: float = 0.4, **kw):
    """(the run compiled whole, the reference run, their controllers) after checking the
    run with only the law compiled (a plant schedule keeps the loop in Python) against
    the reference too."""
    sc = get_scenario(scenario)
    sc = sc.with_duration(max(duration, 2 * sc.period))
    run_kw = {k: kw.pop(k) for k in ('delay_samples', 'noise', 'analytic') if k in kw}
    plant = PlantParams(torque_noise_std=run_kw.get('noise', 0.0))
    args = dict(plant_params=plant, delay_samples=run_kw.get('delay_samples', 0),
                analytic_xd_dot=run_kw.get('analytic', False))
    fast, law_only, ref = (AftcController(gains, **kw), AftcController(gains, **kw),
                           Reference(gains, **kw))
    a, b = simulate(fast, sc, **args), simulate(ref, sc, **args)
    _assert_same(simulate(law_only, sc, schedule=lambda t: plant, **args), b)
    assert law_only.state == ref.state
    return a, b, fast, ref


def _assert_same(a, b, tol: float = 1e-12) -> None:
    for name in ('voltage', 'torque', 'torque_true', 'theta_a'):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=tol,
                                   err_msg=name)
    assert list(a.internals) == list(b.internals)
    for key in a.internals:
        np.testing.assert_allclose(a.internals[key], b.internals[key], rtol=0, atol=tol,
                                   err_msg=key)


@needs_numba
@pytest.mark.parametrize('preset', sorted(PRESETS))
@pytest.mark.parametrize('scenario,delay,noise', [('extra_torque', 0, 0.0),
                                                  ('extra_torque', 3, 0.2),
                                                  ('static_6hz', 1, 0.2), ('gradient', 0, 0.0)])
def test_every_preset_runs_to_the_same_numbers_compiled_and_in_python(preset, scenario, delay,
                                                                      noise):
    a, b, fast, ref = _pair(PRESETS[preset], scenario, 0.5, delay_samples=delay, noise=noise)
    _assert_same(a, b)
    # The compiled run left the controller where its own steps leave it.
    assert fast.state == ref.state
    assert fast._estimator.x == pytest.approx(ref._estimator.x, abs=0.0)
    assert fast.internals() == ref.internals()


@needs_numba
def test_the_runs_are_the_same_bits_not_only_within_the_tolerance():
    a, b, _, _ = _pair(DEFAULT_GAINS, 'extra_torque', 1.0)
    assert np.array_equal(a.voltage, b.voltage)
    assert all(np.array_equal(a.internals[k], b.internals[k]) for k in a.internals)


def _varied(g: AftcGains, name: str):
    """``name`` moved so that it matters: booleans flipped, numbers scaled (0 made > 0)."""
    v = getattr(g, name)
    if isinstance(v, bool):
        return not v
    if name == 'loop_delay':
        return v + 2
    if name in ('gain_margin_db', 'phase_margin_deg', 'align_samples'):
        return v * 0.7
    if name in ('lambda_max', 'model_bound'):
        return {'lambda_max': 0.45, 'model_bound': 0.01}[name]  # reached at once
    return v * 1.3 if v != 0.0 else {'observer_bandwidth': 150.0, 'friction_rate': 10.0}.get(name, 0.5)


# A gain that leaves every internal of these short runs unchanged: the friction
# estimate's bound, not reached.
_INERT = {'friction_max'}


@needs_numba
@pytest.mark.parametrize('name', [f.name for f in fields(AftcGains)])
def test_each_gain_is_read_where_the_law_reads_it(name):
    # A gain packed into the wrong slot, or not at all, shows up as a difference here, on
    # the default preset (gain box, D3-D10 on) or the paper's (unbounded, D off), with the
    # actuator moving (extra torque) or a torque reference (static loading).
    changed = []
    for base in (DEFAULT_GAINS, PRESETS['paper']):
        for scenario in ('extra_torque', 'static_6hz'):
            a, b, _, _ = _pair(replace(base, **{name: _varied(base, name)}), scenario, 0.35)
            _assert_same(a, b)
            ref = _pair(base, scenario, 0.35)[0]
            changed.append(any(not np.array_equal(a.internals[k], ref.internals[k])
                               for k in a.internals))
    assert any(changed) != (name in _INERT), f'{name}: changed an internal {changed}'


@needs_numba
@pytest.mark.parametrize('kw', [dict(adapt=False), dict(voltage_limit=0.5),
                                dict(analytic=True), dict(rate_hz=1000.0)])
def test_settings_and_an_analytic_reference_rate_keep_the_numbers(kw):
    gains = PRESETS['paper'] if 'voltage_limit' in kw else DEFAULT_GAINS
    rate = kw.pop('rate_hz', 2000.0)
    sc = get_scenario('static_6hz').with_duration(0.4)
    analytic = kw.pop('analytic', False)
    a = simulate(AftcController(gains, rate_hz=rate, **kw), sc, rate_hz=rate,
                 analytic_xd_dot=analytic)
    b = simulate(Reference(gains, rate_hz=rate, **kw), sc, rate_hz=rate, analytic_xd_dot=analytic)
    _assert_same(a, b)
    if 'voltage_limit' in kw:
        assert np.max(np.abs(a.voltage)) == pytest.approx(0.5)


@needs_numba
def test_simulate_takes_the_compiled_law_only_for_an_aftc_at_its_own_rate():
    assert batch._CompiledAftc.of(AftcController(), 5e-4, 10) is not None
    assert batch._CompiledAftc.of(Reference(), 5e-4, 10) is None
    assert batch._CompiledAftc.of(AftcController(), 1e-3, 10) is None   # built for 2 kHz


@needs_numba
def test_a_non_finite_input_raises_the_controllers_error_and_changes_nothing():
    c = AftcController()
    fast = batch._CompiledAftc(c, aftc_kernel.available(), 4)
    fast.step(ControlInput(1.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    before = fast.packed.s.copy()
    with pytest.raises(ControllerInputError, match='torque'):
        fast.step(ControlInput(float('nan'), 0.0, 0.0, 0.0, 0.0), 5e-4)
    assert np.array_equal(fast.packed.s, before)
    with pytest.raises(ControllerInputError, match='dt'):
        fast.step(ControlInput(1.0, 0.0, 0.0, 0.0, 0.0), 0.0)


def test_the_python_kernel_is_the_same_law_without_numba():
    # aftc_kernel.step is plain Python until compiled: run it as such for a few samples.
    c, ref = AftcController(), Reference()
    pk = aftc_compiled.Packed(c)
    out = np.zeros((50, len(aftc_kernel.INTERNALS)))
    for k in range(50):
        inp = ControlInput(0.3 * k, 1e-4 * k, 0.01 * k, 0.001 * k, 0.2 * k)
        u = aftc_kernel.step(pk.p, pk.s, pk.x, out, k, inp.torque, inp.theta_m, inp.omega_m,
                             inp.theta_d, inp.xd, 0.0, False, 5e-4)
        assert u == ref.step(inp, 5e-4)
        assert list(out[k]) == list(ref.internals().values())
    pk.unpack(c, out[-1])
    assert c.state == ref.state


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

