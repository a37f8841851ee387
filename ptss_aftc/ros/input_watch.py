"""The controller's look at the ROS graph, away from its loop: the publishers of its
inputs (a second rig on the domain) and its clock (``use_sim_time`` with no /clock).

:class:`InputWatch` runs on a timer of the steady clock every GRAPH_PERIOD s, so it
runs when the node clock is simulated and /clock stands still or never came. Each run
hands the supervisor (ptss_aftc.control.supervisor) the publishers of each input
topic (:meth:`Supervisor.input_publishers`; named by node and gid when there is more
than one) and what it knows of the clock (``use_sim_time``, the publishers of /clock:
``Supervisor.clock``, for the cause a ``sensor_timeout`` detail names). On simulated
time with no /clock message yet it logs that it waits for /clock (after
CLOCK_WAIT_GRACE s, then every CLOCK_WAIT_LOG s) and says so on /diagnostics: the
node's loop and its 2 Hz report run on the node clock, so neither has run.

Cost, per run: count_publishers for each topic; get_publishers_info_by_topic, ten
times dearer, only for a topic with more than one publisher; nothing in the tick.
The count at each arrival (the subscription's matched publishers, a cheap call) is the
node's, in its input callbacks: it sees a new publisher before that publisher's first
message reaches the callback; this watch names it and sees one that sends nothing.
"""
from __future__ import annotations

import time
from typing import Callable, Mapping

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher

from ptss_aftc.control.supervisor import Supervisor
from ptss_aftc.interface import ACTUATOR_COMMAND, CLOCK, ELS_JOINT_STATES, TORQUE_REFERENCE
from ptss_aftc.ros.diagnostics import clock_wait_status, publish

GRAPH_PERIOD = 0.5
"""s of steady time between two looks at the graph."""
CLOCK_WAIT_GRACE = 2.0
"""s of steady time without /clock before the first 'waiting for /clock' line and
status: a lockstep simulator started with the controller sends its first /clock within
this (it waits for the controller's subscriptions)."""
CLOCK_WAIT_LOG = 10.0
"""s of steady time between two 'waiting for /clock' log lines after the first."""
INPUT_TOPICS: dict[str, str] = {'joint_states': ELS_JOINT_STATES, 'command': ACTUATOR_COMMAND,
                                'reference': TORQUE_REFERENCE}
"""The supervisor's input names (ptss_aftc.control.input_conflict.TOPICS) and topics."""


def describe_publishers(node: Node, topic: str) -> list[str]:
    """The publishers of resolved ``topic`` that ``node`` has discovered, each as
    ``/namespace/node (gid <hex>)``, sorted."""
    return sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name} '
                  f'(gid {bytes(i.endpoint_gid[:16]).hex()})'
                  for i in node.get_publishers_info_by_topic(topic))


class InputWatch:
    """The graph and clock checks of controller ``node`` for ``supervisor``, with the
    waiting status on ``diagnostics`` named ``name``; ``state()`` is the node's
    lifecycle state, ``matched[input]()`` the publishers matched to the node's
    subscription of that input. :meth:`check` runs one at once; :meth:`destroy` stops
    the timer."""

    def __init__(self, node: Node, supervisor: Supervisor, diagnostics: Publisher, name: str,
                 state: Callable[[], str], matched: Mapping[str, Callable[[], int]]) -> None:
        self.node, self.supervisor, self._matched = node, supervisor, matched
        self._diagnostics, self._name, self._state = diagnostics, name, state
        self._topics = {k: node.resolve_topic_name(t) for k, t in INPUT_TOPICS.items()}
        self._since = time.monotonic()
        self._waiting_logged: float | None = None  # monotonic s of the last waiting line
        self._timer = node.create_timer(GRAPH_PERIOD, self.check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.check()

    def check(self) -> None:
        """One look at the graph and the clock."""
        node, sup = self.node, self.supervisor
        for key, topic in self._topics.items():
            # The graph lists publishers of any QoS, the subscription counts its matches.
            n = max(node.count_publishers(topic), self._matched[key]())
            sup.input_publishers(key, topic, describe_publishers(node, topic) if n > 1 else [],
                                 n)
        clock = sup.clock
        clock.sim_time = bool(node.get_parameter('use_sim_time').value)
        clock.clock_publishers = node.count_publishers(CLOCK)
        waiting = clock.sim_time and node.get_clock().now().nanoseconds == 0
        now = time.monotonic()
        if waiting and now - self._since < CLOCK_WAIT_GRACE:
            return
        if not waiting:
            if self._waiting_logged is not None:
                node.get_logger().info(f'/clock arrived after {now - self._since:.1f} s')
                self._waiting_logged = None
            return
        publish(self._diagnostics, node.get_clock(),
                clock_wait_status(self._name, self._state(), clock.clock_publishers))
        if self._waiting_logged is None or now - self._waiting_logged >= CLOCK_WAIT_LOG:
            self._waiting_logged = now
            node.get_logger().warning(
                f'waiting for /clock (use_sim_time is true): no /clock message in '
                f'{now - self._since:.1f} s, /clock has {clock.clock_publishers} '
                'publisher(s); the loop and /diagnostics run on /clock (start the simulator '
                'in lockstep, or the controller with use_sim_time:=false)')

    def destroy(self) -> None:
        """Stop the checks."""
        self.node.destroy_timer(self._timer)
