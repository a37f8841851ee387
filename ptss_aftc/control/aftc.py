"""The adaptive fuzzy torque controller (AFTC), Wang, Wang & Zhao 2012, Eq. (25)-(56).

Two-step backstepping on the strict-feedback plant (19): x1 = Tl (N·m), x2 = ωm
(rad/s). Step 1 makes the virtual velocity μ = μ1 + μ2 with velocity synchronization
μ2 from the identified actuator model (28); step 2 makes the voltage u = u1 + u2 with
model compensation u2 (44). Each step has one adaptive scalar λ̂i that scales a
fuzzy robust term ψi (the T-S fuzzy systems enter only through ||ξi||).

Preset ``paper`` is the law and gains as printed. Preset ``default`` keeps the law and
changes what a sampled loop with latency and a noisy sensor needs (docs/deviations.md);
each change is a switch or a gain that the paper preset leaves off:

* D1 base gains k1, k2 inside the 2 kHz sampled-data stable region;
* D2 total loop gains K1 = k1 + λ̂1ψ1 and K2 = k2 + λ̂2ψ2 kept in the box that
  margins.design_bounds derives from ``loop_delay`` (``bound_gains``);
* D3 robust terms normalized: torques by torque_scale, rates by rate_scale, errors
  in the adaptive laws by e1_scale, e2_scale, so ψi and λ̂i are dimensionless O(1);
* D4 the computable derivative terms that the paper dominates with its robust terms
  are used as certainty-equivalence feed-forward: xd'/Ks_hat in μ1, and
  (Ĵm·μ_ff' + B̂m·μ_ff)/Km_hat in u (``feedforward``);
* D5 adaptation that cannot drift: dead zones on e1, e2, no drive while Ki is on its
  bound, λ̂i projected onto [0, lambda_max];
* D6 the actuator model's velocity estimate ω̂a corrected by the measured actuator
  angle θm - Tl/Ks_hat (Eq. 16) through an observer (the paper runs Ga(s) open loop);
* D7 the Coulomb part of the friction in f2 estimated online (T̂c), switched by the
  feed-forward velocity μ_ff;
* D8 the inertia, damping and torque-constant compensation adapted online (Ĵm, B̂m, κ̂);
* D9 the reference feed-forward led over the derivative filter's lag and loop_delay;
* D10 the velocity error e2 taken at one instant for x2, ω̂a and the led xd'.

The switches ``velocity_sync`` (μ2) and ``fuzzy_basis`` (||ξi||) exist for ablation
studies only.

Discretization (decision 7): the actuator model is exact ZOH (lti.DiscreteLti); the
λ̂ laws are integrated exactly for the sample-held ψ e² (leakage makes them linear);
while the voltage saturates the λ̂ laws are frozen. Plain Python; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, AftcGains, NominalModel
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput, FilteredRate, check_step, clamp
from ptss_aftc.control.fuzzy import norm_sq_1d, norm_sq_1d_with_derivative, scale
from ptss_aftc.control.lti import DiscreteLti, LtiObserver, TransferFunction
from ptss_aftc.control.margins import design_bounds


@dataclass
class AftcState:
    """What evolves: the adaptive estimates, the last internals, saturation count."""

    lambda1_hat: float
    lambda2_hat: float
    internals: dict[str, float] = field(default_factory=dict)
    saturated_steps: int = 0
    Tc_hat: float = 0.0
    Jm_hat: float = 0.0   # D8, set to the nominal value at reset
    Bm_hat: float = 0.0
    kappa_hat: float = 1.0


class AftcController:
    """The AFTC law on the common step interface: ``step(inp, dt) -> volts``."""

    name = 'aftc'

    def __init__(self, gains: AftcGains = DEFAULT_GAINS, model: NominalModel = NominalModel(),
                 voltage_limit: float = 10.0, rate_hz: float = 2000.0,
                 adapt: bool = True, xd_dot_cutoff_hz: float = 100.0):
        if not (math.isfinite(voltage_limit) and voltage_limit > 0.0):
            raise ValueError(f'voltage_limit must be a finite number > 0 V, got {voltage_limit!r}')
        self.model = model
        self.rate_hz = float(rate_hz)
        self.gains = gains
        self.voltage_limit = float(voltage_limit)
        self.adapt = adapt
        self._xd_rate = FilteredRate(xd_dot_cutoff_hz)
        self._xd_dot_rate = FilteredRate(xd_dot_cutoff_hz)
        self._xd_ddot_rate = FilteredRate(xd_dot_cutoff_hz)
        self._tf = TransferFunction.from_coefficients(model.actuator_num, model.actuator_den)
        if not self._tf.is_stable():
            raise ValueError(f'actuator model {model.actuator_num}/{model.actuator_den} is '
                             f'unstable (poles {self._tf.poles()}): ω̂a would diverge')
        self._estimator = self._make_estimator(1.0 / rate_hz)
        self.state = AftcState(gains.lambda10, gains.lambda20)
        self.reset()

    @property
    def gains(self) -> AftcGains:
        return self._gains

    @gains.setter
    def gains(self, gains: AftcGains) -> None:
        """New gains; with D2 the loop-gain box is derived again for them (loop_delay,
        margins, the nominal model and the rate).

        Raises:
            MarginError: no loop gains have the margins asked for.
        """
        self.bounds = None
        if gains.bound_gains:
            m = self.model
            self.bounds = design_bounds(gains.loop_delay, self.rate_hz, m.Km, m.Ks, m.Jm, m.Bm,
                                        gains.k1, gains.k2, gains.gain_margin_db,
                                        gains.phase_margin_deg)
        self._gains = gains
        b = self.bounds
        self._k1, self._k2 = (b.k1, b.k2) if b else (gains.k1, gains.k2)
        self._K1_max, self._K2_max = (b.K1_max, b.K2_max) if b else (math.inf, math.inf)

    def reset(self) -> None:
        """Back to rest: λ̂i = λi0, actuator model at rest, internals zeroed."""
        g = self.gains
        self._estimator.reset()
        self._xd_rate.reset()
        self._xd_dot_rate.reset()
        self._xd_ddot_rate.reset()
        m = self.model
        self.state = AftcState(g.lambda10, g.lambda20, Tc_hat=0.0, Jm_hat=m.Jm, Bm_hat=m.Bm)
        self.state.internals = {k: 0.0 for k in INTERNAL_LABELS}
        self.state.internals.update(lambda1_hat=g.lambda10, lambda2_hat=g.lambda20)

    def internals(self) -> dict[str, float]:
        return dict(self.state.internals)

    def retune(self, gains: AftcGains, settings: LoopSettings) -> None:
        """New gains, voltage limit and ``adapt`` in place: λ̂ and the actuator-model state
        carry over (a changed λ0 moves only the leakage target).

        Raises:
            MarginError: no loop gains have the margins asked for (D2).
        """
        self.gains = gains
        self.voltage_limit = settings.voltage_limit
        self.adapt = settings.adapt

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

    def _lead_time(self, dt: float) -> float:
        """D9: the prediction horizon (s) of the reference feed-forward."""
        fc = self._xd_rate.cutoff_hz
        return 1.0 / (2.0 * math.pi * fc) + 0.5 * dt + self.gains.loop_delay * dt

    @staticmethod
    def _dead_zone(e: float, width: float) -> float:
        """e shrunk by ``width`` towards 0 (0 inside the zone): a continuous dead zone."""
        if e > width:
            return e - width
        if e < -width:
            return e + width
        return 0.0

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
        xd_ddot = self._xd_dot_rate.update(xd_dot, dt) if g.feedforward else 0.0
        x1_u2 = x1
        if g.reference_lead:
            # D9: the filtered xd' lags by 1/(2π fc) + dt/2, and the voltage acts loop_delay
            # samples late; a smooth reference is predicted over both, and u2 balances the
            # torque the shaft will carry when the voltage acts.
            lead = self._lead_time(dt)
            xd_dot += lead * xd_ddot
            xd_ddot += lead * self._xd_ddot_rate.update(xd_ddot, dt)
            x1_u2 = x1 + g.loop_delay * dt * xd_dot
        omega_a_hat, alpha_a_hat = self._actuator_estimate(inp, dt)
        lam1, lam2 = st.lambda1_hat, st.lambda2_hat

        # Step 1: torque loop.
        e1 = x1 - xd                                           # Eq. (25)
        sync = m.Ks / m.g1_min if g.velocity_sync else 0.0
        mu2 = sync * omega_a_hat                               # Eq. (28)
        z1 = scale(x1, g.span_x1)
        n1, dn1_dz = norm_sq_1d_with_derivative(z1) if g.fuzzy_basis else (1.0, 0.0)  # ||ξ1||², Eq. (8)
        xi1 = math.sqrt(n1)
        dz1_dx1 = 3.0 / g.span_x1 if abs(z1) < 3.0 else 0.0
        axd = abs(xd) / g.torque_scale
        q1 = (1.0 + axd) * xi1 + 1.0 + g.phi1 + abs(xd_dot) / g.rate_scale
        psi1 = n1 / (4.0 * g.gamma1 ** 2) + q1 * q1 / (4.0 * g.rho1 ** 2)
        K1 = self._k1 + lam1 * psi1
        capped1 = K1 > self._K1_max
        if capped1:
            K1 = self._K1_max                                  # D2
        mu1 = -K1 * e1                                         # Eq. (36)
        mu_ff = mu2
        if g.feedforward:
            mu1 += xd_dot / m.Ks                               # D4
            mu_ff += xd_dot / m.Ks
        mu = mu1 + mu2
        e2 = x2 - mu                                           # Eq. (26)
        if g.align_samples:
            # D10: x2, the encoder difference, is the velocity half a sample back, ω̂a the
            # model's one sample ahead and the led xd' (D9) loop_delay samples ahead: the
            # velocity error compares them at one instant, align_samples behind ω̂a's.
            e2 += g.align_samples * dt * sync * alpha_a_hat
            if g.reference_lead and g.feedforward:
                e2 += (g.loop_delay - 1.0 + g.align_samples) * dt * xd_ddot / m.Ks
        # Products, not ** 2: a float power raises OverflowError where a product gives inf
        # (then u is not finite and the step returns 0 V).
        en1 = self._dead_zone(e1, g.dead_zone_e1) / g.e1_scale            # D5 dead zone
        drive1 = 0.0 if capped1 else psi1 * (en1 * en1)                  # D5 projection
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
        mu2_dot = sync * alpha_a_hat
        w2 = dmu_dlam1 * lam1_dot + dmu_dxd * xd_dot + mu2_dot    # Eq. (47)

        # Step 2: velocity loop and voltage.
        u2 = st.kappa_hat * x1_u2 / (m.g2_min * m.Jm)              # Eq. (44); κ̂ = 1 but D8
        n2 = 1.0
        if g.fuzzy_basis:
            for v, span in ((e1, g.span_e1), (x2, g.span_x2), (dmu_dx1, g.span_dmu),
                            (xd, g.span_xd), (w2, g.span_w2)):
                n2 *= norm_sq_1d(scale(v, span))               # ||ξ2||², product formula
        xi2 = math.sqrt(n2)
        xdn = xd / g.torque_scale
        q2 = ((math.sqrt(1.0 + dmu_dx1 * dmu_dx1 + xdn * xdn) + abs(mu)) * xi2
              + g.phi2 + 1.0 + abs(w2) / g.w2_scale)               # Eq. (54)
        psi2 = n2 / (4.0 * g.gamma2 ** 2) + q2 * q2 / (4.0 * g.rho2 ** 2)
        K2 = self._k2 + lam2 * psi2
        capped2 = K2 > self._K2_max
        if capped2:
            K2 = self._K2_max                                      # D2
        u1 = -K2 * e2                                              # Eq. (55)
        u = u1 + u2                                                # Eq. (43)
        mu_ff_dot = 0.0
        if g.feedforward:
            # D4: drive the motor's identified inertia and damping along the feed-forward
            # part of μ, μ_ff = μ2 + xd'/Ks_hat, whose rate is μ2' + xd''/Ks_hat (D8:
            # with the adapted Ĵm, B̂m).
            mu_ff_dot = mu2_dot + xd_ddot / m.Ks
            u += (st.Jm_hat * mu_ff_dot + st.Bm_hat * mu_ff) / m.Km
        ez2 = self._dead_zone(e2, g.dead_zone_e2)                  # D5 dead zone
        en2 = ez2 / g.e2_scale
        drive2 = 0.0 if capped2 else psi2 * (en2 * en2)            # D5 projection
        sgn_ff = 0.0
        if g.friction_rate > 0.0:
            # D7: Coulomb part of Tf in f2 (21), estimated: T̂c' = -Γf e2 tanh(μ_ff/ε_f),
            # switched by the feed-forward velocity (no feedback through the tanh).
            sgn_ff = math.tanh(mu_ff / g.friction_smoothing)
            u += st.Tc_hat * sgn_ff / m.Km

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
                tc = st.Tc_hat - g.friction_rate * ez2 * sgn_ff * dt
                st.Tc_hat = min(max(tc, 0.0), g.friction_max)
            if g.feedforward:
                self._adapt_model(ez2, mu_ff_dot, mu_ff, x1, dt)
        st.internals = {
            'xd': xd, 'x1': x1, 'e1': e1, 'e2': e2, 'mu': mu, 'omega_a_hat': omega_a_hat,
            'lambda1_hat': st.lambda1_hat, 'lambda2_hat': st.lambda2_hat, 'u': u_out,
            'K1': K1, 'K2': K2, 'psi1': psi1, 'psi2': psi2, 'Tc_hat': st.Tc_hat,
            'Jm_hat': st.Jm_hat, 'Bm_hat': st.Bm_hat, 'kappa_hat': st.kappa_hat,
            'q1': q1, 'q2': q2, 'w2': w2, 'dmu_dx1': dmu_dx1, 'dmu_dxd': dmu_dxd,
            'dmu_dlam1': dmu_dlam1, 'xd_dot': xd_dot}
        return u_out

    def _adapt_model(self, e2: float, mu_ff_dot: float, mu_ff: float, x1: float,
                     dt: float) -> None:
        """D8: gradient laws of the model compensation (Lyapunov V = Jm e2²/2 + Σ θ̃²/(2Γ)),
        θ̂' = -Γ·φ·e2 - Γ·σ_m·(θ̂ - θ_nominal), projected onto nominal·[1 - b, 1 + b]."""
        g, m, st = self.gains, self.model, self.state
        b, sig = g.model_bound, g.model_leakage
        if g.adapt_rate_Jm > 0.0:
            j = st.Jm_hat - g.adapt_rate_Jm * (mu_ff_dot * e2 + sig * (st.Jm_hat - m.Jm)) * dt
            st.Jm_hat = min(max(j, m.Jm * (1.0 - b)), m.Jm * (1.0 + b))
        if g.adapt_rate_Bm > 0.0:
            bm = st.Bm_hat - g.adapt_rate_Bm * (mu_ff * e2 + sig * (st.Bm_hat - m.Bm)) * dt
            st.Bm_hat = min(max(bm, m.Bm * (1.0 - b)), m.Bm * (1.0 + b))
        if g.adapt_rate_Km > 0.0:
            k = st.kappa_hat - g.adapt_rate_Km * (x1 * e2 / m.Km + sig * (st.kappa_hat - 1.0)) * dt
            st.kappa_hat = min(max(k, 1.0 - b), 1.0 + b)
