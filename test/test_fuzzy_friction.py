"""D12, the fuzzy friction approximator of the AFTC (ptss_aftc.control.aftc_kernel): its
memberships, its learning law with leakage and projection, and what it learns of a
Stribeck curve on the simulated plant (the family of curves is test_friction_study.py's)."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from ptss_aftc.control import aftc_kernel
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, FRICTION_RULES_MAX, PAPER_GAINS
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import simulate
from ptss_sim.closed_loop.study_runs import Condition
from ptss_sim.plant import stribeck_torque

P, S = aftc_kernel.P, aftc_kernel.S


def _params(rules: int, span: float = 2.0, spacing: float = 1.0, leakage: float = 0.0,
            top: float = 30.0) -> list[float]:
    g = replace(DEFAULT_GAINS, fuzzy_friction_rules=rules, fuzzy_friction_span=span,
                fuzzy_friction_spacing=spacing, fuzzy_friction_leakage=leakage,
                friction_max=top)
    return AftcController(g, backend='python').kernel_arrays()[0]


@pytest.mark.parametrize('spacing', [1.0, 2.0])
def test_memberships_are_a_partition_of_unity_peaking_at_their_centres(spacing):
    rules, span = 6, 2.0
    p = _params(rules, span, spacing)
    centres = [span * (i / (rules - 1)) ** spacing for i in range(rules)]
    for i, c in enumerate(centres[:-1]):
        assert aftc_kernel.friction_rule(p, c, rules) == (i, pytest.approx(0.0, abs=1e-12))
        assert aftc_kernel.friction_rule(p, -c, rules) == (i, pytest.approx(0.0, abs=1e-12))
    for v in np.linspace(0.0, 1.5 * span, 97):
        i, w = aftc_kernel.friction_rule(p, v, rules)
        assert 0 <= i <= rules - 2 and 0.0 <= w <= 1.0
        # Triangular: linear between the two centres around |v| (the last one beyond).
        lo, hi = centres[i], centres[i + 1]
        expected = min(max((v - lo) / (hi - lo), 0.0), 1.0)
        assert w == pytest.approx(expected, abs=1e-9)
        assert lo - 1e-12 <= min(v, span) <= hi + 1e-12
    assert aftc_kernel.friction_rule(p, 0.7, 1) == (0, 0.0)


def test_spacing_above_one_puts_more_rules_below_a_quarter_of_the_span():
    rules, span = 7, 2.0
    below = {sp: sum(span * (i / (rules - 1)) ** sp < span / 4 for i in range(rules))
             for sp in (1.0, 2.0)}
    p = _params(rules, span, 2.0)
    assert aftc_kernel.friction_rule(p, span / 4 - 1e-9, rules)[0] == below[2.0] - 1
    assert below[2.0] > below[1.0]


def test_learning_moves_only_the_two_firing_rules_and_leakage_keeps_their_mean():
    rules = 5
    p = _params(rules, leakage=0.0)
    s = [0.0] * len(aftc_kernel.STATE)
    for j in range(rules):
        s[S.theta_f0 + j] = 2.0
    aftc_kernel._learn_friction(p, s, rules, 1, 0.25, -0.4, 5e-4)
    got = [s[S.theta_f0 + j] for j in range(rules)]
    assert got == pytest.approx([2.0, 2.0 + 0.4 * 0.75, 2.0 + 0.4 * 0.25, 2.0, 2.0])
    # Leakage alone: each weight relaxes to the mean by exp(-σ dt); the mean stays.
    p = _params(rules, leakage=2.0)
    for j, v in enumerate((0.0, 1.0, 4.0, 2.0, 3.0)):
        s[S.theta_f0 + j] = v
    aftc_kernel._learn_friction(p, s, rules, 0, 0.0, 0.0, 0.1)
    got = np.array([s[S.theta_f0 + j] for j in range(rules)])
    assert got.mean() == pytest.approx(2.0)
    assert got - 2.0 == pytest.approx((np.array([0.0, 1.0, 4.0, 2.0, 3.0]) - 2.0)
                                      * math.exp(-0.2))


def test_projection_holds_every_weight_in_zero_to_friction_max():
    rules = 4
    p = _params(rules, top=1.5)
    s = [0.0] * len(aftc_kernel.STATE)
    for _ in range(50):
        aftc_kernel._learn_friction(p, s, rules, 2, 0.5, -1.0, 5e-4)
    got = [s[S.theta_f0 + j] for j in range(rules)]
    assert got == [0.0, 0.0, 1.5, 1.5]
    for _ in range(50):
        aftc_kernel._learn_friction(p, s, rules, 2, 0.5, 1.0, 5e-4)
    assert [s[S.theta_f0 + j] for j in range(rules)] == [0.0] * rules


def test_one_rule_compensates_as_d7_does():
    # Frozen at the same level, a one-rule approximator and D7's T̂c give the same
    # voltages; what differs while they adapt is only D12's delayed regressor.
    sc = get_scenario('extra_torque').with_duration(0.5)
    one = AftcController(replace(DEFAULT_GAINS, fuzzy_friction_rules=1), adapt=False)
    d7 = AftcController(replace(DEFAULT_GAINS, fuzzy_friction_rules=0), adapt=False)
    one.state.theta_f0 = d7.state.Tc_hat = 3.4
    a, b = simulate(one, sc, delay_samples=2), simulate(d7, sc, delay_samples=2)
    assert np.array_equal(a.voltage, b.voltage)
    assert np.array_equal(a.internals['Tc_hat'], b.internals['Tc_hat'])
    assert np.abs(a.voltage).max() > 0.05


def test_paper_preset_has_no_approximator_and_default_has_one():
    assert PAPER_GAINS.fuzzy_friction_rules == 0
    assert 2 <= DEFAULT_GAINS.fuzzy_friction_rules <= FRICTION_RULES_MAX
    assert DEFAULT_GAINS.friction_rate > 0.0


HUMP = (3.3, 9.9, 0.5)  # Tc, Ts (N·m), ωs (rad/s): a broad Stribeck hump, Ts = 3 Tc


@pytest.mark.slow
def test_it_learns_the_stribeck_hump_of_the_plant_and_removes_more_than_d7():
    # No noise, no delay: what is learned is the friction (and the damping the D8
    # estimate B̂m leaves), f̂(v) + (B̂m - Bm_hat)·v against the plant's Tf(v). The box
    # for 3 samples, where what feedback leaves of the friction is large: designed for 0
    # samples the loop's feedback rejects the hump itself, and a single level does as
    # well as the rules.
    sc = get_scenario('extra_torque').with_duration(30.0)
    plant = Condition('hump', curve=HUMP).params()
    runs = {}
    for rules in (0, DEFAULT_GAINS.fuzzy_friction_rules):
        c = AftcController(replace(DEFAULT_GAINS, fuzzy_friction_rules=rules, loop_delay=3))
        r = simulate(c, sc, plant_params=plant, internals=False)
        runs[rules] = (c, r.metrics_true.eF)
    c, ef = runs[DEFAULT_GAINS.fuzzy_friction_rules]
    weights = c.state.friction_weights
    assert all(0.0 <= w <= DEFAULT_GAINS.friction_max for w in weights)
    assert weights[DEFAULT_GAINS.fuzzy_friction_rules:] == (0.0,) * (
        FRICTION_RULES_MAX - DEFAULT_GAINS.fuzzy_friction_rules)
    v = np.array([0.6, 1.25, 2.0])
    learned = c.friction_curve(v) + (c.state.Bm_hat - c.model.Bm) * v
    true = np.array([stribeck_torque(x, HUMP[0], HUMP[1] - HUMP[0], HUMP[2], 0.01) for x in v])
    # The hump: at 0.6 rad/s the plant's friction is 1.6 N·m above its Coulomb level;
    # a constant level (D7) would learn no difference at all. Five rules 0.625 rad/s
    # apart and 30 s of a 4 Hz sine: the curve to a fifth of the hump's height Ts - Tc.
    assert learned[0] - learned[2] > 0.5 * (true[0] - true[2])
    assert learned == pytest.approx(true, abs=0.2 * (HUMP[1] - HUMP[0]))
    assert ef < 0.8 * runs[0][1]


def test_the_weights_learn_from_the_regressor_of_loop_delay_plus_one_samples_ago():
    # A steady reference ramp: μ_ff = xd'/Ks_hat ≠ 0 and e2 far outside the dead zone
    # from the first sample; the weights stay 0 until the first regressor is
    # loop_delay + 1 samples old (the buffer starts empty).
    from ptss_aftc.control.control_input import ControlInput
    g = replace(DEFAULT_GAINS, loop_delay=3)
    c = AftcController(g)
    moved = []
    for k in range(8):
        xd = 500.0 * k * 5e-4
        c.step(ControlInput(xd, xd / c.model.Ks, -1.0, 0.0, xd, 500.0), 5e-4)
        moved.append(any(w != 0.0 for w in c.state.friction_weights))
    assert moved == [False] * (g.loop_delay + 1) + [True] * (7 - g.loop_delay)


def test_the_weights_are_on_diagnostics_and_in_the_bags_adaptive_state():
    from ptss_aftc.control.adaptive_state import ADAPTIVE_STATE, adaptive_state
    c = AftcController()
    c.state.theta_f2 = 4.25
    assert set(aftc_kernel.FRICTION_WEIGHTS) <= set(ADAPTIVE_STATE)
    assert adaptive_state(c)['theta_f2'] == 4.25
