"""The closed-loop studies' batch runs: plant conditions, jobs and a process pool (ROS-free).

Plant conditions are factors on Table 1 (a heating ramp among them); the AFTC may have
its estimates frozen or its ticks stalled; a :class:`Job` is one deterministic
(seeded) run. ``ptss_sim.closed_loop.studies`` builds its tables from these runs, and
``robustness_study`` its plants from :class:`Condition`.
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
import multiprocessing
import os
from typing import Any, Callable

import numpy as np

from ptss_aftc.control.aftc_gains import AftcGains
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_kernel import FRICTION_WEIGHTS
from ptss_aftc.loading.metrics import is_bounded
from ptss_aftc.loading.scenarios import get_scenario

from ptss_sim.batch import simulate
from ptss_sim.plant import FrictionParams, PlantParams

__all__ = ['ADAPTIVE_STATE', 'Condition', 'NOMINAL', 'MISMATCH_SET', 'PassesLatency', 'Frozen',
           'GAP_RATE', 'Stalled', 'Job', 'run_job', 'run_all']

ADAPTIVE_STATE = ('lambda1_hat', 'lambda2_hat', 'Tc_hat', 'Jm_hat', 'Bm_hat',
                  'kappa_hat') + FRICTION_WEIGHTS


@dataclass(frozen=True)
class Condition:
    """A plant condition: factors on the nominal plant, noise, an optional ramp
    (Km and friction factors reached linearly between ramp[0] and ramp[1] s), and an
    optional friction curve (Tc, Ts in N·m, ωs in rad/s) in place of the nominal one."""

    label: str
    Jm: float = 1.0
    Bm: float = 1.0
    Km: float = 1.0
    Ks: float = 1.0
    friction: float = 1.0
    noise: float = 0.0
    ramp: tuple[float, float] | None = None
    ramp_Km: float = 1.0
    ramp_friction: float = 1.0
    curve: tuple[float, float, float] | None = None

    def params(self, Km_f: float = 1.0, fr_f: float = 1.0) -> PlantParams:
        p, f = PlantParams(), FrictionParams()
        if self.curve is not None:
            f = replace(f, Tc=self.curve[0], Ts=self.curve[1], omega_s=self.curve[2])
        fr = self.friction * fr_f
        return replace(p, Jm=p.Jm * self.Jm, Bm=p.Bm * self.Bm, Km=p.Km * self.Km * Km_f,
                       Ks=p.Ks * self.Ks, torque_noise_std=self.noise,
                       friction=replace(f, Tc=f.Tc * fr, Ts=f.Ts * fr))

    def schedule(self) -> Callable[[float], PlantParams] | None:
        if self.ramp is None:
            return None
        t0, t1 = self.ramp
        cache: dict[float, PlantParams] = {}

        def at(t: float) -> PlantParams:
            s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
            s = round(s, 3)  # 1000 distinct plants over the ramp
            if s not in cache:
                cache[s] = self.params(1.0 + s * (self.ramp_Km - 1.0),
                                       1.0 + s * (self.ramp_friction - 1.0))
            return cache[s]
        return at


NOMINAL = Condition('nominal')
MISMATCH_SET: tuple[Condition, ...] = (
    Condition('Jm ×0.6', Jm=0.6), Condition('Jm ×1.5', Jm=1.5),
    Condition('Bm ×0.6', Bm=0.6), Condition('Bm ×1.5', Bm=1.5),
    Condition('Km ×0.8', Km=0.8), Condition('Km ×1.2', Km=1.2),
    Condition('Ks ×0.85', Ks=0.85), Condition('Ks ×1.15', Ks=1.15),
    Condition('friction ×0.5', friction=0.5), Condition('friction ×2', friction=2.0),
    Condition('heating: Km −20 %, friction ×1.5 over 10 s', ramp=(10.0, 20.0),
              ramp_Km=0.8, ramp_friction=1.5),
    Condition('noise 0.2 N·m', noise=0.2), Condition('noise 0.5 N·m', noise=0.5),
)


class PassesLatency:
    """For a wrapper of a law (``self.inner``): the inner law's ``latency``, which
    batch.simulate sets on an AFTC for the delay it simulates."""

    @property
    def latency(self) -> int:
        """The inner law's loop latency (samples)."""
        return self.inner.latency

    @latency.setter
    def latency(self, samples: int) -> None:
        self.inner.latency = samples


class Frozen(PassesLatency):
    """An AFTC whose adaptive estimates are held at given values (adapt off)."""

    name = 'aftc'

    def __init__(self, gains: AftcGains, values: dict[str, float]):
        self.inner = AftcController(gains, adapt=False)
        self.values = values

    def reset(self) -> None:
        self.inner.reset()
        for k, v in self.values.items():
            setattr(self.inner.state, k, v)

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    def step(self, inp, dt):
        return self.inner.step(inp, dt)


GAP_RATE = 2000.0  # Hz, the batch runs' rate: a gap's onset (s) as a tick index


class Stalled(PassesLatency):
    """A controller that does not run for ``periods`` ticks from tick ``first``: its
    last voltage is held, and the samples of those ticks never reach it."""

    def __init__(self, inner, first: int, periods: int) -> None:
        self.inner, self.first, self.periods = inner, first, periods
        self.name = inner.name
        self._k, self._u = 0, 0.0

    def reset(self) -> None:
        self.inner.reset()
        self._k, self._u = 0, 0.0

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    def step(self, inp, dt):
        k, self._k = self._k, self._k + 1
        if not self.first <= k < self.first + self.periods:
            self._u = self.inner.step(inp, dt)
        return self._u


@dataclass(frozen=True)
class Job:
    """One batch run: what to build and where to run it: the AFTC's ``gains``, a
    built-in ``scenario`` run for ``duration`` s, on the plant ``condition``, with
    ``delay`` samples between a sample and its voltage; ``frozen``: (estimate, value)
    pairs the AFTC holds (adapt off), ``adapt`` False: every estimate held at its
    initial value; ``seed`` of the sensor noise; ``gap``: one stall of the controller."""

    gains: AftcGains
    scenario: str
    duration: float
    condition: Condition = NOMINAL
    delay: int = 0
    frozen: tuple[tuple[str, float], ...] | None = None
    adapt: bool = True
    seed: int = 0
    gap: tuple[float, int] | None = None  # (s, periods): the controller stalls then


def run_job(job: Job) -> dict[str, Any]:
    """Run one job in the batch runner (``ptss_sim.batch.simulate``).

    Parameters
    ----------
    job : Job
        What to run.

    Returns
    -------
    dict
        ``eF``, ``eM``, ``rms``: the metrics of the noise-free torque error (N·m);
        ``saturated``: the share of samples at the 10 V limit (0-1); ``bounded``: under
        0.1 % saturated and eM below twice the open loop's eF
        (``loading.metrics.is_bounded``);
        ``state``: the adaptive estimates at the end (:data:`ADAPTIVE_STATE`, each in
        its own unit); with a ``gap``, ``gap_max``: the largest |e| (N·m) from 0.1 s
        before to 0.5 s after its onset.
    """
    if job.frozen is not None:
        ctl = Frozen(job.gains, dict(job.frozen))
    else:
        ctl = AftcController(job.gains, adapt=job.adapt)
    sc = get_scenario(job.scenario).with_duration(job.duration)
    if job.gap is not None:
        ctl = Stalled(ctl, int(round(job.gap[0] * GAP_RATE)), job.gap[1])
    r = simulate(ctl, sc, plant_params=job.condition.params(), seed=job.seed,
                 delay_samples=job.delay, schedule=job.condition.schedule())
    m = r.metrics_true
    state = {k: float(r.internals[k][-1]) for k in ADAPTIVE_STATE if k in r.internals}
    saturated = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
    row = {'eF': m.eF, 'eM': m.eM, 'rms': m.rms, 'bounded': is_bounded(m.eM, saturated),
           'saturated': saturated, 'state': state}
    if job.gap is not None:
        near = (r.t >= job.gap[0] - 0.1) & (r.t <= job.gap[0] + 0.5)
        row['gap_max'] = float(np.max(np.abs(r.torque_true - r.xd)[near]))
    return row


def run_all(jobs: list[Job], workers: int | None = None) -> list[dict[str, Any]]:
    """Every job's :func:`run_job` row, in job order, on a process pool.

    Parameters
    ----------
    jobs : list of Job
        The runs.
    workers : int, optional
        Processes (default: one per core); 1 runs them in this process.

    Returns
    -------
    list of dict
        One row per job, in order, equal to the serial runs.

    Notes
    -----
    The workers are spawned, not forked: a child forked from a process that has used
    rclpy (a test session, a node) inherits its DDS objects and can deadlock when its
    garbage collector finalizes them.
    """
    workers = workers or os.cpu_count() or 1
    if workers <= 1 or len(jobs) == 1:
        return [run_job(j) for j in jobs]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
        return list(pool.map(run_job, jobs))

