"""ptss_aftc.control.aftc_kernel: the law's arrays laid out by name (a new gain is one
field and its use), every gain moving the law, and the one equality test of the
compiled against the Python backend (whole runs: every preset, the settings, the
plant's options, the loop compiled whole and stepped, a controller stepped by hand).
What the law computes is test_aftc.py's (recomputed from the equations there)."""
from __future__ import annotations

from dataclasses import MISSING, field, fields, make_dataclass, replace
import math

import numpy as np
import pytest

from ptss_aftc import jit
from ptss_aftc.control import aftc_kernel
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import (AUTO, DEFAULT_GAINS, PRESETS, AftcGains,
                                          NominalModel)
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput, ControllerInputError
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import simulate
from ptss_sim.plant import FrictionParams, PlantParams

needs_numba = pytest.mark.skipif(not jit.enabled(),
                                 reason='numba is not installed (or PTSS_NO_JIT is set)')


def _inputs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        yield ControlInput(30.0 * np.sin(0.01 * k) + rng.normal(0.0, 0.2), 1e-3 * np.sin(0.02 * k),
                           0.3 * np.cos(0.02 * k), 0.1 * np.sin(0.0125 * k), 25.0 * np.sin(0.01 * k),
                           None if k % 3 else 400.0 * np.cos(0.01 * k))


def _trace(c: AftcController, n: int = 300) -> list:
    return [(c.step(inp, 5e-4), c.internals()) for inp in _inputs(n)]


# --- the layout: a slot is a name ---------------------------------------------------------

def _with_new_gain():
    """AftcGains with one more field, first, so that every other gain's slot moves."""
    spec = [('new_gain', float)]
    for f in fields(AftcGains):
        kw = {} if f.default is MISSING else {'default': f.default}
        spec.append((f.name, f.type, field(metadata=f.metadata, **kw)))
    return make_dataclass('GainsPlusOne', spec, frozen=True)


def test_a_new_gain_is_one_field_and_its_use(monkeypatch):
    # The edit a new gain is: a field of the gains, which the layout takes up by itself,
    # and its use, p[P.new_gain], in the law. With the field first, every slot after it
    # moves: a law or a packing that numbered its slots by hand reads the wrong ones,
    # and these runs differ. (Compiled code reads the same names, as constants.)
    plain = AftcController(DEFAULT_GAINS, backend='python')
    p_plain = list(plain.kernel_arrays()[0])
    before, end = _trace(plain), plain.state.as_dict()
    gains_type = _with_new_gain()
    gains = gains_type(new_gain=0.25, **{f.name: getattr(DEFAULT_GAINS, f.name)
                                        for f in fields(AftcGains)})
    params = aftc_kernel.param_names(gains_type)
    assert params == ('new_gain',) + aftc_kernel.PARAMS
    monkeypatch.setattr(aftc_kernel, 'PARAMS', params)
    monkeypatch.setattr(aftc_kernel, 'P', jit.layout('P', params))
    # One more slot of state and one more internal, each first too.
    state = ('new_state',) + aftc_kernel.STATE
    monkeypatch.setattr(aftc_kernel, 'STATE', state)
    monkeypatch.setattr(aftc_kernel, 'S', jit.layout('S', state))
    names = ('new_internal',) + aftc_kernel.INTERNALS
    monkeypatch.setattr(aftc_kernel, 'INTERNALS', names)
    monkeypatch.setattr(aftc_kernel, 'I', jit.layout('I', names))
    c = AftcController(gains, backend='python')
    p = c.kernel_arrays()[0]
    assert len(p) == len(p_plain) + 1 and p[aftc_kernel.P.new_gain] == 0.25
    assert p[1:] == p_plain
    assert list(c.internals()) == list(INTERNAL_LABELS)  # after the reset
    after = _trace(c)
    assert [u for u, _ in after] == [u for u, _ in before]
    for (_, got), (_, want) in zip(after, before):
        assert got.pop('new_internal') == 0.0 and got == want
    got = c.state.as_dict()
    assert got['internals'].pop('new_internal') == 0.0 and got == end


def test_the_three_layouts_name_every_slot_once():
    assert len(set(aftc_kernel.PARAMS)) == len(aftc_kernel.PARAMS) == len(aftc_kernel.P)
    assert aftc_kernel.INTERNALS[:len(INTERNAL_LABELS)] == INTERNAL_LABELS
    assert set(AftcController().state.FIELDS) <= set(aftc_kernel.STATE)


def _varied(g: AftcGains, name: str):
    """``name`` moved so that it matters: booleans flipped, numbers scaled (0 made > 0)."""
    v = getattr(g, name)
    if isinstance(v, bool):
        return not v
    if name == 'loop_delay':
        return 2 if v == AUTO else v + 2
    if name in ('gain_margin_db', 'phase_margin_deg', 'align_samples'):
        return v * 0.7
    if name in ('lambda_max', 'model_bound'):
        return {'lambda_max': 0.45, 'model_bound': 0.01}[name]  # reached at once
    return v * 1.3 if v != 0.0 else {'observer_bandwidth': 150.0, 'friction_rate': 10.0}.get(name, 0.5)


# A gain that leaves every internal of these short runs unchanged: the friction
# estimate's bound, not reached.
_INERT = {'friction_max'}


@pytest.mark.parametrize('name', [f.name for f in fields(AftcGains)])
def test_each_gain_moves_the_law(name):
    # A gain the law forgets to read shows up here, on the default preset (gain box,
    # D3-D10 on) or the paper's (unbounded, D off), with the actuator moving (extra
    # torque) or a torque reference (static loading).
    changed = []
    for base in (DEFAULT_GAINS, PRESETS['paper']):
        for scenario in ('extra_torque', 'static_6hz'):
            sc = get_scenario(scenario)
            sc = sc.with_duration(max(0.35, 2 * sc.period))
            a = simulate(AftcController(replace(base, **{name: _varied(base, name)})), sc)
            b = simulate(AftcController(base), sc)
            changed.append(any(not np.array_equal(a.internals[k], b.internals[k])
                               for k in a.internals))
    assert any(changed) != (name in _INERT), f'{name}: changed an internal {changed}'


# --- the one equality test: compiled against Python ---------------------------------------

def _run(gains=DEFAULT_GAINS, scenario='extra_torque', duration=0.4, rate_hz=2000.0,
         ctl=None, **kw):
    """A case: backend -> the run of an AftcController with that backend (the loop
    compiled whole for 'compiled' where it can be, stepped in Python for 'python')."""
    sc = get_scenario(scenario)
    sc = sc.with_duration(max(duration, 2 * sc.period))

    def go(backend):
        c = AftcController(gains, rate_hz=rate_hz, backend=backend, **(ctl or {}))
        r = simulate(c, sc, rate_hz=rate_hz, backend='auto' if backend == 'compiled' else backend,
                     **kw)
        return r, c
    return go


def _by_hand(backend):
    """After a batch run, steps through a retune, a changed period, refused inputs and a
    reset."""
    c = AftcController(backend=backend)
    simulate(c, get_scenario('extra_torque').with_duration(0.5))
    out = [c.state.as_dict()]
    for k, inp in enumerate(_inputs(1000, seed=3)):
        dt = 1e-3 if 500 <= k < 520 else 5e-4       # rediscretized, and back
        if k == 300:                                # new gains in place, λ̂ kept
            c.retune(replace(DEFAULT_GAINS, k2=0.2, Gamma2=0.9),
                     LoopSettings(2000.0, 8.0, NominalModel(), True))
        if k == 700:
            c.reset()
        if k == 800:
            for bad in (ControlInput(1.0, 0.0, math.inf, 0.0, 0.0), ControlInput(1.0, 0.0, None, 0.0, 0.0)):
                with pytest.raises(ControllerInputError):
                    c.step(bad, dt)
        out.append((c.step(inp, dt), c.internals()))
    return out + [c.state.as_dict()], c


PLANTS = {  # label: (scenario, simulate's arguments)
    'noise, seed, delay': ('extra_torque', dict(plant_params=PlantParams(torque_noise_std=0.2),
                                                seed=7, delay_samples=2)),
    'ideal sensors': ('extra_torque', dict(plant_params=PlantParams(torque_bits=0,
                                                                    encoder_counts=0))),
    'noise unquantized': ('extra_torque', dict(plant_params=PlantParams(torque_noise_std=0.2,
                                                                        torque_bits=0))),
    'mismatched plant': ('gradient', dict(plant_params=PlantParams(
        disturbance=1.5, Km=30.0, Jm=0.06, Bm=1.0, Ks=1700.0,
        friction=FrictionParams(Tc=5.0, Ts=6.0)))),
    '12-bit noisy sensor, delay 4': ('static_6hz', dict(
        plant_params=PlantParams(torque_noise_std=0.5, torque_bits=12), delay_samples=4)),
    "small card, long sub-step, analytic xd'": ('static_1hz', dict(
        plant_params=PlantParams(voltage_limit=2.0, substep=1e-4), analytic_xd_dot=True)),
}
CASES = {
    **{f'{p} {s} delay {d} noise {n}': _run(PRESETS[p], s, 0.5, delay_samples=d,
                                            plant_params=PlantParams(torque_noise_std=n))
       for p in sorted(PRESETS)
       for s, d, n in [('extra_torque', 0, 0.0), ('extra_torque', 3, 0.2),
                       ('static_6hz', 1, 0.2), ('gradient', 0, 0.0)]},
    **{f'plant: {label}': _run(scenario=sc, **kw) for label, (sc, kw) in PLANTS.items()},
    'paper saturating': _run(PRESETS['paper'], 'static_6hz', delay_samples=3,
                             plant_params=PlantParams(torque_noise_std=0.2)),
    'frozen': _run(scenario='static_6hz', ctl=dict(adapt=False)),
    'voltage limit 0.5 V': _run(PRESETS['paper'], 'static_6hz', ctl=dict(voltage_limit=0.5)),
    'analytic xd\'': _run(scenario='static_6hz', analytic_xd_dot=True),
    '1 kHz': _run(scenario='static_6hz', rate_hz=1000.0),
    'plant schedule (the law compiled, the loop in Python)': _run(
        schedule=lambda t: PlantParams(Km=37.7 * (1.0 - 0.1 * t))),
    'by hand': _by_hand,
}


def _assert_same(a, b) -> None:
    if isinstance(a, list):
        assert a == b
        return
    for name in ('voltage', 'torque', 'torque_true', 'theta_a'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert list(a.internals) == list(b.internals)
    for key in a.internals:
        assert np.array_equal(a.internals[key], b.internals[key]), key


@needs_numba
@pytest.mark.parametrize('case', list(CASES))
def test_the_compiled_and_the_python_backend_give_the_same_bits(case):
    (a, fast), (b, ref) = CASES[case]('compiled'), CASES[case]('python')
    assert (fast.backend, ref.backend) == ('compiled', 'python')
    _assert_same(a, b)
    # And leave the controller in the same state, stepping on alike.
    assert fast.state == ref.state
    assert fast.kernel_arrays()[2].tolist() == ref.kernel_arrays()[2]
    inp = ControlInput(1.0, 1e-3, 0.1, 0.02, 2.0, None)
    assert fast.step(inp, fast.dt) == ref.step(inp, ref.dt)
    if 'saturating' in case:
        assert np.mean(np.abs(a.voltage) >= 10.0) > 0.3  # the clamp and the freeze
    if 'limit' in case:
        assert np.max(np.abs(a.voltage)) == pytest.approx(0.5)
