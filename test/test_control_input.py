"""What every controller gets and reports (ptss_aftc.control.control_input): the input
checks, the voltage clamp, the filtered rate, and INTERNAL_LABELS as the node publishes it."""
from __future__ import annotations

import math

import pytest

from ptss_aftc.control.control_input import (INTERNAL_LABELS, ControlInput, ControllerInputError,
                                             FilteredRate, check_step, clamp)
from ptss_aftc.control.registry import controller_names, make_controller
from ptss_aftc.errors import PtssError

GOOD = dict(torque=1.0, theta_m=0.0, omega_m=0.0, theta_d=0.0, xd=0.0)
DT = 5e-4


def test_a_finite_sample_and_time_step_pass():
    check_step(ControlInput(**GOOD), DT)
    check_step(ControlInput(**GOOD, xd_dot=3.0), DT)


@pytest.mark.parametrize('dt', [0.0, -DT, math.nan, math.inf, 'fast'])
def test_a_bad_time_step_is_refused_by_name(dt):
    with pytest.raises(ControllerInputError, match='dt'):
        check_step(ControlInput(**GOOD), dt)


BAD_VALUES = [math.nan, math.inf, -math.inf, 'x']


@pytest.mark.parametrize('field, value', [(f, v) for f in GOOD for v in [*BAD_VALUES, None]]
                         + [('xd_dot', v) for v in BAD_VALUES])  # xd_dot None: not known
def test_a_bad_field_is_refused_by_name(field, value):
    with pytest.raises(ControllerInputError, match=field):
        check_step(ControlInput(**{**GOOD, field: value}), DT)


def test_the_input_error_is_a_package_error_and_a_value_error():
    assert issubclass(ControllerInputError, PtssError) and issubclass(ControllerInputError, ValueError)


def test_clamp_passes_values_inside_the_limit_and_cuts_the_rest():
    assert clamp(3.5, 10.0) == 3.5 and clamp(-10.0, 10.0) == -10.0
    assert clamp(1e300, 10.0) == 10.0 and clamp(-11.0, 10.0) == -10.0
    assert clamp(math.inf, 2.0) == 2.0


def test_filtered_rate_is_zero_until_a_second_sample():
    rate = FilteredRate(100.0)
    assert rate.update(5.0, DT) == 0.0
    assert rate.update(5.0, DT) == 0.0


@pytest.mark.parametrize('cutoff_hz', [20.0, 100.0])
def test_filtered_rate_of_a_ramp_is_the_first_order_step_response(cutoff_hz):
    # A ramp of slope r: every difference is r, so the low-pass output after n of them is
    # r·(1 - exp(-2π·fc·n·dt)), the sampled step response of a first-order lag.
    r, rate = 250.0, FilteredRate(cutoff_hz)
    rate.update(0.0, DT)
    for n in range(1, 401):
        y = rate.update(r * n * DT, DT)
        assert y == pytest.approx(r * (1.0 - math.exp(-2.0 * math.pi * cutoff_hz * n * DT)),
                                  rel=1e-9)


def test_hold_records_a_sample_without_filtering_and_reset_forgets_it():
    rate = FilteredRate(1e6)  # a = 1 - exp(-2π·1e6·dt) = 1: no lag
    rate.hold(2.0)
    assert rate.value == 0.0
    assert rate.update(3.0, DT) == pytest.approx(1.0 / DT)
    rate.reset()
    assert rate.update(10.0, DT) == 0.0


def test_labels_name_the_quantities_of_the_law_once_each_with_u_last():
    assert len(set(INTERNAL_LABELS)) == len(INTERNAL_LABELS)
    assert {'e1', 'e2', 'mu', 'omega_a_hat', 'lambda1_hat', 'lambda2_hat', 'K1', 'K2', 'psi1',
            'psi2', 'Tc_hat'} <= set(INTERNAL_LABELS)
    assert INTERNAL_LABELS[-1] == 'u'  # consumers of a recorded array take u from the end


@pytest.mark.parametrize("name", controller_names())
def test_every_controller_reports_every_label_as_a_float_before_and_after_a_step(name):
    c = make_controller(name)
    assert set(INTERNAL_LABELS) <= set(c.internals())
    u = c.step(ControlInput(torque=5.0, theta_m=0.0, omega_m=0.0, theta_d=0.0, xd=20.0), DT)
    got = c.internals()
    assert all(type(got[k]) is float for k in INTERNAL_LABELS), got
    assert got['u'] == u and got['x1'] == 5.0 and got['xd'] == 20.0 and got['e1'] == -15.0


@pytest.mark.ros
def test_the_node_publishes_the_labels_with_the_controllers_loop_gains_and_estimates():
    # A lockstep graph on real DDS: aftc/internal's layout names INTERNAL_LABELS, and its
    # K1, K2 are the law's k + λ̂ψ (Eq. 36, 55) with λ̂ of the tick before (the gains use
    # λ̂ before this tick's update), cut to the D2 bound. λ10, λ20 are lowered so that the
    # gains are below their bounds on most ticks.
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from ptss_aftc.interface import AFTC_INTERNAL
    from ptss_aftc.loading.scenarios import get_scenario
    from ptss_aftc.ros.qos import PUBLISHER_QOS
    from ptss_sim.ros.graph import LockstepGraph

    params = {'aftc.lambda10': 0.05, 'aftc.lambda20': 0.01}
    with LockstepGraph(get_scenario('extra_torque').with_duration(1.0), params) as graph:
        probe = graph.add_node(Node('internal_probe', context=graph.context))
        msgs: list[Float64MultiArray] = []
        probe.create_subscription(Float64MultiArray, AFTC_INTERNAL, msgs.append, PUBLISHER_QOS)
        graph.start()
        graph.run(600)
        assert graph.spin_until(lambda: len(msgs) >= 600, 10.0)
        core = graph.controller.supervisor.core
        b = core.bounds  # D2's box of the default preset
        k1, k2, K1_max, K2_max = b.k1, b.k2, b.K1_max, b.K2_max
        friction_max = core.gains.friction_max
    (dim,) = msgs[0].layout.dim
    assert dim.label == ','.join(INTERNAL_LABELS) and dim.size == len(INTERNAL_LABELS)
    rows = [dict(zip(INTERNAL_LABELS, m.data)) for m in msgs[:600]]
    free = 0
    for before, now in zip(rows, rows[1:]):
        K1 = k1 + before['lambda1_hat'] * now['psi1']
        K2 = k2 + before['lambda2_hat'] * now['psi2']
        assert now['K1'] == pytest.approx(min(K1, K1_max), rel=1e-12)
        assert now['K2'] == pytest.approx(min(K2, K2_max), rel=1e-12)
        free += K1 < K1_max and K2 < K2_max
        assert 0.0 <= now['Tc_hat'] <= friction_max
    assert free > 100 and len({r['psi1'] for r in rows}) > 100
    assert max(r['Tc_hat'] for r in rows) > 0.0  # D7 adapts while the actuator moves
