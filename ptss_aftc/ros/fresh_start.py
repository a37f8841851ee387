"""What a loading test starts from: ``--fresh`` puts the controller's adaptive state back to
its initial values through its ``~/reset_adaptation`` just before the first set-point,
``--carry-over`` keeps what the previous test left; either way the state at the start and
at the end of the test goes into the bag's ``adaptive_state`` (docs/loading-tests.md).

The start state is the reset's answer (fresh: exact, taken in lockstep while the
simulator holds its clock for the first set-point, so no tick comes between) or the
controller's last /diagnostics before the first set-point (carried over: up to one
report period, 0.5 s of node time, old); the end state is its first /diagnostics after
the end phase. Each says where it came from and how old it was (``age_s``, node clock,
against the first set-point or the end of the end phase).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Mapping

from std_srvs.srv import Trigger

from ptss_aftc.control.adaptive_state import ADAPTIVE_STATE, parse_state
from ptss_aftc.ros.bag_tap import BagTap, LoadingTestError
from ptss_aftc.ros.watch import ControllerStatus, ControllerWatch

Spin = Callable[[Callable[[], bool], float], bool]

FRESH, CARRIED_OVER = 'fresh', 'carried_over'
START_MODES = (FRESH, CARRIED_OVER)


@dataclass(frozen=True)
class StartState:
    """The adaptive state a test starts from: ``mode`` (START_MODES), the estimates, their
    source, the node-clock time (ns) they hold for, and the reset's answer (fresh)."""

    mode: str
    values: Mapping[str, float] = field(default_factory=dict)
    source: str = ''
    stamp_ns: int | None = None
    reset: str | None = None


def reset_adaptation(tap: BagTap, spin: Spin, node: str, wait: float) -> StartState:
    """Call ``node``/reset_adaptation and return the state it reset to, stamped with
    ``tap``'s clock when the answer came.

    Raises:
        LoadingTestError: the service does not exist or answer within ``wait`` s, or
            refused the reset.
    """
    name = f'{node}/reset_adaptation'
    client = tap.create_client(Trigger, name)
    try:
        if not client.wait_for_service(timeout_sec=wait):
            raise LoadingTestError(f'--fresh: {name} does not answer within {wait:g} s (a '
                                   'controller without it: pass --carry-over)')
        answer = client.call_async(Trigger.Request())
        if not spin(answer.done, wait) or answer.result() is None:
            raise LoadingTestError(f'--fresh: {name} did not answer within {wait:g} s')
        result = answer.result()
        if not result.success:
            raise LoadingTestError(f'--fresh: {name}: {result.message}')
    finally:
        tap.destroy_client(client)
    print(f'loading_test: {name}: {result.message}', flush=True)
    now = parse_state(result.message.split(' (was ', 1)[0])
    return StartState(FRESH, now, f'the {name} answer', tap.get_clock().now().nanoseconds,
                      result.message)


def start_state(mode: str, tap: BagTap, watch: ControllerWatch, spin: Spin, node: str,
                wait: float) -> StartState:
    """Just before the first set-point: reset the adaptation (``mode`` FRESH) or take
    the last /diagnostics' estimates (CARRIED_OVER).

    Raises:
        LoadingTestError: as :func:`reset_adaptation`.
    """
    if mode == FRESH:
        return reset_adaptation(tap, spin, node, wait)
    st = watch.latest
    return StartState(CARRIED_OVER, dict(st.adaptive) if st else {},
                      "the controller's last /diagnostics" if st else 'none: no /diagnostics',
                      st.stamp_ns if st else None)


def _age(since_ns: int | None, until_ns: int | None) -> float | None:
    return None if since_ns is None or until_ns is None else (until_ns - since_ns) * 1e-9


def adaptive_record(start: StartState, final: ControllerStatus | None, start_ns: int | None,
                    finished_ns: int) -> dict[str, Any]:
    """The bag's ``adaptive_state``: the start and end estimates, where each came from and
    how old it was against the test (``age_s``: s of node clock from the state to the
    first set-point, from the end of the end phase to the end state)."""
    end = ({'values': dict(final.adaptive), 'source': "the controller's first /diagnostics",
            'age_s': _age(finished_ns, final.stamp_ns)} if final is not None else
           {'values': {}, 'source': 'none: no /diagnostics after the test', 'age_s': None})
    return {
        'start_mode': start.mode, 'quantities': list(ADAPTIVE_STATE),
        'start': {'values': dict(start.values), 'source': start.source,
                  'age_s': _age(start.stamp_ns, start_ns)},
        'end': end, 'reset': start.reset,
        'description': 'the controller\'s adaptive estimates at the start of the test '
                       '(fresh: reset through ~/reset_adaptation; carried_over: what the '
                       'previous test and the idle loop since left) and after its end '
                       'phase; age_s: s of node clock from the start state to the first '
                       'set-point, from the end of the end phase to the end state'}
