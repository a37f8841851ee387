"""The "true" actuation system the load simulator is bolted to.

A stiff kinematic source: θa = G(s)·θd, not back-driven by the load. The default G
is the paper's 5th-order frequency-sweep model taken literally (reconstructed from
the garbled text; stable, DC gain 7/6, close to Ga(s) only below ~40 rad/s); any
proper transfer function can replace it, and ``fixed_shaft`` holds θa = 0 for the
static loading tests. Plain numpy; no ROS.
"""
from __future__ import annotations

from functools import lru_cache
import math
from typing import Callable

import numpy as np

from ptss_aftc.control.lti import DiscreteLti, TransferFunction
from ptss_aftc.errors import PtssError
from ptss_sim import plant_kernel

__all__ = ['G5_NUM', 'G5_DEN', 'ActuatorError', 'Actuator']

G5_NUM: tuple[float, ...] = (3.4e9, 2.0e13, 2.8e16)
G5_DEN: tuple[float, ...] = (1.0, 4.8e4, 1.2e8, 6.7e11, 5.8e14, 2.4e16)


class ActuatorError(PtssError, ValueError):
    """An actuator model that cannot be simulated (unstable, or not finite once
    discretized)."""


class Actuator:
    """θa, ωa from the command θd, advanced exactly for a command held over each step."""

    def __init__(self, num=G5_NUM, den=G5_DEN, fixed_shaft: bool = False):
        """G(s) = num(s)/den(s), coefficients highest power first; ``fixed_shaft`` holds
        θa = 0 whatever the command.

        Raises:
            ActuatorError: an unstable G(s).
        """
        self.fixed_shaft = fixed_shaft
        self.tf = TransferFunction.from_coefficients(num, den)
        if not self.tf.is_stable():
            raise ActuatorError(f'actuator model {num}/{den} is unstable: poles {self.tf.poles()}')
        self._sys: DiscreteLti | None = None
        self._maps: list[tuple[list[float], float]] = []
        self._advance: Callable[[list[float], float], tuple] | None = None
        self._arrays: tuple[np.ndarray, ...] = ()
        self.theta_a = 0.0
        self.omega_a = 0.0

    @classmethod
    def fifth_order(cls) -> 'Actuator':
        return cls(G5_NUM, G5_DEN)

    @classmethod
    def shaft_fixed(cls) -> 'Actuator':
        return cls(fixed_shaft=True)

    def reset(self) -> None:
        if self._sys is not None:
            self._sys.reset()
        self.theta_a = self.omega_a = 0.0

    def _system(self, dt: float, points: int) -> DiscreteLti:
        if self._sys is None or abs(self._sys.dt - dt) > 1e-12 * dt or len(self._maps) != points:
            x = None if self._sys is None else self._sys.x
            self._sys = DiscreteLti(self.tf, dt)
            if x is not None:
                self._sys.x = x
            self._maps, self._advance, self._arrays = _held_step(self.tf, self._sys.dt, points)
        return self._sys

    def pack(self, dt: float, points: int) -> tuple[np.ndarray, ...]:
        """(x, maps, gains, ad, bd, c, du): the model's state and the arrays of
        ``plant_kernel.lti_held`` for a step of dt (s) with ``points`` instants, for code
        that steps the actuator elsewhere (ptss_sim.loop_kernel); zeros of one state for
        a fixed shaft. :meth:`unpack` takes the state back."""
        if self.fixed_shaft:
            return (np.zeros(1), np.zeros((points, 1)), np.zeros(points), np.zeros((1, 1)),
                    np.zeros(1), np.zeros((2, 1)), np.zeros(2))
        sys = self._system(dt, points)
        return (np.array(sys.x, dtype=float), *self._arrays)

    def unpack(self, x) -> None:
        """The model's state, as :meth:`pack` gives it, back into the model that
        :meth:`pack` discretized (θa and ωa are attributes)."""
        if not self.fixed_shaft:
            self._sys.x = x

    def step(self, theta_d: float, dt: float) -> tuple[float, float]:
        """Advance dt holding θd (rad); return (θa, ωa) in rad, rad/s."""
        return self.advance(theta_d, dt, 0)[1:]

    def advance(self, theta_d: float, dt: float, points: int) -> tuple[list[float], float, float]:
        """Advance dt holding θd; return θa at ``points`` instants evenly spaced over
        [t, t + dt] (exact, for an integrator's stages), and (θa, ωa) at t + dt.

        Raises:
            ActuatorError: the model's discretization at this dt is not finite.
        """
        if self.fixed_shaft:
            return [0.0] * points, 0.0, 0.0
        sys = self._system(dt, points)
        kernel = plant_kernel.compiled
        if kernel is None:
            path, sys.x, y, yd = self._advance(sys.x, float(theta_d))
        else:  # the same arithmetic, compiled (plant_kernel.lti_held)
            x = sys.x if isinstance(sys.x, np.ndarray) else np.array(sys.x, dtype=float)
            path, x_next, out = np.empty(points), np.empty(len(x)), np.empty(2)
            kernel['lti_held'](x, float(theta_d), *self._arrays, path, x_next, out)
            sys.x, y, yd = x_next, float(out[0]), float(out[1])
        self.theta_a, self.omega_a = y, yd
        return path, y, yd


@lru_cache(maxsize=32)
def _held_step(tf: TransferFunction, dt: float, points: int
               ) -> tuple[list[tuple[list[float], float]], Callable, tuple[np.ndarray, ...]]:
    """(stage maps, ``_compile_advance``'s function, ``_kernel_arrays``) of a step of dt
    held with ``points`` stage instants: they depend on the model alone, so every
    actuator of one model and step shares them (read only), computed once per process
    (a 2 kHz step's 21 maps cost 21 matrix exponentials, its function a compile)."""
    sys = DiscreteLti(tf, dt)
    maps = sys.held_output_maps([dt * j / (points - 1) for j in range(points)] if points > 1
                                else [])
    return maps, _compile_advance(maps, sys), _kernel_arrays(maps, sys)


def _kernel_arrays(maps: list[tuple[list[float], float]], sys: DiscreteLti
                   ) -> tuple[np.ndarray, ...]:
    """The arguments of ``plant_kernel.lti_held`` after (x, u): the same float entries as
    ``_compile_advance`` writes in, as arrays."""
    n = len(sys.x)
    (c0, u0), (c1, u1) = sys.out_rows[:2]
    return (np.array([row for row, _ in maps], dtype=float).reshape(len(maps), n),
            np.array([g for _, g in maps], dtype=float), np.array(sys.ad_rows, dtype=float),
            np.array(sys.bd_list, dtype=float), np.array([c0, c1], dtype=float),
            np.array([u0, u1], dtype=float))


def _compile_advance(maps: list[tuple[list[float], float]], sys: DiscreteLti
                     ) -> Callable[[list[float], float], tuple]:
    """One function (x, u) -> (path, x_next, y, y') for these maps and this system.

    The same arithmetic as ``[sum(map(mul, row, x)) + g * u for row, g in maps]``
    followed by ``DiscreteLti.step(u)``, products summed left to right in the same
    order, with the matrix entries written in as exact float literals (repr
    round-trips): unrolled, the 21 stage values of a 2 kHz step skip the interpreter's
    loop and list indexing, which cost more than the arithmetic. For Python <= 3.11, whose ``sum`` of floats adds left to right
    (3.12 compensates, a difference of an ulp).
    """
    n = len(sys.x)
    coeffs = [c for row, g in maps for c in (*row, g)]
    coeffs += [c for row in sys.ad_rows for c in row] + list(sys.bd_list)
    coeffs += [c for row, cu in sys.out_rows[:2] for c in (*row, cu)]
    if not all(math.isfinite(c) for c in coeffs):
        raise ActuatorError('actuator discretization is not finite')
    xs = [f'x{j}' for j in range(n)]
    zs = [f'z{j}' for j in range(n)]

    def dot(row, names):
        return ' + '.join(f'({c!r}) * {v}' for c, v in zip(row, names))

    path = ', '.join(f'{dot(row, xs)} + ({g!r}) * u' for row, g in maps)
    lines = ['def advance(x, u):', f'    {", ".join(xs)}, = x',
             f'    path = [{path}]']
    lines += [f'    {z} = {dot(row, xs)} + ({b!r}) * u'
              for z, row, b in zip(zs, sys.ad_rows, sys.bd_list)]
    (c0, u0), (c1, u1) = sys.out_rows[:2]
    lines += [f'    return (path, [{", ".join(zs)}], {dot(c0, zs)} + ({u0!r}) * u, '
              f'{dot(c1, zs)} + ({u1!r}) * u)']
    scope: dict = {}
    exec(compile('\n'.join(lines), '<actuator advance>', 'exec'), scope)  # noqa: S102
    return scope['advance']
