"""The AFTC's gains and presets (ptss_aftc.control.aftc_gains): the paper's printed gains,
Theorem 2's conditions, the presets' deviations and the parameter metadata of the fields."""
from __future__ import annotations

from dataclasses import fields
import math

from ptss_aftc.control.aftc_gains import (DEFAULT_GAINS, LATENCY_TOLERANT_GAINS, PAPER_GAINS,
                                          PRESETS, AftcGains, NominalModel)


def test_paper_preset_holds_the_gains_of_section_5_1():
    g = PAPER_GAINS
    assert (g.k1, g.k2, g.Gamma1, g.Gamma2, g.sigma1, g.sigma2) == (1.1, 0.5, 0.2, 0.6, 0.15, 0.25)
    assert (g.gamma1, g.gamma2, g.rho1, g.rho2, g.lambda10, g.lambda20) == (0.5, 0.5, 10, 8.5, 0.4, 0.5)
    assert not g.bound_gains and not g.feedforward and g.friction_rate == 0.0 and not g.reference_lead
    assert g.adapt_rate_Jm == g.adapt_rate_Bm == g.adapt_rate_Km == 0.0


def test_paper_gains_satisfy_theorem_2_conditions():
    # γ = sqrt(γ1² + γ2²) < 1, k1 > 1/g1min, k2 > 1/g2min (g1min = Ks, g2min = Km/Jm).
    g = PAPER_GAINS
    assert math.hypot(g.gamma1, g.gamma2) < 1.0
    assert g.k1 > 1 / 1964.7 and g.k2 > 0.045 / 37.7




def test_default_preset_keeps_the_papers_robust_weights_and_bounds_the_loop_gains():
    # D1-D10 change base gains, bounds and switches; γi, ρi and the leakages stay printed.
    for name in ('gamma1', 'gamma2', 'rho1', 'rho2', 'sigma1', 'sigma2', 'Gamma1', 'Gamma2'):
        assert getattr(DEFAULT_GAINS, name) == getattr(PAPER_GAINS, name), name
    assert DEFAULT_GAINS.bound_gains and DEFAULT_GAINS.feedforward
    assert DEFAULT_GAINS.k1 < PAPER_GAINS.k1 and DEFAULT_GAINS.k2 < PAPER_GAINS.k2  # D1


def test_latency_tolerant_preset_is_the_default_designed_for_six_samples():
    assert LATENCY_TOLERANT_GAINS.loop_delay == 6
    assert {k: v for k, v in vars(LATENCY_TOLERANT_GAINS).items() if k != 'loop_delay'} == \
        {k: v for k, v in vars(DEFAULT_GAINS).items() if k != 'loop_delay'}
    assert list(PRESETS)[0] == 'default'  # the registry's default is the first preset


def test_nominal_model_holds_table_1_and_the_exact_compensation_bounds():
    m = NominalModel()
    assert (m.Km, m.Ks, m.Jm, m.Bm) == (37.7, 1964.7, 0.045, 2.16)
    assert m.g1_min == m.Ks and m.g2_min == m.Km / m.Jm  # decision 2
    assert m.actuator_num == (7328.0,) and m.actuator_den == (1.0, 108.0, 7372.0)  # Eq. (71)


def test_divisor_gains_exclude_zero_in_their_metadata():
    # γi, ρi, σi, εf, the D3 scales, the fuzzy universes and the nominal model divide in
    # the law: their parameters must refuse 0.
    meta = {f.name: f.metadata for f in fields(AftcGains) + fields(NominalModel)}
    for name in ('gamma1', 'gamma2', 'rho1', 'rho2', 'sigma1', 'sigma2', 'friction_smoothing',
                 'torque_scale', 'rate_scale', 'w2_scale', 'e1_scale', 'e2_scale', 'span_x1',
                 'span_e1', 'span_x2', 'span_dmu', 'span_xd', 'span_w2', 'Km', 'Ks', 'Jm',
                 'g1_min', 'g2_min'):
        assert meta[name]['low'] > 0.0 or meta[name].get('low_open'), name
