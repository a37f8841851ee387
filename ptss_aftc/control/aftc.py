"""The adaptive fuzzy torque controller (AFTC), Wang, Wang & Zhao 2012, Eq. (25)-(56).

Two-step backstepping on the strict-feedback plant (19): x1 = Tl (N·m), x2 = ωm
(rad/s). Step 1 makes the virtual velocity μ = μ1 + μ2 with velocity synchronization
μ2 from the identified actuator model (28); step 2 makes the voltage u = u1 + u2 with
model compensation u2 (44). Each step has one adaptive scalar λ̂i that scales a
fuzzy robust term ψi (the T-S fuzzy systems enter only through ||ξi||). Ks_hat,
Km_hat, Jm_hat, Bm_hat are the off-line identified values of Table 1 (``NominalModel``).

``AftcController.step`` is the printed law, each line marked ``# Eq. (n)``, and the
deviations D1-D10 of docs/deviations.md, each marked ``# D<n>`` and behind a switch or
a gain that preset ``paper`` leaves off: ``paper`` is the printed law (with decisions
1-10 only), ``default`` the law for a sampled loop with latency and sensor noise.
``velocity_sync`` (μ2) and ``fuzzy_basis`` (||ξi||) switch for ablation studies. The
actuator model is exact ZOH, the λ̂ laws are integrated exactly for the sample-held
ψ·e² (decision 7), and frozen while the voltage saturates (decision 8). Plain Python.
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
    """What evolves: λ̂1, λ̂2 of Eq. (37), (56), Tc_hat (N·m, D7), Jm_hat (kg·m²), Bm_hat
    (N·m·s/rad) and kappa_hat (D8), the last internals and the saturation count."""

    lambda1_hat: float
    lambda2_hat: float
    internals: dict[str, float] = field(default_factory=dict)
    saturated_steps: int = 0
    Tc_hat: float = 0.0
    Jm_hat: float = 0.0
    Bm_hat: float = 0.0
    kappa_hat: float = 1.0


def _dead_zone(e: float, width: float) -> float:
    """D5: e shrunk by ``width`` towards 0 (0 inside the zone), a continuous dead zone."""
    return max(e - width, 0.0) if e > 0.0 else min(e + width, 0.0)


def _leaky_update(lam: float, gain: float, drive: float, sigma: float, lam0: float,
                  dt: float) -> float:
    """Exact solution over dt (s) of λ' = Γ(drive - σ(λ - λ0)) with drive held:
    Eq. (37), (56) for the sample-held ψ·e² (decision 7)."""
    a = gain * sigma
    if a <= 0.0:
        return lam + gain * drive * dt
    target = lam0 + drive / sigma
    return target + (lam - target) * math.exp(-a * dt)


class AftcController:
    """The AFTC law on the common step interface: ``step(inp, dt) -> volts``.

    Raises:
        ValueError: a voltage_limit that is not a finite number > 0 V, or an unstable
            actuator model (ω̂a would diverge).
        MarginError: with D2, no loop gains have the margins asked for.
        LtiError: with D6, no observer for the actuator model (lti.LtiObserver).
    """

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
        self._xd_rate, self._xd_dot_rate, self._xd_ddot_rate = (
            FilteredRate(xd_dot_cutoff_hz) for _ in range(3))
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
        """Back to rest: λ̂i = λi0, actuator model at rest, D7, D8 estimates at their
        start values, internals zeroed."""
        g, m = self.gains, self.model
        for part in (self._estimator, self._xd_rate, self._xd_dot_rate, self._xd_ddot_rate):
            part.reset()
        self.state = AftcState(g.lambda10, g.lambda20, Tc_hat=0.0, Jm_hat=m.Jm, Bm_hat=m.Bm)
        self.state.internals = {k: 0.0 for k in INTERNAL_LABELS}
        self.state.internals.update(lambda1_hat=g.lambda10, lambda2_hat=g.lambda20)

    def internals(self) -> dict[str, float]:
        """The last step's INTERNAL_LABELS and more (q1, q2, w2, ∂μ/∂x1, Jm_hat, ...)."""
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
        """(ω̂a, ω̂a') in rad/s, rad/s² from the identified actuator model (71) driven by
        θd; with D6, corrected by the measured actuator angle θm - Tl/Ks_hat of Eq. (16)."""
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

    def _reference(self, inp: ControlInput, dt: float) -> tuple[float, float, float]:
        """(xd' in N·m/s, xd'' in N·m/s², the torque x1 + τ·xd' that u2 balances, N·m;
        τ = loop_delay·dt with D9, else 0).

        xd' (decision 6): analytic if given, else a filtered difference; xd'' (D4): the same
        filter on xd'. D9: the filtered xd' lags by 1/(2π fc) + dt/2 and the voltage acts
        loop_delay samples late; a smooth reference is predicted over both.
        """
        g = self.gains
        if inp.xd_dot is not None:
            self._xd_rate.hold(inp.xd)
            xd_dot = inp.xd_dot
        else:
            xd_dot = self._xd_rate.update(inp.xd, dt)
        xd_ddot = self._xd_dot_rate.update(xd_dot, dt) if g.feedforward else 0.0
        if not g.reference_lead:
            return xd_dot, xd_ddot, inp.torque
        lead = 1.0 / (2.0 * math.pi * self._xd_rate.cutoff_hz) + 0.5 * dt + g.loop_delay * dt
        xd_dot += lead * xd_ddot
        xd_ddot += lead * self._xd_ddot_rate.update(xd_ddot, dt)
        return xd_dot, xd_ddot, inp.torque + g.loop_delay * dt * xd_dot

    def step(self, inp: ControlInput, dt: float) -> float:
        """One control period: the voltage u (V), clamped to ±voltage_limit.

        Raises:
            ControllerInputError: dt <= 0 or not finite, or a non-finite input.
        """
        check_step(inp, dt)
        g, m, st = self.gains, self.model, self.state
        Ks_hat, Km_hat, Jm_hat = m.Ks, m.Km, m.Jm  # Table 1 (D8 adapts st.Jm_hat, st.Bm_hat)
        x1, x2, xd = inp.torque, inp.omega_m, inp.xd
        xd_dot, xd_ddot, x1_u2 = self._reference(inp, dt)           # decision 6; D4, D9
        omega_a_hat, alpha_a_hat = self._actuator_estimate(inp, dt)  # Eq. (71); D6
        lam1, lam2 = st.lambda1_hat, st.lambda2_hat

        # Step 1: torque loop, virtual velocity μ.
        e1 = x1 - xd                                                # Eq. (25)
        sync = Ks_hat / m.g1_min if g.velocity_sync else 0.0
        mu2 = sync * omega_a_hat                                    # Eq. (28)
        z1 = scale(x1, g.span_x1)                                   # decision 3
        n1, dn1_dz = norm_sq_1d_with_derivative(z1) if g.fuzzy_basis else (1.0, 0.0)  # Eq. (8)
        xi1 = math.sqrt(n1)
        dz1_dx1 = 3.0 / g.span_x1 if abs(z1) < 3.0 else 0.0
        axd = abs(xd) / g.torque_scale                              # D3: |xd|/torque_scale
        q1 = (1.0 + axd) * xi1 + 1.0 + g.phi1 + abs(xd_dot) / g.rate_scale  # Eq. (35); D3
        psi1 = n1 / (4.0 * g.gamma1 ** 2) + q1 * q1 / (4.0 * g.rho1 ** 2)   # Eq. (36)
        K1 = self._k1 + lam1 * psi1                                 # Eq. (36): k1 (D1) + λ̂1ψ1
        capped1 = K1 > self._K1_max
        K1 = self._K1_max if capped1 else K1                        # D2
        mu1 = -K1 * e1                                              # Eq. (36)
        mu_ff = mu2
        if g.feedforward:
            mu1 += xd_dot / Ks_hat                                  # D4
            mu_ff += xd_dot / Ks_hat
        mu = mu1 + mu2                                              # Eq. (27)
        e2 = x2 - mu                                                # Eq. (26)
        if g.align_samples:
            # D10: x2 (encoder difference) lags half a sample, ω̂a leads one, the led xd' (D9)
            # loop_delay: e2 compares them at one instant, align_samples behind ω̂a's.
            e2 += g.align_samples * dt * sync * alpha_a_hat
            if g.reference_lead and g.feedforward:
                e2 += (g.loop_delay - 1.0 + g.align_samples) * dt * xd_ddot / Ks_hat
        # Products, not ** 2: a product overflows to inf (then the step returns 0 V), not raises.
        en1 = _dead_zone(e1, g.dead_zone_e1) / g.e1_scale           # D5, D3: e1 in Eq. (37)
        drive1 = 0.0 if capped1 else psi1 * (en1 * en1)             # D5: none on the bound
        lam1_dot = g.Gamma1 * (drive1 - g.sigma1 * (lam1 - g.lambda10))  # Eq. (37)

        # Partial derivatives of μ (w2 and the inputs of ξ2); zero where K1 is capped (D2).
        if capped1:
            dpsi1_dx1 = dpsi1_dxd = dmu_dlam1 = 0.0
        else:
            dxi1_dx1 = dn1_dz * dz1_dx1 / (2.0 * xi1)
            dpsi1_dx1 = (dn1_dz * dz1_dx1 / (4.0 * g.gamma1 ** 2)
                         + 2.0 * q1 * (1.0 + axd) * dxi1_dx1 / (4.0 * g.rho1 ** 2))
            sgn = (xd > 0.0) - (xd < 0.0)
            dpsi1_dxd = 2.0 * q1 * sgn * xi1 / g.torque_scale / (4.0 * g.rho1 ** 2)
            dmu_dlam1 = -psi1 * e1                                  # ∂μ/∂λ̂1
        dmu_dx1 = -K1 - lam1 * e1 * dpsi1_dx1                       # ∂μ/∂x1
        dmu_dxd = K1 - lam1 * e1 * dpsi1_dxd                        # ∂μ/∂xd
        mu2_dot = sync * alpha_a_hat                                # μ2' from (28)
        w2 = dmu_dlam1 * lam1_dot + dmu_dxd * xd_dot + mu2_dot      # Eq. (47)

        # Step 2: velocity loop, voltage u.
        u2 = st.kappa_hat * x1_u2 / (m.g2_min * Jm_hat)             # Eq. (44); κ̂ D8, x1_u2 D9
        n2 = 1.0
        if g.fuzzy_basis:
            for v, span in ((e1, g.span_e1), (x2, g.span_x2), (dmu_dx1, g.span_dmu),
                            (xd, g.span_xd), (w2, g.span_w2)):      # χ2 of Eq. (50)
                n2 *= norm_sq_1d(scale(v, span))                    # ||ξ2||², Eq. (8)
        xi2 = math.sqrt(n2)
        xdn = xd / g.torque_scale                                   # D3
        q2 = ((math.sqrt(1.0 + dmu_dx1 * dmu_dx1 + xdn * xdn) + abs(mu)) * xi2
              + g.phi2 + 1.0 + abs(w2) / g.w2_scale)                # Eq. (54), decision 10; D3
        psi2 = n2 / (4.0 * g.gamma2 ** 2) + q2 * q2 / (4.0 * g.rho2 ** 2)   # Eq. (55)
        K2 = self._k2 + lam2 * psi2                                 # Eq. (55): k2 (D1) + λ̂2ψ2
        capped2 = K2 > self._K2_max
        K2 = self._K2_max if capped2 else K2                        # D2
        u1 = -K2 * e2                                               # Eq. (55)
        u = u1 + u2                                                 # Eq. (43)
        mu_ff_dot = 0.0
        if g.feedforward:
            # D4: Jm_hat, Bm_hat (adapted by D8) driven along μ_ff = μ2 + xd'/Ks_hat.
            mu_ff_dot = mu2_dot + xd_ddot / Ks_hat
            u += (st.Jm_hat * mu_ff_dot + st.Bm_hat * mu_ff) / Km_hat
        ez2 = _dead_zone(e2, g.dead_zone_e2)                        # D5
        en2 = ez2 / g.e2_scale                                      # D3: e2 in Eq. (56)
        drive2 = 0.0 if capped2 else psi2 * (en2 * en2)             # D5: none on the bound
        sgn_ff = 0.0
        if g.friction_rate > 0.0:
            # D7: Coulomb Tf of f2 (21), Tc_hat' = -Γf e2 tanh(μ_ff/ε_f), switched by μ_ff.
            sgn_ff = math.tanh(mu_ff / g.friction_smoothing)
            u += st.Tc_hat * sgn_ff / Km_hat

        saturated = not (-self.voltage_limit <= u <= self.voltage_limit)
        u_out = clamp(u, self.voltage_limit) if math.isfinite(u) else 0.0
        if saturated:
            st.saturated_steps += 1                                 # decision 8: frozen
        elif self.adapt:
            lam1 = _leaky_update(lam1, g.Gamma1, drive1, g.sigma1, g.lambda10, dt)  # Eq. (37)
            lam2 = _leaky_update(lam2, g.Gamma2, drive2, g.sigma2, g.lambda20, dt)  # Eq. (56)
            st.lambda1_hat = min(max(lam1, 0.0), g.lambda_max)      # D5
            st.lambda2_hat = min(max(lam2, 0.0), g.lambda_max)
            if g.friction_rate > 0.0:
                tc = st.Tc_hat - g.friction_rate * ez2 * sgn_ff * dt    # D7
                st.Tc_hat = min(max(tc, 0.0), g.friction_max)
            if g.feedforward:
                self._adapt_model(ez2, mu_ff_dot, mu_ff, x1, dt)    # D8
        st.internals = {  # INTERNAL_LABELS, then what batch runs and tests also read
            'xd': xd, 'x1': x1, 'e1': e1, 'e2': e2, 'mu': mu, 'omega_a_hat': omega_a_hat,
            'lambda1_hat': st.lambda1_hat, 'lambda2_hat': st.lambda2_hat, 'K1': K1, 'K2': K2,
            'psi1': psi1, 'psi2': psi2, 'Tc_hat': st.Tc_hat, 'u': u_out, 'Jm_hat': st.Jm_hat,
            'Bm_hat': st.Bm_hat, 'kappa_hat': st.kappa_hat, 'q1': q1, 'q2': q2, 'w2': w2,
            'dmu_dx1': dmu_dx1, 'dmu_dxd': dmu_dxd, 'dmu_dlam1': dmu_dlam1, 'xd_dot': xd_dot}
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
