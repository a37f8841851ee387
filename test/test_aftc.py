"""The AFTC law itself (ptss_aftc.control.aftc), checked against Eq. (25)-(56) recomputed here.

Nothing below calls ptss_aftc.control.fuzzy: the memberships, the rule grid and ||ξ||² are
rebuilt from Eq. (8), (11), (12) (seven Gaussians at -3..3, h = 1/(2·sqrt(2 ln 2)));
||ξ||² is summed over the full rule grid by brute force (7 rules for ξ1, 7^5 = 16807
for ξ2), not by the product formula the controller uses. The controller's internals
are then compared with these values at rel 1e-9 (floating-point round-off only).
"""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from ptss_aftc import jit
from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, PAPER_GAINS, AftcGains, NominalModel
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import ControlInput, ControllerInputError
from ptss_aftc.control.margins import design_bounds
from ptss_aftc.control.registry import make_controller

DT = 1.0 / 2000.0
CENTRES = np.arange(-3.0, 4.0)                     # NB..PB, Eq. (12)
H = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))  # 0.4247: neighbours cross at 0.5
REL = 1e-9

# Below the loop-gain bound: no delay to tolerate, so the box is wide, and λ̂1 small.
BELOW_BOUND_GAINS = replace(DEFAULT_GAINS, loop_delay=0, lambda10=0.05)


def mu_k(z: float) -> np.ndarray:
    """The seven Gaussian memberships of one scaled input, Eq. (12)."""
    return np.exp(-(z - CENTRES) ** 2 / (2.0 * H * H))


def scaled(value: float, span: float) -> float:
    """Decision 3: the physical span mapped onto the universe [-3, 3], clipped."""
    return float(np.clip(3.0 * value / span, -3.0, 3.0))


def xi_norm_sq_brute(zs: list[float]) -> float:
    """||ξ(z)||² of Eq. (8) over every rule of the full grid (7^n rules)."""
    w = np.ones(())
    for z in zs:
        w = np.multiply.outer(w, mu_k(z))        # firing strength Π_j μ_{i_j}(z_j) of each rule
    xi = w.ravel() / w.sum()
    return float(xi @ xi)


def dxi1_sq_dz(z: float) -> float:
    """d||ξ1||²/dz for one input, ||ξ1||² = Σμ²/(Σμ)², dμ_k/dz = -(z - b_k)/h²·μ_k."""
    m = mu_k(z)
    dm = -(z - CENTRES) / (H * H) * m
    s1, s2 = m.sum(), (m * m).sum()
    return float((2.0 * (m * dm).sum() * s1 - 2.0 * s2 * dm.sum()) / s1 ** 3)


def expected_internals(g: AftcGains, k1: float, K1_max: float, lam1: float, x1: float,
                       x2: float, xd: float, xd_dot: float, mu2: float,
                       mu2_dot: float) -> dict[str, float]:
    """ψ1, q1, μ, its partial derivatives, w2, q2, ψ2 from the equations.

    k1: the base gain in use (the box's lower corner with D2); K1_max: the bound on
    K1 = k1 + λ̂1ψ1 (inf without D2); on the bound μ1 = -K1_max·e1 and λ̂1 is not
    driven (D5). mu2, mu2_dot: the synchronization term (28) and its rate.
    """
    e1 = x1 - xd                                                  # Eq. (25)
    n1 = xi_norm_sq_brute([scaled(x1, g.span_x1)])
    q1 = (1.0 + abs(xd) / g.torque_scale) * math.sqrt(n1) + 1.0 + g.phi1 \
        + abs(xd_dot) / g.rate_scale
    psi1 = n1 / (4.0 * g.gamma1 ** 2) + q1 ** 2 / (4.0 * g.rho1 ** 2)
    K1 = k1 + lam1 * psi1
    capped = K1 > K1_max
    mu = -min(K1, K1_max) * e1 + mu2                              # Eq. (36), (27)
    if g.feedforward:
        mu += xd_dot / NominalModel().Ks                           # D4: xd'/Ks_hat
    if capped:
        dmu_dlam1, lam1_dot, dmu_dx1, dmu_dxd = 0.0, 0.0, -K1_max, K1_max
    else:
        z1 = scaled(x1, g.span_x1)
        dn1_dx1 = dxi1_sq_dz(z1) * (3.0 / g.span_x1 if abs(z1) < 3.0 else 0.0)
        dxi1_dx1 = dn1_dx1 / (2.0 * math.sqrt(n1))
        dpsi1_dx1 = dn1_dx1 / (4.0 * g.gamma1 ** 2) \
            + 2.0 * q1 * (1.0 + abs(xd) / g.torque_scale) * dxi1_dx1 / (4.0 * g.rho1 ** 2)
        dpsi1_dxd = 2.0 * q1 * np.sign(xd) * math.sqrt(n1) / g.torque_scale / (4.0 * g.rho1 ** 2)
        dmu_dx1 = -K1 - lam1 * e1 * dpsi1_dx1
        dmu_dxd = K1 - lam1 * e1 * dpsi1_dxd
        dmu_dlam1 = -psi1 * e1
        ez = max(abs(e1) - g.dead_zone_e1, 0.0) / g.e1_scale     # D5 dead zone
        lam1_dot = g.Gamma1 * (psi1 * ez * ez - g.sigma1 * (lam1 - g.lambda10))  # Eq. (37)
    w2 = dmu_dlam1 * lam1_dot + dmu_dxd * xd_dot + mu2_dot         # Eq. (47)
    n2 = xi_norm_sq_brute([scaled(e1, g.span_e1), scaled(x2, g.span_x2),
                           scaled(dmu_dx1, g.span_dmu), scaled(xd, g.span_xd),
                           scaled(w2, g.span_w2)])
    q2 = (math.sqrt(1.0 + dmu_dx1 ** 2 + (xd / g.torque_scale) ** 2) + abs(mu)) * math.sqrt(n2) \
        + g.phi2 + 1.0 + abs(w2) / g.w2_scale                        # Eq. (54)
    psi2 = n2 / (4.0 * g.gamma2 ** 2) + q2 ** 2 / (4.0 * g.rho2 ** 2)
    return dict(e1=e1, q1=q1, psi1=psi1, mu=mu, dmu_dx1=dmu_dx1, dmu_dxd=dmu_dxd,
                dmu_dlam1=dmu_dlam1, w2=w2, q2=q2, psi2=psi2, lam1_dot=lam1_dot)


# (x1, x2, xd, xd_dot, λ̂1): N·m, rad/s, N·m, N·m/s, -; inside the universes and outside
# (x1 = 320 N·m clips at the torque sensor's range).
SAMPLES = [
    (12.0, 0.3, 10.0, 150.0, None),
    (-75.0, -1.2, -80.0, -2000.0, 0.9),
    (150.0, 2.5, 139.0, 500.0, 0.2),
    (-3.0, 0.05, 0.0, 0.0, 1.5),
    (320.0, -4.0, 40.0, -800.0, 0.4),
]


def _step(gains: AftcGains, x1: float, x2: float, xd: float, xd_dot: float,
          lam1: float | None = None, theta_d: float = 0.0, adapt: bool = True,
          ) -> AftcController:
    c = AftcController(gains, adapt=adapt)
    if lam1 is not None:
        c.state.lambda1_hat = lam1
    # θm = Tl/Ks_hat: the measured actuator angle of Eq. (16) is 0, as θd is.
    c.step(ControlInput(x1, x1 / NominalModel().Ks, x2, theta_d, xd, xd_dot), DT)
    return c


@pytest.mark.parametrize('preset', ['paper', 'default'])
@pytest.mark.parametrize('sample', SAMPLES)
def test_internals_follow_eq_36_to_56_recomputed_independently(preset, sample):
    gains = PAPER_GAINS if preset == 'paper' else DEFAULT_GAINS
    x1, x2, xd, xd_dot, lam1 = sample
    c = _step(gains, x1, x2, xd, xd_dot, lam1)
    got = c.internals()
    lam = gains.lambda10 if lam1 is None else lam1
    k1, K1_max = (c.bounds.k1, c.bounds.K1_max) if c.bounds else (gains.k1, math.inf)
    # The analytic xd' of a first sample is what the controller uses (no filter history,
    # so the D9 lead adds nothing): internals' xd_dot must be it.
    assert got['xd_dot'] == pytest.approx(xd_dot, rel=REL, abs=1e-12)
    mu2 = NominalModel().Ks / NominalModel().g1_min * got['omega_a_hat']   # Eq. (28)
    exp0 = expected_internals(gains, k1, K1_max, lam, x1, x2, xd, xd_dot, mu2, 0.0)
    # μ2' (the actuator model's acceleration) is the residual of Eq. (47); in the paper
    # preset the open-loop actuator model is at rest with θd = 0, so it is exactly 0.
    mu2_dot = got['w2'] - (exp0['dmu_dlam1'] * exp0['lam1_dot'] + exp0['dmu_dxd'] * xd_dot)
    if preset == 'paper':
        assert mu2 == 0.0 and mu2_dot == pytest.approx(0.0, abs=1e-9 * (1.0 + abs(got['w2'])))
        mu2_dot = 0.0
    exp = expected_internals(gains, k1, K1_max, lam, x1, x2, xd, xd_dot, mu2, mu2_dot)
    for key in ('e1', 'q1', 'psi1', 'mu', 'dmu_dx1', 'dmu_dxd', 'dmu_dlam1', 'w2', 'q2',
                'psi2'):
        assert got[key] == pytest.approx(exp[key], rel=REL, abs=1e-12), key
    assert got['K1'] == pytest.approx(min(k1 + lam * exp['psi1'], K1_max), rel=REL)
    assert got['e2'] == pytest.approx(x2 - exp['mu'], rel=REL, abs=1e-12)  # Eq. (26)


def test_paper_preset_w2_has_the_lambda1_term_of_eq_47():
    """∂μ/∂λ̂1 = -ψ1·e1 and λ̂1' = Γ1(ψ1e1² - σ1(λ̂1 - λ10)) (no dead zone, no bound): with
    xd' = 0 and the actuator at rest, w2 is their product alone."""
    x1, xd, lam1 = 30.0, 22.0, 0.7
    c = _step(PAPER_GAINS, x1, 0.0, xd, 0.0, lam1)
    got = c.internals()
    g = PAPER_GAINS
    e1 = x1 - xd
    psi1 = got['psi1']
    assert got['dmu_dlam1'] == pytest.approx(-psi1 * e1, rel=REL)
    lam1_dot = g.Gamma1 * (psi1 * e1 * e1 - g.sigma1 * (lam1 - g.lambda10))
    assert got['w2'] == pytest.approx(-psi1 * e1 * lam1_dot, rel=REL)


def _mu(gains: AftcGains, x1: float, xd: float, xd_dot: float, lam1: float) -> float:
    return _step(gains, x1, 0.4, xd, xd_dot, lam1).internals()['mu']


@pytest.mark.parametrize('gains', [PAPER_GAINS, BELOW_BOUND_GAINS], ids=['paper', 'below-bound'])
@pytest.mark.parametrize('x1, xd, xd_dot, lam1', [
    (40.0, 25.0, 300.0, 0.2),
    (-110.0, -90.0, -1200.0, 0.1),
    (5.0, -8.0, 0.0, 0.15),
])
def test_partial_derivatives_of_mu_match_central_differences(gains, x1, xd, xd_dot, lam1):
    """∂μ/∂x1 and ∂μ/∂xd by central differences of μ from fresh controllers in the same
    state. xd' is given analytically, so it is an independent input here (the D4 term
    xd'/Ks_hat does not move with xd)."""
    c = _step(gains, x1, 0.4, xd, xd_dot, lam1)
    got = c.internals()
    if c.bounds is not None:
        assert got['K1'] < c.bounds.K1_max  # the bound would make μ piecewise in K1
    h = 1e-3  # N·m; the error of a central difference is O(h²·μ''') ≈ 1e-8 here
    d_x1 = (_mu(gains, x1 + h, xd, xd_dot, lam1) - _mu(gains, x1 - h, xd, xd_dot, lam1)) / (2 * h)
    d_xd = (_mu(gains, x1, xd + h, xd_dot, lam1) - _mu(gains, x1, xd - h, xd_dot, lam1)) / (2 * h)
    assert got['dmu_dx1'] == pytest.approx(d_x1, rel=1e-6)
    assert got['dmu_dxd'] == pytest.approx(d_xd, rel=1e-6)


def test_psi1_changes_with_x1_as_the_fuzzy_basis_norm_does():
    """ψ1(150 N·m) - ψ1(0) is what ||ξ1(x1)||² of Eq. (8) gives; a basis replaced by a
    constant (fuzzy_basis=False holds ||ξ||² at 1) leaves ψ1 the same at both x1, so this
    test fails for it."""
    g = PAPER_GAINS
    xd = 0.0  # q1 = ||ξ1|| + 1 with xd = xd' = 0 (φ1 = 0)

    def psi1_expected(x1: float) -> float:
        n1 = xi_norm_sq_brute([scaled(x1, g.span_x1)])
        return n1 / (4 * g.gamma1 ** 2) + (math.sqrt(n1) + 1.0) ** 2 / (4 * g.rho1 ** 2)

    expected = psi1_expected(150.0) - psi1_expected(0.0)
    # z = 1.5 lies halfway between PS and PM: ||ξ1||² is at its minimum there, at z = 0
    # near its maximum, so the difference is large (about -0.25), not round-off.
    assert expected < -0.1
    on = [_step(g, x1, 0.0, xd, 0.0).internals()['psi1'] for x1 in (0.0, 150.0)]
    assert on[1] - on[0] == pytest.approx(expected, rel=1e-9)
    off = [_step(replace(g, fuzzy_basis=False), x1, 0.0, xd, 0.0).internals()['psi1']
           for x1 in (0.0, 150.0)]
    assert off[0] == off[1]  # the constant basis: the assertion above would fail
    assert off[1] - off[0] != pytest.approx(expected, rel=1e-9)


def _run_sustained_error(adapt: bool, steps: int) -> tuple[AftcController, list[float]]:
    """xd = 0, x1 = e1 = 2 N·m held, x2 = 0, actuator at rest, for ``steps`` samples."""
    c = AftcController(BELOW_BOUND_GAINS, adapt=adapt)
    x1 = 2.0
    K1 = []
    for _ in range(steps):
        c.step(ControlInput(x1, x1 / NominalModel().Ks, 0.0, 0.0, 0.0, 0.0), DT)
        K1.append(c.internals()['K1'])
    return c, K1


def test_sustained_error_beyond_dead_zone_raises_lambda1_and_k1_per_eq_37():
    """Below the bound, Eq. (37) with the D5 dead zone and ψ1 constant (x1, xd, xd' held)
    is linear: λ̂1(t) = λ* + (λ10 - λ*)·exp(-Γ1σ1 t), λ* = λ10 + ψ1·(|e1| - dz)²/σ1. A
    frozen λ̂ (adapt=False) stays at λ10 and K1 at k1 + λ10·ψ1."""
    g = BELOW_BOUND_GAINS
    steps = 1000  # 0.5 s: K1 rises from about 0.09 to 0.22, below K1_max = 0.33
    c, K1 = _run_sustained_error(True, steps)
    st = c.internals()
    assert math.isfinite(st['u'])
    assert c.state.saturated_steps == 0
    psi1 = st['psi1']
    ez = 2.0 - g.dead_zone_e1
    target = g.lambda10 + psi1 * ez * ez / g.sigma1
    lam_expected = target + (g.lambda10 - target) * math.exp(-g.Gamma1 * g.sigma1 * steps * DT)
    assert st['lambda1_hat'] == pytest.approx(lam_expected, rel=1e-9)
    # The K1 reported by the last step used λ̂1 before that step's update.
    lam_before = target + (g.lambda10 - target) * math.exp(-g.Gamma1 * g.sigma1 * (steps - 1) * DT)
    assert K1[-1] == pytest.approx(c.bounds.k1 + lam_before * psi1, rel=1e-9)
    assert max(K1) < c.bounds.K1_max  # never on the bound, where λ̂1 is not driven (D5)
    assert K1[-1] - K1[0] > 0.1 * c.bounds.k1  # a visible rise, not round-off

    frozen, K1_frozen = _run_sustained_error(False, steps)
    assert frozen.internals()['lambda1_hat'] == g.lambda10
    assert K1_frozen[-1] == pytest.approx(c.bounds.k1 + g.lambda10 * psi1, rel=1e-12)
    assert K1_frozen[-1] == K1_frozen[0]


def test_error_inside_the_dead_zone_does_not_drive_lambda1():
    """|e1| below dead_zone_e1: Eq. (37) has only its leakage, λ̂1 stays at λ10."""
    c = AftcController(BELOW_BOUND_GAINS)
    for _ in range(200):
        c.step(ControlInput(0.5, 0.5 / NominalModel().Ks, 0.0, 0.0, 0.0, 0.0), DT)
    assert c.internals()['lambda1_hat'] == pytest.approx(BELOW_BOUND_GAINS.lambda10, rel=1e-12)


# --- the law on single samples: saturation, adaptation, dead zone, synchronization ------

def test_aftc_adaptive_estimates_freeze_while_saturated():
    # Decision 8: a step whose computed voltage is beyond the limit moves no estimate.
    for gains in (PAPER_GAINS, replace(DEFAULT_GAINS, loop_delay=0, lambda10=0.05)):
        c = AftcController(gains, voltage_limit=0.01)
        saturated = 0
        for _ in range(100):
            before = (c.state.lambda1_hat, c.state.lambda2_hat, c.state.Tc_hat,
                      c.state.Jm_hat, c.state.Bm_hat, c.state.kappa_hat)
            n = c.state.saturated_steps
            c.step(ControlInput(50.0, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
            if c.state.saturated_steps > n:
                saturated += 1
                assert (c.state.lambda1_hat, c.state.lambda2_hat, c.state.Tc_hat,
                        c.state.Jm_hat, c.state.Bm_hat, c.state.kappa_hat) == before
        assert saturated >= 90


def test_aftc_adaptive_estimate_grows_with_error_and_reset_restores_it():
    c = AftcController(PAPER_GAINS)
    lam0 = c.internals()['lambda1_hat']
    for _ in range(200):
        c.step(ControlInput(0.2, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    assert c.internals()['lambda1_hat'] > lam0
    c.reset()
    assert c.internals()['lambda1_hat'] == lam0


def _lambda1_after(gains, e1: float, steps: int = 200) -> float:
    c = AftcController(gains)
    for _ in range(steps):
        c.step(ControlInput(e1, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    return c.internals()['lambda1_hat']


def test_default_lambda1_ignores_errors_inside_the_dead_zone_and_grows_outside_it():
    # Below its bound (small λ10, the wide box of loop_delay 0), λ̂1 grows only with
    # |e1| beyond dead_zone_e1 (the sensor-noise band).
    g = replace(DEFAULT_GAINS, lambda10=0.05, loop_delay=0)
    inside = 0.5 * g.dead_zone_e1
    assert _lambda1_after(g, inside) <= g.lambda10
    assert _lambda1_after(g, 3.0 * g.dead_zone_e1) > g.lambda10


def test_default_lambda1_does_not_wind_up_while_its_loop_gain_is_on_the_bound():
    # λ10 puts K1 on its delay-derived bound: a large error must not push λ̂1 further.
    g = DEFAULT_GAINS
    c = AftcController(g)
    assert g.k1 + g.lambda10 * 0.8 > c.bounds.K1_max
    assert _lambda1_after(g, 5.0) <= g.lambda10


def test_aftc_voltage_opposes_a_torque_excess():
    # Tl above xd at rest: e1 > 0, μ1 < 0, the motor is driven back (u below u2 = x1/Km).
    c = AftcController()
    u = c.step(ControlInput(5.0, 0.0, 0.0, 0.0, 0.0, 0.0), 5e-4)
    assert u < 5.0 / 37.7


def test_aftc_velocity_synchronization_drives_the_motor_with_the_actuator():
    # θd ramps: the actuator model's velocity makes μ2 > 0, so u > 0 with no torque error.
    c = AftcController(PAPER_GAINS)
    for k in range(200):
        u = c.step(ControlInput(0.0, 0.0, 0.0, 0.001 * k, 0.0, 0.0), 5e-4)
    assert c.internals()['omega_a_hat'] > 0.0
    assert u > 0.0


def _xd_dot_on_a_ramp(gains, held_at: int | None) -> np.ndarray:
    """The controller's xd' (N·m/s) on the ramp xd = 1000·t N·m at 2 kHz, the sample of
    tick ``held_at`` replaced by the one before it (a message that came late)."""
    c, dt, out = AftcController(gains), 5e-4, []
    for k in range(400):
        xd = 1000.0 * dt * (k - 1 if k == held_at else k)
        c.step(ControlInput(xd, 0.0, 0.0, 0.0, xd), dt)
        out.append(c.internals()['xd_dot'])
    return np.array(out)


def test_d11_takes_a_held_reference_sample_as_late_and_keeps_the_rate():
    # On a ramp the filtered rate settles at the slope, 1000 N·m/s; a held sample gives a
    # plain filtered difference the inputs 0, then twice the slope: through the 100 Hz
    # filter of decision 6 (a = 1 - exp(-2π·100·T) = 0.27) the rate dips to 730, then
    # rises to 1073 N·m/s.
    base = replace(DEFAULT_GAINS, reference_lead=False)
    clean = _xd_dot_on_a_ramp(base, None)
    assert clean[-1] == pytest.approx(1000.0, rel=1e-9)
    held = _xd_dot_on_a_ramp(base, 300)
    np.testing.assert_allclose(held[250:], 1000.0, rtol=1e-9)
    plain = _xd_dot_on_a_ramp(replace(base, reference_cutoff_hz=0.0), 300)
    assert plain[-1] == pytest.approx(1000.0, rel=1e-6)
    assert np.min(plain[290:]) < 750.0 and np.max(plain[290:]) > 1050.0


def test_aftc_refuses_an_unstable_actuator_model():
    with pytest.raises(ValueError, match='unstable'):
        AftcController(model=NominalModel(actuator_num=(1.0,), actuator_den=(1.0, -5.0)))


def test_paper_preset_leaves_every_deviation_off():
    # docs/deviations.md: preset `paper` is the printed law; each of D1-D11 is a switch or
    # a gain at its neutral value there (D1: the printed k1, k2 of Section 5.1).
    g = PAPER_GAINS
    assert (g.k1, g.k2) == (1.1, 0.5)                                           # D1
    assert not g.bound_gains                                                     # D2
    assert (g.torque_scale, g.rate_scale, g.w2_scale, g.e1_scale, g.e2_scale) == (1, 1, 1, 1, 1)  # D3
    assert not g.feedforward                                                     # D4
    assert (g.dead_zone_e1, g.dead_zone_e2, g.lambda_max) == (0.0, 0.0, math.inf)  # D5
    assert g.observer_bandwidth == 0.0                                           # D6
    assert g.friction_rate == 0.0                                                # D7
    assert g.adapt_rate_Jm == g.adapt_rate_Bm == g.adapt_rate_Km == 0.0          # D8
    assert not g.reference_lead and g.align_samples == 0.0                       # D9, D10
    assert g.reference_cutoff_hz == 0.0 and g.inertia_regressor_scale == 0.0     # D11
    assert g.velocity_sync and g.fuzzy_basis


# --- the object API: backends, refused inputs ---------------------------------------------

BACKENDS = ['python', pytest.param('compiled', marks=pytest.mark.skipif(
    jit.njit is None, reason='numba is not installed'))]


def test_the_backend_is_its_argument_and_auto_heeds_ptss_no_jit(monkeypatch):
    assert AftcController(backend='python').backend == 'python'
    monkeypatch.setenv('PTSS_NO_JIT', '1')
    assert AftcController().backend == make_controller('aftc').backend == 'python'
    if jit.njit is not None:
        assert AftcController(backend='compiled').backend == 'compiled'
        monkeypatch.delenv('PTSS_NO_JIT')
        assert AftcController().backend == make_controller('aftc').backend == 'compiled'
    with pytest.raises(ValueError, match='backend'):
        AftcController(backend='numba')


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_refused_input_raises_the_controllers_error_and_changes_nothing(backend):
    c, ref = AftcController(backend=backend), AftcController(backend=backend)
    first, then = ControlInput(1.0, 0.0, 0.1, 0.01, 0.5), ControlInput(2.0, 1e-4, 0.2, 0.02, 1.0)
    c.step(first, DT), ref.step(first, DT)
    nan, inf = math.nan, math.inf
    for bad, dt, name in [(ControlInput(nan, 0.0, 0.0, 0.0, 0.0), DT, 'torque'),
                          (ControlInput(1.0, 0.0, inf, 0.0, 0.0), DT, 'omega_m'),
                          (ControlInput(1.0, 0.0, 0.0, None, 0.0), DT, 'theta_d'),
                          (ControlInput(1.0, 0.0, 0.0, 0.0, 0.0, -inf), DT, 'xd_dot'),
                          (first, 0.0, 'dt'), (first, -DT, 'dt'), (first, nan, 'dt'),
                          (first, None, 'dt')]:
        with pytest.raises(ControllerInputError, match=name):
            c.step(bad, dt)
    assert c.state == ref.state
    assert c.step(then, DT) == ref.step(then, DT)


@pytest.mark.parametrize('backend', BACKENDS)
def test_finite_inputs_whose_sum_overflows_are_stepped(backend):
    u = AftcController(backend=backend).step(ControlInput(1.7e308, 1.7e308, 0.0, 0.0, 0.0), DT)
    assert abs(u) <= 10.0


# --- loop_delay auto (ptss_aftc.control.loop_delay) ------------------------------------

def _box(delay):
    m, g = NominalModel(), DEFAULT_GAINS
    return design_bounds(delay, 2000.0, m.Km, m.Ks, m.Jm, m.Bm, g.k1, g.k2, g.gain_margin_db,
                         g.phase_margin_deg)


def test_auto_is_designed_for_the_latency_it_is_given_and_a_number_wins():
    assert DEFAULT_GAINS.loop_delay == 'auto'
    assert AftcController().loop_delay == 0 and AftcController().bounds == _box(0)
    c = AftcController(latency=3)
    assert c.loop_delay == 3 and c.bounds == _box(3)
    c.latency = 1  # designed again
    assert c.loop_delay == 1 and c.bounds == _box(1)
    fixed = AftcController(replace(DEFAULT_GAINS, loop_delay=4), latency=1)
    fixed.latency = 2
    assert fixed.loop_delay == 4 and fixed.bounds == _box(4)
    with pytest.raises(ValueError, match='latency'):
        AftcController(latency=-1)


def _steps(c, n=400):
    inputs = [ControlInput(5.0 * math.sin(0.01 * k), 0.0, 0.0, 0.0,
                           20.0 * math.sin(2 * math.pi * 6.0 * k / 2000.0)) for k in range(n)]
    return [c.step(i, 5e-4) for i in inputs]


def test_a_prepared_design_is_the_law_designed_in_place_once_installed():
    # The node designs the box elsewhere and swaps the packed law in between ticks.
    c, ref = AftcController(latency=6), AftcController(latency=2)
    d = c.prepared(2, _box(2))
    assert c.loop_delay == 6  # not in use until installed
    assert c.install(d) and c.loop_delay == c.latency == 2 and c.bounds == _box(2)
    assert _steps(c) == _steps(ref)  # the D2 box and the D9 lead both at 2 samples


def test_a_prepared_design_is_refused_once_the_gains_changed():
    c = AftcController(latency=6)
    d = c.prepared(2, _box(2))
    c.retune(replace(DEFAULT_GAINS, k2=0.1), LoopSettings(latency=6))
    assert not c.install(d) and c.loop_delay == 6 and c.gains.k2 == 0.1
    c.voltage_limit = 5.0
    d = c.prepared(2, _box(2))
    assert c.install(d) and max(abs(u) for u in _steps(c)) <= 5.0  # the limit carried over
