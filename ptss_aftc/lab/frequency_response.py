"""Frequency response of the actuator (or of any sampled input-output pair) from time
series: the estimation step of the identification the paper did before Eq. (71).

- :func:`tone_response`: multi-sine or single-sine data, per-tone least-squares sine fit
  (``ptss_aftc.loading.analysis.sine_phasors``; the DFT when a block holds whole
  periods) over whole common periods after settling.
- :func:`welch_response`: chirp (or any broadband) data, H1 estimate Suy/Suu with Welch
  averaging (Hann window, 75 % overlap) and the coherence.

Sampling convention: ``t, u, y`` share one uniform time grid; ``y[k]`` is measured at
``t[k]``, the instant ``u[k]`` is applied. If the actuator receives ``u[k]`` through a
zero-order hold until ``t[k+1]``, the estimate carries the hold's lag
(about -w*dt/2); ``FrequencyResponse.without_hold(dt)`` removes it.

Units: s, rad/s for frequencies of responses (Hz only where a signal is built, as in
scenarios.py), the response in units of y per unit of u. Pure numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.loading.analysis import sine_phasors

__all__ = ['IdentificationError', 'FrequencyResponse', 'fundamental_period',
           'tone_response', 'welch_response']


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
        phasors = sine_phasors(t[start:stop] - t[start],
                               np.column_stack([u[start:stop], y[start:stop]]), w)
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
