"""The AFTC's loop delay found by the controller (ptss_aftc.control.loop_delay), applied off
the tick path. Plain Python; no ROS.

:class:`BoxDesign` computes the D2 box (margins.design_bounds, 80-250 ms of numpy) in a
child process, ``python -m ptss_aftc.control.delay_design``: in a thread of the node's
process it would hold the interpreter lock, and the ticks with it, for ms at a time.
The child drops a real-time scheduling class it inherited and runs niced.

:class:`AutoLoopDelay` is what a controller node runs: the resolver for its
``aftc.loop_delay`` (:meth:`configured`, :meth:`activate`), each report's sample-age
p99 (:meth:`report`), which starts a design when the choice differs from the delay
in use and, when the design is done, packs the law's new parameter array
(``AftcController.prepared``) and leaves it for the supervisor to swap in at the start
of the next tick (``Supervisor.between_ticks``). The tick never waits for a design; a
design made for gains that changed meanwhile is dropped and made again.
"""
from __future__ import annotations

from dataclasses import asdict, replace
import json
import os
from pathlib import Path
import subprocess
import sys
from typing import Any, Callable

from ptss_aftc.control.aftc_gains import AUTO
from ptss_aftc.control.loop_delay import LoopDelayResolver, uses_loop_delay
from ptss_aftc.control.margins import GainBounds, LoopMargins, design_bounds
from ptss_aftc.errors import PtssError

__all__ = ['DesignError', 'BoxDesign', 'AutoLoopDelay', 'main']

_ROOT = Path(__file__).resolve().parents[2]  # where ptss_aftc is imported from


class DesignError(PtssError, RuntimeError):
    """The child process could not design the box."""


class BoxDesign:
    """margins.design_bounds(delay, rate_hz, model, gains' k1, k2 and margins) in a child
    process, started at construction; :meth:`poll` gives its result once done."""

    def __init__(self, delay: int, rate_hz: float, model: Any, gains: Any) -> None:
        self.delay = delay
        args = [delay, rate_hz, model.Km, model.Ks, model.Jm, model.Bm, gains.k1, gains.k2,
                gains.gain_margin_db, gains.phase_margin_deg]
        env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
            filter(None, (str(_ROOT), os.environ.get('PYTHONPATH'))))}
        self._proc = subprocess.Popen([sys.executable, '-m', __name__, json.dumps(args)],
                                      stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, env=env, text=True)

    def poll(self) -> GainBounds | None:
        """The box once the child is done, else None.

        Raises:
            DesignError: the child failed (its last error line says why).
        """
        if self._proc.poll() is None:
            return None
        out, err = self._proc.communicate()
        if self._proc.returncode != 0:
            lines = err.strip().splitlines() or [f'exit code {self._proc.returncode}']
            raise DesignError(f'loop-gain box for {self.delay} samples: {lines[-1]}')
        d = json.loads(out)
        return GainBounds(**{**d, 'worst': LoopMargins(**d['worst'])})

    def cancel(self) -> None:
        """Stop the child if it still runs."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.communicate()


class AutoLoopDelay:
    """The loop delay of a node's AFTC, chosen (loop_delay.LoopDelayResolver) and
    designed off the tick path; ``log`` takes each line to log (a choice, a swap)."""

    def __init__(self, config: Any, lockstep: bool, log: Callable[[str], None]) -> None:
        self._log, self.lockstep = log, bool(lockstep)
        self._job: tuple[BoxDesign, Any] | None = None
        self._in_use: int | None = None
        self.resolver = self._resolver(config)

    def _resolver(self, config: Any) -> LoopDelayResolver:
        gains = config.gains.get('aftc')
        r = LoopDelayResolver(AUTO if gains is None else gains.loop_delay, self.lockstep)
        if gains is not None and (r.setting != AUTO or uses_loop_delay(gains)):
            self._log(f'aftc.loop_delay {r.choice.delay} samples: {r.choice.reason}')
        return r

    @property
    def delay(self) -> int:
        """The chosen delay (samples)."""
        return self.resolver.choice.delay

    def configured(self, config: Any) -> Any:
        """``config`` (a ControllerConfig) with the chosen delay as its latency; a new
        aftc.loop_delay in it starts the choice again."""
        gains = config.gains.get('aftc')
        if gains is not None and gains.loop_delay != self.resolver.setting:
            self.resolver = self._resolver(config)
        return replace(config, latency=self.delay)

    def activate(self, sup: Any, lockstep: bool) -> None:
        """Before the loop starts (no tick yet): the choice again for the clock the node
        runs on now, designed in place."""
        if bool(lockstep) != self.lockstep:
            self.lockstep = bool(lockstep)
            self.resolver = self._resolver(sup.config)
        self.cancel()
        if hasattr(sup.core, 'latency'):
            sup.core.latency = self.delay
        sup.config = replace(sup.config, latency=self.delay)

    def report(self, sup: Any, p99_periods: float, ages: int) -> None:
        """One report's sample-age p99 (periods) over ``ages`` ticks: the choice moved,
        a design started, finished or swapped (from the report timer, between ticks)."""
        core = getattr(sup, 'core', None)
        delay = getattr(core, 'loop_delay', None)
        if delay is not None and delay != self._in_use:
            if self._in_use is not None:
                self._log(f'aftc.loop_delay {delay} samples in use (designed off the tick '
                          f'path, swapped in between ticks), was {self._in_use}')
            self._in_use = delay
        choice = self.resolver.observe(p99_periods, ages)
        if choice is not None:
            self._log(f'aftc.loop_delay {choice.delay} samples: {choice.reason}')
        if delay is None or core.gains.loop_delay != AUTO:
            self.cancel()
            return
        if self._job is not None:
            self._finish(sup, core)
        elif delay != self.delay:
            gains = core.gains
            if gains.bound_gains:
                self._job = (BoxDesign(self.delay, core.rate_hz, core.model, gains), gains)
            else:  # no box to design: only the D9 lead changes
                self._swap(sup, core, core.prepared(self.delay, None))

    def _finish(self, sup: Any, core: Any) -> None:
        job, gains = self._job
        try:
            bounds = job.poll()
        except DesignError as exc:
            self._job = None
            self._log(f'aftc.loop_delay stays {core.loop_delay} samples: {exc}')
            return
        if bounds is None:
            return
        self._job = None
        if job.delay == self.delay and gains is core.gains:
            self._swap(sup, core, core.prepared(job.delay, bounds))

    @staticmethod
    def _swap(sup: Any, core: Any, design: Any) -> None:
        sup.between_ticks(lambda: core.install(design))

    def cancel(self) -> None:
        """Stop a design that still runs (the node is going)."""
        if self._job is not None:
            self._job[0].cancel()
            self._job = None

    def values(self, sup: Any) -> dict[str, str]:
        """The /diagnostics keys: the delay in use, the one chosen and why, the design."""
        delay = getattr(sup.core, 'loop_delay', None)
        return {'loop_delay': 'n/a' if delay is None else str(delay),
                'loop_delay_setting': str(self.resolver.setting),
                'loop_delay_choice': str(self.delay),
                'loop_delay_reason': self.resolver.choice.reason,
                'loop_delay_design': 'running' if self._job is not None else 'idle'}


def main(argv: list[str] | None = None) -> int:
    """The child: design_bounds of the JSON argument list, its result as JSON on stdout."""
    try:  # a child of a SCHED_FIFO node inherits its class: give the CPU to the loop
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    os.nice(19)
    args = json.loads((sys.argv[1:] if argv is None else argv)[0])
    print(json.dumps(asdict(design_bounds(*args))))
    return 0


if __name__ == '__main__':
    sys.exit(main())
