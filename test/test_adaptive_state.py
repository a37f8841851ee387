"""The adaptive state without ROS: what a core reports, its text form read back exactly,
and the supervisor's reset_adaptation (estimates back to their initial values, a trip kept).
"""
from __future__ import annotations

from dataclasses import replace
import math

from ptss_aftc.control.adaptive_state import (ADAPTIVE_STATE, adaptive_state, format_state,
                                              parse_state)
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.baselines import PidController
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.supervisor import Supervisor
from ptss_aftc.params.controller_params import ControllerConfig

T_NS = 500_000
DT = T_NS * 1e-9


def _initial(gains, model) -> dict[str, float]:
    """The start values the paper and D7/D8/D12 give: λ̂i = λi0, T̂c = 0, Ĵm and B̂m
    nominal, κ̂ = 1, every friction weight 0."""
    return {'lambda1_hat': gains.lambda10, 'lambda2_hat': gains.lambda20, 'Tc_hat': 0.0,
            'Jm_hat': model.Jm, 'Bm_hat': model.Bm, 'kappa_hat': 1.0,
            **{k: 0.0 for k in ADAPTIVE_STATE if k.startswith('theta_f')}}


def _used(gains) -> list[str]:
    """ADAPTIVE_STATE but D12's weights past its rule count (they stay 0)."""
    return [k for k in ADAPTIVE_STATE
            if not k.startswith('theta_f') or int(k[7:]) < gains.fuzzy_friction_rules]


# Without the D2 gain box: at the default preset K1, K2 sit on its bound from λ0 on,
# which stops the drive of λ̂1, λ̂2 (D5), and only T̂c, Ĵm, B̂m, κ̂ would move.
UNBOUNDED = replace(PRESETS['default'], bound_gains=False)


def _drive(core, steps: int = 400) -> None:
    """A torque error of 5 N·m amplitude at 6.4 Hz, short of saturation: it moves every
    estimate the law adapts."""
    for k in range(steps):
        t = k * DT
        core.step(ControlInput(5.0 * math.sin(40.0 * t), 0.0, 2.0 * math.cos(40.0 * t), 0.0,
                               0.0), DT)


def test_a_new_aftc_reports_every_estimate_at_its_initial_value_before_any_step():
    c = AftcController(PRESETS['default'])
    assert adaptive_state(c) == _initial(c.gains, c.model)
    assert list(adaptive_state(c)) == list(ADAPTIVE_STATE)


def test_after_steps_and_a_reset_the_estimates_are_back_at_their_initial_values():
    c = AftcController(UNBOUNDED)
    _drive(c)
    moved, initial = adaptive_state(c), _initial(c.gains, c.model)
    assert all(moved[k] != initial[k] for k in _used(c.gains)), moved
    c.reset()
    assert adaptive_state(c) == _initial(c.gains, c.model)


def test_a_baseline_reports_0_for_the_estimates_on_aftc_internal_and_nothing_else():
    pid = PidController()
    _drive(pid)
    assert adaptive_state(pid) == {'lambda1_hat': 0.0, 'lambda2_hat': 0.0, 'Tc_hat': 0.0}


def test_the_text_form_reads_back_exactly_and_ignores_what_is_not_an_estimate():
    state = {'lambda1_hat': 0.1 + 0.2, 'lambda2_hat': 8.0, 'Tc_hat': 3.5460000000000003,
             'kappa_hat': 1e-17}
    assert parse_state(format_state(state)) == state
    assert parse_state('lambda1_hat=1.5, bogus=2, lambda2_hat=x, Tc_hat, =3') == {
        'lambda1_hat': 1.5}
    assert parse_state('') == {}
    assert parse_state('to lambda2_hat=2.5 (was kappa_hat=0.5); still') == {'lambda2_hat': 2.5}
    assert parse_state('x (was lambda1_hat=0.5, kappa_hat=0.25); still tripped') == {
        'lambda1_hat': 0.5, 'kappa_hat': 0.25}


def _supervisor() -> Supervisor:
    config = ControllerConfig.from_values({'aftc.bound_gains': False})
    sup = Supervisor(config, config.build(), 0.5)
    sup.start(0)
    return sup


def _run(sup: Supervisor, first: int, last: int, torque: float = 10.0) -> list[float]:
    out = []
    for k in range(first, last + 1):
        t = k * DT
        sup.joint_states(['load_motor'], [0.0], [2.0 * math.cos(40.0 * t)],
                         [torque + 5.0 * math.sin(40.0 * t)], k * T_NS, k * T_NS)
        sup.reference(torque, k * T_NS)
        out.append(sup.tick(k * T_NS))
    return out


def test_reset_adaptation_restarts_the_estimates_and_says_what_they_were():
    sup = _supervisor()
    _run(sup, 1, 400)
    was = adaptive_state(sup.core)
    initial = _initial(sup.config.gains['aftc'], sup.config.model)
    assert all(was[k] != initial[k] for k in _used(sup.config.gains['aftc'])), was
    ticks = sup.ticks
    message = sup.reset_adaptation()
    assert adaptive_state(sup.core) == initial
    assert message == f'adaptation reset to {format_state(initial)} (was {format_state(was)})'
    assert parse_state(message.split(' (was ')[0]) == initial
    assert sup.ticks == ticks and sup.trip is None and sup.running
    assert all(math.isfinite(u) and u != 0.0 for u in _run(sup, 401, 410))


def test_reset_adaptation_keeps_a_trip_latched_at_0_V():
    sup = _supervisor()
    _run(sup, 1, 50)
    assert _run(sup, 51, 51, torque=300.0) == [0.0] and sup.trip[0] == 'torque_limit'
    message = sup.reset_adaptation()
    assert message.endswith('; still tripped by torque_limit')
    assert sup.trip[0] == 'torque_limit' and sup.trips == 1
    assert adaptive_state(sup.core) == _initial(sup.config.gains['aftc'], sup.config.model)
    assert _run(sup, 52, 80) == [0.0] * 29
