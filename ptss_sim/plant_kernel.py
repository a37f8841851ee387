"""The plant's inner loops, compiled by numba where it is installed: the RK4 integration
of Eq. (15) over one held control period, and the actuator's exact state update.

Each function is written once, in plain Python. Without numba they run as they are;
with numba (``pip install numba``, or Debian/Ubuntu's python3-numba) ``compiled`` holds
their machine-code versions, compiled once and cached beside this file. Both versions
do the same IEEE operations in the same order (no fast-math, no reassociation), so a
run gives the same numbers either way (test_plant_kernel.py compares them over whole
batch runs). ``PTSS_NO_JIT=1`` in the environment selects the Python versions.
No ROS.
"""
from __future__ import annotations

from math import exp, tanh

from ptss_aftc import jit
from ptss_aftc.jit import register_jitable


@register_jitable
def stribeck_torque(omega: float, tc: float, ts_minus_tc: float, omega_s: float,
                    epsilon: float) -> float:
    """Friction Tf(ω) = (Tc + (Ts - Tc) exp(-(ω/ωs)²)) tanh(ω/ε) in N·m at the motor
    velocity ω (rad/s); Tc and Ts - Tc in N·m, ωs and ε in rad/s (FrictionParams).

    Plain arguments, not a FrictionParams, because the RK4 loop calls it four times a
    sub-step: an attribute lookup per term would cost more than the formula.
    """
    w = omega / omega_s
    return (tc + ts_minus_tc * exp(-w * w)) * tanh(omega / epsilon)


@register_jitable
def rk4_held(th: float, om: float, path, tm: float, bm: float, ks: float, jm: float,
             tc: float, dts: float, ws: float, eps: float, h: float) -> tuple[float, float]:
    """(θm, ωm) after len(path) // 2 RK4 sub-steps of h s from (th, om), the motor torque
    ``tm`` = Km u + Td held; ``path`` holds θa at every stage instant (sub-step ends and
    midpoints, 2n + 1 values). Classic RK4 with the acceleration of Eq. (15) written out
    at each stage: Jm ω' = Tm - Bm ω - Ks (θm - θa) - Tf(ω).
    """
    half = 0.5 * h
    a0 = path[0]
    for i in range(len(path) // 2):
        am = path[2 * i + 1]
        a1 = path[2 * i + 2]
        k1w = (tm - bm * om - ks * (th - a0) - stribeck_torque(om, tc, dts, ws, eps)) / jm
        k2t = om + half * k1w
        k2w = (tm - bm * k2t - ks * (th + half * om - am)
               - stribeck_torque(k2t, tc, dts, ws, eps)) / jm
        k3t = om + half * k2w
        k3w = (tm - bm * k3t - ks * (th + half * k2t - am)
               - stribeck_torque(k3t, tc, dts, ws, eps)) / jm
        k4t = om + h * k3w
        k4w = (tm - bm * k4t - ks * (th + h * k3t - a1)
               - stribeck_torque(k4t, tc, dts, ws, eps)) / jm
        th += h * (om + 2.0 * k2t + 2.0 * k3t + k4t) / 6.0
        om += h * (k1w + 2.0 * k2w + 2.0 * k3w + k4w) / 6.0
        a0 = a1
    return th, om


@register_jitable
def lti_held(x, u: float, maps, gains, ad, bd, c, du, path, x_next, out) -> None:
    """One exact step of x' = A x + B u with u held: ``path[i]`` = maps[i]·x + gains[i] u
    (the output at evenly spaced instants of the step), ``x_next`` = Ad x + Bd u, and
    ``out[j]`` = c[j]·x_next + du[j] u (y and y' at the step's end). Products are summed
    left to right, as ``sum`` of floats does in Python 3.11; writes into the last three
    arrays.
    """
    n = x.shape[0]
    for i in range(maps.shape[0]):
        acc = maps[i, 0] * x[0]
        for j in range(1, n):
            acc += maps[i, j] * x[j]
        path[i] = acc + gains[i] * u
    for i in range(n):
        acc = ad[i, 0] * x[0]
        for j in range(1, n):
            acc += ad[i, j] * x[j]
        x_next[i] = acc + bd[i] * u
    for i in range(c.shape[0]):
        acc = c[i, 0] * x_next[0]
        for j in range(1, n):
            acc += c[i, j] * x_next[j]
        out[i] = acc + du[i] * u


# Compiled at import for these types (from the cache after the first time), not at the
# first call: a node's first plant step must not stall for the compiler.
_SIGNATURES = {
    'rk4_held': 'UniTuple(f8, 2)(f8, f8, f8[::1], f8, f8, f8, f8, f8, f8, f8, f8, f8)',
    'lti_held': 'void(f8[::1], f8, f8[:, ::1], f8[::1], f8[:, ::1], f8[::1], f8[:, ::1], '
                'f8[::1], f8[::1], f8[::1], f8[::1])',
}


def _compile():
    """{name: compiled function}, or None without numba or with PTSS_NO_JIT set."""
    if not jit.enabled():
        return None
    return {name: jit.njit(sig, cache=True)(globals()[name]) for name, sig in _SIGNATURES.items()}


compiled = _compile()
