"""The AFTC's gains (Eq. 36, 37, 55, 56 and the deviations D1-D11), its presets, and the
identified nominal model (Table 1, Eq. 71) it is designed on.

Each field carries its parameter metadata (``field(metadata=...)``: unit, range,
description), from which ``ptss_aftc.params`` builds the ``aftc.*`` and ``model.*``
parameters. Preset ``paper`` is the gains as printed; ``default`` the ones a sampled
loop with latency and a noisy sensor needs (docs/deviations.md). Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

from ptss_aftc.params.spec import Validator

__all__ = ['GA_NUM', 'GA_DEN', 'TORQUE_RESOLUTION', 'PSI_WEIGHT', 'FRICTION_RULES_MAX', 'AUTO',
           'MAX_LOOP_DELAY', 'loop_delay_value', 'LOOP_DELAY', 'NominalModel',
           'AftcGains', 'PAPER_GAINS', 'DEFAULT_GAINS', 'LATENCY_TOLERANT_GAINS', 'PRESETS']

GA_NUM: tuple[float, ...] = (7328.0,)
GA_DEN: tuple[float, ...] = (1.0, 108.0, 7372.0)  # Eq. (71), the identified actuator


# Ranges: a divisor is bounded away from 0 (and a squared one from overflow: in Python
# x ** 2 raises OverflowError above 1.3e154), a gain, rate or leakage of the adaptive laws
# is >= 0 (a negative one reverses the sign its Lyapunov derivative needs), and the upper
# bounds lie decades beyond any tuning the loop can use, where the law's arithmetic still
# stays finite (test_parameter_table.py runs it at both ends of every range).
TORQUE_RESOLUTION = 1e-2  # N·m: the torque sensor's step, 600 N·m / 2^16 = 0.009 N·m
PSI_WEIGHT = dict(unit='1', low=1e-3, high=1e3)  # γi, ρi: they divide, squared, in ψi
FRICTION_RULES_MAX = 12  # D12: the state holds this many friction weights
AUTO = 'auto'  # loop_delay chosen by the controller (ptss_aftc.control.loop_delay)
MAX_LOOP_DELAY = 20  # samples: 10 ms at 2 kHz, beyond any loop this rig can close


def loop_delay_value(value: int | str) -> int | str:
    """``value`` as a loop_delay: 'auto', or a whole number of samples 0-MAX_LOOP_DELAY
    (its text accepted: a ROS string parameter).

    Raises:
        ValueError: anything else.
    """
    if isinstance(value, str) and value != AUTO and value.strip().isdigit():
        value = int(value)
    if value != AUTO and (isinstance(value, bool) or not isinstance(value, int)
                          or not 0 <= value <= MAX_LOOP_DELAY):
        raise ValueError(f'loop_delay must be {AUTO!r} or a whole number of samples 0-'
                         f'{MAX_LOOP_DELAY}, got {value!r}')
    return value


def _loop_delay_problem(value: str) -> str | None:
    try:
        loop_delay_value(value)
    except ValueError:
        return f'neither {AUTO} nor a whole number of samples 0-{MAX_LOOP_DELAY}'
    return None


LOOP_DELAY = Validator(f'{AUTO}, or a whole number of samples 0-{MAX_LOOP_DELAY}',
                       _loop_delay_problem)


@dataclass(frozen=True)
class NominalModel:
    """Off-line identified plant values (Table 1) and the gain bounds g1min, g2min.

    g1_min = Ks_hat and g2_min = Km_hat/Jm_hat (decision 2) make μ2 and u2 cancel
    Φ1 and Φ2 exactly for the identified model; smaller values over-compensate.
    """

    Km: float = field(default=37.7, metadata=dict(
        unit='N·m/V', low=0.01, high=1e4,
        description='nominal motor torque constant Km_hat (Table 1); divides the model '
                    'compensation of u'))
    Ks: float = field(default=1964.7, metadata=dict(
        unit='N·m/rad', low=1.0, high=1e8,
        description='nominal shaft stiffness Ks_hat (Table 1); divides xd\'/Ks_hat and the '
                    'actuator-angle measurement θm - Tl/Ks_hat'))
    Jm: float = field(default=0.045, metadata=dict(
        unit='kg·m²', low=1e-6, high=1e3,
        description='nominal motor inertia Jm_hat (Table 1); divides u2 of Eq. (44)'))
    Bm: float = field(default=2.16, metadata=dict(
        unit='N·m·s/rad', low=0.0, high=1e4,
        description='nominal motor viscous damping Bm_hat (Table 1)'))
    g1_min: float = field(default=1964.7, metadata=dict(
        unit='N·m/rad', low=1.0, high=1e8,
        description='lower bound g1min of g1 = Ks, Eq. (28); μ2 = (Ks_hat/g1min)·ω̂a'))
    g2_min: float = field(default=37.7 / 0.045, metadata=dict(
        unit='rad/(V·s²)', low=1e-2, high=1e10,
        description='lower bound g2min of g2 = Km/Jm, Eq. (44); divides u2'))
    actuator_num: tuple[float, ...] = field(default=GA_NUM, metadata=dict(
        parameter='actuator_model.num', unit='s^k', length=(1, 11),
        description='identified actuator model θa/θd numerator, coefficient of s^k in s^k '
                    'units, highest power of s first, Eq. (71)'))
    actuator_den: tuple[float, ...] = field(default=GA_DEN, metadata=dict(
        parameter='actuator_model.den', unit='s^k', length=(2, 11),
        description='identified actuator model θa/θd denominator, highest power of s first; '
                    'must be stable, of higher degree than num'))


@dataclass(frozen=True)
class AftcGains:
    """Gains of Eq. (36), (37), (55), (56) plus the default preset's bounds (D1-D5).

    Units: k1 in rad/s per N·m, k2 in V per rad/s; Γ, σ, γ, ρ, λ0 as in the paper.
    """

    k1: float = field(metadata=dict(
        unit='rad/(s·N·m)', low=0.0, high=100.0,
        description='k1, static torque-loop gain of μ1 = -(k1 + λ̂1ψ1)·e1, Eq. (36)'))
    k2: float = field(metadata=dict(
        unit='V/(rad/s)', low=0.0, high=100.0,
        description='k2, static velocity-loop gain of u1 = -(k2 + λ̂2ψ2)·e2, Eq. (55)'))
    Gamma1: float = field(metadata=dict(
        unit='1/s', low=0.0, high=1e3,
        description='Γ1, adaptation gain of λ̂1, Eq. (37); 0 freezes λ̂1'))
    Gamma2: float = field(metadata=dict(
        unit='1/s', low=0.0, high=1e3,
        description='Γ2, adaptation gain of λ̂2, Eq. (56); 0 freezes λ̂2'))
    sigma1: float = field(metadata=dict(
        unit='1', low=1e-6, high=1e3,
        description='σ1, σ-modification leakage of λ̂1 towards λ10, Eq. (37); it divides '
                    '(λ̂1 tends to λ10 + ψ1·e1²/σ1), so > 0'))
    sigma2: float = field(metadata=dict(
        unit='1', low=1e-6, high=1e3,
        description='σ2, σ-modification leakage of λ̂2 towards λ20, Eq. (56); it divides '
                    '(λ̂2 tends to λ20 + ψ2·e2²/σ2), so > 0'))
    gamma1: float = field(metadata=dict(
        **PSI_WEIGHT, description='γ1, weight of the fuzzy part ||ξ1||²/(4γ1²) of the robust '
                                  'term ψ1, Eq. (36)'))
    gamma2: float = field(metadata=dict(
        **PSI_WEIGHT, description='γ2, weight of the fuzzy part ||ξ2||²/(4γ2²) of the robust '
                                  'term ψ2, Eq. (55)'))
    rho1: float = field(metadata=dict(
        **PSI_WEIGHT, description='ρ1, weight of the bound part q1²/(4ρ1²) of the robust term '
                                  'ψ1, Eq. (36)'))
    rho2: float = field(metadata=dict(
        **PSI_WEIGHT, description='ρ2, weight of the bound part q2²/(4ρ2²) of the robust term '
                                  'ψ2, Eq. (55)'))
    lambda10: float = field(metadata=dict(
        unit='1', low=0.0, high=1e3,
        description='λ10, initial value of λ̂1 and target of its leakage, Eq. (37); at most '
                    'lambda_max'))
    lambda20: float = field(metadata=dict(
        unit='1', low=0.0, high=1e3,
        description='λ20, initial value of λ̂2 and target of its leakage, Eq. (56); at most '
                    'lambda_max'))
    phi1: float = field(default=0.0, metadata=dict(
        unit='1', low=0.0, high=1e3,
        description='φ1, constant part of the bound of the step-1 uncertainty, Eq. (24), '
                    'added to q1 of Eq. (35)'))
    phi2: float = field(default=0.0, metadata=dict(
        unit='1', low=0.0, high=1e3,
        description='φ2, constant part of the bound of the step-2 uncertainty, Eq. (24), '
                    'added to q2 of Eq. (54)'))
    bound_gains: bool = field(default=False, metadata=dict(
        description='keep K1 = k1 + λ̂1ψ1 and K2 = k2 + λ̂2ψ2 in the box derived from the '
                    'sampled-data margins at loop_delay (D2); false: unbounded (paper)'))
    loop_delay: int | str = field(default=AUTO, metadata=dict(
        validator=LOOP_DELAY,
        description='sample-to-voltage delay (samples) the loop gains are designed for (D2) and the '
                    'reference feed-forward leads by (D9); auto: chosen by the controller, 0 '
                    'on sim time, in real time 6 until the latency is measured, then its p99 '
                    '+ 1 sample (docs/realtime.md, "The loop delay"); a number: that delay'))
    gain_margin_db: float = field(default=10.0, metadata=dict(
        unit='dB', low=0.0, high=20.0,
        description='gain margin every corner of the loop-gain box keeps at loop_delay (D2)'))
    phase_margin_deg: float = field(default=30.0, metadata=dict(
        unit='deg', low=0.0, high=80.0,
        description='phase margin every corner of the loop-gain box keeps at loop_delay (D2)'))
    lambda_max: float = field(default=math.inf, metadata=dict(
        unit='1', low=0.0,
        description='projection bound of λ̂1, λ̂2: both kept in [0, lambda_max] (D5); '
                    'inf: no projection (the paper)'))
    dead_zone_e1: float = field(default=0.0, metadata=dict(
        unit='N·m', low=0.0, high=300.0,
        description='|e1| below this does not drive λ̂1 (D5; about 3σ of the torque-sensor '
                    'noise)'))
    dead_zone_e2: float = field(default=0.0, metadata=dict(
        unit='rad/s', low=0.0, high=100.0,
        description='|e2| below this drives neither λ̂2 nor the adapted model (D5, D8)'))
    torque_scale: float = field(default=1.0, metadata=dict(
        unit='N·m', low=TORQUE_RESOLUTION, high=1e4,
        description='torque normalization of |xd| in the robust terms q1, q2 (D3; divides)'))
    rate_scale: float = field(default=1.0, metadata=dict(
        unit='N·m/s', low=TORQUE_RESOLUTION, high=1e7,
        description='torque-rate normalization of |xd\'| in q1 (D3; divides)'))
    w2_scale: float = field(default=1.0, metadata=dict(
        unit='rad/s²', low=1e-3, high=1e7,
        description='normalization of |w2| in q2 (D3; divides)'))
    e1_scale: float = field(default=1.0, metadata=dict(
        unit='N·m', low=TORQUE_RESOLUTION, high=1e4,
        description='normalization of e1 in the adaptive law Eq. (37) (D3; divides)'))
    e2_scale: float = field(default=1.0, metadata=dict(
        unit='rad/s', low=1e-3, high=1e3,
        description='normalization of e2 in the adaptive law Eq. (56) (D3; divides)'))
    feedforward: bool = field(default=False, metadata=dict(
        description='certainty-equivalence feed-forward terms (D4)'))
    observer_bandwidth: float = field(default=0.0, metadata=dict(
        unit='rad/s', low=0.0, high=1e4,
        description='actuator-model observer bandwidth (D6); 0 = open-loop model'))
    friction_rate: float = field(default=0.0, metadata=dict(
        unit='N·m/rad', low=0.0, high=1e4,
        description='Γf, adaptation gain of the Coulomb friction estimate, '
                    'T̂c\' = -Γf·e2·tanh(μ_ff/εf) (D7); 0: no friction compensation'))
    friction_max: float = field(default=10.0, metadata=dict(
        unit='N·m', low=0.0, high=300.0,
        description='projection bound of the friction estimates: T̂c (D7) and every weight '
                    'of the fuzzy friction approximator (D12) kept in [0, friction_max]'))
    friction_smoothing: float = field(default=0.05, metadata=dict(
        unit='rad/s', low=1e-4, high=100.0,
        description='εf, velocity scale of the switching function tanh(μ_ff/εf) of the '
                    'friction compensation (D7); it divides, so > 0'))
    # D12: the Coulomb level of D7 becomes a T-S fuzzy system over the motor velocity,
    # f̂ = Σ θ̂i·ξi(|ωm|)·tanh(μ_ff/εf), ξ triangular on centres span·(i/(n - 1))^spacing;
    # θ̂i' = -Γf·ξi·tanh(μ_ff/εf)·e2, Γf and εf D7's (the one-rule case is D7).
    fuzzy_friction_rules: int = field(default=0, metadata=dict(
        unit='rules', low=0, high=FRICTION_RULES_MAX,
        description='rules of the fuzzy friction approximator over |ωm| (D12): 0 = off '
                    '(D7\'s single Coulomb level T̂c), 1 = the same level, n >= 2: a learned '
                    'friction curve of n weights'))
    fuzzy_friction_span: float = field(default=2.5, metadata=dict(
        unit='rad/s', low=1e-3, high=1e3,
        description='velocity of the last rule of the fuzzy friction approximator (D12); '
                    'beyond it the last weight holds; it divides'))
    fuzzy_friction_spacing: float = field(default=1.0, metadata=dict(
        unit='1', low=1.0, high=4.0,
        description='the rules of D12 sit at span·(i/(n - 1))^spacing: 1 evenly spaced, '
                    'above 1 denser near zero velocity, where the Stribeck hump is'))
    fuzzy_friction_measured: bool = field(default=False, metadata=dict(
        description='the rules of D12 fire on the measured motor velocity ωm (true) or on '
                    'the feed-forward velocity μ_ff (false); the sign is μ_ff\'s either way'))
    fuzzy_friction_leakage: float = field(default=0.05, metadata=dict(
        unit='1/s', low=0.0, high=1e3,
        description='leakage of each weight of D12 towards the mean of the weights: a rule '
                    'the motion stops visiting relaxes to the common level at this rate'))
    # D8: the identified inertia, damping and torque constant of f2 (21) adapted online.
    # Ĵm' = -Γ_J·μ_ff'·e2, B̂m' = -Γ_B·μ_ff·e2, κ̂' = -Γ_κ·x1·e2 (κ̂ scales u2 = κ̂·x1/Km_hat).
    adapt_rate_Jm: float = field(default=0.0, metadata=dict(
        unit='kg·m²·s²/rad²', low=0.0, high=1e3,
        description='Γ_J, adaptation gain of the motor inertia estimate, '
                    'Ĵm\' = -Γ_J·μ_ff\'·e2 (D8); 0: Ĵm stays Jm_hat'))
    adapt_rate_Bm: float = field(default=0.0, metadata=dict(
        unit='N·m·s²/rad³', low=0.0, high=1e4,
        description='Γ_B, adaptation gain of the motor damping estimate, '
                    'B̂m\' = -Γ_B·μ_ff·e2 (D8); 0: B̂m stays Bm_hat'))
    adapt_rate_Km: float = field(default=0.0, metadata=dict(
        unit='1/(V·rad)', low=0.0, high=1e3,
        description='Γ_κ, adaptation gain of κ̂, the scale of u2 = κ̂·x1/Km_hat (a '
                    'torque-constant error), κ̂\' = -Γ_κ·(x1/Km_hat)·e2 (D8)'))
    model_bound: float = field(default=0.6, metadata=dict(
        unit='1', low=0.0, high=0.95,
        description='Ĵm, B̂m, κ̂ projected onto nominal·[1 - b, 1 + b] (D8); below 1, so the '
                    'estimates stay positive'))
    model_leakage: float = field(default=0.0, metadata=dict(
        unit='1/(Γ·s)', low=0.0, high=1e3,
        description='σm, leakage of Ĵm, B̂m, κ̂ back to nominal (D8): each estimate gets '
                    '-Γ·σm·(estimate - nominal), Γ its adapt_rate, so Γ·σm is a rate in '
                    '1/s'))
    velocity_sync: bool = field(default=True, metadata=dict(
        description='velocity synchronization μ2, Eq. (28) (off: ablation only)'))
    fuzzy_basis: bool = field(default=True, metadata=dict(
        description='||ξi||² of Eq. (8) computed (off: held at 1, ablation only)'))
    align_samples: float = field(default=0.0, metadata=dict(
        unit='samples', low=0.0, high=10.0,
        description='the velocity error e2 compares x2 with μ this many samples behind the '
                    'one-ahead ω̂a (D10; 1.5: the encoder difference is half a sample old)'))
    reference_lead: bool = field(default=False, metadata=dict(
        description='reference feed-forward predicted over the derivative filter lag and '
                    'loop_delay samples (D9)'))
    reference_cutoff_hz: float = field(default=0.0, metadata=dict(
        unit='Hz', low=0.0, high=1e5,
        description='cut-off of the filtered differences that give xd\', xd\'\' and xd\'\'\' '
                    'of the reference feed-forward (D11); 0: the controller\'s '
                    'xd_dot_cutoff_hz (decision 6)'))
    inertia_regressor_scale: float = field(default=0.0, metadata=dict(
        unit='rad/s²', low=0.0, high=1e7,
        description='m of the normalized inertia adaptation, Γ_J/(1 + (xd\'\'/(Ks_hat·m))²) '
                    '(D11): a kink of the reference, differentiated fast, cannot throw Ĵm onto '
                    'its bound; 0: not normalized'))
    # Universes of the fuzzy inputs (decision 3): physical span mapped onto [-3, 3].
    span_x1: float = field(default=300.0, metadata=dict(
        unit='N·m', low=TORQUE_RESOLUTION, high=1e4,
        description='fuzzy universe of x1 mapped onto [-3, 3] (decision 3; divides)'))
    span_e1: float = field(default=30.0, metadata=dict(
        unit='N·m', low=TORQUE_RESOLUTION, high=1e4,
        description='fuzzy universe of e1 mapped onto [-3, 3] (decision 3; divides)'))
    span_x2: float = field(default=10.0, metadata=dict(
        unit='rad/s', low=1e-3, high=1e4,
        description='fuzzy universe of x2 mapped onto [-3, 3] (decision 3; divides)'))
    span_dmu: float = field(default=2.0, metadata=dict(
        unit='rad/(s·N·m)', low=1e-4, high=1e3,
        description='fuzzy universe of ∂μ/∂x1 mapped onto [-3, 3] (decision 3; divides)'))
    span_xd: float = field(default=300.0, metadata=dict(
        unit='N·m', low=TORQUE_RESOLUTION, high=1e4,
        description='fuzzy universe of xd mapped onto [-3, 3] (decision 3; divides)'))
    span_w2: float = field(default=500.0, metadata=dict(
        unit='rad/s²', low=1e-3, high=1e7,
        description='fuzzy universe of w2 mapped onto [-3, 3] (decision 3; divides)'))

    def __post_init__(self) -> None:
        object.__setattr__(self, 'loop_delay', loop_delay_value(self.loop_delay))


PAPER_GAINS = AftcGains(
    k1=1.1, k2=0.5, Gamma1=0.2, Gamma2=0.6, sigma1=0.15, sigma2=0.25,
    gamma1=0.5, gamma2=0.5, rho1=10.0, rho2=8.5, lambda10=0.4, lambda20=0.5)

DEFAULT_GAINS = replace(
    PAPER_GAINS, k1=0.05, k2=0.15, lambda10=0.4, lambda20=8.0,
    bound_gains=True, loop_delay=AUTO, lambda_max=10.0, dead_zone_e1=0.6, dead_zone_e2=0.02,
    torque_scale=300.0, rate_scale=3000.0, w2_scale=500.0, e1_scale=1.0, e2_scale=0.1,
    feedforward=True, observer_bandwidth=300.0, friction_rate=20.0,
    fuzzy_friction_rules=5, friction_max=30.0,
    adapt_rate_Jm=3e-3, adapt_rate_Bm=4.0, adapt_rate_Km=0.03, model_leakage=0.02,
    reference_lead=True, align_samples=1.5, reference_cutoff_hz=1000.0,
    inertia_regressor_scale=300.0)

# The default law with its gain box designed for a sample-to-voltage latency of 6
# samples (3 ms at 2 kHz): the preset of the profile for a machine without a real-time
# kernel (config/aftc_controller_no_rt.yaml).
LATENCY_TOLERANT_GAINS = replace(DEFAULT_GAINS, loop_delay=6)

PRESETS: dict[str, AftcGains] = {'default': DEFAULT_GAINS, 'paper': PAPER_GAINS,
                                 'latency_tolerant': LATENCY_TOLERANT_GAINS}
