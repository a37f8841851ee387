"""The DOB composite baseline (ptss_aftc.control.dob): the Q-filter and nominal inverse
as designed, a step disturbance rejected in steady state by the observer alone, the
safe path for bad input, the voltage limit and its anti-windup, and the reference
inverse and velocity-synchronizing feed-forward.

The expected values come from the transfer functions in the module docstring and
from the plant (Eq. 15-17), not from the law's output.
"""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.baselines import OpenLoop
from ptss_aftc.control.control_input import ControlInput, ControllerInputError
from ptss_aftc.control.dob import DobController, DobGains, q_filters
from ptss_aftc.loading.scenarios import Scenario, Table, get_scenario
from ptss_sim.batch import simulate
from ptss_sim.plant import FrictionParams, PlantParams

DT = 5e-4
M = NominalModel()
# Friction off where a test is about a linear property: the DOB compensates friction
# with Q's lag, and on a shaft at rest that hunts around the reference (stick-slip).
SMOOTH = PlantParams(friction=FrictionParams(Tc=0.0, Ts=0.0))
OBSERVER_ONLY = DobGains(q_bandwidth=300.0, kp=0.0, ki=0.0, kd=0.0, loop_delay=0,
                         velocity_sync=False)


def _constant(value: float, duration: float) -> Scenario:
    return Scenario('constant', f'xd = {value} N·m, shaft fixed', duration, 0.25,
                    reference=Table((0.0, duration), (value, value)), fixed_shaft=True)


def test_q_is_1_at_low_frequency_to_second_order_and_rolls_off_with_relative_degree_2():
    q, q_motor = q_filters(M, 500.0)
    tau = 1.0 / 500.0
    w = 0.01 / tau
    # (3τs + 1)/(τs + 1)³ = 1 - 3(τs)² + O((τs)³): no first-order lag.
    assert abs(1.0 - q.freqresp([w])[0]) == pytest.approx(3.0 * (w * tau) ** 2, rel=0.02)
    high = 1e3 / tau
    assert abs(q.freqresp([high])[0]) == pytest.approx(3.0 / (high * tau) ** 2, rel=0.01)
    # Q·(Jm s + Bm)/Km: the motor's inverse, Bm/Km at DC, strictly proper.
    assert q_motor.dc_gain() == pytest.approx(M.Bm / M.Km)
    assert len(q_motor.num) < len(q_motor.den)
    s = 1j * 50.0
    assert q_motor.freqresp([50.0])[0] == pytest.approx(
        q.freqresp([50.0])[0] * (M.Jm * s + M.Bm) / M.Km)


def test_the_filters_refuse_a_bandwidth_that_is_no_number_above_0():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='q_bandwidth'):
            q_filters(M, bad)


def test_the_observer_alone_rejects_a_step_disturbance_in_steady_state():
    # No PID: only d̂ can hold Tl at xd against Td = 5 N·m switched on at 0.5 s, and it
    # must settle at the voltage that cancels it: at rest Tl/Km - u = Td/Km.
    sc = _constant(20.0, 1.5)

    def plant(t: float) -> PlantParams:
        return replace(SMOOTH, disturbance=5.0 if t >= 0.5 else 0.0)
    r = simulate(DobController(OBSERVER_ONLY), sc, schedule=plant)
    before, after = (r.t > 0.4) & (r.t < 0.5), r.t > 1.3
    # Left: a ripple of ±0.1 N·m from the encoder's quantized velocity through Jm·s.
    for window in (before, after):
        assert abs(np.mean(r.torque_true[window] - 20.0)) < 0.01
        assert np.max(np.abs(r.torque_true[window] - 20.0)) < 0.1
    assert np.max(np.abs(r.torque_true - 20.0)[r.t > 0.5]) > 0.5  # the step was felt
    assert np.mean(r.internals['d_hat'][after]) == pytest.approx(5.0 / M.Km, rel=0.03)


class _Constant:
    """A filter that holds 0: the observer replaced by a constant."""

    x: list[float] = []

    def step(self, u):
        return 0.0, 0.0, 0.0

    def outputs(self, u):
        return 0.0, 0.0, 0.0

    def reset(self):
        pass


def test_without_the_observer_the_same_disturbance_stays_in_the_error():
    # d̂ held at 0: the reference inverse alone sets Km·u = xd, and at rest Tl = Km·u + Td.
    sc = _constant(20.0, 1.0)
    law = DobController(OBSERVER_ONLY)
    law._q_u = law._q_w = law._q_t = _Constant()
    r = simulate(law, sc, plant_params=replace(SMOOTH, disturbance=5.0))
    assert np.mean(r.torque_true[r.t > 0.8] - 20.0) == pytest.approx(5.0, rel=0.05)


@pytest.mark.parametrize('field', ['torque', 'theta_m', 'omega_m', 'theta_d', 'xd', 'xd_dot'])
def test_a_non_finite_input_is_refused_and_changes_nothing(field):
    law = DobController(OBSERVER_ONLY)
    good = ControlInput(5.0, 0.0, 0.0, 0.0, 10.0, 0.0)
    law.step(good, DT)
    before = law.internals()
    with pytest.raises(ControllerInputError, match=field):
        law.step(ControlInput(**{**good.__dict__, field: math.nan}), DT)
    assert law.internals() == before


def test_an_input_that_overflows_the_law_gives_0_volts_and_the_law_recovers():
    law = DobController(replace(OBSERVER_ONLY, kp=0.1, ki=1.0))
    for _ in range(3):
        u = law.step(ControlInput(1e308, 0.0, 0.0, 0.0, -1e308, 0.0), DT)
        assert math.isfinite(u) and abs(u) <= 10.0
    u = law.step(ControlInput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), DT)
    assert math.isfinite(u) and all(math.isfinite(v) for v in law.internals().values())


def test_the_integral_holds_on_the_rail_so_the_loop_leaves_it_when_the_reference_drops():
    # xd = 60 N·m cannot be reached with 1 V (37.7 N·m): on the rail the integral holds
    # (a wound-up one, ki·22 N·m·0.5 s = 5.5 V, would keep u on the rail for long)
    # and the observer takes the clamped voltage; once xd drops to 0 the torque follows
    # once the shaft's ringing has decayed.
    g = replace(OBSERVER_ONLY, kp=0.01, ki=0.5)
    sc = Scenario('drop', 'xd 60 N·m for 0.5 s, then 0', 1.0, 0.25,
                  reference=Table((0.0, 0.5, 0.5 + 1e-9, 1.0), (60.0, 60.0, 0.0, 0.0)),
                  fixed_shaft=True)
    r = simulate(DobController(g, voltage_limit=1.0), sc, plant_params=SMOOTH)
    assert np.max(np.abs(r.voltage)) <= 1.0
    assert np.mean(r.voltage[(r.t > 0.1) & (r.t < 0.5)] == 1.0) > 0.99
    assert np.max(np.abs(r.internals['integral'])) < 60.0 * 0.1  # held within 0.1 s of the rail
    # The drop rings the shaft mode, damped by Bm alone (ζ = 0.11, 1/(ζ·209) = 43 ms).
    assert np.max(np.abs(r.torque_true[r.t > 0.75])) < 1.0


def test_the_reference_inverse_tracks_a_slow_sine_without_feedback():
    # On the frictionless nominal plant the inverse (xd + (Jm·xd'' + Bm·xd')/Ks)/Km
    # is the voltage the torque xd needs, and the observer finds (almost) nothing.
    sc = get_scenario('static_1hz').with_duration(2.0)
    r = simulate(DobController(replace(OBSERVER_ONLY, q_bandwidth=1000.0)), sc,
                 plant_params=SMOOTH)
    tail = r.t > 1.0
    assert np.max(np.abs(r.torque_true - r.xd)[tail]) < 0.01 * 80.0
    assert np.sqrt(np.mean(r.internals['d_hat'][tail] ** 2)) < 0.01 * 80.0 / M.Km


def test_the_velocity_synchronizing_feed_forward_moves_the_motor_with_the_actuator():
    # The actuator reaches the motor only through the measured Tl, so the observer does
    # not see its motion: without feed-forward (and no PID) the motor stays put and the
    # extra torque is the open loop's; u_sync = (Jm·ω̂a' + Bm·ω̂a)/Km moves it along.
    sc = get_scenario('extra_torque').with_duration(1.0)
    g = replace(OBSERVER_ONLY, velocity_sync=True)
    on = simulate(DobController(g), sc, plant_params=SMOOTH).metrics_true.eF
    off = simulate(DobController(replace(g, velocity_sync=False)), sc, plant_params=SMOOTH
                   ).metrics_true.eF
    nothing = simulate(OpenLoop(), sc, plant_params=SMOOTH).metrics_true.eF
    assert off == pytest.approx(nothing, rel=0.2)
    assert on < 0.25 * off


def test_bad_gains_and_limits_are_refused_naming_them():
    with pytest.raises(ValueError, match='kp'):
        DobController(replace(OBSERVER_ONLY, kp=-0.1))
    with pytest.raises(ValueError, match='voltage_limit'):
        DobController(OBSERVER_ONLY, voltage_limit=math.nan)


def test_reset_returns_the_law_to_rest():
    law = DobController(replace(OBSERVER_ONLY, kp=0.1, ki=1.0))
    inp = ControlInput(3.0, 0.0, 0.0, 0.0, 10.0, 0.0)
    first = law.step(inp, DT)
    for _ in range(50):
        law.step(inp, DT)
    law.reset()
    assert law.step(inp, DT) == first
