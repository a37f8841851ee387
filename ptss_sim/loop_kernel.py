"""The closed loop of ``batch.simulate`` for the AFTC, compiled whole by numba: the law
(``aftc_kernel.step``), the held-voltage delay line, the plant's step (``ElsPlant.step``:
the actuator's exact update, RK4 of Eq. (15)) and its sensors (``ElsPlant._measure``:
noise, AD and encoder quantization, the encoder difference), one call for the run.

The same IEEE operations in the same order as the Python loop, so the same bits
(test_loop_kernel.py compares whole runs); the torque noise is drawn beforehand from the
plant's own generator, which gives the same numbers in the same order and leaves the
generator where the loop would. ``run`` takes a reset controller and a fresh plant and
leaves both where the Python loop would; it returns None (nothing run) where the loop
cannot be compiled: no numba, PTSS_NO_JIT, or a controller other than an AftcController
(or aftc_compiled's) at the loop's rate. No ROS.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from ptss_aftc import jit
from ptss_aftc.control import aftc, aftc_compiled, aftc_kernel, control_input, fuzzy
from ptss_sim import plant_kernel
from ptss_sim.plant import ElsPlant, Measurement

# q: the plant's constants (PlantParams and the step's sub-division), in this order.
PLANT: tuple[str, ...] = ('voltage_limit', 'Km', 'disturbance', 'Bm', 'Ks', 'Jm', 'Tc',
                          'Ts_minus_Tc', 'omega_s', 'epsilon', 'h', 'noise', 'lsb',
                          'torque_range', 'count', 'fixed_shaft')


def closed_loop(p, s, x, out, q, xa, maps, gains, ad, bd, c, du, theta_d, xd, xd_dot,
                has_xd_dot, noise, delay, dt, state, rec):
    """Steps 0..n-1 of batch.simulate; state = (θm, ωm, θa, ωa, encoder angle, encoder
    difference, measured torque, true torque, previous encoder angle, t) at the start,
    updated in place; rec[:, k] = (measured torque, true torque, θa, voltage applied)
    of sample k; out[k] the law's internals of sample k, or with one row for n > 1,
    out[0] those of the newest. Returns n, or the sample whose input the law refused
    (nothing past it run).
    """
    n = rec.shape[1]
    every = out.shape[0] == n
    vl, km, dist, bm, ks, jm, tc, dts, ws, eps, h, std, lsb, rng, count = (
        q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], q[12],
        q[13], q[14])
    fixed = q[15] != 0.0
    points = maps.shape[0]
    path = np.zeros(points)
    x_next = np.empty(xa.shape[0])
    y = np.empty(2)
    law_u = np.empty(n)
    th, om, tha, oma, enc, omega, reading, tl, enc_prev, t = (
        state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7],
        state[8], state[9])
    for k in range(n):
        u_new = aftc_kernel.step(p, s, x, out, k if every else 0, reading, enc, omega,
                                 theta_d[k], xd[k], xd_dot[k], has_xd_dot, dt)
        if u_new != u_new:
            n = k
            break
        law_u[k] = u_new
        volts = law_u[k - delay] if k >= delay else 0.0
        rec[0, k], rec[1, k], rec[2, k], rec[3, k] = reading, tl, tha, volts
        # ElsPlant.step(volts, θd[k + 1], dt)
        uc = max(-vl, min(vl, volts))
        tm = km * uc + dist
        if fixed:
            tha = oma = 0.0
        else:
            plant_kernel.lti_held(xa, theta_d[k + 1], maps, gains, ad, bd, c, du, path, x_next, y)
            for i in range(xa.shape[0]):
                xa[i] = x_next[i]
            tha, oma = y[0], y[1]
        th, om = plant_kernel.rk4_held(th, om, path, tm, bm, ks, jm, tc, dts, ws, eps, h)
        t += dt
        # ElsPlant._measure(dt)
        tl = ks * (th - tha)
        reading = tl
        if std > 0.0:
            reading += noise[k]
        if lsb > 0.0:
            reading = max(-rng, min(rng, math.floor(reading / lsb + 0.5) * lsb))
        enc = th if count <= 0.0 else math.floor(th / count + 0.5) * count
        omega = (enc - enc_prev) / dt
        enc_prev = enc
    state[0], state[1], state[2], state[3], state[4] = th, om, tha, oma, enc
    state[5], state[6], state[7], state[8], state[9] = omega, reading, tl, enc_prev, t
    return n


_DEPENDENCIES = (aftc, aftc_kernel, control_input, fuzzy, plant_kernel)
_compiled: list = []


def compiled():
    """The compiled ``closed_loop`` (compiled at the first call, from numba's cache after
    the first time), or None without numba or with PTSS_NO_JIT set."""
    if not _compiled:
        fn = None
        if jit.enabled() and plant_kernel.compiled is not None:
            aftc_kernel.register()
            fn = jit.njit(cache=jit.cacheable(sys.modules[__name__], _DEPENDENCIES))(closed_loop)
        _compiled.append(fn)
    return _compiled[0]


def run(controller, plant: ElsPlant, theta_d: np.ndarray, xd: np.ndarray,
        xd_dot: np.ndarray | None, delay: int, dt: float, internals: bool = True):
    """(rec, internals rows) of the run, as batch.simulate's loop over len(theta_d) - 1
    samples would record them (rec's rows: measured torque, true torque, θa, voltage),
    with ``controller`` and ``plant`` left where it leaves them; None if this loop
    cannot run it (then nothing changed). Without ``internals`` the rows are only the
    last sample's (a study needs none: 24 channels of a 120 s run are 46 MB written)."""
    fn = compiled()
    n = len(theta_d) - 1
    if (fn is None or n <= 0 or not aftc_compiled.runs_at(controller, dt)
            or not all(np.all(np.isfinite(a)) for a in (theta_d, xd, xd if xd_dot is None else xd_dot))):
        return None
    p_ = plant.p
    sub = p_.substeps(dt)
    act = plant.actuator
    if act.fixed_shaft:
        arrays = (np.zeros((2 * sub + 1, 1)), np.zeros(2 * sub + 1), np.zeros((1, 1)),
                  np.zeros(1), np.zeros((2, 1)), np.zeros(2))
        xa = np.zeros(1)
    else:
        sys_ = act._system(dt, 2 * sub + 1)
        arrays, xa = act._arrays, np.array(sys_.x, dtype=float)
    f = p_.friction
    q = np.array([p_.voltage_limit, p_.Km, p_.disturbance, p_.Bm, p_.Ks, p_.Jm, f.Tc,
                  f.Ts - f.Tc, f.omega_s, f.epsilon, dt / sub, p_.torque_noise_std,
                  2.0 * p_.torque_range / 2 ** p_.torque_bits if p_.torque_bits > 0 else 0.0,
                  p_.torque_range,
                  2.0 * math.pi / p_.encoder_counts if p_.encoder_counts > 0 else 0.0,
                  float(act.fixed_shaft)], dtype=float)
    noise = (plant._rng.normal(0.0, p_.torque_noise_std, size=n) if p_.torque_noise_std > 0.0
             else np.zeros(0))
    m = plant.measurement
    state = np.array([plant.theta_m, plant.omega_m, act.theta_a, act.omega_a, m.theta_m,
                      m.omega_m, m.torque, m.torque_true, plant._enc_prev, plant.t])
    packed = aftc_compiled.Packed(controller)
    out = np.zeros((n if internals else 1, len(aftc_kernel.INTERNALS)))
    rec = np.zeros((4, n))
    has = xd_dot is not None
    done = fn(packed.p, packed.s, packed.x, out, q, xa, *arrays, np.ascontiguousarray(theta_d),
              np.ascontiguousarray(xd), np.ascontiguousarray(xd_dot if has else xd), has, noise,
              int(delay), float(dt), state, rec)
    if done < n:  # a refused input (a plant driven to inf): unreachable with a bounded u
        raise RuntimeError(f'closed loop stopped at sample {done} of {n}')
    packed.write_back(controller, out[-1])
    plant.theta_m, plant.omega_m, act.theta_a, act.omega_a = map(float, state[:4])
    if not act.fixed_shaft:
        act._sys.x = xa
    plant._enc_prev, plant.t = float(state[8]), float(state[9])
    plant._last = Measurement(plant.t, float(state[6]), float(state[4]), float(state[5]),
                              act.theta_a, act.omega_a, float(state[7]), plant.omega_m)
    return rec, out
