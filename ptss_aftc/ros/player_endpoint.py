"""A node's scenario player on the ROS graph: play requests in, progress and set-points
out (``ptss_aftc.loading.play``).

:class:`PlayEndpoint` subscribes ``loading/play`` (std_msgs/String, reliable,
transient-local: a request sent before the node was discovered still reaches it; one
whose start has passed is refused), answers each request on ``loading/progress``
(armed, aborted or refused with a reason; then playing and done), and publishes a
``<node>: scenario player`` status on /diagnostics every :data:`REPORT_PERIOD` s. The
node calls :meth:`PlayEndpoint.tick` once per control period: while a play runs it
returns the set-points for this tick and publishes the node's own part of them for
the next tick (one period ahead, as ``ScenarioDriver`` does) on its topic. The
simulator plays θd on actuator/command and announces the test on
actuator/command_active (latched: true when armed, false once done, so the controller
disarms its command watchdog at the orderly end); the controller plays xd on
load/torque_reference, which is then a record of the xd it used.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Float64, String

from ptss_aftc.interface import COMMAND_ACTIVE
from ptss_aftc.loading.play import (PLAY_TOPIC, PROGRESS_TOPIC, ROLE_THETA_D, ScenarioPlayer,
                                    progress_document)
from ptss_aftc.loading.scenarios import Scenario
from ptss_aftc.ros.cdr import PreparedDoubles
from ptss_aftc.ros.diagnostics import publish, status
from ptss_aftc.ros.qos import LATCHED_QOS, PUBLISHER_QOS
from ptss_aftc.ros.rclpy_shim import clock_reader

REPORT_PERIOD = 0.5  # s, node clock: /diagnostics and "playing" progress
PLAY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""loading/play: the newest request reaches a node matched after it was sent."""
PROGRESS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""loading/progress: a loading test matched late still gets a node's recent answers."""


class PlayEndpoint:
    """The player of ``node`` for ``role`` (ROLE_THETA_D or ROLE_XD), publishing its
    set-point on ``topic``; ``check(scenario)`` says why the node cannot play one (or
    None). ``announce``: publish actuator/command_active around each play."""

    def __init__(self, node: Node, role: str, topic: str,
                 check: Callable[[Scenario], str | None], announce: bool = False) -> None:
        self.node, self.role = node, role
        self.player = ScenarioPlayer(check)
        self._index = 0 if role == ROLE_THETA_D else 1
        self._name = node.get_fully_qualified_name()
        self._now = clock_reader(node.get_clock())
        self._value = PreparedDoubles(Float64(), 1)
        # Created when a play is armed and destroyed when it ends: an idle player is no
        # second publisher of an input that a driver or a flight-control stack feeds
        # (the controller trips input_conflict on two).
        self._topic = topic
        self._setpoint_pub = None
        self._progress_pub = node.create_publisher(String, PROGRESS_TOPIC, PROGRESS_QOS)
        self._active_pub = (node.create_publisher(Bool, COMMAND_ACTIVE, LATCHED_QOS)
                            if announce else None)
        self._diag_pub = node.create_publisher(DiagnosticArray, '/diagnostics', PUBLISHER_QOS)
        node.create_subscription(String, PLAY_TOPIC, self._on_request, PLAY_QOS)
        node.create_timer(REPORT_PERIOD, self._report)
        self.refusal: str | None = None  # the reason of the last refused request
        self.ahead: tuple[float, float] | None = None  # set-points for the next tick

    def tick(self, now_ns: int, period_ns: int) -> tuple[float, float] | None:
        """One control period at node time ``now_ns``: this tick's (θd, xd), or None
        when no play runs; publishes this role's set-point for ``now_ns + period_ns``
        and keeps both in :attr:`ahead` (None when there is none)."""
        p = self.player
        if p.play is None:
            self.ahead = None
            return None
        current = p.sample(now_ns)
        self.ahead = ahead = p.peek(now_ns + period_ns)
        if ahead is not None and self._setpoint_pub is not None:
            self._setpoint_pub.publish(self._value.pack(ahead[self._index]))
        if p.events:
            self._flush()
        return current

    def _answer(self, state: str, fields: dict[str, Any]) -> None:
        self._progress_pub.publish(String(data=progress_document(
            self._name, self.role, state, **{'test_id': None, **fields})))

    def _on_request(self, msg: String) -> None:
        state, fields = self.player.request(msg.data, self._now())
        self._answer(state, fields)
        self.refusal = fields.get('reason') if state == 'refused' else None
        if state == 'armed':
            if self._setpoint_pub is None:
                self._setpoint_pub = self.node.create_publisher(Float64, self._topic,
                                                                PUBLISHER_QOS)
            if self._active_pub is not None:
                self._active_pub.publish(Bool(data=True))
        log = self.node.get_logger()
        if state == 'refused':
            log.warning(f'play request refused: {self.refusal}')
        else:
            log.info(f'play request {fields.get("test_id")!r}: {state}')

    def _flush(self) -> None:
        events, self.player.events = self.player.events, []
        for state, fields in events:
            self._answer(state, fields)
            if state == 'done':
                self._release()
            if state == 'done' and self._active_pub is not None:
                self._active_pub.publish(Bool(data=False))

    def _release(self) -> None:
        """The set-point publisher goes once a play has ended, after its end hold (so a
        set-point it still had in flight is 0, after the test window)."""
        pub, self._setpoint_pub = self._setpoint_pub, None
        if pub is not None:
            self.node.destroy_publisher(pub)

    def _report(self) -> None:
        p = self.player
        p.update(self._now())
        if p.events:
            self._flush()
        if p.state == 'playing' and p.play is not None:
            self._answer('playing', {'test_id': p.play.test_id, 't': p.scenario_time,
                                     'T': p.play.scenario.duration, 'ticks': p.ticks})
        level = DiagnosticStatus.WARN if self.refusal else DiagnosticStatus.OK
        message = p.describe() + (f'; last request refused: {self.refusal}'
                                  if self.refusal else '')
        publish(self._diag_pub, self.node.get_clock(), status(
            level, f'{self.node.get_name()}: scenario player', f'player_{self.role}', message,
            {'state': p.state, 'test_id': p.play.test_id if p.play else p.last_id or '',
             'ticks': p.ticks, 'role': self.role}))
