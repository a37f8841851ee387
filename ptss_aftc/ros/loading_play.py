"""``loading_test --player nodes``: the nodes play the scenario, the test only arms them.

:class:`PlayClient` is the test's side of ``ptss_aftc.loading.play``: it sends one play
request on ``loading/play`` with a start :data:`PLAY_LEAD` s ahead on its clock (the
nodes' clock: wall time in real time), collects each node's answer and progress from
``loading/progress`` by role (the simulator plays θd, the controller xd), and aborts
a play it cannot finish (refused by one node, a signal). It publishes no set-point:
nothing at the control rate runs in the test's process.

The client is a node of its own on an executor of its own: the test's recorder
subscribes the 2 kHz topics, and on a loaded machine their messages queue up in its
executor for seconds, in front of any answer (the nodes arm at once; the test would
see their answers only after the samples queued before them).
"""
from __future__ import annotations

from collections.abc import Callable
import json
import os
import time
from typing import Any

import numpy as np
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from ptss_aftc.loading.play import (PLAY_TOPIC, PROGRESS_TOPIC, ROLE_THETA_D, ROLE_XD,
                                    EndPhase, abort_document, play_document,
                                    scenario_description)
from ptss_aftc.loading.scenarios import Scenario
from ptss_aftc.ros.bag_tap import LoadingTestError
from ptss_aftc.ros.player_endpoint import PLAY_QOS, PROGRESS_QOS

ROLES = (ROLE_THETA_D, ROLE_XD)
ROLE_NODES = {ROLE_THETA_D: 'the simulator (real time) or the rig\'s command source',
              ROLE_XD: 'the controller with reference.mode scenario'}
PLAY_LEAD = 6.0
"""s from sending a play request to its start: time for both nodes to answer and for
the test to open its bag before the first set-point. An answer takes milliseconds on
an idle machine; on a loaded 2-core machine, beside two SCHED_FIFO nodes, the test's
own process (its DDS threads busy with the recorder's 2 kHz topics) may see neither
answer for seconds after both nodes armed (bench.real_loop)."""
ANSWER_WAIT = 5.0
"""s within which both nodes must have answered a request; later, the test is
called off (aborted) before its start."""


POLL_PERIOD = 0.02
"""s between two polls of the players' answers while a test records."""


class PlayClient:
    """The play publisher and progress subscription, on a node ``name`` of its own in
    ``context``; :meth:`poll` takes the answers that have come. ``stopped()`` cuts its
    waits short (a signal)."""

    def __init__(self, context: Context | None = None, name: str = 'loading_test_play',
                 stopped: Callable[[], bool] = lambda: False) -> None:
        self.node = node = Node(name, context=context)
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._stopped = stopped
        self._pub = node.create_publisher(String, PLAY_TOPIC, PLAY_QOS)
        self._sub = node.create_subscription(String, PROGRESS_TOPIC, self._on_progress,
                                             PROGRESS_QOS)
        self.test_id: str | None = None
        self.start_ns = 0
        self.answers: dict[str, dict[str, Any]] = {}   # role → first answer to test_id
        self.latest: dict[str, dict[str, Any]] = {}    # role → newest report on test_id

    def poll(self, timeout: float = 0.0) -> None:
        """Handle what has arrived (waiting up to ``timeout`` s for the first of it)."""
        self._executor.spin_once(timeout_sec=timeout)
        for _ in range(20):  # a burst of reports: up to 20 more, none waited for
            self._executor.spin_once(timeout_sec=0.0)

    def wait(self, done: Callable[[], bool], timeout: float) -> bool:
        """Poll until ``done()`` or ``timeout`` s of wall time or a signal; done()."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline and not self._stopped():
            self.poll(0.01)
        return done()

    def destroy(self) -> None:
        self._executor.remove_node(self.node)
        self.node.destroy_node()

    def matched(self) -> bool:
        """Both players discovered: their play subscriptions and progress publishers."""
        return (self._pub.get_subscription_count() >= len(ROLES)
                and self._sub.get_publisher_count() >= len(ROLES))

    def _on_progress(self, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if not isinstance(doc, dict) or doc.get('test_id') != self.test_id \
                or doc.get('role') not in ROLES:
            return
        role = doc['role']
        if doc.get('state') in ('armed', 'refused'):
            self.answers.setdefault(role, doc)
        self.latest[role] = doc

    def arm(self, scenario: dict[str, Any], end: EndPhase) -> int:
        """Send the play request; the start time (ns, node clock) once both nodes armed.

        Raises:
            LoadingTestError: a node refused it (its reason), or not both answered
                within ANSWER_WAIT s (the request is aborted in both cases).
        """
        self.test_id = f'lt-{time.strftime("%Y%m%d-%H%M%S")}-{os.getpid()}'
        self.answers, self.latest = {}, {}
        self.start_ns = self.node.get_clock().now().nanoseconds + int(PLAY_LEAD * 1e9)
        self._pub.publish(String(data=play_document(self.test_id, scenario, self.start_ns,
                                                    end)))
        self.wait(lambda: len(self.answers) == len(ROLES), ANSWER_WAIT)
        refused = [f'{a.get("node", role)}: {a.get("reason", "?")}'
                   for role, a in self.answers.items() if a.get('state') == 'refused']
        silent = [f'{role} ({ROLE_NODES[role]})' for role in ROLES if role not in self.answers]
        if refused or silent:
            self.abort()
            if refused:
                raise LoadingTestError('refused: the scenario players refused the play '
                                       'request: ' + '; '.join(refused))
            raise LoadingTestError(f'no answer to the play request within {ANSWER_WAIT:g} s '
                                   f'from the player of {", ".join(silent)}')
        return self.start_ns

    def abort(self) -> None:
        """End the play now through its end phase, in every node that runs it."""
        if self.test_id is not None:
            self._pub.publish(String(data=abort_document(self.test_id)))

    def done(self) -> bool:
        """Both nodes reported the play done (its end phase over), after a :meth:`poll`."""
        self.poll()
        return all(self.latest.get(r, {}).get('state') == 'done' for r in ROLES)

    def ticks(self) -> int:
        """The fewer set-points either node played (0 if one has not reported done)."""
        return min(int(self.latest.get(r, {}).get('ticks') or 0) for r in ROLES)

    def progress(self) -> str:
        """Each node's newest report, in words (for a test that did not finish)."""
        return '; '.join(f'{r}: {self.latest[r].get("state")}' if r in self.latest
                         else f'{r}: no report' for r in ROLES)


def request_scenario(scenario: Scenario, csv: str | None) -> dict[str, Any]:
    """The ``scenario`` of a play request: a built-in by name (with its duration and
    period), or the CSV file's table inline (the nodes may not see the test's files).

    Raises:
        LoadingTestError: the CSV cannot be read again.
    """
    if csv is None:
        return scenario_description(scenario)
    try:
        data = np.genfromtxt(csv, delimiter=',', names=True)
    except (OSError, ValueError) as exc:
        raise LoadingTestError(f'cannot read scenario CSV {csv}: {exc}') from exc
    return scenario_description(scenario, {k: np.atleast_1d(data[k])
                                           for k in ('t', 'theta_d', 'xd')})


class Throttled:
    """``check()`` called at most every ``period`` s of wall time, its last answer given
    in between: a condition that :func:`ptss_aftc.ros.spinning.spin_until` checks after
    every callback of a recorder taking thousands of messages a second must not poll
    another executor each time."""

    def __init__(self, check: Callable[[], bool], period: float = POLL_PERIOD) -> None:
        self._check, self._period = check, period
        self._next, self._answer = 0.0, False

    def __call__(self) -> bool:
        now = time.monotonic()
        if now >= self._next:
            self._next, self._answer = now + self._period, self._check()
        return self._answer
