"""Every controller: the step interface, bad inputs, limits; the paper's printed gains."""
import math

import pytest

from dataclasses import replace

from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, PAPER_GAINS
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.registry import CONTROLLERS, ControlInput, ControllerInputError, make_controller

GOOD = ControlInput(torque=1.0, theta_m=0.0, omega_m=0.0, theta_d=0.0, xd=0.0, xd_dot=0.0)
NAN = float('nan')


@pytest.mark.parametrize('name', CONTROLLERS)
@pytest.mark.parametrize('dt', [0.0, -5e-4, NAN, math.inf])
def test_controller_rejects_bad_time_step(name, dt):
    with pytest.raises(ControllerInputError, match='dt'):
        make_controller(name).step(GOOD, dt)


@pytest.mark.parametrize('name', CONTROLLERS)
@pytest.mark.parametrize('field', ['torque', 'theta_m', 'omega_m', 'theta_d', 'xd', 'xd_dot'])
def test_controller_rejects_non_finite_input(name, field):
    bad = ControlInput(**{**GOOD.__dict__, field: NAN})
    with pytest.raises(ControllerInputError, match=field):
        make_controller(name).step(bad, 5e-4)


@pytest.mark.parametrize('name', CONTROLLERS)
def test_output_stays_within_voltage_limit_for_huge_errors(name):
    c = make_controller(name, voltage_limit=3.0)
    for torque in (1e6, -1e6, 250.0, -250.0):
        u = c.step(ControlInput(torque, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
        assert -3.0 <= u <= 3.0 and math.isfinite(u)


def test_unknown_names_are_rejected():
    with pytest.raises(ValueError, match='unknown controller'):
        make_controller('lqr')
    with pytest.raises(ValueError, match='unknown AFTC preset'):
        make_controller('aftc', aftc_gains='fast')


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


def test_aftc_adaptive_estimates_freeze_while_saturated():
    # Decision 8: a step whose computed voltage is beyond the limit moves no estimate.
    for gains in (PAPER_GAINS, replace(DEFAULT_GAINS, loop_delay=0, lambda10=0.05)):
        c = AftcController(gains, voltage_limit=0.01)
        saturated = 0
        for _ in range(100):
            before = (c.state.lambda1_hat, c.state.lambda2_hat, c.state.Tc_hat,
                      c.state.Jm_hat, c.state.Bm_hat, c.state.kappa_hat)
            n = c.state.saturated_steps
            c.step(ControlInput(50.0, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
            if c.state.saturated_steps > n:
                saturated += 1
                assert (c.state.lambda1_hat, c.state.lambda2_hat, c.state.Tc_hat,
                        c.state.Jm_hat, c.state.Bm_hat, c.state.kappa_hat) == before
        assert saturated >= 90


def test_aftc_adaptive_estimate_grows_with_error_and_reset_restores_it():
    c = AftcController(PAPER_GAINS)
    lam0 = c.internals()['lambda1_hat']
    for _ in range(200):
        c.step(ControlInput(0.2, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    assert c.internals()['lambda1_hat'] > lam0
    c.reset()
    assert c.internals()['lambda1_hat'] == lam0


def _lambda1_after(gains, e1: float, steps: int = 200) -> float:
    c = AftcController(gains)
    for _ in range(steps):
        c.step(ControlInput(e1, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    return c.internals()['lambda1_hat']


def test_default_lambda1_ignores_errors_inside_the_dead_zone_and_grows_outside_it():
    # Below its bound (small λ10, the wide box of loop_delay 0), λ̂1 grows only with
    # |e1| beyond dead_zone_e1 (the sensor-noise band).
    g = replace(DEFAULT_GAINS, lambda10=0.05, loop_delay=0)
    inside = 0.5 * g.dead_zone_e1
    assert _lambda1_after(g, inside) <= g.lambda10
    assert _lambda1_after(g, 3.0 * g.dead_zone_e1) > g.lambda10


def test_default_lambda1_does_not_wind_up_while_its_loop_gain_is_on_the_bound():
    # λ10 puts K1 on its delay-derived bound: a large error must not push λ̂1 further.
    g = DEFAULT_GAINS
    c = AftcController(g)
    assert g.k1 + g.lambda10 * 0.8 > c.bounds.K1_max
    assert _lambda1_after(g, 5.0) <= g.lambda10


def test_aftc_voltage_opposes_a_torque_excess():
    # Tl above xd at rest: e1 > 0, μ1 < 0, the motor is driven back (u below u2 = x1/Km).
    c = AftcController()
    u = c.step(ControlInput(5.0, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    assert u < 5.0 / 37.7


def test_aftc_velocity_synchronization_drives_the_motor_with_the_actuator():
    # θd ramps: the actuator model's velocity makes μ2 > 0, so u > 0 with no torque error.
    c = make_controller('aftc', aftc_gains='paper')
    for k in range(200):
        u = c.step(ControlInput(0.0, 0.0, 0.0, 0.001 * k, 0.0, 0.0), 5e-4)
    assert c.internals()['omega_a_hat'] > 0.0
    assert u > 0.0


def test_aftc_refuses_an_unstable_actuator_model():
    from ptss_aftc.control.aftc_gains import NominalModel
    with pytest.raises(ValueError, match='unstable'):
        AftcController(model=NominalModel(actuator_num=(1.0,), actuator_den=(1.0, -5.0)))
