"""The AFTC's gains (Eq. 36, 37, 55, 56 and the deviations D1-D10), its presets, and the
identified nominal model (Table 1, Eq. 71) it is designed on.

Each field carries its parameter metadata (``field(metadata=...)``: unit, range,
description), from which ``ptss_aftc.params`` builds the ``aftc.*`` and ``model.*``
parameters. Preset ``paper`` is the gains as printed; ``default`` the ones a sampled
loop with latency and a noisy sensor needs (docs/deviations.md). Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

GA_NUM: tuple[float, ...] = (7328.0,)
GA_DEN: tuple[float, ...] = (1.0, 108.0, 7372.0)  # Eq. (71), the identified actuator


@dataclass(frozen=True)
class NominalModel:
    """Off-line identified plant values (Table 1) and the gain bounds g1min, g2min.

    g1_min = Ks_hat and g2_min = Km_hat/Jm_hat (decision 2) make μ2 and u2 cancel
    Φ1 and Φ2 exactly for the identified model; smaller values over-compensate.
    """

    Km: float = field(default=37.7, metadata=dict(
        unit='N·m/V', low=0.0, low_open=True,
        description='nominal motor torque constant Km (Table 1)'))
    Ks: float = field(default=1964.7, metadata=dict(
        unit='N·m/rad', low=0.0, low_open=True,
        description='nominal shaft stiffness Ks (Table 1)'))
    Jm: float = field(default=0.045, metadata=dict(
        unit='kg·m²', low=0.0, low_open=True, description='nominal motor inertia Jm (Table 1)'))
    Bm: float = field(default=2.16, metadata=dict(
        unit='N·m·s/rad', low=0.0, description='nominal motor damping Bm (Table 1)'))
    g1_min: float = field(default=1964.7, metadata=dict(
        unit='N·m/rad', low=0.0, low_open=True,
        description='lower bound g1min of g1 = Ks, Eq. (28)'))
    g2_min: float = field(default=37.7 / 0.045, metadata=dict(
        unit='rad/(V·s²)', low=0.0, low_open=True,
        description='lower bound g2min of g2 = Km/Jm, Eq. (44)'))
    actuator_num: tuple[float, ...] = field(default=GA_NUM, metadata=dict(
        parameter='actuator_model.num',
        description='identified actuator model numerator, highest power of s first, Eq. (71)'))
    actuator_den: tuple[float, ...] = field(default=GA_DEN, metadata=dict(
        parameter='actuator_model.den',
        description='identified actuator model denominator, highest power of s first; must be '
                    'stable, of higher degree than num'))


@dataclass(frozen=True)
class AftcGains:
    """Gains of Eq. (36), (37), (55), (56) plus the default preset's bounds (D1-D5).

    Units: k1 in rad/s per N·m, k2 in V per rad/s; Γ, σ, γ, ρ, λ0 as in the paper.
    """

    k1: float = field(metadata=dict(
        unit='rad/(s·N·m)', low=0.0, description='torque-loop gain k1, Eq. (36)'))
    k2: float = field(metadata=dict(
        unit='V/(rad/s)', low=0.0, description='velocity-loop gain k2, Eq. (55)'))
    Gamma1: float = field(metadata=dict(
        unit='1/s', low=0.0, description='adaptation rate Γ1 of λ̂1, Eq. (37)'))
    Gamma2: float = field(metadata=dict(
        unit='1/s', low=0.0, description='adaptation rate Γ2 of λ̂2, Eq. (56)'))
    sigma1: float = field(metadata=dict(low=0.0, description='leakage σ1 of λ̂1, Eq. (37)'))
    sigma2: float = field(metadata=dict(low=0.0, description='leakage σ2 of λ̂2, Eq. (56)'))
    gamma1: float = field(metadata=dict(
        low=0.0, low_open=True, description='robust-term weight γ1 of ψ1 (divides)'))
    gamma2: float = field(metadata=dict(
        low=0.0, low_open=True, description='robust-term weight γ2 of ψ2 (divides)'))
    rho1: float = field(metadata=dict(
        low=0.0, low_open=True, description='robust-term weight ρ1 of ψ1 (divides)'))
    rho2: float = field(metadata=dict(
        low=0.0, low_open=True, description='robust-term weight ρ2 of ψ2 (divides)'))
    lambda10: float = field(metadata=dict(
        low=0.0, description='initial value and leakage target λ10 of λ̂1'))
    lambda20: float = field(metadata=dict(
        low=0.0, description='initial value and leakage target λ20 of λ̂2'))
    phi1: float = field(default=0.0, metadata=dict(
        low=0.0, description='constant bound φ1 of Eq. (24)'))
    phi2: float = field(default=0.0, metadata=dict(
        low=0.0, description='constant bound φ2 of Eq. (24)'))
    bound_gains: bool = field(default=False, metadata=dict(
        description='keep K1 = k1 + λ̂1ψ1 and K2 = k2 + λ̂2ψ2 in the box derived from the '
                    'sampled-data margins at loop_delay (D2); false: unbounded (paper)'))
    loop_delay: int = field(default=3, metadata=dict(
        unit='samples', low=0, high=20,
        description='sample-to-voltage delay the loop gains are designed for (D2) and the '
                    'reference feed-forward leads by (D9); set it to the p99 latency of the '
                    'loop (make bench)'))
    gain_margin_db: float = field(default=10.0, metadata=dict(
        unit='dB', low=0.0, high=20.0,
        description='gain margin every corner of the loop-gain box keeps at loop_delay (D2)'))
    phase_margin_deg: float = field(default=30.0, metadata=dict(
        unit='deg', low=0.0, high=80.0,
        description='phase margin every corner of the loop-gain box keeps at loop_delay (D2)'))
    lambda_max: float = field(default=math.inf, metadata=dict(
        low=0.0, description='projection bound of λ̂1, λ̂2 (D5)'))
    dead_zone_e1: float = field(default=0.0, metadata=dict(
        unit='N·m', low=0.0,
        description='|e1| below this does not drive λ̂1 (D5; about 3σ of the torque-sensor '
                    'noise)'))
    dead_zone_e2: float = field(default=0.0, metadata=dict(
        unit='rad/s', low=0.0,
        description='|e2| below this drives neither λ̂2 nor the adapted model (D5, D8)'))
    torque_scale: float = field(default=1.0, metadata=dict(
        unit='N·m', low=0.0, low_open=True,
        description='torque normalization of the robust terms (D3)'))
    rate_scale: float = field(default=1.0, metadata=dict(
        unit='N·m/s', low=0.0, low_open=True, description='torque-rate normalization of q1 (D3)'))
    w2_scale: float = field(default=1.0, metadata=dict(
        unit='rad/s²', low=0.0, low_open=True, description='w2 normalization of q2 (D3)'))
    e1_scale: float = field(default=1.0, metadata=dict(
        unit='N·m', low=0.0, low_open=True, description='e1 normalization in Eq. (37) (D3)'))
    e2_scale: float = field(default=1.0, metadata=dict(
        unit='rad/s', low=0.0, low_open=True, description='e2 normalization in Eq. (56) (D3)'))
    feedforward: bool = field(default=False, metadata=dict(
        description='certainty-equivalence feed-forward terms (D4)'))
    observer_bandwidth: float = field(default=0.0, metadata=dict(
        unit='rad/s', low=0.0,
        description='actuator-model observer bandwidth (D6); 0 = open-loop model'))
    friction_rate: float = 0.0       # D7 Γf (N·m per rad/s per s): 0 = no friction estimate
    friction_max: float = 10.0       # D7 bound of the Coulomb friction estimate (N·m)
    friction_smoothing: float = 0.05  # D7 ε_f (rad/s) of tanh(μ_ff/ε_f)
    # D8: the identified inertia, damping and torque constant of f2 (21) adapted online.
    # Ĵm' = -Γ_J·μ_ff'·e2, B̂m' = -Γ_B·μ_ff·e2, κ̂' = -Γ_κ·x1·e2 (κ̂ scales u2 = κ̂·x1/Km_hat).
    adapt_rate_Jm: float = field(default=0.0, metadata=dict(
        low=0.0, description='adaptation rate of the motor inertia estimate Ĵm (D8)'))
    adapt_rate_Bm: float = field(default=0.0, metadata=dict(
        low=0.0, description='adaptation rate of the motor damping estimate B̂m (D8)'))
    adapt_rate_Km: float = field(default=0.0, metadata=dict(
        low=0.0,
        description='adaptation rate of κ̂, the scale of u2 = κ̂·x1/Km_hat (a torque-constant '
                    'error) (D8)'))
    model_bound: float = field(default=0.6, metadata=dict(
        low=0.0, high=0.95, description='Ĵm, B̂m, κ̂ projected onto nominal·[1 - b, 1 + b] (D8)'))
    model_leakage: float = field(default=0.0, metadata=dict(
        unit='1/s', low=0.0, description='leakage of Ĵm, B̂m, κ̂ back to nominal (D8)'))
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
    # Universes of the fuzzy inputs (decision 3): physical span mapped onto [-3, 3].
    span_x1: float = field(default=300.0, metadata=dict(
        unit='N·m', low=0.0, low_open=True,
        description='fuzzy universe of x1 mapped onto [-3, 3]'))
    span_e1: float = field(default=30.0, metadata=dict(
        unit='N·m', low=0.0, low_open=True,
        description='fuzzy universe of e1 mapped onto [-3, 3]'))
    span_x2: float = field(default=10.0, metadata=dict(
        unit='rad/s', low=0.0, low_open=True,
        description='fuzzy universe of x2 mapped onto [-3, 3]'))
    span_dmu: float = field(default=2.0, metadata=dict(
        unit='rad/(s·N·m)', low=0.0, low_open=True,
        description='fuzzy universe of ∂μ/∂x1 mapped onto [-3, 3]'))
    span_xd: float = field(default=300.0, metadata=dict(
        unit='N·m', low=0.0, low_open=True,
        description='fuzzy universe of xd mapped onto [-3, 3]'))
    span_w2: float = field(default=500.0, metadata=dict(
        unit='rad/s²', low=0.0, low_open=True,
        description='fuzzy universe of w2 mapped onto [-3, 3]'))


PAPER_GAINS = AftcGains(
    k1=1.1, k2=0.5, Gamma1=0.2, Gamma2=0.6, sigma1=0.15, sigma2=0.25,
    gamma1=0.5, gamma2=0.5, rho1=10.0, rho2=8.5, lambda10=0.4, lambda20=0.5)

DEFAULT_GAINS = replace(
    PAPER_GAINS, k1=0.05, k2=0.15, lambda10=0.4, lambda20=8.0,
    bound_gains=True, loop_delay=3, lambda_max=10.0, dead_zone_e1=0.6, dead_zone_e2=0.02,
    torque_scale=300.0, rate_scale=3000.0, w2_scale=500.0, e1_scale=1.0, e2_scale=0.1,
    feedforward=True, observer_bandwidth=300.0, friction_rate=20.0,
    adapt_rate_Jm=3e-3, adapt_rate_Bm=4.0, adapt_rate_Km=0.03, model_leakage=0.02,
    reference_lead=True, align_samples=1.5)

# The default law with its gain box designed for a sample-to-voltage latency of 6
# samples (3 ms at 2 kHz): the preset of the profile for a machine without a real-time
# kernel (config/aftc_controller_no_rt.yaml).
LATENCY_TOLERANT_GAINS = replace(DEFAULT_GAINS, loop_delay=6)

PRESETS: dict[str, AftcGains] = {'default': DEFAULT_GAINS, 'paper': PAPER_GAINS,
                                 'latency_tolerant': LATENCY_TOLERANT_GAINS}
