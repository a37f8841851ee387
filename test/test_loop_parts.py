"""What the observer baselines share (ptss_aftc.control.loop_parts): the AFTC's actuator
estimate and the voltage that moves the unloaded motor with it, the reference rates,
the voltages on their way to the plant."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, NominalModel
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.loop_parts import ActuatorSync, ReferenceRates, VoltageHistory

DT = 5e-4


def _motion(k: int) -> ControlInput:
    """The extra-torque command 0.1 sin(8πt) rad, the motor following it a little late."""
    t = k * DT
    return ControlInput(torque=20.0 * math.sin(8 * math.pi * t),
                        theta_m=0.1 * math.sin(8 * math.pi * (t - 0.004)),
                        omega_m=0.8 * math.pi * math.cos(8 * math.pi * (t - 0.004)),
                        theta_d=0.1 * math.sin(8 * math.pi * t), xd=0.0)


@pytest.mark.parametrize('bandwidth', [300.0, 0.0])
def test_the_actuator_estimate_is_the_aftcs(bandwidth):
    # The same model, observer and measurement θm - Tl/Ks_hat as the AFTC's μ2 (Eq. 28, D6).
    from dataclasses import replace
    aftc = AftcController(replace(DEFAULT_GAINS, observer_bandwidth=bandwidth))
    sync = ActuatorSync(NominalModel(), bandwidth, DT)
    for k in range(400):
        inp = _motion(k)
        aftc.step(inp, DT)
        omega, _ = sync.step(inp, DT)
        assert omega == aftc.internals()['omega_a_hat']


def test_the_sync_voltage_moves_the_unloaded_motor_with_the_actuator():
    # Eq. (15) with Tl = Tf = 0: Km·u = Jm·ω' + Bm·ω.
    m = NominalModel()
    sync = ActuatorSync(m, 0.0, DT)
    assert sync.voltage(2.0, 50.0) == pytest.approx((m.Jm * 50.0 + m.Bm * 2.0) / m.Km)


def test_an_unstable_actuator_model_is_refused():
    with pytest.raises(ValueError, match='unstable'):
        ActuatorSync(NominalModel(actuator_den=(1.0, -1.0, 10.0)), 0.0, DT)


def test_a_new_period_rediscretizes_the_model_keeping_its_state():
    # At rest with θd = 0 nothing moves whatever the period; after a step in θd the
    # estimate at 2·DT after one long step is that of two short ones to first order.
    a, b = ActuatorSync(NominalModel(), 0.0, DT), ActuatorSync(NominalModel(), 0.0, DT)
    inp = ControlInput(0.0, 0.0, 0.0, 0.01, 0.0)
    for _ in range(20):
        a.step(inp, DT)
        b.step(inp, DT)
    w_long, _ = a.step(inp, 2 * DT)
    b.step(inp, DT)
    w_short, _ = b.step(inp, DT)
    assert w_long == pytest.approx(w_short, rel=1e-9)


def test_reference_rates_take_the_analytic_rate_or_filter_the_difference():
    r = ReferenceRates(100.0)
    assert r.step(ControlInput(0.0, 0.0, 0.0, 0.0, 3.0, xd_dot=7.0), DT)[0] == 7.0
    r.reset()
    slope = 200.0  # N·m/s: a ramp's filtered rate settles at its slope, its second at 0
    for k in range(2000):
        rate, second = r.step(ControlInput(0.0, 0.0, 0.0, 0.0, slope * k * DT), DT)
    assert rate == pytest.approx(slope, rel=1e-9) and abs(second) < 1e-6


def test_the_history_gives_each_voltage_delay_ticks_later():
    h = VoltageHistory(3)
    out = [h.push(float(u)) for u in range(1, 8)]
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]
    assert h.pending() == (5.0, 6.0, 7.0)
    assert VoltageHistory(0).push(2.5) == 2.5 and VoltageHistory(0).pending() == ()
    h.reset()
    assert h.pending() == (0.0, 0.0, 0.0)
