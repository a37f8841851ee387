"""The baselines of Section 5 (ptss_aftc.control.baselines): open loop, PID, fuzzy PD.

The torque error they act on is e = xd - Tl (N·m): a torque below its reference must
give a positive voltage. The expected values come from the control laws written out
(P, I, D of a constant or a ramp; decision 9's rule table), not from the code's output.
"""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.baselines import (PID_PRESETS, FuzzyController, FuzzyGains, OpenLoop,
                                         PidController, PidGains, rule_consequent)
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput

DT = 5e-4


def sample(e: float) -> ControlInput:
    """A sample whose torque error xd - Tl is e (N·m), the shaft at rest."""
    return ControlInput(torque=0.0, theta_m=0.0, omega_m=0.0, theta_d=0.0, xd=e)


def test_open_loop_gives_zero_volts_and_reports_the_torque_error():
    c = OpenLoop()
    assert c.step(ControlInput(12.0, 0.1, 2.0, 0.1, 30.0), DT) == 0.0
    got = c.internals()
    assert got['e1'] == 12.0 - 30.0 and got['u'] == 0.0


def test_pid_paper_preset_holds_the_gains_of_section_5_1():
    g = PID_PRESETS['paper']
    assert (g.kp, g.ki, g.kd) == (0.7, 0.1, 0.0001)


def test_pid_proportional_part_is_kp_times_the_error():
    c = PidController(PidGains(kp=0.5, ki=0.0, kd=0.0))
    assert c.step(sample(2.0), DT) == pytest.approx(1.0)
    assert c.step(sample(-4.0), DT) == pytest.approx(-2.0)


def test_pid_integral_of_a_constant_error_grows_linearly():
    # The integral enters u before this sample is added: after n samples u = ki·e·(n-1)·dt.
    c = PidController(PidGains(kp=0.0, ki=2.0, kd=0.0))
    for _ in range(1000):
        u = c.step(sample(1.5), DT)
    assert u == pytest.approx(2.0 * 1.5 * 999 * DT, rel=1e-12)


def test_pid_derivative_of_a_ramp_error_settles_at_kd_times_its_slope():
    c = PidController(PidGains(kp=0.0, ki=0.0, kd=1e-3, derivative_cutoff_hz=200.0))
    slope = 400.0  # N·m/s
    for k in range(2000):  # 1 s, 200 time constants of the 200 Hz filter
        u = c.step(sample(slope * k * DT), DT)
    assert u == pytest.approx(1e-3 * slope, rel=1e-9)


def test_pid_integrator_holds_while_saturated_with_the_error_so_it_leaves_the_rail_at_once():
    c = PidController(PidGains(kp=1.0, ki=10.0, kd=0.0), voltage_limit=1.0)
    for _ in range(2000):  # 1 s on the +1 V rail with e = +100 N·m
        assert c.step(sample(100.0), DT) == 1.0
    # Wound up, the integral would hold 100 N·m·s and keep u at +1 V for seconds.
    assert c.step(sample(-0.5), DT) == pytest.approx(-0.5)


def test_pid_reset_forgets_the_integral():
    c = PidController(PidGains(kp=0.0, ki=5.0, kd=0.0))
    for _ in range(100):
        c.step(sample(3.0), DT)
    c.reset()
    assert c.step(sample(3.0), DT) == 0.0


@pytest.mark.parametrize('gains', [PidGains(-0.1, 0.0, 0.0), PidGains(0.1, math.nan, 0.0),
                                   PidGains(0.1, 0.0, math.inf)])
def test_pid_refuses_negative_or_non_finite_gains(gains):
    with pytest.raises(ValueError, match='PID gain'):
        PidController(gains)


def test_fuzzy_rule_table_is_the_diagonal_macvicar_whelan_table():
    # Labels NB..PB are -3..3; the output label is the sum of the input labels over 3, cut.
    assert rule_consequent(3, 3) == 0.0            # ZE, ZE → ZE
    assert rule_consequent(4, 3) == pytest.approx(1.0 / 3.0)
    assert rule_consequent(0, 6) == 0.0            # NB, PB → ZE
    assert rule_consequent(6, 6) == 1.0 and rule_consequent(0, 0) == -1.0
    assert rule_consequent(6, 0) == -rule_consequent(0, 6)


def test_fuzzy_output_is_odd_monotone_and_within_its_scale_for_a_steady_error():
    g = FuzzyGains()
    volts = []
    for e in [-50.0, -30.0, -10.0, -3.0, 0.0, 3.0, 10.0, 30.0, 50.0]:
        c = FuzzyController(g)
        volts.append(c.step(sample(e), DT))  # first sample: the error rate is 0
    assert volts[4] == pytest.approx(0.0, abs=1e-12)
    assert all(a == pytest.approx(-b, abs=1e-12) for a, b in zip(volts, reversed(volts)))
    inside = volts[1:-1]  # |e| <= e_span = 30 N·m; beyond it the input is clipped to ±3
    assert all(a < b for a, b in zip(inside, inside[1:]))
    assert volts[0] == volts[1] and volts[-1] == volts[-2]
    assert all(abs(u) <= g.u_scale for u in volts)
    assert volts[-1] > 0.5 * g.u_scale  # an error beyond the span drives the motor hard


def test_fuzzy_output_is_capped_by_the_voltage_limit():
    c = FuzzyController(FuzzyGains(u_scale=20.0), voltage_limit=3.0)
    assert c.step(sample(100.0), DT) == 3.0


@pytest.mark.parametrize('controller', [OpenLoop(), PidController(), FuzzyController()])
def test_baselines_report_zero_for_what_only_the_aftc_has(controller):
    u = controller.step(ControlInput(4.0, 0.0, 0.0, 0.0, 10.0), DT)
    got = controller.internals()
    assert set(got) == set(INTERNAL_LABELS)
    assert got['xd'] == 10.0 and got['x1'] == 4.0 and got['e1'] == -6.0 and got['u'] == u
    assert all(got[k] == 0.0 for k in INTERNAL_LABELS if k not in ('xd', 'x1', 'e1', 'u'))
