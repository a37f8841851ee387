"""Actuator identification: frequency response from time series, transfer-function fit.

The off-line step the paper did before Eq. (71): drive the actuator with a chirp or a
multi-sine, estimate its frequency response from the sampled command u and measured
angle y, and fit a low-order transfer function (Ga(s) = 7328 / (s^2 + 108 s + 7372) in
the paper) over the band where the controller needs it (below 80 rad/s).

- ``tone_response``: multi-sine or single-sine data, per-tone least-squares sine fit
  (the DFT when a block holds whole periods) over whole common periods after settling.
- ``welch_response``: chirp (or any broadband) data, H1 estimate Suy/Suu with Welch
  averaging (Hann window, 50 % overlap) and the coherence.
- ``fit_transfer_function``: Levy's linearized least squares, then Sanathanan-Koerner
  iterations, on a frequency axis scaled by a reference w0, weighted for relative error.
- ``actuator_yaml`` / ``write_bode_plot``: the controller's parameter snippet and a
  measured-vs-fitted Bode diagram.

Sampling convention: ``t, u, y`` share one uniform time grid; ``y[k]`` is measured at
``t[k]``, the instant ``u[k]`` is applied. If the actuator receives ``u[k]`` through a
zero-order hold until ``t[k+1]``, the estimate carries the hold's lag
(about -w*dt/2); ``FrequencyResponse.without_hold(dt)`` removes it.

Units: s, rad/s for frequencies of responses and fits (Hz only where a signal is
built, as in scenarios.py), the response in units of y per unit of u. Pure numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import yaml

from ptss_aftc.errors import PtssError
from ptss_aftc.control.lti import LtiError, TransferFunction


class IdentificationError(PtssError, ValueError):
    """Unusable time series or frequency-response data, or an impossible fit."""


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Complex frequency response samples.

    Attributes:
        omega: angular frequencies, rad/s, increasing, > 0.
        response: complex response at omega (output units per input unit).
        coherence: squared coherence in [0, 1] per frequency (1: output fully
            explained by a linear function of the input; noise lowers it).
    """

    omega: np.ndarray
    response: np.ndarray
    coherence: np.ndarray

    def __post_init__(self):
        w = np.asarray(self.omega, dtype=float)
        h = np.asarray(self.response, dtype=complex)
        c = np.asarray(self.coherence, dtype=float)
        if w.ndim != 1 or h.shape != w.shape or c.shape != w.shape:
            raise IdentificationError(
                f'omega, response and coherence must be 1-D of one length, got shapes '
                f'{w.shape}, {h.shape}, {c.shape}')
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(h)) and np.all(np.isfinite(c))):
            raise IdentificationError('frequency response holds non-finite values')
        if w.size and (w[0] <= 0.0 or np.any(np.diff(w) <= 0.0)):
            raise IdentificationError('omega must be > 0 rad/s and strictly increasing')
        object.__setattr__(self, 'omega', w)
        object.__setattr__(self, 'response', h)
        object.__setattr__(self, 'coherence', c)

    def __len__(self) -> int:
        return self.omega.size

    def in_band(self, w_low: float, w_high: float) -> FrequencyResponse:
        """The samples with w_low <= omega <= w_high (rad/s).

        Raises:
            IdentificationError: an empty or reversed band, or no sample inside it.
        """
        if not (np.isfinite(w_low) and np.isfinite(w_high) and 0.0 <= w_low < w_high):
            raise IdentificationError(
                f'band must satisfy 0 <= low < high (rad/s), got ({w_low!r}, {w_high!r})')
        keep = (self.omega >= w_low) & (self.omega <= w_high)
        if not np.any(keep):
            raise IdentificationError(
                f'no frequency-response sample in the band {w_low:g}-{w_high:g} rad/s '
                f'(data span {self.omega[0]:g}-{self.omega[-1]:g} rad/s)'
                if self.omega.size else 'no frequency-response samples')
        return FrequencyResponse(self.omega[keep], self.response[keep], self.coherence[keep])

    def without_hold(self, dt: float) -> FrequencyResponse:
        """Divide out a zero-order hold of period dt (s) on the input:
        (1 - exp(-j w dt)) / (j w dt), a lag of w*dt/2 and a sinc amplitude."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise IdentificationError(f'hold period dt must be a finite number > 0 s, got {dt!r}')
        x = 1j * self.omega * dt
        return FrequencyResponse(self.omega, self.response * x / (1.0 - np.exp(-x)),
                                 self.coherence)


def _series(t, u, y) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Validate (t, u, y) and return them as arrays with the sample period dt (s)."""
    arrays = []
    for name, v in (('t', t), ('u', u), ('y', y)):
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError) as exc:
            raise IdentificationError(f'{name} must be an array of numbers') from exc
        if a.ndim != 1:
            raise IdentificationError(f'{name} must be 1-D, got shape {a.shape}')
        if not np.all(np.isfinite(a)):
            raise IdentificationError(f'{name} holds non-finite values')
        arrays.append(a)
    t, u, y = arrays
    if not (t.size == u.size == y.size):
        raise IdentificationError(
            f't, u and y must have one length, got {t.size}, {u.size}, {y.size}')
    if t.size < 8:
        raise IdentificationError(f'need at least 8 samples, got {t.size}')
    steps = np.diff(t)
    dt = float(np.median(steps))
    if dt <= 0.0 or np.max(np.abs(steps - dt)) > 1e-6 * dt + 1e-9:
        raise IdentificationError(
            't must be uniformly sampled and increasing (resample the recording first); '
            f'steps range {steps.min():g}-{steps.max():g} s')
    return t, u, y, dt


def fundamental_period(omega) -> float:
    """Period (s) of the common fundamental of tones at omega (rad/s): the longest T
    such that every tone completes a whole number of cycles in T.

    Raises:
        IdentificationError: no tones, a tone <= 0, or tones that are not integer
            multiples (within 1e-6 cycle) of a fundamental at least 1/1000 of the lowest
            tone.
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise IdentificationError(f'tone frequencies must be finite and > 0 rad/s, got {omega!r}')
    ratios = w / w.min()
    for k in range(1, 1001):
        harmonics = ratios * k
        if np.all(np.abs(harmonics - np.round(harmonics)) < 1e-6):
            return 2.0 * np.pi * k / w.min()
    raise IdentificationError(
        'tones are not on a common frequency grid (no fundamental down to 1/1000 of the '
        'lowest tone); analyse them separately')


def _coherence(cross, auto_u, auto_y) -> np.ndarray:
    """|Suy|^2 / (Suu Syy), 0 where the output carries no power."""
    denom = auto_u * auto_y
    with np.errstate(invalid='ignore', divide='ignore'):
        c = np.where(denom > 0.0, np.abs(cross) ** 2 / denom, 0.0)
    return np.clip(c, 0.0, 1.0)


def tone_response(t, u, y, omega, settle_time: float = 0.0) -> FrequencyResponse:
    """Frequency response at known excitation tones (multi-sine or stepped sine).

    The record after ``settle_time`` (s, from t[0]) is cut, from its end backwards,
    into as many whole common periods (``fundamental_period``) as fit; in each block a
    least-squares fit of an offset and cos/sin at every tone gives the phasors U_p, Y_p
    (exactly the DFT bins when a block holds a whole number of samples). Then
    H = sum Y_p U_p* / sum |U_p|^2 and the coherence is the same statistic over blocks
    (identically 1 with a single block).

    Args:
        t, u, y: uniformly sampled time (s), input and output.
        omega: excitation tones, rad/s, below the Nyquist frequency pi/dt.
        settle_time: initial transient to skip, s, >= 0.

    Raises:
        IdentificationError: bad series, tones off a common grid or above Nyquist, a
            record shorter than one common period after settling, a block with too few
            samples for the tones, or a tone with no input amplitude.
    """
    t, u, y, dt = _series(t, u, y)
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    period = fundamental_period(w)
    if np.any(w >= np.pi / dt):
        raise IdentificationError(
            f'tones must lie below the Nyquist frequency {np.pi / dt:g} rad/s, got max {w.max():g}')
    if not (np.isfinite(settle_time) and settle_time >= 0.0):
        raise IdentificationError(f'settle_time must be a finite number >= 0 s, got {settle_time!r}')
    w = np.sort(w)
    available = t.size - int(np.ceil(settle_time / dt - 1e-9))
    per_block = period / dt
    blocks = int(np.floor((available + 0.5) / per_block))
    if blocks < 1:
        raise IdentificationError(
            f'record after settling ({max(available, 0) * dt:g} s) is shorter than one common '
            f'period of the tones ({period:g} s)')
    if per_block < 2 * w.size + 2:
        raise IdentificationError(
            f'a common period holds {per_block:.1f} samples, too few for {w.size} tones')
    u_ph = np.empty((blocks, w.size), dtype=complex)
    y_ph = np.empty((blocks, w.size), dtype=complex)
    for p in range(blocks):
        start = max(0, t.size - int(round((blocks - p) * per_block)))
        stop = t.size - int(round((blocks - p - 1) * per_block))
        tb = t[start:stop] - t[start]
        arg = np.outer(tb, w)
        basis = np.hstack([np.cos(arg), np.sin(arg), np.ones((tb.size, 1))])
        coef, *_ = np.linalg.lstsq(basis, np.column_stack([u[start:stop], y[start:stop]]),
                                   rcond=None)
        # a cos + b sin = Re((a - j b) e^{j w t}): the phasor is a - j b.
        phasors = coef[:w.size] - 1j * coef[w.size:2 * w.size]
        u_ph[p], y_ph[p] = phasors[:, 0], phasors[:, 1]
    auto_u = np.sum(np.abs(u_ph) ** 2, axis=0)
    silent = auto_u <= 1e-24 * auto_u.max()
    if np.any(silent):
        raise IdentificationError(
            f'no input amplitude at tone(s) {[round(float(x), 6) for x in w[silent]]} rad/s')
    cross = np.sum(y_ph * np.conj(u_ph), axis=0)
    auto_y = np.sum(np.abs(y_ph) ** 2, axis=0)
    return FrequencyResponse(w, cross / auto_u, _coherence(cross, auto_u, auto_y))


def welch_response(t, u, y, segment_time: float = 4.0,
                   band: tuple[float, float] | None = None) -> FrequencyResponse:
    """H1 frequency-response estimate Suy/Suu with Welch averaging, and the coherence.

    Segments of ``segment_time`` s (frequency resolution 2*pi/segment_time rad/s),
    Hann window, 75 % overlap, the record's mean removed and the record padded at both
    ends (see the comments in the code). Suited to a chirp recorded from rest to rest:
    every frequency it sweeps is seen by several segments, and the coherence flags
    bins the sweep did not excite (or where noise dominates).

    Args:
        t, u, y: uniformly sampled time (s), input and output.
        segment_time: Welch segment length, s.
        band: (low, high) rad/s to keep; default every bin above 0 up to Nyquist.

    Raises:
        IdentificationError: bad series, a segment longer than the record or shorter
            than 8 samples, an empty band, or bins with no input power in the band.
    """
    t, u, y, dt = _series(t, u, y)
    if not (np.isfinite(segment_time) and segment_time > 0.0):
        raise IdentificationError(f'segment_time must be a finite number > 0 s, got {segment_time!r}')
    n = int(round(segment_time / dt))
    if n < 8 or n > t.size:
        raise IdentificationError(
            f'segment_time {segment_time:g} s gives {n} samples per segment; need 8 to '
            f'{t.size} (the record length)')
    # Periodic Hann at 75 % overlap: the squared windows sum to a constant, so a
    # frequency the sweep passes at time t* is weighted alike in every segment it falls
    # in, and the first-order bias of a time-varying excitation (window slope times
    # group delay) cancels between segments.
    # The record is taken to rest at its mean outside [t0, t_end] (a chirp recorded
    # from rest to rest) and padded with 3/4 segment of it at each end, so that every
    # recorded sample gets the same total weight.
    window = np.hanning(n + 1)[:n]
    hop = max(1, n // 4)
    head = np.zeros(n - hop)
    tail = np.zeros(n - hop + (-(t.size + n - 2 * hop)) % hop)  # segments end flush
    u = np.concatenate([head, u - u.mean(), tail])
    y = np.concatenate([head, y - y.mean(), tail])
    starts = range(0, u.size - n + 1, hop)
    suu = np.zeros(n // 2 + 1)
    syy = np.zeros(n // 2 + 1)
    suy = np.zeros(n // 2 + 1, dtype=complex)
    for s in starts:
        uf = np.fft.rfft(window * u[s:s + n])
        yf = np.fft.rfft(window * y[s:s + n])
        suu += np.abs(uf) ** 2
        syy += np.abs(yf) ** 2
        suy += yf * np.conj(uf)
    omega = 2.0 * np.pi * np.fft.rfftfreq(n, dt)
    keep = omega > 0.0
    if band is not None:
        low, high = band
        if not (np.isfinite(low) and np.isfinite(high) and 0.0 <= low < high):
            raise IdentificationError(
                f'band must satisfy 0 <= low < high (rad/s), got {band!r}')
        keep &= (omega >= low) & (omega <= high)
    if not np.any(keep):
        raise IdentificationError(f'no frequency bin in the band {band!r} rad/s at resolution '
                                  f'{2 * np.pi / (n * dt):g} rad/s')
    if np.any(suu[keep] <= 0.0):
        raise IdentificationError('the input has no power at some frequencies of the band; '
                                  'narrow the band to what the excitation covers')
    return FrequencyResponse(omega[keep], suy[keep] / suu[keep],
                             _coherence(suy[keep], suu[keep], syy[keep]))


@dataclass(frozen=True)
class FitQuality:
    """How well a fitted model matches the measured response over the fitted band.

    Attributes:
        max_relative_error: max over the band of |H_fit - H_meas| / |H_meas|.
        rms_relative_error: RMS over the band of the same.
        max_phase_error_deg: max over the band of |angle(H_fit / H_meas)|, degrees.
        band: (lowest, highest) frequency of the samples used, rad/s.
        points: number of frequency samples.
    """

    max_relative_error: float
    rms_relative_error: float
    max_phase_error_deg: float
    band: tuple[float, float]
    points: int


def fit_quality(tf: TransferFunction, fr: FrequencyResponse) -> FitQuality:
    """Relative and phase error of the model ``tf`` against the samples ``fr``.

    Raises:
        IdentificationError: no samples, or a zero measured response.
    """
    if len(fr) == 0:
        raise IdentificationError('no frequency-response samples to compare against')
    if np.any(fr.response == 0.0):
        raise IdentificationError('measured response is zero at some frequency; '
                                  'relative error is undefined there')
    fitted = tf.freqresp(fr.omega)
    rel = np.abs(fitted - fr.response) / np.abs(fr.response)
    phase = np.degrees(np.abs(np.angle(fitted / fr.response)))
    return FitQuality(float(rel.max()), float(np.sqrt(np.mean(rel ** 2))), float(phase.max()),
                      (float(fr.omega[0]), float(fr.omega[-1])), len(fr))


@dataclass(frozen=True)
class TfFit:
    """A fitted transfer function and its quality.

    Attributes:
        tf: the model, coefficients highest power of s first, monic denominator.
        quality: its error against the data over the band.
        iterations: Sanathanan-Koerner iterations run after Levy's solution.
        converged: the coefficients settled to the tolerance before the limit.
    """

    tf: TransferFunction
    quality: FitQuality
    iterations: int
    converged: bool

    @property
    def stable(self) -> bool:
        """All poles of the fit in the open left half plane."""
        return self.tf.is_stable()

    def summary(self) -> str:
        """Multi-line text: the model, its poles, stability and band errors."""
        q = self.quality
        lines = [f'G(s) = ({format_polynomial(self.tf.num)}) / ({format_polynomial(self.tf.den)})',
                 'poles (rad/s): ' + ', '.join(f'{p:.6g}' for p in np.sort_complex(self.tf.poles())),
                 f'stable: {"yes" if self.stable else "NO"}; DC gain '
                 + (f'{self.tf.dc_gain():.6g}' if self.tf.den[-1] != 0.0 else 'infinite'),
                 f'band {q.band[0]:g}-{q.band[1]:g} rad/s, {q.points} points: relative error '
                 f'max {100 * q.max_relative_error:.3g} %, RMS {100 * q.rms_relative_error:.3g} %, '
                 f'phase error max {q.max_phase_error_deg:.3g} deg',
                 f'Sanathanan-Koerner iterations: {self.iterations}'
                 + ('' if self.converged else ' (limit reached, not converged)')]
        return '\n'.join(lines)


def format_polynomial(coefficients: Sequence[float], var: str = 's') -> str:
    """'7328' or 's^2 + 108 s + 7372' from coefficients, highest power first."""
    c = list(coefficients)
    n = len(c) - 1
    terms = []
    for i, a in enumerate(c):
        if a == 0.0:
            continue
        p = n - i
        mag = abs(a)
        body = f'{mag:.6g}' if (mag != 1.0 or p == 0) else ''
        if p >= 1:
            body = (body + ' ' if body else '') + (var if p == 1 else f'{var}^{p}')
        sign = '-' if a < 0 else '+'
        terms.append((sign, body))
    if not terms:
        return '0'
    text = ('-' if terms[0][0] == '-' else '') + terms[0][1]
    for sign, body in terms[1:]:
        text += f' {sign} {body}'
    return text


def _weights(fr: FrequencyResponse, weights) -> np.ndarray:
    if weights is None:
        return np.ones(len(fr))
    w = np.asarray(weights, dtype=float)
    if w.shape != fr.omega.shape or not np.all(np.isfinite(w)) or np.any(w < 0.0) or not np.any(w > 0.0):
        raise IdentificationError(
            f'weights must be finite, >= 0, not all zero, one per frequency ({len(fr)})')
    return w


def fit_transfer_function(fr: FrequencyResponse, order: int = 2, num_order: int = 0,
                          band: tuple[float, float] | None = None, weights=None,
                          max_iterations: int = 100, tol: float = 1e-10) -> TfFit:
    """Fit num(s)/den(s) of degrees ``num_order`` / ``order`` to frequency-response data.

    Minimizes, approximately, the weighted relative error sum w_i |G(j w_i) - H_i|^2 /
    |H_i|^2 over the band: Levy's linearization N(s) - H D(s) = 0 with a monic
    denominator, solved by least squares on stacked real and imaginary rows, then
    Sanathanan-Koerner iterations that divide each row by |D_prev(j w_i)| so the
    linearized residual converges to the output error. The frequency axis is scaled by
    w0 = sqrt(w_min w_max) and the columns normalized, which keeps high orders well
    conditioned. Of all iterates the one with the lowest RMS relative error is kept.
    The default num_order 0 gives an all-pole model like Eq. (71),
    7328 / (s^2 + 108 s + 7372).

    Args:
        fr: measured response (rad/s, complex).
        order: denominator degree n >= 1.
        num_order: numerator degree m, 0 <= m <= n (relative degree n - m).
        band: (low, high) rad/s to fit over; default all of ``fr``.
        weights: optional non-negative weight per sample of ``fr`` (after ``band``),
            e.g. the coherence.
        max_iterations: Sanathanan-Koerner iteration limit, >= 0.
        tol: convergence threshold on the relative change of the scaled coefficients.

    Raises:
        IdentificationError: bad orders, fewer real equations than unknowns, a zero
            measured response, or a fit that gives no finite proper model.
    """
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise IdentificationError(f'order must be an integer >= 1, got {order!r}')
    if not (isinstance(num_order, (int, np.integer)) and 0 <= num_order <= order):
        raise IdentificationError(
            f'num_order must be an integer in [0, order={order}], got {num_order!r}')
    if not (isinstance(max_iterations, (int, np.integer)) and max_iterations >= 0):
        raise IdentificationError(f'max_iterations must be an integer >= 0, got {max_iterations!r}')
    if band is not None:
        fr = fr.in_band(*band)
    w_user = _weights(fr, weights)
    unknowns = num_order + 1 + order
    if 2 * len(fr) < unknowns:
        raise IdentificationError(
            f'{len(fr)} frequency samples give {2 * len(fr)} real equations, fewer than the '
            f'{unknowns} unknowns of an order-{order} / num-order-{num_order} model')
    h = fr.response
    if np.any(h == 0.0):
        raise IdentificationError('measured response is zero at some frequency')
    w0 = float(np.sqrt(fr.omega[0] * fr.omega[-1]))
    s = 1j * fr.omega / w0
    num_cols = s[:, None] ** np.arange(num_order + 1)
    den_cols = s[:, None] ** np.arange(order)
    a_complex = np.hstack([num_cols, -h[:, None] * den_cols])
    b_complex = h * s ** order
    base = np.sqrt(w_user) / np.abs(h)  # relative error: rows scaled by 1/|H|

    def solve(row_weight: np.ndarray) -> np.ndarray:
        a = a_complex * row_weight[:, None]
        b = b_complex * row_weight
        a_real = np.vstack([a.real, a.imag])
        b_real = np.concatenate([b.real, b.imag])
        norms = np.linalg.norm(a_real, axis=0)
        norms[norms == 0.0] = 1.0
        theta, *_ = np.linalg.lstsq(a_real / norms, b_real, rcond=None)
        return theta / norms

    def model(theta: np.ndarray) -> TransferFunction | None:
        # Scaled coefficients (ascending powers of s/w0) -> monic, highest power of s first.
        num = theta[:num_order + 1] * w0 ** (order - np.arange(num_order + 1))
        den = np.append(theta[num_order + 1:] * w0 ** (order - np.arange(order)), 1.0)
        try:
            return TransferFunction.from_coefficients(num[::-1], den[::-1])
        except LtiError:
            return None

    best: TransferFunction | None = None
    best_rms = np.inf

    def consider(theta: np.ndarray) -> None:
        nonlocal best, best_rms
        tf = model(theta)
        if tf is not None:
            rms = fit_quality(tf, fr).rms_relative_error
            if rms < best_rms:
                best, best_rms = tf, rms

    theta = solve(base)  # Levy
    consider(theta)
    iterations, converged = 0, False
    while iterations < max_iterations and not converged:
        den_prev = np.abs(s ** order + den_cols @ theta[num_order + 1:])
        if np.any(den_prev == 0.0):
            break  # a pole on the sampled axis: no further reweighting possible
        new = solve(base / den_prev)  # Sanathanan-Koerner
        iterations += 1
        converged = np.max(np.abs(new - theta)) <= tol * np.max(np.abs(new))
        theta = new
        consider(theta)
    if best is None:
        raise IdentificationError('the fit produced no finite proper transfer function')
    return TfFit(best, fit_quality(best, fr), iterations, converged)


def actuator_yaml(tf: TransferFunction, comment: str | None = None) -> str:
    """The controller's actuator-model parameters as a ROS 2 parameter-file snippet:
    ``aftc_controller: ros__parameters: actuator_model: {num: [...], den: [...]}``
    (parameters ``actuator_model.num`` / ``actuator_model.den``, floats, highest power
    of s first). ``comment`` lines go on top as YAML comments.

    Raises:
        IdentificationError: an unstable model (the controller would run it open loop).
    """
    if not tf.is_stable():
        raise IdentificationError(
            'refusing to write an unstable actuator model (poles '
            + ', '.join(f'{p:.4g}' for p in tf.poles()) + ')')
    doc = {'aftc_controller': {'ros__parameters': {'actuator_model': {
        'num': [float(c) for c in tf.num], 'den': [float(c) for c in tf.den]}}}}
    header = ''.join(f'# {line}\n' for line in (comment.splitlines() if comment else []))
    return header + yaml.safe_dump(doc, default_flow_style=None, sort_keys=False)


def write_actuator_yaml(path: str, tf: TransferFunction, comment: str | None = None) -> None:
    """Write ``actuator_yaml(tf, comment)`` to ``path`` (overwriting it).

    Raises:
        IdentificationError: an unstable model, or the file cannot be written.
    """
    text = actuator_yaml(tf, comment)
    try:
        with open(path, 'w', encoding='utf-8') as f:
            f.write(text)
    except OSError as exc:
        raise IdentificationError(f'cannot write {path}: {exc}') from exc


def write_bode_plot(path: str, measured: FrequencyResponse,
                    models: Mapping[str, TransferFunction] | None = None,
                    title: str = '', marks: Mapping[str, float] | None = None,
                    measured_label: str = 'measured') -> None:
    """Bode diagram (magnitude dB, phase deg, log frequency rad/s) to a PNG file.

    Args:
        path: output file (.png).
        measured: data, drawn as markers.
        models: label -> transfer function, drawn as lines over the data's span.
        title: figure title.
        marks: label -> frequency (rad/s), drawn as vertical lines.
        measured_label: legend entry of the data.

    Raises:
        IdentificationError: empty data, or the file cannot be written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if len(measured) == 0:
        raise IdentificationError('nothing to plot: no frequency-response samples')
    fig = Figure(figsize=(8.0, 6.5))
    FigureCanvasAgg(fig)
    ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
    w = measured.omega
    ax_mag.semilogx(w, 20 * np.log10(np.abs(measured.response)), 'o', ms=3, label=measured_label)
    ax_ph.semilogx(w, np.degrees(np.unwrap(np.angle(measured.response))), 'o', ms=3)
    dense = np.geomspace(w[0], w[-1], 400) if w.size > 1 else w
    for label, tf in (models or {}).items():
        g = tf.freqresp(dense)
        ax_mag.semilogx(dense, 20 * np.log10(np.abs(g)), '-', label=label)
        ax_ph.semilogx(dense, np.degrees(np.unwrap(np.angle(g))), '-')
    for label, wm in (marks or {}).items():
        for ax in (ax_mag, ax_ph):
            ax.axvline(wm, ls='--', lw=0.8, color='gray')
        ax_mag.annotate(label, (wm, 0.02), xycoords=('data', 'axes fraction'),
                        rotation=90, fontsize=8, ha='right', va='bottom')
    ax_mag.set_ylabel('magnitude (dB)')
    ax_ph.set_ylabel('phase (deg)')
    ax_ph.set_xlabel('frequency (rad/s)')
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which='both', lw=0.3)
    ax_mag.legend(fontsize=8)
    if title:
        ax_mag.set_title(title)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=120)
    except OSError as exc:
        raise IdentificationError(f'cannot write {path}: {exc}') from exc
