"""Linear time-invariant systems given as transfer functions, simulated exactly.

A proper transfer function num(s)/den(s) (coefficients highest power first, as in
Eq. (71)) is realized in controllable canonical form on a frequency-scaled time axis,
so that coefficients as large as the 5th-order actuator model's (2.4e16) stay well
conditioned, and discretized *exactly* for a zero-order-hold input (matrix
exponential). Besides the output y, the realization gives y' and y'' from the state,
without numerical differentiation: for a strictly proper model of relative degree r,
y^(k) = C A^k x for k < r and y^(r) = C A^r x + C A^(r-1) B u (input derivatives,
which a sampled command does not have, are taken as zero).

``DiscreteLti.pack`` lays a discretized system out flat and :func:`advance_packed`
steps it there, plain Python that compiled code (the AFTC law) calls too. Pure numpy;
no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from operator import mul

import numpy as np

from scipy.linalg import expm

from ptss_aftc.errors import PtssError
from ptss_aftc.jit import register_jitable

__all__ = ['LtiError', 'zoh', 'TransferFunction', 'DiscreteLti', 'LtiObserver',
           'advance_packed']


class LtiError(PtssError, ValueError):
    """A transfer function or a time step that cannot be simulated."""


def _coefficients(values, what: str) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError) as exc:
        raise LtiError(f'{what} must be a list of numbers, got {values!r}') from exc
    if arr.ndim != 1 or arr.size == 0:
        raise LtiError(f'{what} must be a non-empty 1-D list of numbers, got {values!r}')
    if not np.all(np.isfinite(arr)):
        raise LtiError(f'{what} must be finite, got {list(arr)}')
    nz = np.flatnonzero(arr)
    if nz.size == 0:
        raise LtiError(f'{what} must not be all zeros')
    return arr[nz[0]:]


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of x' = a x + b u for u held over dt (s): exact, from the matrix
    exponential of the augmented matrix [[a, b], [0, 0]]·dt (scipy.linalg.expm)."""
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a * dt
    m[:n, n] = b * dt
    em = expm(m)
    return em[:n, :n], em[:n, n]


@dataclass(frozen=True)
class TransferFunction:
    """A proper continuous-time transfer function num(s)/den(s)."""

    num: tuple[float, ...]
    den: tuple[float, ...]

    @classmethod
    def from_coefficients(cls, num, den) -> 'TransferFunction':
        """Validate and normalize coefficient lists (highest power of s first).

        Raises:
            LtiError: non-finite or empty coefficients, an improper model (numerator
                of higher degree than the denominator), or a zero denominator.
        """
        n = _coefficients(num, 'numerator')
        d = _coefficients(den, 'denominator')
        if n.size > d.size:
            raise LtiError(
                f'transfer function must be proper: numerator degree {n.size - 1} '
                f'exceeds denominator degree {d.size - 1}')
        if d.size < 2:
            raise LtiError('denominator must have degree >= 1 (a dynamic system)')
        return cls(tuple(n / d[0]), tuple(d / d[0]))

    @property
    def order(self) -> int:
        return len(self.den) - 1

    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def is_stable(self) -> bool:
        return bool(np.all(self.poles().real < 0.0))

    def dc_gain(self) -> float:
        if self.den[-1] == 0.0:
            raise LtiError('a transfer function with a pole at s = 0 has no DC gain')
        return self.num[-1] / self.den[-1]

    def freqresp(self, omega) -> np.ndarray:
        """Complex frequency response at angular frequencies omega (rad/s)."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)


class DiscreteLti:
    """Exact zero-order-hold discretization of a transfer function, stepped in time.

    The state lives on a time axis scaled by w0 = |a0|^(1/n) (a0: constant term of the
    monic denominator), which balances the companion matrix. ``step(u)`` advances the
    state by ``dt`` holding ``u`` and returns the output and its first two time
    derivatives at the new sample instant, evaluated with that same ``u``.

    The discretized system, as plain floats, for code that steps it elsewhere (read
    only): ``ad_rows`` (Ad, row by row), ``bd_list`` (Bd) and ``out_rows``, the
    (C A^k, C A^(k-1) B) that give y, y', y'' from [x, u]; :meth:`pack` lays them out
    for :func:`advance_packed`.
    """

    def __init__(self, tf: TransferFunction, dt: float):
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0.0):
            raise LtiError(f'time step dt must be a finite number > 0 s, got {dt!r}')
        self.tf = tf
        self.dt = float(dt)
        n = tf.order
        den = np.asarray(tf.den)
        a0 = abs(den[-1])
        self.w0 = a0 ** (1.0 / n) if a0 > 0.0 else 1.0
        # Scaled variable s' = s / w0: monic denominator coefficients d_k / w0^k.
        scale = self.w0 ** np.arange(n + 1)
        dsc = den / scale
        num = np.zeros(n + 1)
        num[n + 1 - len(tf.num):] = tf.num
        nsc = num / scale
        feed = nsc[0]
        nsc = nsc - feed * dsc  # strictly proper remainder (in the scaled variable)
        a = np.zeros((n, n))
        a[:-1, 1:] = np.eye(n - 1)
        a[-1, :] = -dsc[:0:-1]
        b = np.zeros(n)
        b[-1] = 1.0
        c = nsc[:0:-1].copy()
        self._a = a * self.w0  # true-time dynamics of the scaled state
        self._b = b * self.w0
        self._c = c
        self._d = float(feed)  # a Python float: an np.float64 would make every sample numpy
        self._ad, self._bd = zoh(self._a, self._b, self.dt)
        # Rows giving y, y', y'' from [x, u]: y^(k) = C A^k x + C A^(k-1) B u (+ D u
        # for k = 0); C A^(k-1) B vanishes below the relative degree.
        rows = [(self._c.copy(), self._d)]
        ca = self._c.copy()
        for _ in range(2):
            cu = float(ca @ self._b)
            ca = ca @ self._a
            rows.append((ca.copy(), cu))
        self._rows = rows
        # The per-sample recursion runs on plain floats: for n <= 5, Python arithmetic
        # is several times faster than numpy's per-call overhead. Dot products are
        # sum(map(mul, row, x)): left to right, as sum([...]) would, without the list.
        self.ad_rows = [list(map(float, r)) for r in self._ad]
        self.bd_list = list(map(float, self._bd))
        self.out_rows = [(list(map(float, ca)), float(cu)) for ca, cu in rows]
        self.x: list[float] = [0.0] * n

    def reset(self, u0: float = 0.0) -> None:
        """Start at rest, or in the steady state for a constant input u0."""
        self.x = [0.0] * self.tf.order
        if u0 != 0.0:
            self.x = list(map(float, -np.linalg.solve(self._a, self._b) * float(u0)))

    def outputs(self, u: float) -> tuple[float, float, float]:
        """(y, y', y'') at the current state for the input u."""
        x = self.x
        (c0, u0), (c1, u1), (c2, u2) = self.out_rows
        return (sum(map(mul, c0, x)) + u0 * u, sum(map(mul, c1, x)) + u1 * u,
                sum(map(mul, c2, x)) + u2 * u)

    def step(self, u: float) -> tuple[float, float, float]:
        """Hold u for dt, advance, and return (y, y', y'') at the new instant."""
        x = self.x
        u = float(u)
        self.x = [sum(map(mul, row, x)) + b * u for row, b in zip(self.ad_rows, self.bd_list)]
        return self.outputs(u)

    def pack(self) -> list[float]:
        """The system as one flat list, the layout :func:`advance_packed` reads: n, Ad
        (row by row), Bd, the observer gain L, the rows C, C A, C A² of y, y', y'', their
        input gains, C·L, C·A·L, dt, and 1.0 for an observer (L and its terms are 0 for
        a plain model)."""
        n = len(self.x)
        gain, c_gain, ca_gain, observer = [0.0] * n, 0.0, 0.0, 0.0
        if isinstance(self, LtiObserver):
            gain, c_gain, ca_gain, observer = self.gain_list, self.c_gain, self.ca_gain, 1.0
        return ([float(n)] + [v for row in self.ad_rows for v in row] + self.bd_list + gain
                + [v for row, _ in self.out_rows for v in row] + [u for _, u in self.out_rows]
                + [c_gain, ca_gain, self.dt, observer])

    def held_output_maps(self, taus) -> list[tuple[list[float], float]]:
        """For each τ in ``taus`` (0 <= τ <= dt), (C Φ(τ), C Γ(τ) + D): the output τ
        after the current instant is C Φ(τ) x + (C Γ(τ) + D) u for the input u held."""
        maps = []
        for tau in taus:
            phi, gamma = zoh(self._a, self._b, tau)
            maps.append((list(map(float, self._c @ phi)), float(self._c @ gamma) + self._d))
        return maps

    def freqresp(self, omega) -> np.ndarray:
        """Frequency response of the sampled system from u[k] to the y that step(u[k])
        returns: z C (zI - Ad)^-1 Bd + D. Against the continuous system it carries the
        hold's half-sample lead, a phase of +omega*dt/2."""
        n = self.tf.order
        out = []
        for zi in np.atleast_1d(np.exp(1j * np.asarray(omega, dtype=float) * self.dt)):
            out.append(zi * (self._c @ np.linalg.solve(zi * np.eye(n) - self._ad, self._bd))
                       + self._d)
        return np.asarray(out)


class LtiObserver(DiscreteLti):
    """The model of ``DiscreteLti`` corrected by a measurement of its output.

    x̂[k+1] = Ad x̂[k] + Bd u[k] + L (y_meas[k] - C x̂[k]), with L placed by
    scipy.signal.place_poles on the dual system (Adᵀ, Cᵀ): each continuous pole p of
    the model with |p| < ``bandwidth`` (rad/s) is moved to p·bandwidth/|p|, faster poles
    stay, and Ad - L C gets the images exp(p·dt). Model error and offsets then decay at
    least at ``bandwidth``.
    """

    def __init__(self, tf: TransferFunction, dt: float, bandwidth: float):
        """The model discretized for dt (s) and its gain L placed for ``bandwidth`` (rad/s).

        Raises:
            LtiError: a bad dt or bandwidth, a model with a feed-through, one not
                observable from its output, or observer poles that cannot be placed
                (a repeated pole: one output places each pole once).
        """
        super().__init__(tf, dt)
        if not (np.isfinite(bandwidth) and bandwidth > 0.0):
            raise LtiError(f'observer bandwidth must be a finite number > 0 rad/s, got {bandwidth!r}')
        if self._d != 0.0:
            raise LtiError('an observer needs a strictly proper model')
        n = tf.order
        obs = np.vstack([self._c @ np.linalg.matrix_power(self._ad, k) for k in range(n)])
        if np.linalg.cond(obs) > 1e12:
            raise LtiError('model is not observable from its output')
        # Each model pole slower than the bandwidth is moved out radially to it; faster
        # ones are kept (slowing them would make the estimate worse than the model's).
        cont = np.array([p if abs(p) >= bandwidth else p * (bandwidth / abs(p)) if p != 0
                         else -bandwidth for p in tf.poles()])
        from scipy.signal import place_poles  # ~1 s to import: only an observer needs it
        try:
            placed = place_poles(self._ad.T, self._c[:, None], np.exp(cont * self.dt))
        except ValueError as exc:
            raise LtiError(f'observer poles {cont} cannot be placed: {exc}') from exc
        self._gain = placed.gain_matrix[0]
        # Read only, for code that steps the observer elsewhere (DiscreteLti.pack).
        self.gain_list = list(map(float, self._gain))
        self.c_gain = float(self._c @ self._gain)
        self.ca_gain = float(self._c @ self._a @ self._gain)
        self.bandwidth = float(bandwidth)

    def correct_and_step(self, u: float, y_meas: float) -> tuple[float, float, float]:
        """Inject the output error at the current instant, advance holding u, and
        return (y, y', y'') of the corrected model at the new instant."""
        x = self.x
        innovation = float(y_meas) - sum(map(mul, self.out_rows[0][0], x))  # y = C x (D = 0)
        u = float(u)
        self.x = [sum(map(mul, row, x)) + b * u + g * innovation
                  for row, b, g in zip(self.ad_rows, self.bd_list, self.gain_list)]
        y, yd, ydd = self.outputs(u)
        # The injection moves the state too: its rate (gain·innovation/dt) adds to y'.
        rate = innovation / self.dt
        return y, yd + self.c_gain * rate, ydd + self.ca_gain * rate


@register_jitable
def _dot(p, start: int, x, n: int) -> float:
    """p[start:start + n] · x, summed left to right (as sum(map(mul, row, x)))."""
    acc = 0.0
    for j in range(n):
        acc += p[start + j] * x[j]
    return acc


@register_jitable
def advance_packed(p, start: int, x, u: float, y_meas: float) -> tuple[float, float]:
    """(y', y'') after one step of the system packed at p[start:] (:meth:`DiscreteLti.pack`)
    holding ``u``: ``LtiObserver.correct_and_step(u, y_meas)`` for an observer, else
    ``DiscreteLti.step(u)`` (``y_meas`` unused), the same operations in the same order.

    ``x`` holds the state (n values), advanced in place, then n values of scratch, so
    that compiled code allocates nothing. Plain Python on lists or arrays; compiled
    code calls it too.
    """
    n = int(p[start])
    ad = start + 1
    bd = ad + n * n
    gain = bd + n
    rows = gain + n
    inputs = rows + 3 * n
    tail = inputs + 3                                   # C·L, C·A·L, dt, observer
    observer = p[tail + 3] != 0.0
    innovation = y_meas - _dot(p, rows, x, n) if observer else 0.0  # y = C x (D = 0)
    for i in range(n):
        v = _dot(p, ad + i * n, x, n) + p[bd + i] * u
        x[n + i] = v + p[gain + i] * innovation if observer else v
    for i in range(n):
        x[i] = x[n + i]
    yd = _dot(p, rows + n, x, n) + p[inputs + 1] * u
    ydd = _dot(p, rows + 2 * n, x, n) + p[inputs + 2] * u
    if not observer:
        return yd, ydd
    # The injection moves the state too: its rate (gain·innovation/dt) adds to y'.
    rate = innovation / p[tail + 2]
    return yd + p[tail] * rate, ydd + p[tail + 1] * rate
