"""What a ``loading_test`` checks and waits for before it records.

The controller fit to be measured (:func:`preflight`, ``--reset``), one rig on the
domain (:func:`refuse_a_second_rig`), and in lockstep the simulator held for the test's
first command (:func:`hold_simulator`).

Each takes ``spin(done, timeout) -> bool``: spin the test's executor until ``done()``
(True) or ``timeout`` s of wall time or a signal (False).
"""
from __future__ import annotations

from collections.abc import Callable
import time

from std_srvs.srv import Trigger

from ptss_aftc.interface import ELS_JOINT_STATES
from ptss_aftc.ros.bag_tap import BagTap, LoadingTestError
from ptss_aftc.ros.scenario_driver import ScenarioDriver
from ptss_aftc.ros.watch import ControllerStatus, ControllerWatch, named, publishers_of

Spin = Callable[[Callable[[], bool], float], bool]

RESET_RETRY = 0.2  # s of wall time between two --reset requests the controller refused
DISCOVERY_SETTLE = 1.0  # s the publishers of els/joint_states must stay the same, first
# s since this process joined the domain before that check counts: a participant that
# was there first may be seen only at its next periodic announcement (Fast DDS's
# leaseDuration_announcementperiod, 3 s by default), plus a margin; the settle alone can
# pass before a rig that was there first has been seen.
DISCOVERY_MIN_AGE = 4.0
HOLD_WAIT = 3.0
"""Lockstep: wall time (s) to wait for the simulator to hold its clock for the test's
first command before recording (:func:`hold_simulator`)."""


def preflight(tap: BagTap, watch: ControllerWatch, spin: Spin, node: str, reset: bool,
              wait: float) -> ControllerStatus:
    """The status of the controller ``node`` once it is fit to be measured: active and
    not tripped (a latched trip cleared through its ~/reset when ``reset``).

    Raises:
        LoadingTestError: no /diagnostics from the controller within ``wait`` s, not
            active, tripped (and not ``reset``, or the reset was refused).
    """
    if not spin(lambda: watch.latest is not None, wait):
        raise LoadingTestError(f'no /diagnostics from {node!r} within {wait:g} s: '
                               'cannot tell whether it is active and untripped')
    status = watch.latest
    if status.state != 'active':
        raise LoadingTestError(f'refused: controller {node!r} is {status.state}, not active '
                               f'(ros2 lifecycle set {node} activate)')
    if not status.tripped:
        return status
    cause = f'controller {node!r} is tripped by {status.trip_cause}: {status.trip_detail}'
    if not reset:
        raise LoadingTestError(f'refused: {cause}; pass --reset to clear it through '
                               f'{node}/reset, or find the cause first (docs/safety.md, "When '
                               'the controller trips")')
    client = tap.create_client(Trigger, f'{node}/reset')
    if not client.wait_for_service(timeout_sec=wait):
        raise LoadingTestError(f'{cause}; its reset service {node}/reset does not answer')
    # A cause that persists for a moment (a stall of the sample stream) may clear:
    # ask again every RESET_RETRY s until ``wait`` runs out.
    deadline = time.monotonic() + wait
    while True:
        answer = client.call_async(Trigger.Request())
        if not spin(answer.done, wait) or answer.result() is None:
            raise LoadingTestError(f'{cause}; {node}/reset did not answer within {wait:g} s')
        if answer.result().success:
            break
        if time.monotonic() + RESET_RETRY > deadline:
            raise LoadingTestError(f'{cause}; --reset: {answer.result().message}')
        spin(lambda: False, RESET_RETRY)
    print(f'loading_test: {node}/reset: {answer.result().message}', flush=True)
    after = status.stamp_ns
    if not spin(lambda: watch.latest.stamp_ns > after and not watch.latest.tripped, wait):
        raise LoadingTestError(f'{cause}; after --reset /diagnostics still reports: '
                               f'{watch.latest.message}')
    return watch.latest


def refuse_a_second_rig(tap: BagTap, spin: Spin, joined: float) -> None:
    """Refuse a test while els/joint_states has more than one publisher. Discovery
    brings each participant in its own time (a second rig may be seen seconds after the
    first): the count is taken once it stayed the same DISCOVERY_SETTLE s and this
    process has been on the domain (since monotonic time ``joined``) DISCOVERY_MIN_AGE s.

    Raises:
        LoadingTestError: two or more publishers, named where discovery names them.
    """
    topic = tap.names[ELS_JOINT_STATES]
    publishers, settled_at = publishers_of(tap, topic), time.monotonic()

    def settled() -> bool:
        nonlocal publishers, settled_at
        if (now := publishers_of(tap, topic)) != publishers:
            publishers, settled_at = now, time.monotonic()
        return (time.monotonic() - settled_at >= DISCOVERY_SETTLE
                and time.monotonic() - joined >= DISCOVERY_MIN_AGE)
    spin(settled, DISCOVERY_MIN_AGE + 3.0 * DISCOVERY_SETTLE)
    if len(publishers) > 1:
        # A publisher discovered before its node has no name yet: wait for it a little.
        spin(lambda: named(publishers_of(tap, topic)), 1.0)
        publishers = publishers_of(tap, topic) or publishers
        raise LoadingTestError(
            f'refused: {len(publishers)} publishers on {topic}: {", ".join(publishers)}; '
            'another rig or simulator on this ROS domain (ROS_DOMAIN_ID)? stop it or move '
            'to another domain or namespace')


def hold_simulator(driver: ScenarioDriver, tap: BagTap, spin: Spin, wait: float) -> bool:
    """Lockstep, before recording: wait for the simulator's /clock, then until it holds
    its clock for ``driver``'s first command (it waits for the commands of a publisher
    it has discovered), seen as no message on ``tap`` for its DRAIN_QUIET s, at most
    HOLD_WAIT s.

    Until then a simulator with no scenario player steps as fast as the controller
    answers, faster than loading_test records: a bag begun then loses samples. Past
    HOLD_WAIT the test goes on; the simulator waits for commands from the first one it
    gets.

    Returns whether a /clock came within ``wait`` s (False too when ``spin`` was cut
    short by a signal).
    """
    if not spin(lambda: driver.get_clock().now().nanoseconds > 0, wait):
        return False
    spin(lambda: driver.subscribers() > 0 and tap.quiet(), HOLD_WAIT)
    return True
