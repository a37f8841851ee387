"""The adaptive state of a controller: what carries over from one loading test to the next
unless it is reset, and its one-line text form.

:data:`ADAPTIVE_STATE` names the estimates a core may report in ``internals()``;
:func:`adaptive_state` reads them from a core; :func:`format_state` and
:func:`parse_state` are the text of ``~/reset_adaptation``'s answer and its reading by
``loading_test``, written once here so that both sides agree. Plain Python; no ROS.
"""
from __future__ import annotations

from typing import Mapping, Protocol

from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX

ADAPTIVE_STATE: tuple[str, ...] = ('lambda1_hat', 'lambda2_hat', 'Tc_hat', 'Jm_hat', 'Bm_hat',
                                   'kappa_hat') + tuple(f'theta_f{i}'
                                                        for i in range(FRICTION_RULES_MAX))
"""λ̂1, λ̂2 (Eq. 37, 56), T̂c (N·m, D7; with D12 the learned friction level at the
present velocity), Ĵm (kg·m²), B̂m (N·m·s/rad), κ̂ (D8), the weights θ̂i of D12's fuzzy
friction approximator (N·m; 0 past its rule count), in this order: what /diagnostics
reports and a loading test's bag keeps at its end. A baseline law reports 0 for those
on aftc/internal (INTERNAL_LABELS) and nothing for the others; a PID's integral is reset with the rest of its state but not
reported (it is not among its internals)."""


class _HasInternals(Protocol):
    def internals(self) -> Mapping[str, float]: ...


def adaptive_state(core: _HasInternals) -> dict[str, float]:
    """Those of ADAPTIVE_STATE that ``core.internals()`` holds, as floats, in that order;
    one it lacks is taken from the core's ``state`` where that has it (the AFTC's
    internals after a reset hold only INTERNAL_LABELS until its next step)."""
    values = dict(core.internals())
    state = getattr(core, 'state', None)
    for k in ADAPTIVE_STATE:
        if k not in values and isinstance(getattr(state, k, None), (int, float)):
            values[k] = getattr(state, k)
    return {k: float(values[k]) for k in ADAPTIVE_STATE if k in values}


def format_state(state: Mapping[str, float]) -> str:
    """``name=value`` pairs, comma-separated, each float exact (``repr``)."""
    return ', '.join(f'{k}={float(v)!r}' for k, v in state.items())


def parse_state(text: str) -> dict[str, float]:
    """The pairs of :func:`format_state` in ``text`` whose name is in ADAPTIVE_STATE and
    whose value is a number; the words around a list (``reset to lambda1_hat=0.4, ...
    kappa_hat=1.0) ...``) are skipped, anything else is left out."""
    out = {}
    for pair in text.split(','):
        words, sep, value = pair.partition('=')
        name = words.split()[-1] if words.split() else ''
        if not sep or name not in ADAPTIVE_STATE or not value.split():
            continue
        try:
            out[name] = float(value.split()[0].rstrip(');'))
        except ValueError:
            pass
    return out
