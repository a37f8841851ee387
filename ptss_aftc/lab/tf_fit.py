"""Transfer-function fit to a measured frequency response, and the controller's
actuator-model parameters from it: the fitting step of the identification the paper
did before Eq. (71), Ga(s) = 7328 / (s^2 + 108 s + 7372), over the band where the
controller needs it (below 80 rad/s).

- :func:`fit_transfer_function`: Levy's linearized least squares, then
  Sanathanan-Koerner iterations, on a frequency axis scaled by a reference w0, weighted
  for relative error; :func:`fit_quality` its errors over the band.
- :func:`actuator_yaml` / :func:`write_actuator_yaml`: the controller's parameter
  snippet.

Units: rad/s, coefficients highest power of s first. Pure numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import yaml

from ptss_aftc.control.lti import LtiError, TransferFunction
from ptss_aftc.lab.frequency_response import FrequencyResponse, IdentificationError

__all__ = ['FitQuality', 'fit_quality', 'TfFit', 'format_polynomial',
           'fit_transfer_function', 'actuator_yaml', 'write_actuator_yaml']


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
