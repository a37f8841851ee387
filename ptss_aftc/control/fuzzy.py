"""T-S fuzzy basis of the paper (Eq. 8, 11, 12) and the norm the AFTC law needs.

Seven Gaussian membership functions per input, NB..PB centred at -3..3, width
h = 1/(2·sqrt(2 ln 2)) so that neighbours cross at 0.5. For the full rule grid (all
7^n label combinations) the squared norm of the basis vector factorizes exactly:

    ||ξ(z)||² = Π_j ( Σ_k μ_k(z_j)² / (Σ_k μ_k(z_j))² )

so its cost is 7 exponentials per input, not 7^n; the AFTC multiplies the factors
:func:`norm_sq_1d` of its inputs. Plain Python (math); no ROS.
"""
from __future__ import annotations

import math

__all__ = ['CENTERS', 'LABELS', 'H', 'UNIVERSE', 'memberships', 'scale', 'norm_sq_1d',
           'norm_sq_1d_with_derivative']

CENTERS: tuple[float, ...] = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
LABELS: tuple[str, ...] = ('NB', 'NM', 'NS', 'ZE', 'PS', 'PM', 'PB')
H: float = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))  # 0.42466: μ = 0.5 halfway
UNIVERSE: float = 3.0
_INV_2H2 = 1.0 / (2.0 * H * H)


def memberships(z: float) -> list[float]:
    """μ_k(z) for the seven labels, Eq. (12): exp(-(z - b_k)² / (2 h²))."""
    return [math.exp(-(z - b) * (z - b) * _INV_2H2) for b in CENTERS]


def scale(value: float, span: float) -> float:
    """Map a physical value into the universe [-3, 3]: 3·value/span, clipped."""
    z = UNIVERSE * value / span
    return UNIVERSE if z > UNIVERSE else (-UNIVERSE if z < -UNIVERSE else z)


_C = _INV_2H2
_Q = math.exp(-_C)  # μ_k / μ_{k-1} = r · q^(2k-1) for unit-spaced centres
_Q2 = _Q * _Q


def norm_sq_1d(z: float) -> float:
    """Σμ²/(Σμ)² for one input z (scaled, dimensionless): the factor of the product formula.

    The seven μ_k(z) come from two exponentials, as the centres are unit-spaced: with
    d = z - b_0 and c = 1/(2h²), μ_0 = exp(-c d²) and μ_k = μ_(k-1) · r_k, where
    r_1 = exp(2 c d)·q and r_(k+1) = r_k·q², q = exp(-c) (the AFTC calls this five times
    a tick).
    """
    d = z - CENTERS[0]
    m = math.exp(-_C * d * d)
    step = math.exp(2.0 * _C * d) * _Q
    s1, s2 = m, m * m
    for _ in range(6):
        m *= step
        step *= _Q2
        s1 += m
        s2 += m * m
    return s2 / (s1 * s1)


def norm_sq_1d_with_derivative(z: float) -> tuple[float, float]:
    """(Σμ²/(Σμ)², its derivative d/dz), with dμ_k/dz = -(z - b_k)/h² · μ_k.

    The memberships come from the recursion of :func:`norm_sq_1d`, advanced in the loop.
    """
    d = z - CENTERS[0]
    m = math.exp(-_C * d * d)
    step = math.exp(2.0 * _C * d) * _Q
    s1 = s2 = d1 = d2 = 0.0
    for b in CENTERS:
        dm = -(z - b) * 2.0 * _C * m
        s1 += m
        s2 += m * m
        d1 += dm
        d2 += 2.0 * m * dm
        m *= step
        step *= _Q2
    inv = 1.0 / s1
    return s2 * inv * inv, (d2 * s1 - 2.0 * s2 * d1) * inv * inv * inv
