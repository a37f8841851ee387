"""The AFTC law of ``aftc.AftcController.step``, compiled by numba: the same IEEE
operations in the same order, on flat arrays instead of objects.

``AftcController`` stays the law (the reference, and what runs without numba): this is
its compiled twin. ``step`` advances the arrays of ``aftc_compiled.Packed`` (the gains,
nominal model and actuator observer in ``p``, the state in ``s`` and ``x``) by one
sample and writes that sample's internals into a row of ``out`` (the order of
``INTERNALS``). It calls the controller's own helpers (fuzzy norms, dead zone, leaky λ̂
update), registered for numba here. ``aftc_compiled`` builds on it the controller the
node runs and batch's compiled loops (ptss_sim.loop_kernel). test_aftc_kernel.py holds
the two to the same bits over whole runs of every preset, switch and gain. No ROS;
``available()`` is None without numba or with ``PTSS_NO_JIT`` set.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from ptss_aftc import jit
from ptss_aftc.control import aftc, control_input, fuzzy
from ptss_aftc.control.fuzzy import norm_sq_1d, norm_sq_1d_with_derivative, scale

INTERNALS: tuple[str, ...] = (
    'xd', 'x1', 'e1', 'e2', 'mu', 'omega_a_hat', 'lambda1_hat', 'lambda2_hat', 'K1', 'K2',
    'psi1', 'psi2', 'Tc_hat', 'u', 'Jm_hat', 'Bm_hat', 'kappa_hat', 'q1', 'q2', 'w2',
    'dmu_dx1', 'dmu_dxd', 'dmu_dlam1', 'xd_dot')
"""The keys of ``AftcController.internals()``, in its order: the columns of ``out``."""

# p: gains and model, in this order (``step`` unpacks them by these indices), then the
# actuator observer: n, Ad (n x n), Bd, L, the rows of y, y', y'' (3 x n), their input
# gains (3), C·L, C·A·L and its dt.
PARAMS: tuple[str, ...] = (
    'k1', 'k2', 'K1_max', 'K2_max', 'sync', 'Ks', 'Km', 'Jm', 'Bm', 'g2_min',
    'span_x1', 'span_e1', 'span_x2', 'span_dmu', 'span_xd', 'span_w2',
    'torque_scale', 'rate_scale', 'w2_scale', 'e1_scale', 'e2_scale', 'phi1', 'phi2',
    'four_gamma1_sq', 'four_rho1_sq', 'four_gamma2_sq', 'four_rho2_sq',
    'Gamma1', 'Gamma2', 'sigma1', 'sigma2', 'lambda10', 'lambda20', 'lambda_max',
    'dead_zone_e1', 'dead_zone_e2', 'feedforward', 'reference_lead', 'loop_delay',
    'align_samples', 'friction_rate', 'friction_max', 'friction_smoothing',
    'adapt_rate_Jm', 'adapt_rate_Bm', 'adapt_rate_Km', 'model_bound', 'model_leakage',
    'fuzzy_basis', 'voltage_limit', 'adapt', 'cutoff_xd', 'cutoff_xd_dot', 'cutoff_xd_ddot',
    'observer')
# s: the evolving scalars; then each FilteredRate's (prev, has prev, value).
STATE: tuple[str, ...] = ('lambda1_hat', 'lambda2_hat', 'Tc_hat', 'Jm_hat', 'Bm_hat',
                          'kappa_hat', 'saturated_steps')
_RATES = ('_xd_rate', '_xd_dot_rate', '_xd_ddot_rate')
_NP = len(PARAMS)
_NS = len(STATE)


@jit.register_jitable
def _rate(s, i: int, x: float, dt: float, cutoff_hz: float) -> float:
    """FilteredRate.update on s[i:i + 3] = (prev, has prev, value)."""
    if s[i + 1] != 0.0:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)
        s[i + 2] += a * ((x - s[i]) / dt - s[i + 2])
    s[i] = x
    s[i + 1] = 1.0
    return s[i + 2]


@jit.register_jitable
def _dot(p, start: int, x, n: int) -> float:
    """p[start:start + n] · x, summed left to right (as sum(map(mul, row, x)))."""
    acc = 0.0
    for j in range(n):
        acc += p[start + j] * x[j]
    return acc


@jit.register_jitable
def _estimate(p, x, theta_d: float, y_meas: float) -> tuple[float, float]:
    """(ω̂a, ω̂a'): LtiObserver.correct_and_step(θd, y_meas) or DiscreteLti.step(θd) on x."""
    n = int(p[_NP])
    ad, bd, lg, rows, ug = _NP + 1, _NP + 1 + n * n, _NP + 1 + n * n + n, _NP + 1 + n * n + 2 * n, \
        _NP + 1 + n * n + 5 * n
    observer = p[_NP - 1] != 0.0
    innovation = y_meas - _dot(p, rows, x, n) if observer else 0.0
    x_new = np.empty(n)
    for i in range(n):
        v = _dot(p, ad + i * n, x, n) + p[bd + i] * theta_d
        x_new[i] = v + p[lg + i] * innovation if observer else v
    for i in range(n):
        x[i] = x_new[i]
    yd = _dot(p, rows + n, x, n) + p[ug + 1] * theta_d
    ydd = _dot(p, rows + 2 * n, x, n) + p[ug + 2] * theta_d
    if not observer:
        return yd, ydd
    rate = innovation / p[ug + 5]
    return yd + p[ug + 3] * rate, ydd + p[ug + 4] * rate


def step(p, s, x, out, k: int, torque: float, theta_m: float, omega_m: float,
         theta_d: float, xd: float, xd_dot_in: float, has_xd_dot: bool, dt: float) -> float:
    """``AftcController.step`` on (p, s, x); the internals into out[k]. Returns the
    voltage, or NaN (nothing changed) for a non-finite input or dt: the caller then
    lets the controller's own step raise its ControllerInputError."""
    total = torque + theta_m + omega_m + theta_d + xd + dt
    if has_xd_dot:
        total += xd_dot_in
    if not (dt > 0.0 and math.isfinite(total)):
        return math.nan
    (k1, k2, K1_max, K2_max, sync, Ks_hat, Km_hat, Jm_nom, Bm_nom, g2_min) = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9])
    span_x1, span_e1, span_x2, span_dmu, span_xd, span_w2 = p[10], p[11], p[12], p[13], p[14], p[15]
    torque_scale, rate_scale, w2_scale, e1_scale, e2_scale, phi1, phi2 = (
        p[16], p[17], p[18], p[19], p[20], p[21], p[22])
    four_g1, four_r1, four_g2, four_r2 = p[23], p[24], p[25], p[26]
    Gamma1, Gamma2, sigma1, sigma2, lambda10, lambda20, lambda_max = (
        p[27], p[28], p[29], p[30], p[31], p[32], p[33])
    dz_e1, dz_e2, feedforward, reference_lead, loop_delay = (
        p[34], p[35], p[36] != 0.0, p[37] != 0.0, p[38])
    align, friction_rate, friction_max, friction_smoothing = p[39], p[40], p[41], p[42]
    rate_Jm, rate_Bm, rate_Km, model_bound, model_leakage = p[43], p[44], p[45], p[46], p[47]
    fuzzy_basis, voltage_limit, adapt = p[48] != 0.0, p[49], p[50] != 0.0
    cutoff_xd, cutoff_xd_dot, cutoff_xd_ddot = p[51], p[52], p[53]
    x1, x2 = torque, omega_m

    # AftcController._reference
    if has_xd_dot:
        s[_NS] = xd                                                 # FilteredRate.hold
        s[_NS + 1] = 1.0
        xd_dot = xd_dot_in
    else:
        xd_dot = _rate(s, _NS, xd, dt, cutoff_xd)
    xd_ddot = _rate(s, _NS + 3, xd_dot, dt, cutoff_xd_dot) if feedforward else 0.0
    x1_u2 = x1
    if reference_lead:
        lead = 1.0 / (2.0 * math.pi * cutoff_xd) + 0.5 * dt + loop_delay * dt
        xd_dot += lead * xd_ddot
        xd_ddot += lead * _rate(s, _NS + 6, xd_ddot, dt, cutoff_xd_ddot)
        x1_u2 = x1 + loop_delay * dt * xd_dot
    omega_a_hat, alpha_a_hat = _estimate(p, x, theta_d, theta_m - torque / Ks_hat)
    lam1, lam2 = s[0], s[1]
    Tc_hat, Jm_hat, Bm_hat, kappa_hat = s[2], s[3], s[4], s[5]

    # Step 1 (the lines of AftcController.step, in its order)
    e1 = x1 - xd
    mu2 = sync * omega_a_hat
    z1 = scale(x1, span_x1)
    if fuzzy_basis:
        n1, dn1_dz = norm_sq_1d_with_derivative(z1)
    else:
        n1, dn1_dz = 1.0, 0.0
    xi1 = math.sqrt(n1)
    dz1_dx1 = 3.0 / span_x1 if abs(z1) < 3.0 else 0.0
    axd = abs(xd) / torque_scale
    q1 = (1.0 + axd) * xi1 + 1.0 + phi1 + abs(xd_dot) / rate_scale
    psi1 = n1 / four_g1 + q1 * q1 / four_r1
    K1 = k1 + lam1 * psi1
    capped1 = K1 > K1_max
    K1 = K1_max if capped1 else K1
    mu1 = -K1 * e1
    mu_ff = mu2
    if feedforward:
        mu1 += xd_dot / Ks_hat
        mu_ff += xd_dot / Ks_hat
    mu = mu1 + mu2
    e2 = x2 - mu
    if align != 0.0:
        e2 += align * dt * sync * alpha_a_hat
        if reference_lead and feedforward:
            e2 += (loop_delay - 1.0 + align) * dt * xd_ddot / Ks_hat
    en1 = aftc._dead_zone(e1, dz_e1) / e1_scale
    drive1 = 0.0 if capped1 else psi1 * (en1 * en1)
    lam1_dot = Gamma1 * (drive1 - sigma1 * (lam1 - lambda10))
    if capped1:
        dpsi1_dx1 = dpsi1_dxd = dmu_dlam1 = 0.0
    else:
        dxi1_dx1 = dn1_dz * dz1_dx1 / (2.0 * xi1)
        dpsi1_dx1 = (dn1_dz * dz1_dx1 / four_g1
                     + 2.0 * q1 * (1.0 + axd) * dxi1_dx1 / four_r1)
        sgn = (xd > 0.0) - (xd < 0.0)
        dpsi1_dxd = 2.0 * q1 * sgn * xi1 / torque_scale / four_r1
        dmu_dlam1 = -psi1 * e1
    dmu_dx1 = -K1 - lam1 * e1 * dpsi1_dx1
    dmu_dxd = K1 - lam1 * e1 * dpsi1_dxd
    mu2_dot = sync * alpha_a_hat
    w2 = dmu_dlam1 * lam1_dot + dmu_dxd * xd_dot + mu2_dot

    # Step 2
    u2 = kappa_hat * x1_u2 / (g2_min * Jm_nom)
    n2 = 1.0
    if fuzzy_basis:
        n2 *= norm_sq_1d(scale(e1, span_e1))
        n2 *= norm_sq_1d(scale(x2, span_x2))
        n2 *= norm_sq_1d(scale(dmu_dx1, span_dmu))
        n2 *= norm_sq_1d(scale(xd, span_xd))
        n2 *= norm_sq_1d(scale(w2, span_w2))
    xi2 = math.sqrt(n2)
    xdn = xd / torque_scale
    q2 = ((math.sqrt(1.0 + dmu_dx1 * dmu_dx1 + xdn * xdn) + abs(mu)) * xi2
          + phi2 + 1.0 + abs(w2) / w2_scale)
    psi2 = n2 / four_g2 + q2 * q2 / four_r2
    K2 = k2 + lam2 * psi2
    capped2 = K2 > K2_max
    K2 = K2_max if capped2 else K2
    u1 = -K2 * e2
    u = u1 + u2
    mu_ff_dot = 0.0
    if feedforward:
        mu_ff_dot = mu2_dot + xd_ddot / Ks_hat
        u += (Jm_hat * mu_ff_dot + Bm_hat * mu_ff) / Km_hat
    ez2 = aftc._dead_zone(e2, dz_e2)
    en2 = ez2 / e2_scale
    drive2 = 0.0 if capped2 else psi2 * (en2 * en2)
    sgn_ff = 0.0
    if friction_rate > 0.0:
        sgn_ff = math.tanh(mu_ff / friction_smoothing)
        u += Tc_hat * sgn_ff / Km_hat

    saturated = not (-voltage_limit <= u <= voltage_limit)
    u_out = control_input.clamp(u, voltage_limit) if math.isfinite(u) else 0.0
    if saturated:
        s[6] += 1.0
    elif adapt:
        lam1 = aftc._leaky_update(lam1, Gamma1, drive1, sigma1, lambda10, dt)
        lam2 = aftc._leaky_update(lam2, Gamma2, drive2, sigma2, lambda20, dt)
        s[0] = min(max(lam1, 0.0), lambda_max)
        s[1] = min(max(lam2, 0.0), lambda_max)
        if friction_rate > 0.0:
            tc = Tc_hat - friction_rate * ez2 * sgn_ff * dt
            s[2] = min(max(tc, 0.0), friction_max)
        if feedforward:                                             # _adapt_model
            b, sig = model_bound, model_leakage
            if rate_Jm > 0.0:
                j = Jm_hat - rate_Jm * (mu_ff_dot * ez2 + sig * (Jm_hat - Jm_nom)) * dt
                s[3] = min(max(j, Jm_nom * (1.0 - b)), Jm_nom * (1.0 + b))
            if rate_Bm > 0.0:
                bm = Bm_hat - rate_Bm * (mu_ff * ez2 + sig * (Bm_hat - Bm_nom)) * dt
                s[4] = min(max(bm, Bm_nom * (1.0 - b)), Bm_nom * (1.0 + b))
            if rate_Km > 0.0:
                kk = kappa_hat - rate_Km * (x1 * ez2 / Km_hat + sig * (kappa_hat - 1.0)) * dt
                s[5] = min(max(kk, 1.0 - b), 1.0 + b)
    row = out[k]
    row[0], row[1], row[2], row[3], row[4], row[5] = xd, x1, e1, e2, mu, omega_a_hat
    row[6], row[7], row[8], row[9], row[10], row[11] = s[0], s[1], K1, K2, psi1, psi2
    row[12], row[13], row[14], row[15], row[16], row[17] = s[2], u_out, s[3], s[4], s[5], q1
    row[18], row[19], row[20], row[21], row[22], row[23] = q2, w2, dmu_dx1, dmu_dxd, dmu_dlam1, xd_dot
    return u_out


_DEPENDENCIES = (aftc, control_input, fuzzy)


_registered: list = []


def register() -> None:
    """Let compiled code call ``step`` and the controller's helpers it calls (once a
    process; here, not where they are defined, so that importing the law does not
    import numba)."""
    if not _registered:
        for fn in (fuzzy.scale, fuzzy.norm_sq_1d, fuzzy.norm_sq_1d_with_derivative,
                   aftc._dead_zone, aftc._leaky_update, control_input.clamp, step):
            jit.register_jitable(fn)
        _registered.append(True)


def _compile():
    """The compiled ``step``, or None without numba or with PTSS_NO_JIT set."""
    if not jit.enabled():
        return None
    register()
    return jit.njit('f8(f8[::1], f8[::1], f8[::1], f8[:, ::1], i8, f8, f8, f8, f8, f8, f8, b1, f8)',
                    cache=jit.cacheable(sys.modules[__name__], _DEPENDENCIES))(step)


_compiled: list = []


def available():
    """The compiled step (compiled at the first call, from numba's cache after the first
    time; about 3 s, then 0.2 s), or None without numba or with PTSS_NO_JIT set."""
    if not _compiled:
        _compiled.append(_compile())
    return _compiled[0]
