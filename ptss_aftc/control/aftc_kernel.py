"""The AFTC law, Wang, Wang & Zhao 2012, Eq. (25)-(56), written once: ``step``, plain
Python on flat arrays, compiled by numba where it is installed.

Two-step backstepping on the strict-feedback plant (19): x1 = Tl (N·m), x2 = ωm
(rad/s). Step 1 makes the virtual velocity μ = μ1 + μ2 with velocity synchronization
μ2 from the identified actuator model (28); step 2 makes the voltage u = u1 + u2 with
model compensation u2 (44). Each step has one adaptive scalar λ̂i that scales a fuzzy
robust term ψi (the T-S fuzzy systems enter only through ||ξi||). Each line is marked
``# Eq. (n)``, and the deviations D1-D12 of docs/deviations.md ``# D<n>``, each behind
a switch or a gain that preset ``paper`` leaves off. The actuator model is exact ZOH
(lti.advance_packed), the λ̂ laws are integrated exactly for the sample-held ψ·e²
(decision 7) and frozen while the voltage saturates (decision 8).

The arrays (``aftc.AftcController`` packs them and is the object API over this law):
``p`` the parameters, laid out as PARAMS (every AftcGains field, then the values the
controller derives from its gains, model and settings) followed by the actuator model
(``DiscreteLti.pack``); ``s`` the state, as STATE; ``x`` the actuator model's state (and
scratch); ``out[k]`` the sample's internals, as INTERNALS. P, S and I (aftc_layout) name the slots
(``jit.layout``): a new gain is a field of AftcGains and its use here. ``kernel(backend)``
is ``step`` itself or its compiled twin (compiled at the first call, from numba's cache
after the first time). No ROS.
"""
from __future__ import annotations

import math
import sys

from ptss_aftc import jit
from ptss_aftc.control import aftc_gains, aftc_layout, control_input, fuzzy, lti
from ptss_aftc.control.aftc_layout import (DERIVED, FRICTION_WEIGHTS, HISTORY, INTERNALS,
                                           PARAMS, STATE, I, P, S, param_names)
from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX
from ptss_aftc.control.control_input import clamp
from ptss_aftc.control.fuzzy import norm_sq_1d, norm_sq_1d_with_derivative, scale
from ptss_aftc.control.lti import advance_packed

__all__ = ['DERIVED', 'param_names', 'PARAMS', 'P', 'FRICTION_WEIGHTS', 'STATE', 'S',
           'INTERNALS', 'I', 'friction_rule', 'step', 'DEPENDENCIES', 'register', 'kernel']


@jit.register_jitable
def _dead_zone(e: float, width: float) -> float:
    """D5: e shrunk by ``width`` towards 0 (0 inside the zone), a continuous dead zone."""
    return max(e - width, 0.0) if e > 0.0 else min(e + width, 0.0)


@jit.register_jitable
def _leaky_update(lam: float, gain: float, drive: float, sigma: float, lam0: float,
                  dt: float) -> float:
    """Exact solution over dt (s) of λ' = Γ(drive - σ(λ - λ0)) with drive held:
    Eq. (37), (56) for the sample-held ψ·e² (decision 7)."""
    a = gain * sigma
    if a <= 0.0:
        return lam + gain * drive * dt
    target = lam0 + drive / sigma
    return target + (lam - target) * math.exp(-a * dt)


@jit.register_jitable
def friction_rule(p, v: float, rules: int) -> tuple[int, float]:
    """D12: the triangular memberships of |v| (rad/s) over ``rules`` centres
    c_j = span·(j/(rules - 1))^spacing, a partition of unity: rule i has ξ = 1 - w,
    rule i + 1 has ξ = w, the others 0; (0, 0.0) for one rule. Beyond the span the
    last rule alone."""
    if rules <= 1:
        return 0, 0.0
    r = min(abs(v) / p[P.fuzzy_friction_span], 1.0)             # |v| / span, in [0, 1]
    power, last = p[P.fuzzy_friction_spacing], rules - 1.0
    i = min(int(last * r ** (1.0 / power)), rules - 2)           # c_i <= |v| < c_(i+1)
    lo, hi = (i / last) ** power, ((i + 1.0) / last) ** power
    return i, min(max((r - lo) / (hi - lo), 0.0), 1.0)


@jit.register_jitable
def _learn_friction(p, s, rules: int, i: int, w: float, drive: float, dt: float) -> None:
    """D12: θ̂' = -Γf·ξ·tanh(μ_ff/εf)·e2 (``drive`` = Γf·tanh·e2·dt, ξ = the pair of
    friction_rule), the leakage towards the weights' mean (exact over dt; the mean
    itself does not move), projection onto [0, friction_max]."""
    base = S.theta_f0
    s[base + i] -= drive * (1.0 - w)
    if w > 0.0:
        s[base + i + 1] -= drive * w
    a = 1.0 - math.exp(-p[P.fuzzy_friction_leakage] * dt)
    mean = 0.0
    for j in range(rules):
        mean += s[base + j]
    mean /= rules
    top = p[P.friction_max]
    for j in range(rules):
        s[base + j] = min(max(s[base + j] + a * (mean - s[base + j]), 0.0), top)


@jit.register_jitable
def _rate(s, last: int, seen: int, rate: int, x: float, dt: float, cutoff_hz: float,
          hold: bool = False) -> float:
    """control_input.FilteredRate.update on s[last], s[seen], s[rate]: the backward
    difference through a first-order low-pass, 0 until a second sample; with ``hold``
    the rate, unchanged, and nothing updated."""
    if hold:
        return s[rate]
    if s[seen] != 0.0:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)
        s[rate] += a * ((x - s[last]) / dt - s[rate])
    s[last] = x
    s[seen] = 1.0
    return s[rate]


@jit.register_jitable
def _finite(torque: float, theta_m: float, omega_m: float, theta_d: float, xd: float,
            xd_dot: float, dt: float) -> bool:
    """dt > 0 and every input finite (their sum may still overflow)."""
    return (dt > 0.0 and math.isfinite(dt) and math.isfinite(torque)
            and math.isfinite(theta_m) and math.isfinite(omega_m)
            and math.isfinite(theta_d) and math.isfinite(xd) and math.isfinite(xd_dot))


@jit.register_jitable
def step(p, s, x, out, k: int, torque: float, theta_m: float, omega_m: float,
         theta_d: float, xd: float, xd_dot_in: float, has_xd_dot: bool, dt: float) -> float:
    """One control period of dt (s) on (p, s, x), the internals into out[k]: the voltage
    u (V), clamped to ±voltage_limit, or NaN (nothing changed) for a non-finite input
    or dt <= 0. ``xd_dot_in`` (N·m/s) is the analytic xd' if ``has_xd_dot``."""
    total = torque + theta_m + omega_m + theta_d + xd + dt
    if has_xd_dot:
        total += xd_dot_in
    if not (dt > 0.0 and math.isfinite(total)) and not _finite(
            torque, theta_m, omega_m, theta_d, xd, xd_dot_in if has_xd_dot else 0.0, dt):
        return math.nan
    Ks_hat, Km_hat, Jm_nom, Bm_nom = p[P.Ks], p[P.Km], p[P.Jm], p[P.Bm]  # Table 1
    feedforward, reference_lead = p[P.feedforward] != 0.0, p[P.reference_lead] != 0.0
    fuzzy_basis, loop_delay, cutoff = p[P.fuzzy_basis] != 0.0, p[P.loop_delay], p[P.rate_cutoff_hz]
    span, held = dt, False                                          # the rates' interval
    if p[P.reference_cutoff_hz] > 0.0:
        cutoff = p[P.reference_cutoff_hz]                           # D11
        # D11: an xd equal to the last is one the transport held (a late message): the
        # rates hold, and the next difference spans two periods (one held sample in a row).
        held = (not has_xd_dot and s[S.xd_seen] != 0.0 and xd == s[S.xd_last]
                and s[S.xd_held] == 0.0)
        span = dt * (1.0 + s[S.xd_held])
        s[S.xd_held] = 1.0 if held else 0.0
    sync = p[P.sync]
    x1, x2 = torque, omega_m

    # The reference: xd' (decision 6) analytic if given, else a filtered difference; xd''
    # (D4) the same filter on xd'. D9: the filtered xd' lags by 1/(2π fc) + dt/2 and the
    # voltage acts loop_delay samples late; a smooth reference is predicted over both.
    # A rate is differenced only once it is one (its own input has had two samples): the
    # first rate after a reset is not a step from 0 that the next stage would turn into
    # an impulse.
    dot_valid = has_xd_dot or s[S.xd_seen] != 0.0
    ddot_valid = dot_valid and s[S.xd_dot_seen] != 0.0
    if has_xd_dot:
        s[S.xd_last] = xd                                           # FilteredRate.hold
        s[S.xd_seen] = 1.0
        xd_dot = xd_dot_in
    else:
        xd_dot = _rate(s, S.xd_last, S.xd_seen, S.xd_rate, xd, span, cutoff, held)
    xd_ddot = 0.0
    if feedforward and dot_valid:                                   # D4
        xd_ddot = _rate(s, S.xd_dot_last, S.xd_dot_seen, S.xd_dot_rate, xd_dot, span, cutoff,
                        held)
    x1_u2 = x1                                                      # the torque u2 balances
    if reference_lead:                                              # D9
        lead = 1.0 / (2.0 * math.pi * cutoff) + 0.5 * dt + loop_delay * dt
        xd_dot += lead * xd_ddot
        if ddot_valid:
            xd_ddot += lead * _rate(s, S.xd_ddot_last, S.xd_ddot_seen, S.xd_ddot_rate,
                                    xd_ddot, span, cutoff, held)
        x1_u2 = x1 + loop_delay * dt * xd_dot
    # (ω̂a, ω̂a') from the identified actuator model (71) driven by θd; with D6 corrected
    # by the measured actuator angle θm - Tl/Ks_hat of Eq. (16).
    omega_a_hat, alpha_a_hat = advance_packed(p, len(P), x, theta_d,
                                              theta_m - torque / Ks_hat)
    lam1, lam2 = s[S.lambda1_hat], s[S.lambda2_hat]
    Tc_hat, Jm_hat, Bm_hat, kappa_hat = s[S.Tc_hat], s[S.Jm_hat], s[S.Bm_hat], s[S.kappa_hat]

    # Step 1: torque loop, virtual velocity μ.
    e1 = x1 - xd                                                    # Eq. (25)
    mu2 = sync * omega_a_hat                                        # Eq. (28)
    span_x1 = p[P.span_x1]
    z1 = scale(x1, span_x1)                                         # decision 3
    if fuzzy_basis:
        n1, dn1_dz = norm_sq_1d_with_derivative(z1)                 # Eq. (8)
    else:
        n1, dn1_dz = 1.0, 0.0
    xi1 = math.sqrt(n1)
    dz1_dx1 = 3.0 / span_x1 if abs(z1) < 3.0 else 0.0
    torque_scale = p[P.torque_scale]
    axd = abs(xd) / torque_scale                                    # D3: |xd|/torque_scale
    q1 = (1.0 + axd) * xi1 + 1.0 + p[P.phi1] + abs(xd_dot) / p[P.rate_scale]  # Eq. (35); D3
    four_r1 = p[P.four_rho1_sq]
    psi1 = n1 / p[P.four_gamma1_sq] + q1 * q1 / four_r1             # Eq. (36)
    K1 = p[P.k1_base] + lam1 * psi1                                 # Eq. (36): k1 (D1) + λ̂1ψ1
    capped1 = K1 > p[P.K1_max]
    K1 = p[P.K1_max] if capped1 else K1                             # D2
    mu1 = -K1 * e1                                                  # Eq. (36)
    mu_ff = mu2
    if feedforward:
        mu1 += xd_dot / Ks_hat                                      # D4
        mu_ff += xd_dot / Ks_hat
    mu = mu1 + mu2                                                  # Eq. (27)
    e2 = x2 - mu                                                    # Eq. (26)
    align = p[P.align_samples]
    if align != 0.0:
        # D10: x2 (encoder difference) lags half a sample, ω̂a leads one, the led xd' (D9)
        # loop_delay: e2 compares them at one instant, align_samples behind ω̂a's.
        e2 += align * dt * sync * alpha_a_hat
        if reference_lead and feedforward:
            e2 += (loop_delay - 1.0 + align) * dt * xd_ddot / Ks_hat
    # Products, not ** 2: a product overflows to inf (then the step returns 0 V), not raises.
    en1 = _dead_zone(e1, p[P.dead_zone_e1]) / p[P.e1_scale]         # D5, D3: e1 in Eq. (37)
    drive1 = 0.0 if capped1 else psi1 * (en1 * en1)                 # D5: none on the bound
    lam1_dot = p[P.Gamma1] * (drive1 - p[P.sigma1] * (lam1 - p[P.lambda10]))  # Eq. (37)

    # Partial derivatives of μ (w2 and the inputs of ξ2); zero where K1 is capped (D2).
    if capped1:
        dpsi1_dx1 = dpsi1_dxd = dmu_dlam1 = 0.0
    else:
        dxi1_dx1 = dn1_dz * dz1_dx1 / (2.0 * xi1)
        dpsi1_dx1 = (dn1_dz * dz1_dx1 / p[P.four_gamma1_sq]
                     + 2.0 * q1 * (1.0 + axd) * dxi1_dx1 / four_r1)
        sgn = 1.0 if xd > 0.0 else -1.0 if xd < 0.0 else 0.0  # numpy bools do not subtract
        dpsi1_dxd = 2.0 * q1 * sgn * xi1 / torque_scale / four_r1
        dmu_dlam1 = -psi1 * e1                                      # ∂μ/∂λ̂1
    dmu_dx1 = -K1 - lam1 * e1 * dpsi1_dx1                           # ∂μ/∂x1
    dmu_dxd = K1 - lam1 * e1 * dpsi1_dxd                            # ∂μ/∂xd
    mu2_dot = sync * alpha_a_hat                                    # μ2' from (28)
    w2 = dmu_dlam1 * lam1_dot + dmu_dxd * xd_dot + mu2_dot          # Eq. (47)

    # Step 2: velocity loop, voltage u.
    u2 = kappa_hat * x1_u2 / (p[P.g2_min] * Jm_nom)                 # Eq. (44); κ̂ D8, x1_u2 D9
    n2 = 1.0
    if fuzzy_basis:                                                 # χ2 of Eq. (50)
        n2 *= norm_sq_1d(scale(e1, p[P.span_e1]))                   # ||ξ2||², Eq. (8)
        n2 *= norm_sq_1d(scale(x2, p[P.span_x2]))
        n2 *= norm_sq_1d(scale(dmu_dx1, p[P.span_dmu]))
        n2 *= norm_sq_1d(scale(xd, p[P.span_xd]))
        n2 *= norm_sq_1d(scale(w2, p[P.span_w2]))
    xi2 = math.sqrt(n2)
    xdn = xd / torque_scale                                         # D3
    q2 = ((math.sqrt(1.0 + dmu_dx1 * dmu_dx1 + xdn * xdn) + abs(mu)) * xi2
          + p[P.phi2] + 1.0 + abs(w2) / p[P.w2_scale])              # Eq. (54), decision 10; D3
    psi2 = n2 / p[P.four_gamma2_sq] + q2 * q2 / p[P.four_rho2_sq]   # Eq. (55)
    K2 = p[P.k2_base] + lam2 * psi2                                 # Eq. (55): k2 (D1) + λ̂2ψ2
    capped2 = K2 > p[P.K2_max]
    K2 = p[P.K2_max] if capped2 else K2                             # D2
    u1 = -K2 * e2                                                   # Eq. (55)
    u = u1 + u2                                                     # Eq. (43)
    mu_ff_dot = 0.0
    if feedforward:
        # D4: Jm_hat, Bm_hat (adapted by D8) driven along μ_ff = μ2 + xd'/Ks_hat.
        mu_ff_dot = mu2_dot + xd_ddot / Ks_hat
        u += (Jm_hat * mu_ff_dot + Bm_hat * mu_ff) / Km_hat
    ez2 = _dead_zone(e2, p[P.dead_zone_e2])                         # D5
    en2 = ez2 / p[P.e2_scale]                                       # D3: e2 in Eq. (56)
    drive2 = 0.0 if capped2 else psi2 * (en2 * en2)                 # D5: none on the bound
    friction_rate, rules = p[P.friction_rate], int(p[P.fuzzy_friction_rules])
    sgn_ff, rule, w_rule, level = 0.0, 0, 0.0, Tc_hat
    if friction_rate > 0.0:
        # D7: Coulomb Tf of f2 (21), Tc_hat' = -Γf e2 tanh(μ_ff/ε_f), switched by μ_ff.
        sgn_ff = math.tanh(mu_ff / p[P.friction_smoothing])
        if rules > 0:
            # D12: the level a T-S fuzzy system of |μ_ff| (or |ωm|), θ̂ᵀξ, triangular ξ.
            v_rule = x2 if p[P.fuzzy_friction_measured] != 0.0 else mu_ff
            rule, w_rule = friction_rule(p, v_rule, rules)
            level = ((1.0 - w_rule) * s[S.theta_f0 + rule]
                     + w_rule * s[S.theta_f0 + min(rule + 1, rules - 1)])
        u += level * sgn_ff / Km_hat

    limit = p[P.voltage_limit]
    saturated = not (-limit <= u <= limit)
    u_out = clamp(u, limit) if math.isfinite(u) else 0.0
    lam_max = p[P.lambda_max]
    if saturated:
        s[S.saturated_steps] += 1.0                                 # decision 8: frozen
    elif p[P.adapt] != 0.0:
        lam1 = _leaky_update(lam1, p[P.Gamma1], drive1, p[P.sigma1], p[P.lambda10], dt)  # (37)
        lam2 = _leaky_update(lam2, p[P.Gamma2], drive2, p[P.sigma2], p[P.lambda20], dt)  # (56)
        s[S.lambda1_hat] = min(max(lam1, 0.0), lam_max)             # D5
        s[S.lambda2_hat] = min(max(lam2, 0.0), lam_max)
        if friction_rate > 0.0 and rules > 0:                       # D12
            # The voltage of this sample acts loop_delay samples late, and the hold and
            # the encoder difference add about one more: e2 now answers the regressor
            # of loop_delay + 1 samples ago.
            head = int(s[S.friction_head])
            s[S.friction_pos0 + head], s[S.friction_sgn0 + head] = rule + w_rule, sgn_ff
            back = (head - int(loop_delay) - 1 + HISTORY) % HISTORY
            pos, sgn_back = s[S.friction_pos0 + back], s[S.friction_sgn0 + back]
            r_back = min(int(pos), max(rules - 2, 0))
            _learn_friction(p, s, rules, r_back, pos - r_back,
                            friction_rate * ez2 * sgn_back * dt, dt)
            s[S.friction_head] = float((head + 1) % HISTORY)
        elif friction_rate > 0.0:
            tc = Tc_hat - friction_rate * ez2 * sgn_ff * dt         # D7
            s[S.Tc_hat] = min(max(tc, 0.0), p[P.friction_max])
        if feedforward:
            # D8: gradient laws of the model compensation (Lyapunov V = Jm e2²/2 +
            # Σ θ̃²/(2Γ)), θ̂' = -Γ·φ·e2 - Γ·σ_m·(θ̂ - θ_nominal), projected onto
            # nominal·[1 - b, 1 + b].
            b, sig = p[P.model_bound], p[P.model_leakage]
            rate_Jm, rate_Bm, rate_Km = p[P.adapt_rate_Jm], p[P.adapt_rate_Bm], p[P.adapt_rate_Km]
            if rate_Jm > 0.0:
                m = p[P.inertia_regressor_scale] * Ks_hat
                if m > 0.0:                                         # D11: normalized by
                    rate_Jm /= 1.0 + (xd_ddot / m) * (xd_ddot / m)  # the reference's part
                j = Jm_hat - rate_Jm * (mu_ff_dot * ez2 + sig * (Jm_hat - Jm_nom)) * dt
                s[S.Jm_hat] = min(max(j, Jm_nom * (1.0 - b)), Jm_nom * (1.0 + b))
            if rate_Bm > 0.0:
                bm = Bm_hat - rate_Bm * (mu_ff * ez2 + sig * (Bm_hat - Bm_nom)) * dt
                s[S.Bm_hat] = min(max(bm, Bm_nom * (1.0 - b)), Bm_nom * (1.0 + b))
            if rate_Km > 0.0:
                kk = kappa_hat - rate_Km * (x1 * ez2 / Km_hat + sig * (kappa_hat - 1.0)) * dt
                s[S.kappa_hat] = min(max(kk, 1.0 - b), 1.0 + b)
    s[S.stepped] = 1.0
    if rules > 0:  # D12: the level at this sample's velocity, after its update (as D7's)
        level = ((1.0 - w_rule) * s[S.theta_f0 + rule]
                 + w_rule * s[S.theta_f0 + min(rule + 1, rules - 1)])
    row = out[k]
    row[I.xd], row[I.x1], row[I.e1], row[I.e2], row[I.mu] = xd, x1, e1, e2, mu
    row[I.omega_a_hat], row[I.lambda1_hat], row[I.lambda2_hat] = (
        omega_a_hat, s[S.lambda1_hat], s[S.lambda2_hat])
    row[I.K1], row[I.K2], row[I.psi1], row[I.psi2] = K1, K2, psi1, psi2
    row[I.Tc_hat], row[I.u], row[I.Jm_hat], row[I.Bm_hat] = (
        s[S.Tc_hat] if rules == 0 else level, u_out, s[S.Jm_hat], s[S.Bm_hat])

    row[I.kappa_hat], row[I.q1], row[I.q2], row[I.w2] = s[S.kappa_hat], q1, q2, w2
    row[I.dmu_dx1], row[I.dmu_dxd], row[I.dmu_dlam1], row[I.xd_dot] = (
        dmu_dx1, dmu_dxd, dmu_dlam1, xd_dot)
    for j in range(FRICTION_RULES_MAX):
        row[I.theta_f0 + j] = s[S.theta_f0 + j]
    return u_out


# Modules whose code or constants the compiled step holds: an edit of one of them
# compiles it afresh (jit.cacheable).
DEPENDENCIES = (aftc_gains, aftc_layout, control_input, fuzzy, jit, lti)
_SIGNATURE = 'f8(f8[::1], f8[::1], f8[::1], f8[:, ::1], i8, f8, f8, f8, f8, f8, f8, b1, f8)'
_registered: list = []


def register() -> None:
    """Let compiled code call ``step``: the plain-Python helpers of other modules that it
    calls are registered with numba (once a process; here, so that importing them does
    not import numba)."""
    if not _registered:
        for fn in (fuzzy.scale, fuzzy.norm_sq_1d, fuzzy.norm_sq_1d_with_derivative, clamp):
            jit.register_jitable(fn)
        _registered.append(True)


_compiled: list = []


def _compiled_step():
    """``step`` compiled for the arrays AftcController packs (the compiler runs once, at
    the first call of a process; later processes load it from numba's cache)."""
    if not _compiled:
        register()
        cache = jit.cacheable(sys.modules[__name__], DEPENDENCIES)
        _compiled.append(jit.njit(_SIGNATURE, cache=cache)(step))
    return _compiled[0]


def kernel(backend: str):
    """The law for ``backend`` (jit.backend's answer): the compiled step, or ``step``.

    Raises:
        ValueError: as jit.backend.
    """
    return _compiled_step() if jit.backend(backend) == 'compiled' else step
