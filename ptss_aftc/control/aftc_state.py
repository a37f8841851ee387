"""The AFTC's state as the object API shows it: ``AftcState``, a live view of the slots of
``aftc_kernel.STATE`` that the law adapts. No ROS."""
from __future__ import annotations

from ptss_aftc.control import aftc_kernel

__all__ = ['AftcState']


def _slot(name: str, kind: type) -> property:
    def get(self) -> float:
        return kind(self._s[getattr(aftc_kernel.S, name)])

    def put(self, value: float) -> None:
        self._s[getattr(aftc_kernel.S, name)] = float(value)

    return property(get, put, doc=f'{name}, the slot of the state (aftc_kernel.STATE)')


class AftcState:
    """What evolves, a live view of a controller's state: λ̂1, λ̂2 of Eq. (37), (56),
    Tc_hat (N·m, D7), Jm_hat (kg·m²), Bm_hat (N·m·s/rad) and kappa_hat (D8), the count
    of saturated steps, the friction weights theta_f0... (N·m, D12), and the last
    internals. Setting one sets the controller's."""

    FIELDS: tuple[str, ...] = ('lambda1_hat', 'lambda2_hat', 'Tc_hat', 'Jm_hat', 'Bm_hat',
                               'kappa_hat', 'saturated_steps') + aftc_kernel.FRICTION_WEIGHTS
    __slots__ = ('_s', '_internals')
    lambda1_hat = _slot('lambda1_hat', float)
    lambda2_hat = _slot('lambda2_hat', float)
    Tc_hat = _slot('Tc_hat', float)
    Jm_hat = _slot('Jm_hat', float)
    Bm_hat = _slot('Bm_hat', float)
    kappa_hat = _slot('kappa_hat', float)
    saturated_steps = _slot('saturated_steps', int)

    def __init__(self, s, internals) -> None:
        self._s, self._internals = s, internals

    @property
    def friction_weights(self) -> tuple[float, ...]:
        """D12: every weight θ̂i (N·m), rule 0 first (those past the gains' rule count
        stay 0)."""
        return tuple(getattr(self, name) for name in aftc_kernel.FRICTION_WEIGHTS)

    @property
    def internals(self) -> dict[str, float]:
        """The controller's ``internals()``."""
        return self._internals()

    def as_dict(self) -> dict:
        return {**{name: getattr(self, name) for name in self.FIELDS},
                'internals': self.internals}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, AftcState) and self.as_dict() == other.as_dict()

    def __repr__(self) -> str:
        return f'AftcState({self.as_dict()!r})'


for _name in aftc_kernel.FRICTION_WEIGHTS:
    setattr(AftcState, _name, _slot(_name, float))
