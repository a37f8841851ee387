"""Exact discretization of transfer functions (the actuator models of Eq. 71 and G5)."""
import math

import numpy as np
import pytest

from ptss_aftc.control.lti import (DiscreteLti, LtiError, LtiObserver, TransferFunction,
                                   advance_packed, zoh)

GA = ([7328.0], [1.0, 108.0, 7372.0])
G5 = ([3.4e9, 2.0e13, 2.8e16], [1.0, 4.8e4, 1.2e8, 6.7e11, 5.8e14, 2.4e16])
DT = 5e-4


def test_ga_discretized_keeps_continuous_dc_gain():
    tf = TransferFunction.from_coefficients(*GA)
    sys = DiscreteLti(tf, DT)
    for _ in range(4000):
        y, yd, _ = sys.step(1.0)
    assert y == pytest.approx(7328.0 / 7372.0, rel=1e-9)
    assert yd == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize('omega', [10.0, 25.0, 80.0])
def test_ga_discretized_frequency_response(omega):
    # Exact ZOH: the sampled response equals the continuous one up to the hold's
    # half-sample shift (phase ω·dt/2, as returned at the end of the held interval)
    # and a magnitude error of order (ω dt)²/24 < 1e-4 at 80 rad/s.
    tf = TransferFunction.from_coefficients(*GA)
    sys = DiscreteLti(tf, DT)
    ratio = sys.freqresp([omega])[0] / tf.freqresp([omega])[0]
    assert abs(ratio) == pytest.approx(1.0, abs=2e-4)
    assert math.degrees(np.angle(ratio)) == pytest.approx(math.degrees(omega * DT / 2), abs=0.01)


@pytest.mark.parametrize('omega', [10.0, 25.0, 80.0])
def test_simulated_sine_response_matches_continuous_response(omega):
    tf = TransferFunction.from_coefficients(*GA)
    sys = DiscreteLti(tf, DT)
    t = np.arange(int(4.0 / DT)) * DT
    y = np.array([sys.step(math.sin(omega * tk))[0] for tk in t])
    h = tf.freqresp([omega])[0]
    expected = abs(h) * np.sin(omega * (t + DT) + np.angle(h) - omega * DT / 2)
    tail = t > 2.0
    assert np.max(np.abs(y[tail] - expected[tail])) < 2e-3 * abs(h)


def test_fifth_order_model_is_stable_with_known_dc_gain():
    tf = TransferFunction.from_coefficients(*G5)
    assert tf.is_stable()
    assert tf.dc_gain() == pytest.approx(2.8e16 / 2.4e16)
    sys = DiscreteLti(tf, 5e-5)
    for _ in range(20000):
        y, _, _ = sys.step(1.0)
    assert y == pytest.approx(2.8 / 2.4, rel=1e-6)


def test_derivative_outputs_agree_with_differentiated_output():
    tf = TransferFunction.from_coefficients(*GA)
    sys = DiscreteLti(tf, DT)
    t = np.arange(4000) * DT
    out = np.array([sys.step(math.sin(25.0 * tk)) for tk in t])
    fd = np.gradient(out[:, 0], DT)
    assert np.max(np.abs(fd[10:-10] - out[10:-10, 1])) < 0.01 * np.max(np.abs(out[:, 1]))


@pytest.mark.parametrize('num, den', [([1, 2, 3], [1, 2]), ([], [1, 2]), ([1], [float('nan'), 1]),
                                      ([1], [0, 0]), ([1], [5])])
def test_bad_transfer_functions_are_rejected(num, den):
    with pytest.raises(LtiError):
        TransferFunction.from_coefficients(num, den)


@pytest.mark.parametrize('dt', [0.0, -1e-3, float('nan')])
def test_bad_time_step_is_rejected(dt):
    with pytest.raises(LtiError):
        DiscreteLti(TransferFunction.from_coefficients(*GA), dt)


def test_observer_follows_the_measured_output_of_a_mismatched_system():
    model = TransferFunction.from_coefficients(*GA)
    truth = DiscreteLti(TransferFunction.from_coefficients(*G5), DT)
    open_loop = DiscreteLti(model, DT)
    obs = LtiObserver(model, DT, bandwidth=300.0)
    err_open, err_obs = [], []
    for k in range(8000):
        u = 0.1 * math.sin(8 * math.pi * k * DT)
        y_now = truth.outputs(u)[0]
        _, w_open, _ = open_loop.step(u)
        _, w_obs, _ = obs.correct_and_step(u, y_now)
        _, w_true, _ = truth.step(u)
        if k > 4000:
            err_open.append(abs(w_open - w_true))
            err_obs.append(abs(w_obs - w_true))
    # The velocity error of the corrected model is a fraction of the open-loop model's.
    assert max(err_obs) < 0.5 * max(err_open)


def test_samples_and_held_output_maps_are_python_floats():
    # A numpy scalar leaking into the per-sample recursion makes every downstream
    # operation numpy-scalar arithmetic (the plant's RK4 ran ~3x slower that way).
    sys = DiscreteLti(TransferFunction.from_coefficients([3.4e9, 2.0e13, 2.8e16],
                                                         [1.0, 4.8e4, 1.2e8, 6.7e11, 5.8e14, 2.4e16]),
                      5e-4)
    values = list(sys.step(0.1)) + sys.x
    for row, feed in sys.held_output_maps([0.0, 2.5e-4, 5e-4]):
        values += row + [feed]
    assert all(type(v) is float for v in values)


def test_zoh_of_a_first_order_lag_is_its_closed_form():
    # x' = -p x + u, u held: x[k+1] = e^(-p dt) x[k] + (1 - e^(-p dt))/p u[k].
    p = 300.0
    ad, bd = zoh(np.array([[-p]]), np.array([1.0]), DT)
    assert ad[0, 0] == pytest.approx(math.exp(-p * DT), rel=1e-14)
    assert bd[0] == pytest.approx((1.0 - math.exp(-p * DT)) / p, rel=1e-14)


def test_zoh_of_a_double_integrator_is_its_closed_form():
    # x'' = u, u held: position gains dt²/2·u, velocity dt·u.
    ad, bd = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([0.0, 1.0]), DT)
    np.testing.assert_allclose(ad, [[1.0, DT], [0.0, 1.0]], rtol=0.0, atol=1e-18)
    np.testing.assert_allclose(bd, [DT * DT / 2.0, DT], rtol=1e-14)


def _placed(poles: np.ndarray, bandwidth: float) -> np.ndarray:
    """The observer's design rule: poles slower than the bandwidth moved out radially."""
    return np.array([p if abs(p) >= bandwidth else p * bandwidth / abs(p) for p in poles])


@pytest.mark.parametrize('num, den', [GA, G5])
def test_observer_error_dynamics_have_the_model_poles_moved_to_the_bandwidth(num, den):
    obs = LtiObserver(TransferFunction.from_coefficients(num, den), DT, bandwidth=300.0)
    c = np.asarray(obs.out_rows[0][0])
    error_poles = np.linalg.eigvals(obs._ad - np.outer(obs._gain, c))
    wanted = np.exp(_placed(np.roots(den), 300.0) * DT)
    assert np.sort_complex(error_poles) == pytest.approx(np.sort_complex(wanted), abs=1e-9)


def test_observer_refuses_a_model_whose_moved_poles_coincide():
    # Two real poles below the bandwidth both move to -300 rad/s: one output cannot
    # place a repeated pole.
    tf = TransferFunction.from_coefficients([4000.0], np.poly([-50.0, -80.0]))
    with pytest.raises(LtiError, match='cannot be placed'):
        LtiObserver(tf, DT, bandwidth=300.0)


@pytest.mark.parametrize('observer', [False, True])
@pytest.mark.parametrize('num, den', [GA, G5])
def test_the_packed_step_is_the_objects_step_bit_for_bit(num, den, observer):
    # advance_packed is what the AFTC law steps (compiled or not): the same operations
    # as DiscreteLti.step / LtiObserver.correct_and_step, in the same order.
    tf = TransferFunction.from_coefficients(num, den)
    sys = LtiObserver(tf, DT, bandwidth=300.0) if observer else DiscreteLti(tf, DT)
    n = tf.order
    p = [7.0] + sys.pack()  # at an offset, as after the law's own parameters
    assert len(p) == 1 + 1 + n * n + 5 * n + 7
    x = [0.0] * (2 * n)     # the state, then scratch
    for k in range(200):
        u, y_meas = 0.1 * math.sin(0.05 * k), 0.08 * math.sin(0.05 * k - 0.3)
        want = sys.correct_and_step(u, y_meas) if observer else sys.step(u)
        assert advance_packed(p, 1, x, u, y_meas) == want[1:]
        assert x[:n] == sys.x
