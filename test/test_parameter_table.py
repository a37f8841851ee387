"""Both nodes' whole parameter tables: every parameter has a unit, a range, choices or
a validator, and a description in words; the control laws run at either end of every
range they read; and each value that would make a law divide by zero, overflow or lose
the sign its Lyapunov argument needs is refused, naming the parameter, the value and
what is allowed. The same refusals through a running node: test_parameter_service.py.

The table walk also covers parameters added later (a new controller's gains, a new
node parameter): its failure message lists each parameter and what it lacks."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.registry import controller_entries
from ptss_aftc.params.controller_params import ControllerConfig, controller_table
from ptss_aftc.params.spec import NO_UNIT, ParameterError, ParamSpec
from ptss_sim.parameters import SIMULATOR_PARAMS, parameters_markdown, plant_from_values

TABLES = {'aftc_controller': controller_table, 'els_simulator': lambda: SIMULATOR_PARAMS}
NUMBER = (int, float)


def problems(spec: ParamSpec) -> list[str]:
    """What ``spec`` lacks, in words (empty: nothing)."""
    out = []
    if not spec.unit:
        out.append('no unit (SI; "1" for a dimensionless number)')
    elif spec.kind in NUMBER + (tuple,) and spec.unit == NO_UNIT:
        out.append(f'unit "{NO_UNIT}" on a number (that is for switches, choices and text)')
    elif spec.kind in (bool, str) and spec.unit != NO_UNIT:
        out.append(f'unit {spec.unit!r} on a {spec.kind.__name__} (the convention is "{NO_UNIT}")')
    if spec.kind in NUMBER and math.isinf(spec.low) and math.isinf(spec.high):
        out.append('no range: low and high are both infinite')
    if spec.kind is tuple and (spec.length is None or math.isinf(spec.length[1])):
        out.append('no length rule for the array (length=(fewest, most))')
    if spec.kind is str and not spec.choices and spec.validator is None:
        out.append('a string with neither choices nor a validator')
    if 'inf, inf' in spec.allowed():
        out.append(f'allowed text reads {spec.allowed()!r}')
    words = spec.description.split()
    if len(words) < 4:
        out.append(f'description {spec.description!r} has fewer than 4 words')
    if 'see the core dataclass' in spec.description or spec.description.lower().startswith('see '):
        out.append(f'description {spec.description!r} points elsewhere instead of saying what '
                   f'the parameter is')
    try:
        spec.check(spec.default)
    except ParameterError as exc:
        out.append(f'its default is refused: {exc}')
    return out


@pytest.mark.parametrize('node', TABLES)
def test_every_parameter_has_a_unit_a_range_or_rule_and_a_description(node):
    table = TABLES[node]()
    missing = {name: p for name, spec in table.items() if (p := problems(spec))}
    assert not missing, f'{node}: ' + '; '.join(
        f'{name}: {", ".join(p)}' for name, p in missing.items())


def test_the_walk_names_each_thing_a_parameter_lacks():
    # The walk itself: an entry as group() makes it from a field without metadata.
    bare = ParamSpec('law.gain', 1.0, '', '')
    assert any('no unit' in p for p in problems(bare))
    assert any('no range' in p for p in problems(bare))
    assert any('fewer than 4 words' in p for p in problems(bare))
    assert any('neither choices nor a validator' in p for p in problems(ParamSpec('x', '', '', '')))
    assert any('length rule' in p for p in problems(ParamSpec('a', (1.0,), '1', 'a b c d')))
    assert problems(ParamSpec('law.gain', 1.0, 'V', 'a gain of the law', low=0.0)) == []


def test_strings_say_what_they_allow_and_the_docs_state_the_unit_convention():
    cpus = controller_table()['realtime.cpus']
    assert 'CPU numbers' in cpus.allowed() and 'inf' not in cpus.allowed()
    with pytest.raises(ParameterError) as exc:
        cpus.check('abc')
    for word in ('realtime.cpus', "'abc'", 'not a list of CPU numbers', '"0,2-3"'):
        assert word in str(exc.value)
    assert cpus.check('0,2-3') == '0,2-3'
    with pytest.raises(ParameterError, match='realtime.cpus'):
        cpus.check('0-100000000')  # beyond an affinity mask: refused, not a huge set built
    doc = parameters_markdown()
    assert '`1` marks a dimensionless number and `-` a value that is not a quantity' in doc
    assert '[-inf, inf]' not in doc


# Inputs for a law: a 4 Hz loading reference followed with a 30 Hz torque error, the
# motor moving, then rest (the zero crossings divide where a divisor can be 0).
def _inputs():
    for k in range(300):
        t = k * 5e-4
        xd = 50.0 * math.sin(2 * math.pi * 4 * t)
        yield ControlInput(xd + 3.0 * math.sin(2 * math.pi * 30 * t), 0.02 * math.sin(20 * t),
                           0.4 * math.cos(20 * t), 0.01 * math.sin(25 * t), xd)
    for _ in range(20):
        yield ControlInput(0.0, 0.0, 0.0, 0.0, 0.0)


def _ends(spec: ParamSpec) -> list[float]:
    low = math.nextafter(spec.low, math.inf) if spec.low_open else spec.low
    return [spec.kind(low) if spec.kind is int else low,
            spec.kind(spec.high) if spec.kind is int else spec.high]


def _law_cases():
    table = controller_table()
    laws = {e.name: e for e in controller_entries()}
    for name, spec in table.items():
        head = name.split('.')[0]
        if spec.kind not in NUMBER or not (head in laws or head == 'model'
                                           or name == 'voltage_limit'):
            continue
        controllers = [head] if head in laws else ['aftc', 'pid', 'fuzzy']
        for controller in controllers:
            presets = sorted(laws[controller].presets) if laws[controller].preset_parameter \
                else [None]
            for preset in presets:
                for value in _ends(spec):
                    yield pytest.param(controller, preset, name, value,
                                       id=f'{controller}-{preset}-{name}={value:g}')


@pytest.mark.parametrize('controller, preset, name, value', list(_law_cases()))
def test_each_law_runs_at_either_end_of_every_range_it_reads(controller, preset, name, value):
    values = {'controller': controller, name: value}
    if preset is not None:
        values[f'{controller}.preset'] = preset
    try:
        config = ControllerConfig.from_values(values)
    except ParameterError as exc:
        # A whole set may still be refused (no gain box with these margins, a start
        # above the projection bound): then with a reason that names a parameter.
        assert 'parameter' in str(exc) or 'cannot be built' in str(exc)
        return
    law = config.build()
    for inp in _inputs():
        u = law.step(inp, 5e-4)
        assert math.isfinite(u) and abs(u) <= config.voltage_limit
    bad = {k: v for k, v in law.internals().items() if not math.isfinite(v)}
    assert not bad, f'{name} = {value!r}: non-finite internals {bad}'


# (values, words): each set breaks the law it reaches; words[0] is the parameter the
# refusal names (test_parameter_service.py sends the same sets to a running controller).
BREAKING = [
    # Divisors of the AFTC law (aftc.py, aftc_kernel.py): tanh(μ_ff/εf), 1/(4γ²), 1/(4ρ²),
    # the D3 normalizations, the fuzzy universes, the leakage target drive/σ.
    ({'aftc.friction_smoothing': 0.0},
     ['aftc.friction_smoothing', '0.0', '[0.0001, 100]', 'rad/s']),
    ({'aftc.friction_smoothing': -1.0}, ['aftc.friction_smoothing', '-1.0']),
    ({'aftc.gamma1': 0.0}, ['aftc.gamma1', '[0.001, 1000]']),
    ({'aftc.gamma2': 1e-200}, ['aftc.gamma2']),   # 4γ² underflows to 0
    ({'aftc.rho1': 1e200}, ['aftc.rho1']),        # ρ ** 2 raises OverflowError
    ({'aftc.rho2': 0.0}, ['aftc.rho2']),
    ({'aftc.sigma1': 0.0}, ['aftc.sigma1', '[1e-06, 1000]']),
    ({'aftc.sigma2': 1e-300}, ['aftc.sigma2']),   # λ̂2 → λ20 + drive/σ2 = inf
    ({'aftc.torque_scale': 0.0}, ['aftc.torque_scale', 'N·m']),
    ({'aftc.rate_scale': 1e-300}, ['aftc.rate_scale']),
    ({'aftc.w2_scale': 0.0}, ['aftc.w2_scale']),
    ({'aftc.e1_scale': 0.0}, ['aftc.e1_scale']),
    ({'aftc.e2_scale': 1e-300}, ['aftc.e2_scale']),
    ({'aftc.span_x1': 0.0}, ['aftc.span_x1']),
    ({'aftc.span_dmu': 0.0}, ['aftc.span_dmu']),
    ({'model.Km': 0.0}, ['model.Km', 'N·m/V']),
    ({'model.Jm': 1e-300}, ['model.Jm']),
    ({'model.Ks': 0.0}, ['model.Ks']),
    ({'model.g1_min': 0.0}, ['model.g1_min']),
    ({'model.g2_min': 0.0}, ['model.g2_min']),
    # Signs the Lyapunov arguments need (Eq. 36, 37, 55, 56; D7, D8).
    ({'aftc.k1': -0.1}, ['aftc.k1', '-0.1', '[0, 100]']),
    ({'aftc.k2': -0.1}, ['aftc.k2']),
    ({'aftc.Gamma1': -0.2}, ['aftc.Gamma1', '1/s']),
    ({'aftc.Gamma2': -0.2}, ['aftc.Gamma2']),
    ({'aftc.friction_rate': -20.0}, ['aftc.friction_rate', 'N·m/rad']),
    ({'aftc.adapt_rate_Jm': -1e-3}, ['aftc.adapt_rate_Jm', 'kg·m²·s²/rad²']),
    ({'aftc.adapt_rate_Bm': -4.0}, ['aftc.adapt_rate_Bm', 'N·m·s²/rad³']),
    ({'aftc.adapt_rate_Km': -0.03}, ['aftc.adapt_rate_Km', '1/(V·rad)']),
    ({'aftc.model_leakage': -0.02}, ['aftc.model_leakage']),
    # Projection bounds whose order matters (D5, D7, D8).
    ({'aftc.friction_max': -5.0}, ['aftc.friction_max', '-5.0', '[0, 300]', 'N·m']),
    ({'aftc.lambda10': 12.0}, ['aftc.lambda10', '12.0', 'aftc.lambda_max 10']),
    ({'aftc.lambda_max': 5.0}, ['aftc.lambda20', '8.0', 'aftc.lambda_max 5']),
    ({'aftc.model_bound': 1.0}, ['aftc.model_bound', '[0, 0.95]']),
    # The baselines: a negative gain is positive feedback; their universes divide.
    ({'controller': 'pid', 'pid.kp': -0.1}, ['pid.kp', '-0.1']),
    ({'controller': 'pid', 'pid.ki': -1.0}, ['pid.ki']),
    ({'controller': 'pid', 'pid.kd': -1e-4}, ['pid.kd']),
    ({'controller': 'pid', 'pid.derivative_cutoff_hz': 0.0}, ['pid.derivative_cutoff_hz']),
    ({'controller': 'fuzzy', 'fuzzy.e_span': 0.0}, ['fuzzy.e_span', 'N·m']),
    ({'controller': 'fuzzy', 'fuzzy.de_span': 0.0}, ['fuzzy.de_span']),
    ({'controller': 'fuzzy', 'fuzzy.u_scale': -4.0}, ['fuzzy.u_scale', 'V']),
    # The observer baselines: a bandwidth or b0 scale of 0 divides or leaves no observer.
    ({'controller': 'adrc', 'adrc.omega_o': 0.0}, ['adrc.omega_o', '[1, 20000]', 'rad/s']),
    ({'controller': 'adrc', 'adrc.omega_c': -1.0}, ['adrc.omega_c']),
    ({'controller': 'adrc', 'adrc.b0_scale': 0.0}, ['adrc.b0_scale', '[0.1, 10]']),
    ({'controller': 'adrc', 'adrc.loop_delay': -1}, ['adrc.loop_delay', 'samples']),
    ({'controller': 'dob', 'dob.q_bandwidth': 0.0}, ['dob.q_bandwidth', '[1, 20000]']),
    ({'controller': 'dob', 'dob.kp': -0.1}, ['dob.kp', '-0.1']),
    ({'controller': 'dob', 'dob.ki': -1.0}, ['dob.ki']),
    ({'controller': 'dob', 'dob.kd': -1e-4}, ['dob.kd']),
    # Arrays: length and finiteness.
    ({'actuator_model.den': (1.0,)}, ['actuator_model.den', '2 to 11 finite numbers']),
    ({'actuator_model.num': tuple([1.0] * 12)}, ['actuator_model.num', '1 to 11']),
    ({'actuator_model.num': (math.nan,)}, ['actuator_model.num']),
    ({'realtime.cpus': 'abc'}, ['realtime.cpus', "'abc'"]),
]


@pytest.mark.parametrize('values, words', BREAKING)
def test_values_that_divide_by_zero_overflow_or_flip_a_sign_are_refused(values, words):
    with pytest.raises(ParameterError) as exc:
        ControllerConfig.from_values(values)
    for w in words:
        assert w in str(exc.value), f'{w!r} not in {exc.value}'


def test_the_printed_and_shipped_gains_stay_allowed():
    for entry in controller_entries():
        for preset in entry.presets:
            name = f'{entry.name}.preset'
            values = {name: preset} if entry.preset_parameter else {}
            ControllerConfig.from_values({'controller': entry.name, **values})


@pytest.mark.parametrize('values, words', [
    ({'plant.torque_bits': 2000}, ['plant.torque_bits', '[0, 32]', 'bits']),  # 2**2000 overflows
    ({'plant.substep': 1e-300}, ['plant.substep', '[1e-06, 0.001]']),  # 5e296 sub-steps a period
    ({'plant.Ks': 2e8}, ['plant.substep', 'diverge', 'plant.Ks/plant.Jm']),
    ({'plant.Jm': 1e-5}, ['plant.substep', 'diverge']),
    ({'plant.disturbance': 1e6}, ['plant.disturbance', 'N·m']),
    ({'actuator.den': (1.0,) * 12}, ['actuator.den', '2 to 11']),
    ({'realtime.cpus': '1-'}, ['realtime.cpus']),
])
def test_simulator_values_that_break_the_plant_are_refused(values, words):
    with pytest.raises(ParameterError) as exc:
        plant_from_values(values)
    for w in words:
        assert w in str(exc.value), f'{w!r} not in {exc.value}'


def test_a_shaft_mode_the_sub_step_cannot_resolve_diverges_where_it_is_refused():
    # The reason for the RK4 check: at Ks = 2e8 N·m/rad the 50 µs sub-step's growth is
    # above 1 and the plant runs to NaN; at 1e8 (growth below 1) it stays bounded.
    from dataclasses import replace

    from ptss_sim.plant import ElsPlant, PlantParams

    def peak(ks: float) -> float:
        plant = ElsPlant(replace(PlantParams(), Ks=ks))
        top = 0.0
        for k in range(400):
            try:
                m = plant.step(math.sin(0.01 * k), 1e-3 * math.sin(0.02 * k), 5e-4)
            except (ValueError, OverflowError):
                return math.inf
            top = max(top, abs(m.omega_m_true))
            if not math.isfinite(top):
                return math.inf
        return top
    assert plant_from_values({'plant.Ks': 1e8}) and peak(1e8) < 10.0
    assert not math.isfinite(peak(2e8))
