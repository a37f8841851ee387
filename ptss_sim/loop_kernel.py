"""The closed loop of ``batch.simulate`` for the AFTC, compiled whole by numba: the law
(``aftc_kernel.step``), the held-voltage delay line, the plant's step (``ElsPlant.step``:
the actuator's exact update, RK4 of Eq. (15)) and its sensors (``ElsPlant._measure``:
noise, AD and encoder quantization, the encoder difference), one call for the run.

The same IEEE operations in the same order as the Python loop, so the same bits
(test_aftc_kernel.py compares whole runs); the torque noise is drawn beforehand from the
plant's own generator (``ElsPlant.draw_noise``), which gives the same numbers in the
same order. ``run`` takes a reset controller and a fresh plant, steps the controller's
own arrays (``AftcController.kernel_arrays``) and the plant's packed state
(``ElsPlant.pack``, ``Actuator.pack``), and leaves both where the Python loop would; it
returns None (nothing run) where the loop cannot be compiled: no numba, PTSS_NO_JIT, or
a controller other than an AftcController with the compiled backend at the loop's rate.
No ROS.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from ptss_aftc import jit
from ptss_aftc.control import aftc_kernel
from ptss_aftc.control.aftc import AftcController
from ptss_sim import plant as plant_model, plant_kernel
from ptss_sim.plant import ElsPlant

PLANT: tuple[str, ...] = ('voltage_limit', 'Km', 'disturbance', 'Bm', 'Ks', 'Jm', 'Tc',
                          'Ts_minus_Tc', 'omega_s', 'epsilon', 'h', 'noise', 'lsb',
                          'torque_range', 'count', 'fixed_shaft')
"""q: the plant's constants (PlantParams and the step's sub-division)."""
Q = jit.layout('Q', PLANT)
X = jit.layout('X', plant_model.STATE)  # the plant's state, as ElsPlant.pack lays it out


def _closed_loop(p, s, x, out, q, xa, maps, gains, ad, bd, c, du, theta_d, xd, xd_dot,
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
    vl, km, dist, bm, ks, jm = q[Q.voltage_limit], q[Q.Km], q[Q.disturbance], q[Q.Bm], q[Q.Ks], q[Q.Jm]
    tc, dts, ws, eps, h = q[Q.Tc], q[Q.Ts_minus_Tc], q[Q.omega_s], q[Q.epsilon], q[Q.h]
    std, lsb, rng, count = q[Q.noise], q[Q.lsb], q[Q.torque_range], q[Q.count]
    fixed = q[Q.fixed_shaft] != 0.0
    points = maps.shape[0]
    path = np.zeros(points)
    x_next = np.empty(xa.shape[0])
    y = np.empty(2)
    law_u = np.empty(n)
    th, om, tha, oma, enc, omega = (state[X.theta_m], state[X.omega_m], state[X.theta_a],
                                    state[X.omega_a], state[X.encoder], state[X.encoder_rate])
    reading, tl, enc_prev, t = (state[X.torque], state[X.torque_true], state[X.encoder_prev],
                                state[X.t])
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
    state[X.theta_m], state[X.omega_m], state[X.theta_a], state[X.omega_a] = th, om, tha, oma
    state[X.encoder], state[X.encoder_rate], state[X.torque] = enc, omega, reading
    state[X.torque_true], state[X.encoder_prev], state[X.t] = tl, enc_prev, t
    return n


_DEPENDENCIES = (*aftc_kernel.DEPENDENCIES, aftc_kernel, plant_model, plant_kernel)
_compiled: list = []


def _compiled_loop():
    """The compiled ``_closed_loop`` (compiled at the first call, from numba's cache after
    the first time), or None without numba or with PTSS_NO_JIT set."""
    if not _compiled:
        fn = None
        if jit.enabled() and plant_kernel.compiled is not None:
            aftc_kernel.register()
            fn = jit.njit(cache=jit.cacheable(sys.modules[__name__], _DEPENDENCIES))(_closed_loop)
        _compiled.append(fn)
    return _compiled[0]


def refusal(controller, dt: float) -> str | None:
    """Why the loop cannot be compiled for ``controller`` at period ``dt`` (s), or None
    if it can: it needs numba (and PTSS_NO_JIT unset), exactly an AftcController (a
    subclass may change its step) with the compiled backend, discretized for dt."""
    if _compiled_loop() is None:
        return 'numba is not installed, or PTSS_NO_JIT is set'
    if type(controller) is not AftcController:
        return f'{type(controller).__name__} is not an AftcController'
    if controller.backend != 'compiled':
        return f'the controller runs its law with the {controller.backend!r} backend'
    if abs(controller.dt - dt) > 1e-12 * dt:
        return f'the controller is discretized for {controller.dt!r} s, not {dt!r} s'
    return None


def run(controller, plant: ElsPlant, theta_d: np.ndarray, xd: np.ndarray,
        xd_dot: np.ndarray | None, delay: int, dt: float, internals: bool = True):
    """(rec, internals rows) of the run, as batch.simulate's loop over len(theta_d) - 1
    samples would record them (rec's rows: measured torque, true torque, θa, voltage),
    with ``controller`` and ``plant`` left where it leaves them; None if this loop
    cannot run it (:func:`refusal`, or a non-finite command: then nothing changed).
    Without ``internals`` the rows are only the last sample's (a study needs none: 24
    channels of a 120 s run are 46 MB written)."""
    n = len(theta_d) - 1
    if (n <= 0 or refusal(controller, dt) is not None
            or not all(np.all(np.isfinite(a)) for a in (theta_d, xd, xd if xd_dot is None else xd_dot))):
        return None
    p_ = plant.p
    sub = p_.substeps(dt)
    act = plant.actuator
    xa, *arrays = act.pack(dt, 2 * sub + 1)
    f = p_.friction
    values = dict(voltage_limit=p_.voltage_limit, Km=p_.Km, disturbance=p_.disturbance,
                  Bm=p_.Bm, Ks=p_.Ks, Jm=p_.Jm, Tc=f.Tc, Ts_minus_Tc=f.Ts - f.Tc,
                  omega_s=f.omega_s, epsilon=f.epsilon, h=dt / sub, noise=p_.torque_noise_std,
                  lsb=2.0 * p_.torque_range / 2 ** p_.torque_bits if p_.torque_bits > 0 else 0.0,
                  torque_range=p_.torque_range,
                  count=2.0 * math.pi / p_.encoder_counts if p_.encoder_counts > 0 else 0.0,
                  fixed_shaft=float(act.fixed_shaft))
    q = np.array([values[name] for name in PLANT], dtype=float)
    noise = plant.draw_noise(n)
    state = plant.pack()
    law_p, law_s, law_x, law_out = controller.kernel_arrays()
    out = np.zeros((n if internals else 1, len(aftc_kernel.INTERNALS)))
    rec = np.zeros((4, n))
    has = xd_dot is not None
    done = _compiled_loop()(law_p, law_s, law_x, out, q, xa, *arrays,
                            np.ascontiguousarray(theta_d), np.ascontiguousarray(xd),
                            np.ascontiguousarray(xd_dot if has else xd), has, noise,
                            int(delay), float(dt), state, rec)
    if done < n:  # a refused input (a plant driven to inf): unreachable with a bounded u
        raise RuntimeError(f'closed loop stopped at sample {done} of {n}')
    law_out[0] = out[-1]
    plant.unpack(state)
    act.unpack(xa)
    return rec, out
