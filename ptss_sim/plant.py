"""The electric load simulator plant, Eq. (14)-(18), with Table 1's identified values.

    Tm = Km u                                       (14)
    Jm ωm' = Tm + Td - Bm ωm - Tl - Tf(ωm)          (15)
    Tl = Ks (θm - θa) + dn                          (16)

The motor state (θm, ωm) is integrated by classic RK4 at a fixed sub-step (default
50 µs, 10 per 2 kHz control period: the stiffest dynamics are the friction's
smoothing, slope Tc/ε/Jm ≈ 7300 1/s, giving h·λ ≈ 0.37, far inside RK4's stability
limit of 2.78, and the shaft mode at sqrt(Ks/Jm) ≈ 209 rad/s, h·ω ≈ 0.01). The
voltage is held over each control period (zero-order hold, the DA card) and clipped
to its range. The actuator angle θa enters through the elastic shaft; the actuator
(actuator.Actuator) gives it exactly at every RK4 stage instant, the held command's
response, not an interpolation. The sensor adds Gaussian noise dn (seeded) and
16-bit quantization over ±300 N·m; the encoder is quantized and differenced to give
ωm, as on the rig.

Friction (decision 1): Tf = (Tc + (Ts - Tc) exp(-(ω/ωs)²)) tanh(ω/ε), a Stribeck
curve smoothed at zero velocity. Calibrated against Table 2's open-loop row
(eF = 12.461 N·m); see docs/deviations.md for the command. Plain numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_sim import plant_kernel
from ptss_sim.actuator import Actuator
from ptss_sim.plant_kernel import rk4_held, stribeck_torque

__all__ = ['FrictionParams', 'PlantParams', 'Measurement', 'STATE', 'PlantError', 'ElsPlant',
           'stribeck_torque']


@dataclass(frozen=True)
class FrictionParams:
    """Stribeck friction: Coulomb Tc, static Ts (N·m), Stribeck velocity ωs and
    smoothing velocity ε (rad/s)."""

    Tc: float = field(default=3.3, metadata=dict(
        unit='N·m', low=0.0, high=1e3, description='Coulomb friction level Tc of the Stribeck '
                                                'curve'))
    Ts: float = field(default=4.6, metadata=dict(
        unit='N·m', low=0.0, high=1e3, description='static (break-away) friction level Ts of '
                                                'the Stribeck curve'))
    omega_s: float = field(default=0.05, metadata=dict(
        unit='rad/s', low=0.0, low_open=True, high=1e3,
        description='Stribeck velocity ωs: Tf falls from Ts to Tc over about ωs'))
    epsilon: float = field(default=0.01, metadata=dict(
        unit='rad/s', low=0.0, low_open=True, high=1e3,
        description='smoothing velocity ε of tanh(ω/ε) at zero velocity; the RK4 sub-step must '
                    'resolve its slope Ts/(ε·Jm)'))


@dataclass(frozen=True)
class PlantParams:
    """Table 1 values and the simulated instrumentation."""

    Km: float = field(default=37.7, metadata=dict(
        unit='N·m/V', low=0.0, low_open=True, high=1e4,
        description='motor torque constant Km, Eq. (14)'))
    Ks: float = field(default=1964.7, metadata=dict(
        unit='N·m/rad', low=0.0, low_open=True, high=1e9,
        description='shaft stiffness Ks, Eq. (16)'))
    Jm: float = field(default=0.045, metadata=dict(
        unit='kg·m²', low=0.0, low_open=True, high=1e3,
        description='motor inertia Jm, Eq. (15)'))
    Bm: float = field(default=2.16, metadata=dict(
        unit='N·m·s/rad', low=0.0, high=1e4, description='motor viscous damping Bm, Eq. (15)'))
    friction: FrictionParams = FrictionParams()
    voltage_limit: float = field(default=10.0, metadata=dict(
        unit='V', low=0.0, low_open=True, high=1e3,
        description='DA card range: the applied voltage is clipped to it'))
    substep: float = field(default=50e-6, metadata=dict(
        unit='s', low=1e-6, high=1e-3,
        description='longest RK4 integration sub-step; it must resolve the stiffest plant mode'))
    torque_noise_std: float = field(default=0.0, metadata=dict(
        unit='N·m', low=0.0, high=300.0,
        description='standard deviation of the torque-sensor Gaussian noise dn'))
    torque_range: float = field(default=300.0, metadata=dict(
        unit='N·m', low=0.0, low_open=True, high=1e5,
        description='torque-sensor full scale ±torque_range'))
    torque_bits: int = field(default=16, metadata=dict(
        unit='bits', low=0, high=32,
        description='torque AD resolution over ±torque_range (0: not quantized)'))
    encoder_counts: int = field(default=2 ** 18, metadata=dict(
        unit='counts/rev', low=0, high=2 ** 40,
        description='motor encoder resolution (0: ideal, not quantized)'))
    disturbance: float = field(default=0.0, metadata=dict(
        unit='N·m', low=-1e3, high=1e3,
        description='constant disturbance torque Td at the motor, Eq. (15)'))

    def substeps(self, dt: float) -> int:
        """RK4 sub-steps per held interval of dt s: ceil(dt/substep), at least 1, so each
        sub-step dt/n is at most ``substep``."""
        return max(1, int(math.ceil(dt / self.substep - 1e-9)))


@dataclass(frozen=True)
class Measurement:
    """What the rig's sensors report at time t, plus the simulator's ground truth."""

    t: float
    torque: float        # Tl as measured (N·m)
    theta_m: float       # encoder angle (rad)
    omega_m: float       # encoder difference over the last step (rad/s)
    theta_a: float       # true actuator angle (rad)
    omega_a: float       # true actuator velocity (rad/s)
    torque_true: float   # Ks (θm - θa), noise-free (N·m)
    omega_m_true: float  # rad/s


STATE: tuple[str, ...] = ('theta_m', 'omega_m', 'theta_a', 'omega_a', 'encoder',
                          'encoder_rate', 'torque', 'torque_true', 'encoder_prev', 't')
"""The plant's state as :meth:`ElsPlant.pack` lays it out: θm, ωm, θa, ωa (rad, rad/s),
the encoder angle and difference of the last measurement, the measured and true torque
(N·m), the previous encoder angle (rad) and the time t (s)."""


class PlantError(PtssError, ValueError):
    """A voltage or step the plant cannot take."""


class ElsPlant:
    """The loading motor on its elastic shaft, driven by a voltage and an actuator."""

    def __init__(self, params: PlantParams = PlantParams(), actuator: Actuator | None = None,
                 seed: int | None = 0):
        self.p = params
        self.actuator = actuator if actuator is not None else Actuator.fifth_order()
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        self.t = 0.0
        self.theta_m = 0.0
        self.omega_m = 0.0
        self.actuator.reset()
        self._rng = np.random.default_rng(self._seed)
        self._enc_prev = 0.0
        self._last = self._measure(0.0)

    @property
    def measurement(self) -> Measurement:
        return self._last

    def pack(self) -> np.ndarray:
        """The state as an array laid out as STATE, for code that steps the plant
        elsewhere (ptss_sim.loop_kernel); :meth:`unpack` takes it back."""
        m, a = self._last, self.actuator
        return np.array([self.theta_m, self.omega_m, a.theta_a, a.omega_a, m.theta_m,
                         m.omega_m, m.torque, m.torque_true, self._enc_prev, self.t])

    def unpack(self, state) -> None:
        """The state of :meth:`pack`'s layout back into the plant, its actuator's angle
        and velocity and its measurement (the actuator model's own state: Actuator.unpack)."""
        th, om, tha, oma, enc, omega, reading, tl, enc_prev, t = map(float, state)
        self.theta_m, self.omega_m, self._enc_prev, self.t = th, om, enc_prev, t
        self.actuator.theta_a, self.actuator.omega_a = tha, oma
        self._last = Measurement(t, reading, enc, omega, tha, oma, tl, om)

    def draw_noise(self, n: int) -> np.ndarray:
        """The torque noise of the next ``n`` steps (N·m), drawn from the plant's generator
        as those steps would draw it, and leaving it where they would; empty without
        noise. For code that steps the plant elsewhere."""
        std = self.p.torque_noise_std
        return self._rng.normal(0.0, std, size=n) if std > 0.0 else np.zeros(0)

    def _quantize_angle(self, theta: float) -> float:
        n = self.p.encoder_counts
        if n <= 0:
            return theta
        q = 2.0 * math.pi / n
        return math.floor(theta / q + 0.5) * q

    def _measure(self, dt: float) -> Measurement:
        p = self.p
        tl = p.Ks * (self.theta_m - self.actuator.theta_a)
        reading = tl
        if p.torque_noise_std > 0.0:
            reading += float(self._rng.normal(0.0, p.torque_noise_std))
        if p.torque_bits > 0:
            lsb = 2.0 * p.torque_range / 2 ** p.torque_bits
            reading = max(-p.torque_range, min(p.torque_range, math.floor(reading / lsb + 0.5) * lsb))
        enc = self._quantize_angle(self.theta_m)
        omega = (enc - self._enc_prev) / dt if dt > 0.0 else 0.0
        self._enc_prev = enc
        return Measurement(self.t, reading, enc, omega, self.actuator.theta_a,
                           self.actuator.omega_a, tl, self.omega_m)

    def step(self, volts: float, theta_d: float, dt: float) -> Measurement:
        """Hold ``volts`` (clipped to ±voltage_limit) and the actuator command θd (rad)
        for dt seconds, as the DA card and a sampled command do; return the
        measurement at the end.

        Raises:
            PlantError: non-finite voltage or command, or dt <= 0.
        """
        if not math.isfinite(volts):
            raise PlantError(f'voltage must be finite, got {volts!r}')
        if not math.isfinite(theta_d):
            raise PlantError(f'actuator command must be finite, got {theta_d!r}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise PlantError(f'time step dt must be a finite number > 0 s, got {dt!r}')
        p = self.p
        u = max(-p.voltage_limit, min(p.voltage_limit, volts))
        n = p.substeps(dt)
        h = dt / n
        tm = p.Km * u + p.disturbance
        ks, jm, bm = p.Ks, p.Jm, p.Bm
        f = p.friction
        tc, dts, ws, eps = f.Tc, f.Ts - f.Tc, f.omega_s, f.epsilon
        # θa at every RK4 stage instant (sub-step ends and midpoints), exact.
        path, _, _ = self.actuator.advance(theta_d, dt, 2 * n + 1)
        kernel = plant_kernel.compiled
        if kernel is None:
            th, om = rk4_held(self.theta_m, self.omega_m, path, tm, bm, ks, jm, tc, dts, ws, eps, h)
        else:
            th, om = kernel['rk4_held'](self.theta_m, self.omega_m, np.asarray(path, dtype=float),
                                        tm, bm, ks, jm, tc, dts, ws, eps, h)
        self.theta_m, self.omega_m = th, om
        self.t += dt
        self._last = self._measure(dt)
        return self._last
