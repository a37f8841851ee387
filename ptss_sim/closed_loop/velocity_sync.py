"""Velocity synchronization (Eq. 28) on and off, in the batch runner.

The "off" run is made from outside the law, with the public gains and the
controller's input (the law's own switch, ``AftcGains.velocity_sync``, used by the
ablation of ``ptss_sim.closed_loop.studies``, gives μ2 ≡ 0 the same way):

* ``on``: the default preset as it is. ω̂a comes from the identified actuator model
  driven by θd, corrected by the measured actuator angle θm − Tl/Ks_hat (D6 observer).
* ``command_withheld``: the default preset handed θd = 0 every tick
  (:class:`CommandWithheld`; the plant still gets the real θd). This does *not* switch
  μ2 off: the D6 observer still estimates ω̂a, from the measured angle alone.
* ``off``: the default preset with the observer off (``observer_bandwidth = 0``: the
  paper's open-loop Ga(s)) and θd withheld. Ga(s) at rest with zero input gives
  ω̂a ≡ 0 and ω̂a' ≡ 0, so μ2 ≡ 0 (Eq. 28) and μ2' ≡ 0 (in w2, Eq. 47, and in D4's
  feed-forward). Every other part of the default preset (D1-D5, D7) is unchanged.

No ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from ptss_aftc.control.aftc_gains import DEFAULT_GAINS
from ptss_aftc.control.control_input import ControlInput
from ptss_aftc.control.registry import make_controller
from ptss_aftc.loading.scenarios import Scenario, get_scenario

from ptss_sim.batch import RunResult, simulate
from ptss_sim.closed_loop.study_runs import PassesLatency


class CommandWithheld(PassesLatency):
    """Wraps a controller so that it sees θd = 0 every tick (the plant, driven by the
    batch runner, still gets the scenario's θd). Same step/reset/internals interface."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name = getattr(inner, 'name', type(inner).__name__)

    def reset(self) -> None:
        self.inner.reset()

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    def step(self, inp: ControlInput, dt: float) -> float:
        return self.inner.step(replace(inp, theta_d=0.0), dt)


@dataclass(frozen=True)
class SyncCase:
    """One run of the comparison: key, legend label, and what was done to the AFTC."""

    key: str
    label: str
    how: str


CASES: tuple[SyncCase, ...] = (
    SyncCase('on', 'μ2 on (default preset)',
             'the default preset as it is: ω̂a from Ga(s) on θd, corrected by θm − Tl/Ks '
             '(D6)'),
    SyncCase('command_withheld', 'θd withheld, D6 observer kept',
             'the default preset handed θd = 0: ω̂a from the D6 observer on the measured '
             'angle θm − Tl/Ks alone (μ2 still acts)'),
    SyncCase('off', 'μ2 off (ω̂a ≡ 0)',
             'the default preset with observer_bandwidth = 0 (open-loop Ga, no D6) and θd '
             'withheld: ω̂a ≡ 0, so μ2 ≡ 0 and μ2\' ≡ 0; D1-D5 and D7 unchanged'),
)


def velocity_sync_runs(scenario: Scenario | None = None, *, rate_hz: float = 2000.0
                       ) -> dict[str, RunResult]:
    """The three runs of :data:`CASES` on ``scenario`` (default: the extra-torque test),
    by key.

    Raises:
        ValueError: as ptss_sim.batch.simulate.
    """
    sc = scenario if scenario is not None else get_scenario('extra_torque')
    no_observer = replace(DEFAULT_GAINS, observer_bandwidth=0.0)
    controllers = {
        'on': make_controller('aftc', rate_hz=rate_hz),
        'command_withheld': CommandWithheld(make_controller('aftc', rate_hz=rate_hz)),
        'off': CommandWithheld(make_controller('aftc', no_observer, rate_hz=rate_hz)),
    }
    return {c.key: simulate(controllers[c.key], sc, rate_hz=rate_hz) for c in CASES}
