"""The AFTC with its law compiled (``aftc_kernel``): the controller the node builds where
numba is installed, and the arrays batch's compiled loops step.

``Packed(controller)`` lays out an AftcController as ``aftc_kernel.step``'s arrays and
``unpack`` writes them back, so the controller is where its own ``step`` would have left
it. ``CompiledAftcController`` is an AftcController whose ``step`` runs the kernel: the
same voltages and internals (test_aftc_compiled.py steps it beside the Python one
through retunes, resets, a changed period and refused inputs). ``make`` builds one, or
None without numba. No ROS.
"""
from __future__ import annotations

import math

import numpy as np

from ptss_aftc.control import aftc, aftc_kernel, control_input
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_kernel import _NS, INTERNALS, PARAMS, STATE, _RATES
from ptss_aftc.control.lti import LtiObserver


def is_law(controller) -> bool:
    """Whether ``controller`` steps by exactly this law: an AftcController or a
    CompiledAftcController, not another subclass (which may change it)."""
    return type(controller) in (AftcController, CompiledAftcController)


def runs_at(controller, dt: float) -> bool:
    """Whether the kernel can step ``controller`` at period ``dt`` (s): it is this law
    (:func:`is_law`) and its actuator model is discretized for that period."""
    return is_law(controller) and abs(controller._estimator.dt - dt) <= 1e-12 * dt


class Packed:
    """A controller's law as the arrays ``step`` works on, and back.

    Raises:
        TypeError: not an AftcController or a CompiledAftcController (another subclass
            may change the law).
    """

    def __init__(self, controller: AftcController):
        if not is_law(controller):
            raise TypeError(f'an AftcController is needed, got {type(controller).__name__}')
        c, g, m = controller, controller.gains, controller.model
        est = c._estimator
        values = dict(
            k1=c._k1, k2=c._k2, K1_max=c._K1_max, K2_max=c._K2_max,
            sync=m.Ks / m.g1_min if g.velocity_sync else 0.0, Ks=m.Ks, Km=m.Km, Jm=m.Jm,
            Bm=m.Bm, g2_min=m.g2_min, four_gamma1_sq=4.0 * g.gamma1 ** 2,
            four_rho1_sq=4.0 * g.rho1 ** 2, four_gamma2_sq=4.0 * g.gamma2 ** 2,
            four_rho2_sq=4.0 * g.rho2 ** 2, voltage_limit=c.voltage_limit, adapt=c.adapt,
            cutoff_xd=c._xd_rate.cutoff_hz, cutoff_xd_dot=c._xd_dot_rate.cutoff_hz,
            cutoff_xd_ddot=c._xd_ddot_rate.cutoff_hz, observer=isinstance(est, LtiObserver))
        p = [float(values[name]) if name in values else float(getattr(g, name))
             for name in PARAMS]
        n = len(est.x)
        p.append(float(n))
        for row in est._ad_rows:
            p += row
        p += est._bd_list
        p += est._gain_list if values['observer'] else [0.0] * n
        p += [v for row, _ in est._out_rows for v in row]
        p += [u for _, u in est._out_rows]
        p += ([est._c_gain, est._ca_gain] if values['observer'] else [0.0, 0.0]) + [est.dt]
        self.p = np.array(p, dtype=float)
        self.dt = est.dt
        self.load(controller)

    def load(self, controller: AftcController) -> None:
        """Take the controller's state (s, x) as it is now."""
        c = controller
        s = [getattr(c.state, name) for name in STATE]
        for name in _RATES:
            r = getattr(c, name)
            s += [0.0 if r.prev is None else r.prev, float(r.prev is not None), r.value]
        self.s = np.array(s, dtype=float)
        self.x = np.array(c._estimator.x, dtype=float)

    def step(self, kernel, out: np.ndarray, k: int, inp: control_input.ControlInput,
             dt: float) -> float:
        """``kernel`` (aftc_kernel's compiled step) on these arrays, the internals into
        out[k]: the voltage, or NaN (nothing changed) for an input the kernel refuses, a
        non-finite one or a field that is not a number, which the controller's own step
        then judges."""
        has = inp.xd_dot is not None
        try:
            return kernel(self.p, self.s, self.x, out, k, inp.torque, inp.theta_m, inp.omega_m,
                          inp.theta_d, inp.xd, inp.xd_dot if has else 0.0, has, dt)
        except TypeError:
            return math.nan

    def write_back(self, controller: AftcController, last: np.ndarray | None) -> None:
        """:meth:`unpack`, and a CompiledAftcController goes on from there with its own
        arrays (a batch run steps a copy of them)."""
        self.unpack(controller, last)
        if type(controller) is CompiledAftcController:
            controller._last = None
            controller._load()

    def unpack(self, controller: AftcController, last: np.ndarray | None) -> None:
        """Write the state back into ``controller``, with ``last`` (a row of ``out``, or
        None before any step) as its internals()."""
        st = controller.state
        for i, name in enumerate(STATE):
            setattr(st, name, float(self.s[i]))
        st.saturated_steps = int(self.s[STATE.index('saturated_steps')])
        for j, name in enumerate(_RATES):
            r, (prev, has, value) = getattr(controller, name), self.s[_NS + 3 * j:_NS + 3 * j + 3]
            r.prev, r.value = (float(prev) if has else None), float(value)
        controller._estimator.x = [float(v) for v in self.x]
        if last is not None:
            st.internals = dict(zip(INTERNALS, map(float, last)))


class CompiledAftcController(AftcController):
    """An AftcController whose ``step`` runs the compiled law: the same voltages and
    internals, in a few µs instead of 20-30 µs of Python (make bench, step cost).

    Between steps the law's state lives in the packed arrays; ``state`` writes it back
    whenever it is read, and ``reset``, ``retune`` and a changed dt go through the
    controller's own code. A non-finite input is handed to AftcController.step, which
    raises its ControllerInputError. Build it with :func:`make` (None without numba).
    """

    def __init__(self, *args, kernel, **kwargs):
        self._kernel, self._packed, self._stale = kernel, None, False
        self._out = np.zeros((1, len(INTERNALS)))
        self._last: list[float] | None = None
        super().__init__(*args, **kwargs)

    @AftcController.gains.setter
    def gains(self, gains) -> None:
        if self._packed is None:  # in AftcController.__init__, before the first reset
            AftcController.gains.fset(self, gains)
            return
        _ = self.state  # the state the arrays hold goes back into the controller first
        AftcController.gains.fset(self, gains)
        self._load()

    @property
    def state(self) -> aftc.AftcState:
        if self._stale:
            self._stale = False
            self._packed.unpack(self, self._out[0])
        return self._state

    @state.setter
    def state(self, value: aftc.AftcState) -> None:
        self._state = value

    def _load(self) -> None:
        """The arrays from the controller as it is now (its gains, state and dt)."""
        _ = self.state  # any state the arrays hold first goes back into the controller
        self._packed = Packed(self)

    def reset(self) -> None:
        self._stale = False
        super().reset()
        self._last = None
        self._load()

    def retune(self, gains, settings) -> None:
        super().retune(gains, settings)  # the gains setter takes the state back first
        self._load()                     # and the voltage limit and adapt come after it

    def internals(self) -> dict[str, float]:
        if self._last is None:
            return dict(self.state.internals)
        return dict(zip(INTERNALS, self._last))

    def step(self, inp: control_input.ControlInput, dt: float) -> float:
        if runs_at(self, dt):
            u = self._packed.step(self._kernel, self._out, 0, inp, dt)
            if u == u:
                self._stale = True
                self._last = self._out[0].tolist()
                return u
        # A new period (the estimator is rediscretized) or a refused input: the
        # controller's own step, from the state the arrays hold.
        _ = self.state
        u = AftcController.step(self, inp, dt)
        self._last = None
        self._load()
        return u


def describe(controller) -> str:
    """How ``controller`` runs its law, for a log line: 'compiled (numba)' or 'Python'."""
    return 'compiled (numba)' if type(controller) is CompiledAftcController else 'Python'


def make(gains, model, *, voltage_limit: float, rate_hz: float, adapt: bool):
    """A CompiledAftcController of these arguments, or None without numba or with
    PTSS_NO_JIT set (then build an AftcController)."""
    kernel = aftc_kernel.available()
    if kernel is None:
        return None
    return CompiledAftcController(gains, model, voltage_limit=voltage_limit, rate_hz=rate_hz,
                                  adapt=adapt, kernel=kernel)
