"""The linear ADRC baseline (ptss_aftc.control.adrc): the observer's poles where its
bandwidth puts them, the total-disturbance state tracking a constant disturbance, the
state predictor undoing a known delay, the safe path for bad input, the voltage limit
and its anti-windup, and what the velocity-synchronizing feed-forward does.

The expected values come from the equations in the module docstring and from the
plant (Eq. 15-17), not from the law's output.
"""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from ptss_aftc.control.adrc import AdrcController, AdrcGains, eso_design
from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.control_input import ControlInput, ControllerInputError
from ptss_aftc.control.lti import zoh
from ptss_aftc.loading.scenarios import Scenario, Table, get_scenario
from ptss_sim.batch import simulate
from ptss_sim.plant import FrictionParams, PlantParams

DT = 5e-4
M = NominalModel()
B0 = M.Ks * M.Km / M.Jm   # N·m/s² per V
A0, A1 = M.Ks / M.Jm, M.Bm / M.Jm
GAINS = AdrcGains(omega_o=1500.0, omega_c=300.0, loop_delay=0, velocity_sync=False)


def _exact_loop(gains: AdrcGains, delay: int, steps: int, xd: float, f: float = 0.0):
    """The law on the plant its observer models, exactly: Tl'' = b0·u - a0·Tl - a1·Tl' + f
    (fixed shaft, f a constant in N·m/s²), zero-order hold, the voltage ``delay``
    periods late. Returns the torque per tick and the law."""
    a = np.array([[0.0, 1.0], [-A0, -A1]])
    ad, bd = zoh(a, np.array([0.0, 1.0]), DT)
    law = AdrcController(gains)
    x = np.zeros(2)
    queue = [0.0] * delay
    torque = []
    for _ in range(steps):
        u = law.step(ControlInput(x[0], x[0] / M.Ks, x[1] / M.Ks, 0.0, xd, 0.0), DT)
        queue.append(u)
        torque.append(x[0])
        x = ad @ x + bd * (B0 * queue.pop(0) + f)
    return np.array(torque), law


def _constant(value: float, duration: float) -> Scenario:
    """Static loading (shaft fixed) with xd = value from the first tick on."""
    return Scenario('constant', f'xd = {value} N·m, shaft fixed', duration, 0.25,
                    reference=Table((0.0, duration), (value, value)), fixed_shaft=True)


def test_the_observer_poles_sit_at_exp_minus_omega_o_t():
    for omega_o in (300.0, 1500.0, 6000.0):
        ad, _, lc = eso_design(M, DT, omega_o)
        c = np.array([1.0, 0.0, 0.0])
        error_dynamics = ad - np.outer(ad @ lc, c)   # current estimator: Ad (I - Lc C)
        p = math.exp(-omega_o * DT)
        assert np.allclose(np.poly(error_dynamics), np.poly([p, p, p]), atol=1e-9)


def test_the_observer_design_refuses_a_bad_period_or_bandwidth():
    for dt, omega_o in ((0.0, 1000.0), (DT, 0.0), (math.nan, 1000.0), (DT, math.inf)):
        with pytest.raises(ValueError, match='ESO'):
            eso_design(M, dt, omega_o)


def test_the_disturbance_state_tracks_a_constant_disturbance_and_the_torque_its_reference():
    # In steady state Tl = xd, Tl' = 0, so u = (a0·xd - f)/b0: z3 must have found f.
    f = -2.0e5  # N·m/s²: a 4.6 N·m torque at the motor, Ks/Jm·Td
    torque, law = _exact_loop(GAINS, 0, 4000, xd=20.0, f=f)
    got = law.internals()
    assert torque[-1] == pytest.approx(20.0, abs=1e-6)
    assert got['z3'] == pytest.approx(f, rel=1e-6)
    assert got['u'] == pytest.approx((A0 * 20.0 - f) / B0, rel=1e-6)


def test_a_constant_torque_at_the_motor_leaves_no_error_and_the_observer_carries_it():
    # The real plant (friction, quantized sensors), Td = 5 N·m at the motor: the
    # disturbance state holds the voltage that cancels it, Td/Km, and the error vanishes.
    sc = _constant(20.0, 1.0)
    r = simulate(AdrcController(GAINS), sc, plant_params=PlantParams(disturbance=5.0))
    tail = r.t > 0.8
    assert np.max(np.abs(r.torque_true[tail] - 20.0)) < 0.05
    assert np.mean(r.internals['d_hat'][tail]) == pytest.approx(5.0 / M.Km, rel=0.03)


def test_an_observer_whose_disturbance_state_is_constant_leaves_the_error():
    sc = _constant(20.0, 1.0)
    law = AdrcController(GAINS)
    law._lc[2] = 0.0  # z3 never corrected: a constant (0) instead of the observer's state
    r = simulate(law, sc, plant_params=PlantParams(disturbance=5.0))
    # Only the PD on the biased estimate opposes Td: of the order of (Ks/Jm)·Td/ωc², 2.4 N·m.
    assert abs(np.mean(r.torque_true[r.t > 0.8] - 20.0)) > 1.0


@pytest.mark.parametrize('delay', [1, 3])
def test_the_predictor_makes_a_known_delay_a_pure_shift_of_the_delay_free_loop(delay):
    # Exact model, no disturbance, a constant reference: the observer's estimate is the
    # state itself, so the prediction d periods on is exact and each voltage is the one
    # the delay-free loop computed d periods earlier.
    free, _ = _exact_loop(GAINS, 0, 600, xd=30.0)
    late, _ = _exact_loop(replace(GAINS, loop_delay=delay), delay, 600, xd=30.0)
    assert np.allclose(late[delay:], free[:-delay], atol=1e-9 * 30.0)
    assert np.all(late[:delay + 1] == 0.0)


def test_without_the_predictor_the_same_delay_costs_damping():
    free, _ = _exact_loop(GAINS, 0, 600, xd=30.0)
    blind, _ = _exact_loop(GAINS, 3, 600, xd=30.0)  # loop_delay 0 on a 3-sample loop
    assert np.max(blind) - 30.0 > 2.0 * max(np.max(free) - 30.0, 0.01)


@pytest.mark.parametrize('field', ['torque', 'theta_m', 'omega_m', 'theta_d', 'xd', 'xd_dot'])
def test_a_non_finite_input_is_refused_and_changes_nothing(field):
    law = AdrcController(GAINS)
    law.step(ControlInput(5.0, 0.0, 0.0, 0.0, 10.0, 0.0), DT)
    before = law.internals()
    bad = ControlInput(**{**ControlInput(5.0, 0.0, 0.0, 0.0, 10.0, 0.0).__dict__, field: math.nan})
    with pytest.raises(ControllerInputError, match=field):
        law.step(bad, DT)
    assert law.internals() == before


def test_an_input_that_overflows_the_law_gives_0_volts_and_the_law_recovers():
    law = AdrcController(GAINS)
    assert law.step(ControlInput(1e300, 0.0, 0.0, 0.0, -1e300, 0.0), DT) in (0.0, 10.0, -10.0)
    for _ in range(3):
        u = law.step(ControlInput(1e308, 0.0, 0.0, 0.0, -1e308, 0.0), DT)
        assert math.isfinite(u) and abs(u) <= 10.0
    u = law.step(ControlInput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), DT)
    assert math.isfinite(u) and all(math.isfinite(v) for v in law.internals().values())


def test_the_voltage_stays_within_the_limit_and_the_observer_does_not_wind_up():
    # xd = 60 N·m cannot be reached with 1 V (Km·1 V = 37.7 N·m): the output sits on the
    # rail. The observer takes the clamped voltage, so once xd drops to 0 nothing is left
    # to unwind: the torque is back near 0 within the settling time of the unsaturated
    # loop, not seconds later.
    sc = Scenario('drop', 'xd 60 N·m for 0.5 s, then 0', 1.0, 0.25,
                  reference=Table((0.0, 0.5, 0.5 + 1e-9, 1.0), (60.0, 60.0, 0.0, 0.0)),
                  fixed_shaft=True)
    r = simulate(AdrcController(GAINS, voltage_limit=1.0), sc)
    assert np.max(np.abs(r.voltage)) <= 1.0
    assert np.mean(r.voltage[(r.t > 0.1) & (r.t < 0.5)] == 1.0) > 0.99
    settled = r.t > 0.55
    assert np.max(np.abs(r.torque_true[settled])) < 1.0


def test_the_velocity_synchronizing_feed_forward_takes_the_actuator_motion_off_the_observer():
    # Friction off, so that the actuator's motion, (Ks/Jm)(Jm·ωa' + Bm·ωa), is all there
    # is to reject. Without the feed-forward the observer must find it, a 4 Hz
    # disturbance of about (Jm·ωa' + Bm·ωa)/Km = 0.16 V; with it only the estimate's
    # error is left for the observer, and most of the extra torque goes with it.
    sc = get_scenario('extra_torque').with_duration(1.0)
    plant = PlantParams(friction=FrictionParams(Tc=0.0, Ts=0.0))
    g = replace(GAINS, velocity_sync=True)
    on = simulate(AdrcController(g), sc, plant_params=plant)
    off = simulate(AdrcController(replace(g, velocity_sync=False)), sc, plant_params=plant)
    tail = on.t > 0.5

    def rms(x):
        return float(np.sqrt(np.mean(x[tail] ** 2)))
    assert rms(off.internals['d_hat']) == pytest.approx(0.16 / math.sqrt(2), rel=0.3)
    assert rms(on.internals['d_hat']) < 0.2 * rms(off.internals['d_hat'])
    assert on.metrics_true.eF < 0.25 * off.metrics_true.eF


def test_bad_gains_and_limits_are_refused_naming_them():
    with pytest.raises(ValueError, match='omega_c'):
        AdrcController(replace(GAINS, omega_c=-1.0))
    with pytest.raises(ValueError, match='voltage_limit'):
        AdrcController(GAINS, voltage_limit=0.0)


def test_reset_returns_the_law_to_rest():
    law = AdrcController(GAINS)
    first = law.step(ControlInput(3.0, 0.0, 0.0, 0.0, 10.0, 0.0), DT)
    for _ in range(50):
        law.step(ControlInput(3.0, 0.0, 0.0, 0.0, 10.0, 0.0), DT)
    law.reset()
    assert law.step(ControlInput(3.0, 0.0, 0.0, 0.0, 10.0, 0.0), DT) == first
