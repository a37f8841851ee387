"""The adaptive fuzzy torque controller (AFTC), Wang, Wang & Zhao 2012, Eq. (25)-(56).

Two-step backstepping on the strict-feedback plant (19): x1 = Tl (N·m), x2 = ωm
(rad/s). Step 1 makes the virtual velocity μ = μ1 + μ2 with velocity synchronization
μ2 from the identified actuator model (28); step 2 makes the voltage u = u1 + u2 with
model compensation u2 (44). Each step has one adaptive scalar λ̂i that scales a
fuzzy robust term ψi (the T-S fuzzy systems enter only through ||ξi||).

Preset ``paper`` is the law and gains as printed. Preset ``default`` keeps the law and
changes only what the sampled loop needs (docs/deviations.md):

* D1 gains k1, k2 inside the 2 kHz sampled-data stable region;
* D2 total loop gains K1 = k1 + λ̂1ψ1 and K2 = k2 + λ̂2ψ2 bounded by K1_max, K2_max;
* D3 robust terms normalized: torques by torque_scale, rates by rate_scale, errors
  in the adaptive laws by e1_scale, e2_scale, so ψi and λ̂i are dimensionless O(1);
* D4 the computable derivative terms that the paper dominates with its robust terms
  are used as certainty-equivalence feed-forward: xd'/Ks_hat in μ1, and
  (Jm_hat·w2 + Bm_hat·x2)/Km_hat in u;
* D5 λ̂i projected onto [0, lambda_max];
* D6 the actuator model's velocity estimate ω̂a corrected by the measured actuator
  angle θm - Tl/Ks_hat (Eq. 16) through an observer (the paper runs Ga(s) open loop);
* D7 the Coulomb part of the friction in f2 estimated online (one more adaptive
  scalar T̂c) and compensated.

Discretization (decision 7): the actuator model is exact ZOH (lti.DiscreteLti); the
λ̂ laws are integrated exactly for the sample-held ψ e² (leakage makes them linear);
while the voltage saturates the λ̂ laws are frozen. Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

from .control_input import INTERNAL_LABELS, ControlInput, FilteredRate, check_step, clamp
from .fuzzy import norm_sq_1d, norm_sq_1d_with_derivative, scale
from .lti import DiscreteLti, LtiObserver, TransferFunction

GA_NUM: tuple[float, ...] = (7328.0,)
GA_DEN: tuple[float, ...] = (1.0, 108.0, 7372.0)  # Eq. (71), the identified actuator


@dataclass(frozen=True)
class NominalModel:
    """Off-line identified plant values (Table 1) and the gain bounds g1min, g2min.

    g1_min = Ks_hat and g2_min = Km_hat/Jm_hat (decision 2) make μ2 and u2 cancel
    Φ1 and Φ2 exactly for the identified model; smaller values over-compensate.
    """

    Km: float = 37.7      # N·m/V
    Ks: float = 1964.7    # N·m/rad
    Jm: float = 0.045     # kg·m²
    Bm: float = 2.16      # N·m/(rad/s)
    g1_min: float = 1964.7
    g2_min: float = 37.7 / 0.045
    actuator_num: tuple[float, ...] = GA_NUM
    actuator_den: tuple[float, ...] = GA_DEN


@dataclass(frozen=True)
class AftcGains:
    """Gains of Eq. (36), (37), (55), (56) plus the default preset's bounds (D1-D5).

    Units: k1 in rad/s per N·m, k2 in V per rad/s; Γ, σ, γ, ρ, λ0 as in the paper.
    """

    k1: float
    k2: float
    Gamma1: float
    Gamma2: float
    sigma1: float
    sigma2: float
    gamma1: float
    gamma2: float
    rho1: float
    rho2: float
    lambda10: float
    lambda20: float
    phi1: float = 0.0          # constant bounds φ1, φ2 of Eq. (24) (decision 5)
    phi2: float = 0.0
    K1_max: float = math.inf   # D2 (rad/s per N·m)
    K2_max: float = math.inf   # D2 (V per rad/s)
    lambda_max: float = math.inf  # D5
    torque_scale: float = 1.0  # D3 (N·m): |xd| → |xd|/torque_scale in q1, q2
    rate_scale: float = 1.0    # D3 (N·m/s): |xd'| → |xd'|/rate_scale in q1
    w2_scale: float = 1.0      # D3 (rad/s²): |w2| → |w2|/w2_scale in q2
    e1_scale: float = 1.0      # D3 (N·m): e1 → e1/e1_scale in Eq. (37)
    e2_scale: float = 1.0      # D3 (rad/s): e2 → e2/e2_scale in Eq. (56)
    feedforward: bool = False  # D4
    observer_bandwidth: float = 0.0  # D6 (rad/s): 0 = the paper's open-loop actuator model
    friction_rate: float = 0.0       # D7 Γf (N·m per rad/s per s): 0 = no friction estimate
    friction_max: float = 10.0       # D7 bound of the Coulomb friction estimate (N·m)
    friction_smoothing: float = 0.05  # D7 ε_f (rad/s) of tanh(μ/ε_f)
    # Universes of the fuzzy inputs (decision 3): physical span mapped onto [-3, 3].
    span_x1: float = 300.0     # N·m, the torque sensor's range
    span_e1: float = 30.0      # N·m
    span_x2: float = 10.0      # rad/s
    span_dmu: float = 2.0      # rad/s per N·m
    span_xd: float = 300.0     # N·m
    span_w2: float = 500.0     # rad/s²


PAPER_GAINS = AftcGains(
    k1=1.1, k2=0.5, Gamma1=0.2, Gamma2=0.6, sigma1=0.15, sigma2=0.25,
    gamma1=0.5, gamma2=0.5, rho1=10.0, rho2=8.5, lambda10=0.4, lambda20=0.5)

DEFAULT_GAINS = replace(
    PAPER_GAINS, k1=0.1, k2=0.5, lambda10=0.05, lambda20=0.2,
    K1_max=0.35, K2_max=0.7, lambda_max=10.0,
    torque_scale=300.0, rate_scale=3000.0, w2_scale=500.0, e1_scale=1.0, e2_scale=0.1,
    feedforward=True, observer_bandwidth=300.0, friction_rate=20.0)

# For a loop whose sample-to-voltage latency is not bounded by a real-time OS (e.g. two
# CPython processes over DDS): lower loop-gain bounds, stable in batch with up to six
# samples (3 ms) of delay, where the default preset is stable up to two.
LATENCY_TOLERANT_GAINS = replace(DEFAULT_GAINS, k1=0.06, k2=0.3, K1_max=0.1, K2_max=0.3)

PRESETS: dict[str, AftcGains] = {'default': DEFAULT_GAINS, 'paper': PAPER_GAINS,
                                 'latency_tolerant': LATENCY_TOLERANT_GAINS}


@dataclass
class AftcState:
    """What evolves: the adaptive estimates, the last internals, saturation count."""

    lambda1_hat: float
    lambda2_hat: float
    internals: dict[str, float] = field(default_factory=dict)
    saturated_steps: int = 0
    Tc_hat: float = 0.0


class AftcController:
    """The AFTC law on the common step interface: ``step(inp, dt) -> volts``."""

    name = 'aftc'

    def __init__(self, gains: AftcGains = DEFAULT_GAINS, model: NominalModel = NominalModel(),
                 voltage_limit: float = 10.0, rate_hz: float = 2000.0,
                 adapt: bool = True, xd_dot_cutoff_hz: float = 100.0):
        if not (math.isfinite(voltage_limit) and voltage_limit > 0.0):
            raise ValueError(f'voltage_limit must be a finite number > 0 V, got {voltage_limit!r}')
        self.gains = gains
        self.model = model
        self.voltage_limit = float(voltage_limit)
        self.adapt = adapt
        self._xd_rate = FilteredRate(xd_dot_cutoff_hz)
        self._xd_dot_rate = FilteredRate(xd_dot_cutoff_hz)
        self._tf = TransferFunction.from_coefficients(model.actuator_num, model.actuator_den)
        if not self._tf.is_stable():
            raise ValueError(f'actuator model {model.actuator_num}/{model.actuator_den} is '
                             f'unstable (poles {self._tf.poles()}): ω̂a would diverge')
        self._estimator = self._make_estimator(1.0 / rate_hz)
        self.state = AftcState(gains.lambda10, gains.lambda20)
        self.reset()

    def reset(self) -> None:
        """Back to rest: λ̂i = λi0, actuator model at rest, internals zeroed."""
        g = self.gains
        self._estimator.reset()
        self._xd_rate.reset()
        self._xd_dot_rate.reset()
        self.state = AftcState(g.lambda10, g.lambda20)
        self.state.internals = {k: 0.0 for k in INTERNAL_LABELS}
        self.state.internals.update(lambda1_hat=g.lambda10, lambda2_hat=g.lambda20)

    def internals(self) -> dict[str, float]:
        return dict(self.state.internals)

    def _make_estimator(self, dt: float) -> DiscreteLti:
        bw = self.gains.observer_bandwidth
        return LtiObserver(self._tf, dt, bw) if bw > 0.0 else DiscreteLti(self._tf, dt)

    def _actuator_estimate(self, inp: ControlInput, dt: float) -> tuple[float, float]:
        """(ω̂a, ω̂a') from the identified actuator model driven by θd; with D6, corrected
        by the measured actuator angle θm - Tl/Ks_hat of Eq. (16)."""
        est = self._estimator
        if abs(est.dt - dt) > 1e-12 * dt:
            # A new control period: rediscretize, keeping the continuous state.
            x = est.x
            est = self._estimator = self._make_estimator(dt)
            est.x = x
        if isinstance(est, LtiObserver):
            _, w, a = est.correct_and_step(inp.theta_d, inp.theta_m - inp.torque / self.model.Ks)
        else:
            _, w, a = est.step(inp.theta_d)
        return w, a

    def _xd_dot(self, inp: ControlInput, dt: float) -> float:
        """xd' (decision 6): analytic if given, else a first-order filtered difference."""
        if inp.xd_dot is not None:
            self._xd_rate.hold(inp.xd)
            return inp.xd_dot
        return self._xd_rate.update(inp.xd, dt)

    @staticmethod
    def _leaky_update(lam: float, gain: float, drive: float, sigma: float, lam0: float,
                      dt: float) -> float:
        """Exact solution over dt of λ' = Γ(drive - σ(λ - λ0)) with drive held."""
        a = gain * sigma
        if a <= 0.0:
            return lam + gain * drive * dt
        target = lam0 + drive / sigma
        return target + (lam - target) * math.exp(-a * dt)

    def step(self, inp: ControlInput, dt: float) -> float:
        """One control period: the voltage u (V), clamped to ±voltage_limit.

        Raises:
            ControllerInputError: dt <= 0 or not finite, or a non-finite input.
        """
        check_step(inp, dt)
        g, m, st = self.gains, self.model, self.state
        x1, x2, xd = inp.torque, inp.omega_m, inp.xd
        xd_dot = self._xd_dot(inp, dt)
        omega_a_hat, alpha_a_hat = self._actuator_estimate(inp, dt)
        lam1, lam2 = st.lambda1_hat, st.lambda2_hat

        # Step 1: torque loop.
        e1 = x1 - xd                                           # Eq. (25)
        mu2 = m.Ks / m.g1_min * omega_a_hat                    # Eq. (28)
        z1 = scale(x1, g.span_x1)
        n1, dn1_dz = norm_sq_1d_with_derivative(z1)                            # ||ξ1||², Eq. (8)
        xi1 = math.sqrt(n1)
        dz1_dx1 = 3.0 / g.span_x1 if abs(z1) < 3.0 else 0.0
        axd = abs(xd) / g.torque_scale
        q1 = (1.0 + axd) * xi1 + 1.0 + g.phi1 + abs(xd_dot) / g.rate_scale
        psi1 = n1 / (4.0 * g.gamma1 ** 2) + q1 * q1 / (4.0 * g.rho1 ** 2)
        K1 = g.k1 + lam1 * psi1
        capped1 = K1 > g.K1_max
        if capped1:
            K1 = g.K1_max
        mu1 = -K1 * e1                                         # Eq. (36)
        if g.feedforward:
            mu1 += xd_dot / m.Ks                               # D4
        mu = mu1 + mu2
        e2 = x2 - mu                                           # Eq. (26)
        # Products, not ** 2: a float power raises OverflowError where a product gives inf
        # (then u is not finite and the step returns 0 V).
        en1 = e1 / g.e1_scale
        drive1 = psi1 * (en1 * en1)
        lam1_dot = g.Gamma1 * (drive1 - g.sigma1 * (lam1 - g.lambda10))  # Eq. (37)

        # Partial derivatives of μ (for w2 and the inputs of ξ2); zero where K1 is capped.
        if capped1:
            dpsi1_dx1 = dpsi1_dxd = dmu_dlam1 = 0.0
        else:
            dxi1_dx1 = dn1_dz * dz1_dx1 / (2.0 * xi1)
            dpsi1_dx1 = (dn1_dz * dz1_dx1 / (4.0 * g.gamma1 ** 2)
                         + 2.0 * q1 * (1.0 + axd) * dxi1_dx1 / (4.0 * g.rho1 ** 2))
            sgn = (xd > 0.0) - (xd < 0.0)
            dpsi1_dxd = 2.0 * q1 * sgn * xi1 / g.torque_scale / (4.0 * g.rho1 ** 2)
            dmu_dlam1 = -psi1 * e1
        dmu_dx1 = -K1 - lam1 * e1 * dpsi1_dx1
        dmu_dxd = K1 - lam1 * e1 * dpsi1_dxd
        mu2_dot = m.Ks / m.g1_min * alpha_a_hat
        w2 = dmu_dlam1 * lam1_dot + dmu_dxd * xd_dot + mu2_dot    # Eq. (47)

        # Step 2: velocity loop and voltage.
        u2 = x1 / (m.g2_min * m.Jm)                                # Eq. (44)
        n2 = 1.0
        for v, span in ((e1, g.span_e1), (x2, g.span_x2), (dmu_dx1, g.span_dmu),
                        (xd, g.span_xd), (w2, g.span_w2)):
            n2 *= norm_sq_1d(scale(v, span))                   # ||ξ2||², product formula
        xi2 = math.sqrt(n2)
        xdn = xd / g.torque_scale
        q2 = ((math.sqrt(1.0 + dmu_dx1 * dmu_dx1 + xdn * xdn) + abs(mu)) * xi2
              + g.phi2 + 1.0 + abs(w2) / g.w2_scale)               # Eq. (54)
        psi2 = n2 / (4.0 * g.gamma2 ** 2) + q2 * q2 / (4.0 * g.rho2 ** 2)
        K2 = min(g.k2 + lam2 * psi2, g.K2_max)
        u1 = -K2 * e2                                              # Eq. (55)
        u = u1 + u2                                                # Eq. (43)
        if g.feedforward:
            # D4: drive the motor's identified inertia and damping along the feed-forward
            # part of μ, μ2 + xd'/Ks_hat, whose rate is μ2' + xd''/Ks_hat.
            mu_ff_dot = mu2_dot + self._xd_dot_rate.update(xd_dot, dt) / m.Ks
            u += (m.Jm * mu_ff_dot + m.Bm * x2) / m.Km
        en2 = e2 / g.e2_scale
        drive2 = psi2 * (en2 * en2)
        if g.friction_rate > 0.0:
            # D7: Coulomb part of Tf in f2 (21), estimated: T̂c' = -Γf e2 tanh(μ/ε_f).
            sgn_mu = math.tanh(mu / g.friction_smoothing)
            u += st.Tc_hat * sgn_mu / m.Km

        saturated = not (-self.voltage_limit <= u <= self.voltage_limit)
        u_out = clamp(u, self.voltage_limit) if math.isfinite(u) else 0.0
        if saturated:
            st.saturated_steps += 1
        elif self.adapt:
            lam1 = self._leaky_update(lam1, g.Gamma1, drive1, g.sigma1, g.lambda10, dt)
            lam2 = self._leaky_update(lam2, g.Gamma2, drive2, g.sigma2, g.lambda20, dt)  # Eq. (56)
            st.lambda1_hat = min(max(lam1, 0.0), g.lambda_max)    # D5
            st.lambda2_hat = min(max(lam2, 0.0), g.lambda_max)
            if g.friction_rate > 0.0:
                tc = st.Tc_hat - g.friction_rate * e2 * sgn_mu * dt
                st.Tc_hat = min(max(tc, 0.0), g.friction_max)
        st.internals = {
            'xd': xd, 'x1': x1, 'e1': e1, 'e2': e2, 'mu': mu, 'omega_a_hat': omega_a_hat,
            'lambda1_hat': st.lambda1_hat, 'lambda2_hat': st.lambda2_hat, 'u': u_out,
            'K1': K1, 'K2': K2, 'psi1': psi1, 'psi2': psi2, 'Tc_hat': st.Tc_hat}
        return u_out
