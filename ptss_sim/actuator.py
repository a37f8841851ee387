"""The "true" actuation system the load simulator is bolted to.

A stiff kinematic source: θa = G(s)·θd, not back-driven by the load. The default G
is the paper's 5th-order frequency-sweep model taken literally (reconstructed from
the garbled text; stable, DC gain 7/6, close to Ga(s) only below ~40 rad/s); any
proper transfer function can replace it, and ``fixed_shaft`` holds θa = 0 for the
static loading tests. Plain numpy; no ROS.
"""
from __future__ import annotations

from operator import mul

from ptss_aftc.lti import DiscreteLti, TransferFunction

G5_NUM: tuple[float, ...] = (3.4e9, 2.0e13, 2.8e16)
G5_DEN: tuple[float, ...] = (1.0, 4.8e4, 1.2e8, 6.7e11, 5.8e14, 2.4e16)


class Actuator:
    """θa, ωa from the command θd, advanced exactly for a command held over each step."""

    def __init__(self, num=G5_NUM, den=G5_DEN, fixed_shaft: bool = False):
        self.fixed_shaft = fixed_shaft
        self.tf = TransferFunction.from_coefficients(num, den)
        if not self.tf.is_stable():
            raise ValueError(f'actuator model {num}/{den} is unstable: poles {self.tf.poles()}')
        self._sys: DiscreteLti | None = None
        self._maps: list[tuple[list[float], float]] = []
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
            self._maps = self._sys.held_output_maps(
                [dt * j / (points - 1) for j in range(points)] if points > 1 else [])
        return self._sys

    def step(self, theta_d: float, dt: float) -> tuple[float, float]:
        """Advance dt holding θd (rad); return (θa, ωa) in rad, rad/s."""
        return self.advance(theta_d, dt, 0)[1:]

    def advance(self, theta_d: float, dt: float, points: int) -> tuple[list[float], float, float]:
        """Advance dt holding θd; return θa at ``points`` instants evenly spaced over
        [t, t + dt] (exact, for an integrator's stages), and (θa, ωa) at t + dt."""
        if self.fixed_shaft:
            return [0.0] * points, 0.0, 0.0
        sys = self._system(dt, points)
        x, u = sys.x, float(theta_d)
        path = [sum(map(mul, row, x)) + g * u for row, g in self._maps]
        y, yd, _ = sys.step(u)
        self.theta_a, self.omega_a = y, yd
        return path, y, yd
