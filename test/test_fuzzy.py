"""The T-S fuzzy basis (Eq. 8-12) against facts that do not depend on the code."""
from itertools import product
import math
import random

import numpy as np
import pytest

from ptss_aftc.control import fuzzy


def brute_force_basis(zs: list[float]) -> np.ndarray:
    """ξ(z) of Eq. (8) over every rule of the full 7^n grid, from Eq. (12)'s Gaussians."""
    mus = [[math.exp(-(z - b) ** 2 / (2 * fuzzy.H ** 2)) for b in fuzzy.CENTERS] for z in zs]
    w = np.array([math.prod(m[i] for m, i in zip(mus, idx))
                  for idx in product(range(7), repeat=len(zs))])
    return w / w.sum()


def test_memberships_peak_at_their_centres():
    for k, b in enumerate(fuzzy.CENTERS):
        mu = fuzzy.memberships(b)
        assert mu[k] == pytest.approx(1.0)
        assert max(mu) == mu[k]


def test_neighbouring_memberships_cross_at_one_half():
    for left, right in zip(fuzzy.CENTERS, fuzzy.CENTERS[1:]):
        mid = 0.5 * (left + right)
        mu = fuzzy.memberships(mid)
        i = fuzzy.CENTERS.index(left)
        assert mu[i] == pytest.approx(0.5, abs=1e-4)
        assert mu[i + 1] == pytest.approx(0.5, abs=1e-4)


@pytest.mark.parametrize('n', [1, 2, 3, 4])
def test_product_formula_equals_brute_force_grid(n):
    rng = random.Random(10 + n)
    for _ in range(10):
        z = [rng.uniform(-3.0, 3.0) for _ in range(n)]
        brute = float(np.sum(brute_force_basis(z) ** 2))
        assert math.prod(fuzzy.norm_sq_1d(zj) for zj in z) == pytest.approx(brute, rel=1e-12)


def test_norm_derivative_matches_finite_difference():
    for z in np.linspace(-2.9, 2.9, 23):
        n, d = fuzzy.norm_sq_1d_with_derivative(z)
        assert n == pytest.approx(fuzzy.norm_sq_1d(z), rel=1e-12)
        h = 1e-6
        fd = (fuzzy.norm_sq_1d(z + h) - fuzzy.norm_sq_1d(z - h)) / (2 * h)
        assert d == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_scale_maps_span_onto_universe_and_clips():
    assert fuzzy.scale(150.0, 300.0) == pytest.approx(1.5)
    assert fuzzy.scale(-1e9, 300.0) == -3.0
    assert fuzzy.scale(1e9, 300.0) == 3.0


def test_width_gives_half_membership_halfway():
    assert math.exp(-0.25 / (2 * fuzzy.H ** 2)) == pytest.approx(0.5)
    assert fuzzy.H == pytest.approx(0.4247, abs=1e-4)


def test_norm_factor_equals_direct_gaussian_sums_across_the_universe():
    for z in np.linspace(-3.0, 3.0, 121):
        mu = [math.exp(-(z - b) ** 2 / (2 * fuzzy.H ** 2)) for b in fuzzy.CENTERS]
        assert fuzzy.norm_sq_1d(z) == pytest.approx(
            sum(m * m for m in mu) / sum(mu) ** 2, rel=1e-12)
