"""The adaptive fuzzy torque controller (AFTC), Wang, Wang & Zhao 2012, Eq. (25)-(56): the
object API over its law.

The law is written once, in ``aftc_kernel.step`` (each line marked ``# Eq. (n)`` or
``# D<n>``). ``AftcController`` designs what the law needs from its gains, the
identified model (``NominalModel``: Ks_hat, Km_hat, Jm_hat, Bm_hat of Table 1 and the
actuator model of Eq. 71) and its settings: the D2 loop-gain box (margins.design_bounds)
and the actuator model discretized for the control period (lti.DiscreteLti, or with D6
lti.LtiObserver). It packs them into the kernel's arrays, keeps its state there and
steps it, compiled by numba or as Python (``backend``, as python-control's ``method=``:
'auto' compiles where numba is installed and PTSS_NO_JIT is unset), with the same
numbers either way. Preset ``paper`` is the printed law (with decisions 1-10 only),
``default`` the law for a sampled loop with latency and sensor noise (docs/deviations.md).
No ROS.
"""
from __future__ import annotations

from dataclasses import fields
import math

import numpy as np

from ptss_aftc import jit
from ptss_aftc.control import aftc_kernel
from ptss_aftc.control.aftc_state import AftcState
from ptss_aftc.control.aftc_gains import AUTO, DEFAULT_GAINS, AftcGains, NominalModel
from ptss_aftc.control.contract import LoopSettings
from ptss_aftc.control.control_input import (INTERNAL_LABELS, ControlInput,
                                             ControllerInputError, check_step)
from ptss_aftc.control.loop_delay import PreparedDesign, checked_latency
from ptss_aftc.control.lti import DiscreteLti, LtiObserver, TransferFunction
from ptss_aftc.control.margins import design_bounds

__all__ = ['AftcState', 'AftcController']


class AftcController:
    """The AFTC law on the common step interface: ``step(inp, dt) -> volts``.

    Parameters
    ----------
    gains : AftcGains, optional
        The law's gains and switches (each field states its unit); default preset
        ``default``.
    model : NominalModel, optional
        The identified plant it compensates with: Km_hat (N·m/V), Ks_hat (N·m/rad),
        Jm_hat (kg·m²), Bm_hat (N·m·s/rad), g1_min, g2_min (Table 1) and the actuator
        model θa/θd (Eq. 71).
    voltage_limit : float, optional
        Output clamp (V, finite, > 0): u stays within ±voltage_limit, and the adaptation
        is frozen while it saturates (decision 8).
    rate_hz : float, optional
        Control rate (Hz, > 0) the actuator model is discretized for and, with D2, the
        loop-gain box designed for; a step at another dt discretizes the model again.
    adapt : bool, optional
        Whether the adaptive laws run (False holds every estimate where it is).
    xd_dot_cutoff_hz : float, optional
        Cutoff (Hz) of the first-order low-pass on the backward differences of xd, xd'
        and xd'' (decision 6; D4, D9).
    backend : {'auto', 'compiled', 'python'}, optional
        How the law runs: 'auto' compiled where numba is installed and PTSS_NO_JIT is
        unset, else in Python; the same numbers either way.
    latency : int, optional
        The loop's latency (samples, >= 0) loop_delay 'auto' is designed for (loop_delay.py).

    Attributes
    ----------
    backend : str
        The backend it runs, 'compiled' or 'python'.
    rate_hz : float
        The control rate (Hz) it was built for.
    bounds : GainBounds or None
        With D2 (``gains.bound_gains``), the loop-gain box (margins.design_bounds):
        K1_max (rad/(s·N·m)), K2_max (V/(rad/s)); else None.
    loop_delay : int
        Samples the law is designed for: gains.loop_delay, or for 'auto' the latency.

    Raises
    ------
    ValueError
        A voltage_limit that is not a finite number > 0 V, an unstable actuator model
        (ω̂a would diverge), or a backend that is not there (jit.backend).
    MarginError
        With D2, no loop gains have the margins asked for.
    LtiError
        With D6, no observer for the actuator model (lti.LtiObserver).
    """

    name = 'aftc'

    def __init__(self, gains: AftcGains = DEFAULT_GAINS, model: NominalModel = NominalModel(),
                 voltage_limit: float = 10.0, rate_hz: float = 2000.0,
                 adapt: bool = True, xd_dot_cutoff_hz: float = 100.0, backend: str = 'auto',
                 latency: int = 0):
        if not (math.isfinite(voltage_limit) and voltage_limit > 0.0):
            raise ValueError(f'voltage_limit must be a finite number > 0 V, got {voltage_limit!r}')
        self._latency = checked_latency(latency)
        self.backend = jit.backend(backend)
        self._kernel = aftc_kernel.kernel(self.backend)
        self._model = model
        self.rate_hz = float(rate_hz)
        self._voltage_limit, self._adapt = float(voltage_limit), bool(adapt)
        self._cutoff_hz = float(xd_dot_cutoff_hz)
        self._tf = TransferFunction.from_coefficients(model.actuator_num, model.actuator_den)
        if not self._tf.is_stable():
            raise ValueError(f'actuator model {model.actuator_num}/{model.actuator_den} is '
                             f'unstable (poles {self._tf.poles()}): ω̂a would diverge')
        self._p = None
        self.gains = gains
        self._estimator = self._make_estimator(1.0 / rate_hz)
        self._dt = self._estimator.dt
        n = self._tf.order
        if self.backend == 'compiled':
            self._s = np.zeros(len(aftc_kernel.STATE))
            self._x = np.zeros(2 * n)
            self._out = np.zeros((1, len(aftc_kernel.INTERNALS)))
        else:  # lists: in Python, indexing a list is several times faster than an array
            self._s = [0.0] * len(aftc_kernel.STATE)
            self._x = [0.0] * (2 * n)
            self._out = [[0.0] * len(aftc_kernel.INTERNALS)]
        self._pack()
        # The kernel's names, taken once (internals() runs every tick).
        self._names, self._stepped = aftc_kernel.INTERNALS, aftc_kernel.S.stepped
        self._fresh_names = {k: getattr(aftc_kernel.I, k) for k in INTERNAL_LABELS}
        self._state = AftcState(self._s, self.internals)
        self.reset()

    @property
    def gains(self) -> AftcGains:
        """The law's gains; setting them packs them into the running law in place."""
        return self._gains

    @gains.setter
    def gains(self, gains: AftcGains) -> None:
        """New gains; with D2 the loop-gain box is derived again for them (loop_delay,
        or the latency for 'auto', margins, the nominal model and the rate).

        Raises
        ------
        MarginError
            No loop gains have the margins asked for.
        """
        delay = self._latency if gains.loop_delay == AUTO else gains.loop_delay
        bounds = None
        if gains.bound_gains:
            m = self._model
            bounds = design_bounds(delay, self.rate_hz, m.Km, m.Ks, m.Jm, m.Bm, gains.k1,
                                   gains.k2, gains.gain_margin_db, gains.phase_margin_deg)
        self.bounds, self._gains, self.loop_delay = bounds, gains, delay
        if self._p is not None:
            self._pack()

    @property
    def latency(self) -> int:
        """Samples: the loop latency 'auto' is designed for; setting another designs
        again (with D2, margins.design_bounds: tens of ms, not for a tick)."""
        return self._latency

    @latency.setter
    def latency(self, samples: int) -> None:
        self._latency = checked_latency(samples)
        if self._gains.loop_delay == AUTO and self.loop_delay != self._latency:
            self.gains = self._gains

    def prepared(self, delay: int, bounds) -> PreparedDesign:
        """The law for 'auto' at ``delay`` samples with ``bounds`` (its D2 box, computed
        elsewhere; None without D2), not in use until :meth:`install`."""
        return PreparedDesign(self._gains, self._estimator, delay, bounds,
                              self._packed(delay, bounds))

    def install(self, design: PreparedDesign) -> bool:
        """Swap in a prepared design (between ticks; a few assignments): whether it was,
        not if the gains or the discretization it was packed for changed since."""
        if design.gains is not self._gains or design.estimator is not self._estimator:
            return False
        P, p = aftc_kernel.P, design.p
        p[P.voltage_limit], p[P.adapt] = self._voltage_limit, float(self._adapt)
        self._latency = self.loop_delay = design.delay
        self.bounds, self._p = design.bounds, p
        return True

    @property
    def model(self) -> NominalModel:
        """The identified plant the law was built on (read-only)."""
        return self._model

    @property
    def voltage_limit(self) -> float:
        """V: the voltage is clamped to ±voltage_limit, and the adaptation frozen beyond it."""
        return self._voltage_limit

    @voltage_limit.setter
    def voltage_limit(self, value: float) -> None:
        self._voltage_limit = float(value)
        self._p[aftc_kernel.P.voltage_limit] = self._voltage_limit

    @property
    def adapt(self) -> bool:
        """Whether the adaptive laws run (else every estimate stays where it is)."""
        return self._adapt

    @adapt.setter
    def adapt(self, value: bool) -> None:
        self._adapt = bool(value)
        self._p[aftc_kernel.P.adapt] = float(self._adapt)

    @property
    def state(self) -> AftcState:
        """A live view of what evolves (λ̂1, λ̂2, Tc_hat, the D8 estimates, ...)."""
        return self._state

    @property
    def dt(self) -> float:
        """s: the period the actuator model is discretized for (the last step's)."""
        return self._dt

    def reset(self) -> None:
        """Back to rest: λ̂i = λi0, actuator model at rest, D7, D8 estimates at their
        start values, the reference filters empty, internals zeroed."""
        g, m, s, x, row = self._gains, self._model, self._s, self._x, self._out[0]
        S, I = aftc_kernel.S, aftc_kernel.I  # noqa: E741 - the kernel's names
        for a in (s, x, row):
            for i in range(len(a)):
                a[i] = 0.0
        s[S.lambda1_hat], s[S.lambda2_hat] = g.lambda10, g.lambda20
        s[S.Jm_hat], s[S.Bm_hat], s[S.kappa_hat] = m.Jm, m.Bm, 1.0
        row[I.lambda1_hat], row[I.lambda2_hat] = g.lambda10, g.lambda20
        self._fresh = True

    def internals(self) -> dict[str, float]:
        """The last step's intermediate values, for logging and aftc/internal.

        Returns
        -------
        dict of str to float
            aftc_kernel.INTERNALS in order: INTERNAL_LABELS (their units as
            control_input.INTERNAL_LABELS says: N·m, rad/s, V, ...), then Jm_hat
            (kg·m²), Bm_hat (N·m·s/rad), kappa_hat, q1, q2, w2, ∂μ/∂x1, ∂μ/∂xd, ∂μ/∂λ̂1
            and xd' (N·m/s); after a reset, INTERNAL_LABELS only.
        """
        row = self._out[0]
        values = row.tolist() if self.backend == 'compiled' else row
        if self._fresh:  # since the reset: stepped yet (by step, or a loop of its own)?
            if not self._s[self._stepped]:
                return {k: values[i] for k, i in self._fresh_names.items()}
            self._fresh = False
        return dict(zip(self._names, values))

    def retune(self, gains: AftcGains, settings: LoopSettings) -> None:
        """New gains, voltage limit and ``adapt`` in place: λ̂ and the actuator-model state
        carry over (a changed λ0 moves only the leakage target).

        Parameters
        ----------
        gains : AftcGains
            The new gains (with D2, the loop-gain box is designed again for them).
        settings : LoopSettings
            Its ``voltage_limit`` (V), ``adapt`` and ``latency`` are taken; its rate and model are not
            (they are the controller's own, fixed when it was built).

        Raises
        ------
        MarginError
            No loop gains have the margins asked for (D2).
        """
        self._latency = checked_latency(settings.latency)
        self.gains = gains
        self.voltage_limit = settings.voltage_limit
        self.adapt = settings.adapt

    def friction_curve(self, velocity) -> np.ndarray:
        """The friction the law compensates at the feed-forward velocity ``velocity``
        (rad/s, array-like), N·m: D12's θ̂ᵀξ(|v|)·tanh(v/εf), or D7's T̂c·tanh(v/εf);
        0 without friction compensation."""
        g, s = self._gains, self._s
        v = np.asarray(velocity, dtype=float)
        if g.friction_rate <= 0.0:
            return np.zeros_like(v)
        rules, base = g.fuzzy_friction_rules, aftc_kernel.S.theta_f0
        level = np.full_like(v, float(s[aftc_kernel.S.Tc_hat]))
        if rules > 0:
            for k, vk in np.ndenumerate(v):
                i, w = aftc_kernel.friction_rule(self._p, float(vk), rules)
                level[k] = (1.0 - w) * s[base + i] + w * s[base + min(i + 1, rules - 1)]
        return level * np.tanh(v / g.friction_smoothing)

    def kernel_arrays(self) -> tuple:
        """The law's arrays, live, for code that steps this law in its own loop
        (ptss_sim.loop_kernel) at :attr:`dt`: stepping them steps this controller.

        Returns
        -------
        tuple
            (p, s, x, out) of aftc_kernel.step: the parameters (PARAMS, then the
            actuator model), the state (STATE), the actuator model's state, and the
            internals' row; such a loop leaves the last sample's internals in out[0].
        """
        return self._p, self._s, self._x, self._out

    def _make_estimator(self, dt: float) -> DiscreteLti:
        bw = self._gains.observer_bandwidth
        return LtiObserver(self._tf, dt, bw) if bw > 0.0 else DiscreteLti(self._tf, dt)

    def _pack(self) -> None:
        self._p = self._packed(self.loop_delay, self.bounds)

    def _packed(self, delay: int, b):
        """p from the gains at ``delay`` with box ``b``, the model, the settings and the
        actuator model."""
        g, m = self._gains, self._model
        values = {f.name: getattr(g, f.name) for f in fields(g)}
        values.update(
            loop_delay=delay,
            k1_base=b.k1 if b else g.k1, k2_base=b.k2 if b else g.k2,
            K1_max=b.K1_max if b else math.inf, K2_max=b.K2_max if b else math.inf,
            sync=m.Ks / m.g1_min if g.velocity_sync else 0.0, Ks=m.Ks, Km=m.Km, Jm=m.Jm,
            Bm=m.Bm, g2_min=m.g2_min, four_gamma1_sq=4.0 * g.gamma1 ** 2,
            four_rho1_sq=4.0 * g.rho1 ** 2, four_gamma2_sq=4.0 * g.gamma2 ** 2,
            four_rho2_sq=4.0 * g.rho2 ** 2, voltage_limit=self._voltage_limit,
            adapt=self._adapt, rate_cutoff_hz=self._cutoff_hz)
        p = [float(values[name]) for name in aftc_kernel.PARAMS] + self._estimator.pack()
        return np.array(p) if self.backend == 'compiled' else p

    def _new_period(self, inp: ControlInput, dt: float) -> None:
        """A step at another period than the last: checked, and the actuator model
        discretized again for it, keeping its continuous state.

        Raises:
            ControllerInputError: dt <= 0 or not finite, or a non-finite input.
        """
        check_step(inp, dt)
        if abs(self._dt - dt) > 1e-12 * dt:
            self._estimator = self._make_estimator(dt)
            self._dt = self._estimator.dt
            self._pack()

    def step(self, inp: ControlInput, dt: float) -> float:
        """One control period: the law of Eq. (25)-(56) on one sample.

        Parameters
        ----------
        inp : ControlInput
            The sample: torque x1 (N·m), θm (rad), ωm (rad/s), θd (rad), xd (N·m) and xd'
            (N·m/s, or None: the controller filters its own).
        dt : float
            The period (s, finite, > 0) since the last step; at another period than the
            last the actuator model is discretized again for it.

        Returns
        -------
        float
            The voltage u (V), within ±voltage_limit.

        Raises
        ------
        ControllerInputError
            dt <= 0 or not finite, or a non-finite input (the state is left as it was).
        """
        if dt != self._dt:
            self._new_period(inp, dt)
        xd_dot = inp.xd_dot
        try:
            u = self._kernel(self._p, self._s, self._x, self._out, 0, inp.torque, inp.theta_m,
                             inp.omega_m, inp.theta_d, inp.xd,
                             0.0 if xd_dot is None else xd_dot, xd_dot is not None, dt)
        except TypeError:  # a field that is not a number
            check_step(inp, dt)
            raise
        if u != u:  # the kernel refuses what check_step refuses, and changes nothing
            check_step(inp, dt)
            raise ControllerInputError(f'input {inp!r} refused at dt = {dt!r}')
        return u
