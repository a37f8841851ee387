"""The AFTC law's flat arrays, named: the slots of its parameters P (PARAMS: every
AftcGains field, then DERIVED), its state S (STATE) and its internals I (INTERNALS), as
``jit.layout`` classes that ``aftc_kernel.step`` indexes with. No ROS."""
from __future__ import annotations

from dataclasses import fields

from ptss_aftc import jit
from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX, AftcGains
from ptss_aftc.control.control_input import INTERNAL_LABELS

__all__ = ['DERIVED', 'param_names', 'PARAMS', 'P', 'FRICTION_WEIGHTS', 'HISTORY', 'STATE',
           'S', 'INTERNALS', 'I']

DERIVED: tuple[str, ...] = (
    'k1_base', 'k2_base', 'K1_max', 'K2_max',        # D1, D2: the box's corner and bound
    'sync',                                          # Ks_hat/g1min with velocity_sync, else 0
    'Ks', 'Km', 'Jm', 'Bm', 'g2_min',                # Table 1 (NominalModel)
    'four_gamma1_sq', 'four_rho1_sq', 'four_gamma2_sq', 'four_rho2_sq',
    'voltage_limit', 'adapt', 'rate_cutoff_hz')
"""The parameters the controller derives from its gains, model and settings."""


def param_names(gains_type: type = AftcGains) -> tuple[str, ...]:
    """The layout of p before the actuator model: every field of ``gains_type``, in its
    order, then DERIVED."""
    return tuple(f.name for f in fields(gains_type)) + DERIVED


PARAMS = param_names()
P = jit.layout('P', PARAMS)

FRICTION_WEIGHTS: tuple[str, ...] = tuple(f'theta_f{i}' for i in range(FRICTION_RULES_MAX))
"""D12: the weights θ̂i of the fuzzy friction approximator (N·m), rule 0 at rest."""
HISTORY = 22  # D12: the regressors of the last loop_delay + 2 samples (loop_delay <= 20)

STATE: tuple[str, ...] = (
    'lambda1_hat', 'lambda2_hat',                    # Eq. (37), (56)
    'Tc_hat',                                        # D7, N·m
    *FRICTION_WEIGHTS,                               # D12, N·m
    # D12: ring buffers of the regressor (rule + w, tanh) of the last samples, the head.
    *(f'friction_pos{i}' for i in range(HISTORY)),
    *(f'friction_sgn{i}' for i in range(HISTORY)), 'friction_head',
    'Jm_hat', 'Bm_hat', 'kappa_hat',                 # D8
    'saturated_steps',                               # decision 8
    'stepped',                                       # 1 once stepped since the reset
    # The filtered rates of xd, xd', xd'' (decision 6; D4, D9): the last sample, whether
    # there is one, the rate.
    'xd_last', 'xd_seen', 'xd_rate', 'xd_dot_last', 'xd_dot_seen', 'xd_dot_rate',
    'xd_ddot_last', 'xd_ddot_seen', 'xd_ddot_rate',
    'xd_held')                                       # D11: 1 after a held xd sample
S = jit.layout('S', STATE)

INTERNALS: tuple[str, ...] = INTERNAL_LABELS + (
    'Jm_hat', 'Bm_hat', 'kappa_hat', 'q1', 'q2', 'w2', 'dmu_dx1', 'dmu_dxd', 'dmu_dlam1',
    'xd_dot') + FRICTION_WEIGHTS
"""The keys of ``AftcController.internals()``, in its order: the columns of ``out``."""
I = jit.layout('I', INTERNALS)  # noqa: E741 - I for internals, beside P and S
