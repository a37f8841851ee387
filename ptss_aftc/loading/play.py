"""Playing a scenario where its signal is made: the play request, its parsing, and the
player a node runs on its own clock. No rclpy.

A ``loading_test`` against real-time nodes does not publish set-points itself (a third
Python process cannot hold 2 kHz on a busy machine, and θd from it jumps whenever it
is descheduled). It sends one *play request*, a small JSON document on ``loading/play``
(:data:`PLAY_TOPIC`), and each node plays its own part of the scenario on its own
clock from the same start time: the simulator θd (:data:`ROLE_THETA_D`), the
controller xd (:data:`ROLE_XD`). A request is::

    {"test_id": "lt-...", "start_ns": 1766390000000000000,
     "scenario": {"name": "extra_torque", "duration": 2.0},
     "end": {"ramp": 0.2, "hold": 0.2}}

``scenario`` is a built-in (``name``, optional ``duration`` and ``period``) or a table
(``name``, ``period``, ``table``: ``{"t": [...], "theta_d": [...], "xd": [...]}``, as a
scenario CSV's columns). ``start_ns`` is node-clock time (ns). ``{"test_id": ...,
"abort": true}`` ends the running play at once through its end phase. Each node
answers on ``loading/progress`` (:data:`PROGRESS_TOPIC`) with :func:`progress_document`.
"""
from __future__ import annotations

from array import array
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
import json
import math
from typing import Any

import numpy as np

from ptss_aftc.errors import PtssError
from ptss_aftc.loading.scenarios import Scenario, ScenarioError, get_scenario, table_scenario

PLAY_TOPIC = 'loading/play'
PROGRESS_TOPIC = 'loading/progress'
ROLE_THETA_D = 'theta_d'
ROLE_XD = 'xd'
MAX_START_AHEAD = 60.0
"""s: a start further ahead of the node's clock than this is refused (a start time in
the wrong clock or unit: sim time against wall time, s for ns)."""
TABLE_STEP = 1e-4
"""s between the points at which a player evaluates its scenario once, when it accepts
it; a tick interpolates linearly between them, far cheaper than evaluating the numpy
signals per tick, which would take a tenth of a 2 kHz period. The error is at most
TABLE_STEP²/8 · max|f''|: 1e-7 rad for the extra-torque θd, 1.4e-4 N·m for the
static 6 Hz xd of 40 N·m, far below the torque sensor's noise."""
MAX_TABLE_POINTS = 2_000_000
"""A longer scenario is tabulated at a coarser step (duration / this), so that the
table stays within 32 MB."""
MAX_REQUEST_BYTES = 4_000_000
"""A request longer than this is refused unread (an inline table of about 100 000 rows
fits; a scenario beyond that belongs in the controller's parameters, not a message)."""


class PlayError(PtssError, ValueError):
    """A play request that cannot be played; the message is the reason, one line."""


@dataclass(frozen=True)
class EndPhase:
    """How a test ends: ramp to 0 over ``ramp`` s, hold 0 for ``hold`` s (both ≥ 0)."""

    ramp: float = 0.2
    hold: float = 0.2

    def __post_init__(self) -> None:
        if not (self.ramp >= 0.0 and self.hold >= 0.0):
            raise ValueError(f'end phase ramp and hold must be >= 0 s, got {self.ramp!r}, '
                             f'{self.hold!r}')

    @property
    def length(self) -> float:
        return self.ramp + self.hold


@dataclass(frozen=True)
class PlayRequest:
    """A parsed request: a play (``scenario``, ``start_ns``, ``end``) or an abort."""

    test_id: str
    scenario: Scenario | None = None
    start_ns: int = 0
    end: EndPhase = EndPhase()
    abort: bool = False


def scenario_description(scenario: Scenario, table: Mapping[str, Any] | None = None
                         ) -> dict[str, Any]:
    """The ``scenario`` member of a request for ``scenario``: by name (a built-in, with
    its duration and period), or with ``table`` (columns t, theta_d, xd) inline."""
    out: dict[str, Any] = {'name': scenario.name, 'duration': scenario.duration,
                           'period': scenario.period}
    if table is not None:
        out['table'] = {k: [float(x) for x in table[k]] for k in ('t', 'theta_d', 'xd')}
    return out


def play_document(test_id: str, scenario: Mapping[str, Any], start_ns: int,
                  end: EndPhase) -> str:
    """A play request as JSON (``scenario``: :func:`scenario_description`)."""
    return json.dumps({'test_id': test_id, 'start_ns': int(start_ns), 'scenario': scenario,
                       'end': {'ramp': end.ramp, 'hold': end.hold}})


def abort_document(test_id: str) -> str:
    return json.dumps({'test_id': test_id, 'abort': True})


def _number(doc: Mapping[str, Any], key: str, what: str) -> float:
    value = doc.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlayError(f'{what}{key} must be a finite number, got {value!r}')
    return float(value)


def _scenario(doc: Any) -> Scenario:
    if not isinstance(doc, dict) or not isinstance(doc.get('name'), str):
        raise PlayError('scenario must be an object with a name')
    try:
        if 'table' in doc:
            table = doc['table']
            if not isinstance(table, dict):
                raise PlayError('scenario.table must be an object of columns t, theta_d, xd')
            cols = [table.get(k) for k in ('t', 'theta_d', 'xd')]
            if not all(isinstance(c, list) for c in cols):
                raise PlayError('scenario.table needs the lists t, theta_d and xd')
            try:
                arrays = [np.asarray(c, dtype=float) for c in cols]
            except (TypeError, ValueError):
                raise PlayError('scenario.table columns must hold numbers') from None
            sc = table_scenario(*arrays, _number(doc, 'period', 'scenario.'), doc['name'])
        else:
            sc = get_scenario(doc['name'])
            if 'period' in doc:
                period = _number(doc, 'period', 'scenario.')
                if period <= 0.0:
                    raise PlayError(f'scenario.period must be > 0 s, got {period!r}')
                sc = replace(sc, period=period)
        if 'duration' in doc:
            sc = sc.with_duration(_number(doc, 'duration', 'scenario.'))
    except ScenarioError as exc:
        raise PlayError(str(exc)) from None
    return sc


def parse_request(text: str, now_ns: int) -> PlayRequest:
    """The request in ``text`` received at node-clock time ``now_ns``.

    Raises:
        PlayError: not JSON, no test_id, a bad scenario or end phase, a start in the
            past or more than MAX_START_AHEAD s ahead.
    """
    if len(text) > MAX_REQUEST_BYTES:
        raise PlayError(f'request of {len(text)} bytes, more than {MAX_REQUEST_BYTES}')
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise PlayError(f'not JSON: {exc}') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('test_id'), str) or not doc['test_id']:
        raise PlayError('a request must be a JSON object with a non-empty string test_id')
    if doc.get('abort') is True:
        return PlayRequest(doc['test_id'], abort=True)
    start = doc.get('start_ns')
    if isinstance(start, bool) or not isinstance(start, int):
        raise PlayError(f'start_ns must be an integer (node-clock ns), got {start!r}')
    ahead = (start - now_ns) * 1e-9
    if ahead <= 0.0:
        raise PlayError(f'start_ns is {-ahead:.3f} s in the past of this node\'s clock')
    if ahead > MAX_START_AHEAD:
        raise PlayError(f'start_ns is {ahead:.3g} s ahead of this node\'s clock, more than '
                        f'{MAX_START_AHEAD:g} s (another clock or unit?)')
    end = doc.get('end', {})
    if not isinstance(end, dict):
        raise PlayError('end must be an object {"ramp": s, "hold": s}')
    ramp = _number({'ramp': 0.2, **end}, 'ramp', 'end.')
    hold = _number({'hold': 0.2, **end}, 'hold', 'end.')
    if not (0.0 <= ramp <= 60.0 and 0.0 <= hold <= 60.0):
        raise PlayError(f'end.ramp and end.hold must be in [0, 60] s, got {ramp!r}, {hold!r}')
    return PlayRequest(doc['test_id'], _scenario(doc.get('scenario')), start, EndPhase(ramp, hold))


def progress_document(node: str, role: str, state: str, test_id: str | None,
                      **values: Any) -> str:
    """One progress report: ``state`` is armed, playing, done or refused (``reason``)."""
    return json.dumps({'node': node, 'role': role, 'state': state, 'test_id': test_id,
                       **values})


class ScenarioPlayer:
    """One node's player: accepts a request (:meth:`request`), then gives the set-points
    at its clock's times (:meth:`sample`, :meth:`peek`) from ``start_ns`` on: the
    scenario, then its end phase (ramped from the values at the scenario's end, or where
    an abort found them, to 0, then held at 0), then nothing (done).

    ``check(scenario)`` returns why this node cannot play a scenario, or None.
    ``events`` collects (state, fields) at each change, for the node to publish.
    """

    def __init__(self, check: Callable[[Scenario], str | None] | None = None) -> None:
        self._check = check
        self.play: PlayRequest | None = None
        self.state = 'idle'
        self.last_id: str | None = None
        self.ticks = 0
        self.first_ns: int | None = None
        self.scenario_time = 0.0
        self.events: list[tuple[str, dict[str, Any]]] = []
        self._last = (0.0, 0.0)
        self._ending: tuple[float, float, float] | None = None  # began (s), θd, xd from
        # The scenario's θd and xd at 0, _step, 2·_step, ... (the last ones at its end).
        self._step = TABLE_STEP
        self._table: tuple[array, array] = (array('d'), array('d'))

    @property
    def busy(self) -> bool:
        return self.play is not None

    def request(self, text: str, now_ns: int) -> tuple[str, dict[str, Any]]:
        """Answer one request: ('armed' | 'aborted' | 'refused', fields); a refusal
        leaves a running play as it is."""
        try:
            req = parse_request(text, now_ns)
        except PlayError as exc:
            return 'refused', {'reason': str(exc), 'test_id': _test_id(text)}
        if req.abort:
            if self.play is None or req.test_id != self.play.test_id:
                return 'refused', {'reason': f'no play {req.test_id!r} running to abort',
                                   'test_id': req.test_id}
            if self._ending is None:
                s = max(0.0, (now_ns - self.play.start_ns) * 1e-9)
                self._ending = (s, *self._last)
            return 'aborted', {'test_id': req.test_id}
        if self.play is not None:
            return 'refused', {'reason': f'play {self.play.test_id!r} is running',
                               'test_id': req.test_id}
        problem = self._check(req.scenario) if self._check is not None else None
        if problem is not None:
            return 'refused', {'reason': problem, 'test_id': req.test_id}
        sc = req.scenario
        self._step = max(TABLE_STEP, sc.duration / MAX_TABLE_POINTS)
        grid = np.minimum(np.arange(int(math.ceil(sc.duration / self._step)) + 2) * self._step,
                          sc.duration)
        self._table = (array('d', np.asarray(sc.theta_d(grid), dtype=float).tobytes()),
                       array('d', np.asarray(sc.xd(grid), dtype=float).tobytes()))
        self.play, self.state, self.last_id = req, 'armed', req.test_id
        self.ticks, self.first_ns, self.scenario_time = 0, None, 0.0
        self._ending, self._last = None, (0.0, 0.0)
        return 'armed', {'test_id': req.test_id, 'start_ns': req.start_ns,
                         'T': req.scenario.duration}

    def _values(self, s: float) -> tuple[float, float] | None:
        """θd, xd at scenario time ``s`` (None before the start and once done); no
        change of state."""
        p = self.play
        if p is None or s < 0.0:
            return None
        sc, ending = p.scenario, self._ending
        if ending is None and s <= sc.duration:
            return self._at(s)
        if ending is None:
            ending = (sc.duration, *self._at(sc.duration))
        began, theta_from, xd_from = ending
        past = s - began
        if past > p.end.length:
            return None
        scale = max(0.0, 1.0 - past / p.end.ramp) if p.end.ramp > 0.0 else 0.0
        return scale * theta_from, scale * xd_from

    def _at(self, s: float) -> tuple[float, float]:
        """θd, xd of the scenario at ``s`` (0 ≤ s ≤ its duration), from the table."""
        x = s / self._step
        i = int(x)
        f = x - i
        th, xd = self._table
        return th[i] + f * (th[i + 1] - th[i]), xd[i] + f * (xd[i + 1] - xd[i])

    def peek(self, now_ns: int) -> tuple[float, float] | None:
        """The set-points at ``now_ns`` without counting a tick or changing state."""
        if self.play is None:
            return None
        return self._values((now_ns - self.play.start_ns) * 1e-9)

    def update(self, now_ns: int) -> None:
        """Move the state on to ``now_ns`` (playing, done), with an event at each change."""
        p = self.play
        if p is None:
            return
        s = (now_ns - p.start_ns) * 1e-9
        sc = p.scenario
        if s >= 0.0 and self.state == 'armed':
            self.state = 'playing'
            self.events.append(('playing', {'test_id': p.test_id, 'T': sc.duration}))
        if self._ending is None and s > sc.duration:
            self._ending = (sc.duration, *self._at(sc.duration))
        if self._ending is not None and s - self._ending[0] > p.end.length:
            self.play, self.state = None, 'done'
            self.events.append(('done', {
                'test_id': p.test_id, 'T': sc.duration, 'ticks': self.ticks,
                'start_ns': p.start_ns, 'first_ns': self.first_ns,
                'aborted': self._ending[0] < sc.duration}))

    def sample(self, now_ns: int) -> tuple[float, float] | None:
        """The set-points of one tick at ``now_ns`` (counted), or None when not playing."""
        self.update(now_ns)
        values = self.peek(now_ns)
        if values is not None:
            if self.first_ns is None:
                self.first_ns = now_ns
            self.ticks += 1
            self.scenario_time = (now_ns - self.play.start_ns) * 1e-9
            self._last = values
        return values

    def describe(self) -> str:
        """The player's state in words, for /diagnostics."""
        if self.play is None:
            return f'{self.state}' + (f' (last test {self.last_id})' if self.last_id else '')
        t = self.scenario_time if self.state == 'playing' else 0.0
        return f'{self.state} {self.play.test_id}: t {t:.2f} / {self.play.scenario.duration:g} s'


def _test_id(text: str) -> str | None:
    """The test_id of a request that could not be parsed, where it has one."""
    try:
        doc = json.loads(text)
    except ValueError:
        return None
    tid = doc.get('test_id') if isinstance(doc, dict) else None
    return tid if isinstance(tid, str) else None


CHECK_STEP = 0.001
"""s between the points at which :func:`xd_problem` checks a scenario's |xd| (the
scenarios' fastest built-in tone is 15 Hz: 67 points a cycle)."""


def xd_problem(scenario: Scenario, torque_limit: float) -> str | None:
    """Why a controller with ``torque_limit`` (N·m) cannot play ``scenario``'s xd: it
    would refuse such references from a topic too."""
    t = np.arange(0.0, scenario.duration + CHECK_STEP, CHECK_STEP)
    peak = float(np.max(np.abs(np.asarray(scenario.xd(t), dtype=float))))
    if not math.isfinite(peak) or peak > torque_limit:
        return (f'scenario {scenario.name!r} has |xd| up to {peak:.3g} N·m, beyond '
                f'torque_limit {torque_limit:g} N·m')
    return None
