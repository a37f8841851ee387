"""ptss_sim.actuator: the simulated actuation system against its transfer function
(DC gain, frequency response evaluated from the polynomials), the exactness of a held
command's discretization, the stage path, the fixed shaft, and unstable models."""
from __future__ import annotations

import numpy as np
import pytest

from ptss_sim.actuator import G5_DEN, G5_NUM, Actuator, ActuatorError
from ptss_aftc.errors import PtssError

H = 5e-5  # s, the plant's RK4 sub-step


def test_step_response_settles_at_the_dc_gain_of_g5():
    act = Actuator.fifth_order()
    for _ in range(40000):
        theta, omega = act.step(0.01, H)
    assert theta == pytest.approx(0.01 * G5_NUM[-1] / G5_DEN[-1], rel=1e-6)  # 7/6
    assert abs(omega) < 1e-9


@pytest.mark.parametrize('hz', [1.0, 4.0, 10.0])
def test_sine_response_matches_g5_at_that_frequency(hz):
    # Steady-state gain and phase of a sampled sine against num(jω)/den(jω), with the
    # zero-order hold's half-sample lag e^{-jωh/2}.
    w = 2 * np.pi * hz
    act = Actuator.fifth_order()
    n = int(round(3.0 / H))
    t = np.arange(n) * H
    y = np.empty(n)
    for k in range(n):
        y[k] = act.step(float(np.sin(w * t[k])), H)[0]
    last = t >= 2.0  # settled: the slowest pole decays in well under 0.1 s
    basis = np.column_stack([np.sin(w * (t[last] + H)), np.cos(w * (t[last] + H))])
    (a, b), *_ = np.linalg.lstsq(basis, y[last], rcond=None)
    g = np.polyval(G5_NUM, 1j * w) / np.polyval(G5_DEN, 1j * w) * np.exp(-1j * w * H / 2)
    assert np.hypot(a, b) == pytest.approx(abs(g), rel=1e-4)
    assert np.arctan2(b, a) == pytest.approx(np.angle(g), abs=1e-4)


def test_a_held_command_is_advanced_exactly_whatever_the_step():
    # Exact discretization: one 1 ms step equals four 0.25 ms steps of the same command.
    coarse, fine = Actuator.fifth_order(), Actuator.fifth_order()
    for k in range(200):
        u = 0.1 * np.sin(0.05 * k)
        a = coarse.step(u, 1e-3)
        for _ in range(4):
            b = fine.step(u, 2.5e-4)
        assert a[0] == pytest.approx(b[0], abs=1e-12)
        assert a[1] == pytest.approx(b[1], abs=1e-9)


def test_stage_path_is_the_angle_at_evenly_spaced_instants_of_the_step():
    act, ref = Actuator.fifth_order(), Actuator.fifth_order()
    for _ in range(50):
        act.step(0.05, 5e-4)
        ref.step(0.05, 5e-4)
    path, theta, omega = act.advance(-0.02, 5e-4, 5)
    expected = [ref.theta_a] + [ref.step(-0.02, 1.25e-4)[0] for _ in range(4)]
    np.testing.assert_allclose(path, expected, atol=1e-12)
    assert (theta, omega) == (act.theta_a, act.omega_a)
    assert theta == pytest.approx(expected[-1], abs=1e-12)


def test_reset_returns_to_rest():
    act = Actuator.fifth_order()
    first = [act.step(0.1, 5e-4) for _ in range(20)]
    act.reset()
    assert (act.theta_a, act.omega_a) == (0.0, 0.0)
    assert [act.step(0.1, 5e-4) for _ in range(20)] == first


def test_fixed_shaft_stays_put_whatever_the_command():
    act = Actuator.shaft_fixed()
    assert act.step(1.0, 5e-4) == (0.0, 0.0)
    assert act.advance(-3.0, 5e-4, 21) == ([0.0] * 21, 0.0, 0.0)


def test_unstable_actuator_model_is_rejected_as_a_ptss_error():
    with pytest.raises(ActuatorError, match='unstable'):
        Actuator([1.0], [1.0, -1.0])
    assert issubclass(ActuatorError, PtssError) and issubclass(ActuatorError, ValueError)


def test_pack_gives_the_state_and_unpack_takes_it_back():
    act, other = Actuator.fifth_order(), Actuator.fifth_order()
    for _ in range(30):
        act.step(0.1, 5e-4)
    x, maps, gains, ad, bd, c, du = act.pack(5e-4, 5)
    assert maps.shape == (5, 5) and ad.shape == (5, 5) and c.shape == (2, 5)
    other.pack(5e-4, 5)   # discretized alike
    other.unpack(x)
    other.theta_a, other.omega_a = act.theta_a, act.omega_a
    assert [other.step(0.2, 5e-4) for _ in range(5)] == [act.step(0.2, 5e-4) for _ in range(5)]
    fixed = Actuator.shaft_fixed().pack(5e-4, 5)
    assert all(not a.any() for a in fixed) and fixed[1].shape == (5, 1)
