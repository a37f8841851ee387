"""What a loading test watches besides the bag: the controller's /diagnostics, the
publishers of els/joint_states and the voltage at its limit.

:class:`ControllerWatch` keeps the controller's statuses (:class:`ControllerStatus`),
:class:`PublisherWatch` notices a second els/joint_states publisher (another rig or
simulator on the domain), :class:`SaturationCounter` the longest run of voltages at
the limit. Each turns into a reason why a test is INVALID (``problem()``), which the
``loading_test`` command prints and stores in the bag's ``validity``.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import struct
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ptss_aftc.control.adaptive_state import parse_state

DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
SATURATION_FRACTION = 0.999
"""A voltage with |u| >= this fraction of the controller's voltage_limit is saturated."""
PUBLISHER_POLL = 0.1
"""Wall time (s) between two counts of the els/joint_states publishers during a test."""


class SaturationCounter:
    """The voltages of one test against ``limit`` (V): ticks seen, saturated ticks
    (|u| >= SATURATION_FRACTION·limit) and the longest unbroken run of them."""

    def __init__(self, limit: float) -> None:
        self.limit = float(limit)
        self.threshold = SATURATION_FRACTION * abs(self.limit)
        self.ticks = self.saturated = self.longest = self._run = 0

    def update(self, u: float) -> None:
        """Count one voltage ``u`` (V)."""
        self.ticks += 1
        if abs(u) >= self.threshold:  # NaN is not saturated (the controller trips on it)
            self.saturated += 1
            self._run += 1
            self.longest = max(self.longest, self._run)
        else:
            self._run = 0

    def update_raw(self, data: bytes) -> None:
        """One std_msgs/Float64 as CDR bytes (4-byte encapsulation header, then the
        double in the byte order it names)."""
        if len(data) >= 12:
            self.update(struct.unpack_from('<d' if data[1] else '>d', data, 4)[0])

    def problem(self, rate_hz: float, max_seconds: float) -> str | None:
        """Why the test is INVALID for saturation (longest run, in control periods of
        1/rate_hz, over ``max_seconds``), or None."""
        longest_s = self.longest / rate_hz
        if longest_s <= max_seconds + 1e-12:
            return None
        return (f'voltage saturated (|u| >= {SATURATION_FRACTION:g}·voltage_limit '
                f'{self.limit:g} V) for {longest_s:.3f} s on end ({self.longest} ticks) > '
                f'--max-saturation {max_seconds:g} s; {self.saturated} of {self.ticks} '
                'ticks saturated')


UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""What rmw reports as the node name of an endpoint discovered before its node."""


def publishers_of(node: Node, topic: str) -> list[str]:
    """The fully qualified node names of the publishers of ``topic`` (a resolved name)
    that ``node`` has discovered, sorted (one per publisher; a publisher discovered
    before its node is named ``.../_NODE_NAME_UNKNOWN_`` for a moment)."""
    return sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                  for i in node.get_publishers_info_by_topic(topic))


def named(names: Sequence[str]) -> bool:
    """Whether every one of ``names`` (from :func:`publishers_of`) is its node's name."""
    return not any(UNKNOWN_NODE in n for n in names)


class PublisherWatch:
    """Counts the publishers of ``topic`` on ``node`` (at most every PUBLISHER_POLL s of
    wall time through :meth:`poll`); ``extra`` holds the publishers' names and the wall
    time (s since the start of watching) when more than one was first seen."""

    def __init__(self, node: Node, topic: str) -> None:
        self.node, self.topic = node, topic
        self.extra: tuple[float, list[str]] | None = None
        self._t0 = self._last = time.monotonic()

    def poll(self, force: bool = False) -> None:
        """Count the publishers now, if PUBLISHER_POLL s have passed (or ``force``)."""
        now = time.monotonic()
        if self.extra is not None and named(self.extra[1]):
            return
        if not force and now - self._last < PUBLISHER_POLL:
            return
        self._last = now
        names = publishers_of(self.node, self.topic)
        if self.extra is not None:  # seen before its node: keep the time, learn the names
            if len(names) >= len(self.extra[1]):
                self.extra = (self.extra[0], names)
        elif len(names) > 1:
            self.extra = (now - self._t0, names)

    def problem(self) -> str | None:
        """Why the test is INVALID for a second publisher, or None."""
        if self.extra is None:
            return None
        at, names = self.extra
        return (f'{len(names)} publishers on {self.topic} during the test (from '
                f'{at:.2f} s of wall time): {", ".join(names)}; another rig or simulator '
                'on this ROS domain?')


@dataclass(frozen=True)
class ControllerStatus:
    """One /diagnostics status of the controller node: its node-clock stamp (ns), the
    lifecycle state, the trip cause ('none' when not tripped) and detail, the
    cumulative trip count, and the adaptive estimates (its ``adaptive_state`` key;
    empty from a controller without it)."""

    stamp_ns: int
    state: str
    trip_cause: str
    trip_detail: str
    trips: int
    message: str
    adaptive: Mapping[str, float] = field(default_factory=dict, compare=False)

    @property
    def tripped(self) -> bool:
        return self.trip_cause != 'none'

    def problem(self) -> str | None:
        """Why a result recorded now could not be trusted, or None."""
        if self.state != 'active':
            return f'controller {self.state}, not active'
        if self.tripped:
            return f'controller tripped by {self.trip_cause}: {self.trip_detail}'
        return None


class ControllerWatch:
    """The controller's /diagnostics as :class:`ControllerStatus` es, on ``node``:
    ``latest`` (None before the first), and every one received while :attr:`watching`.
    ``controller_node`` is the node name (a namespace before it is ignored)."""

    def __init__(self, node: Node, controller_node: str) -> None:
        self.name = f'{controller_node.rsplit("/", 1)[-1]}: torque loop'
        self.latest: ControllerStatus | None = None
        self.seen: list[ControllerStatus] = []
        self.watching = False
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 DIAGNOSTICS_QOS)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name != self.name:
                continue
            v = {kv.key: kv.value for kv in st.values}
            try:
                trips = int(v.get('trips', '0'))
            except ValueError:
                trips = 0
            self.latest = ControllerStatus(
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                v.get('state', '?'), v.get('trip_cause', 'none'), v.get('trip_detail', ''),
                trips, st.message, parse_state(v.get('adaptive_state', '')))
            if self.watching:
                self.seen.append(self.latest)


def controller_problems(before: ControllerStatus, seen: Sequence[ControllerStatus],
                        final: ControllerStatus | None) -> list[str]:
    """Why the result of a test is INVALID (empty: valid), from the controller's status
    before it, every status during it and the first one after its end."""
    reasons = []
    for st in seen:
        problem = st.problem()
        if problem is not None:
            reasons.append(f'{problem} (diagnostics at {st.stamp_ns * 1e-9:.3f} s)')
            break
    if final is None:
        reasons.append('no /diagnostics from the controller after the test: cannot tell '
                       'whether it tripped')
    elif final.trips > before.trips:
        reasons.append(f'the controller tripped {final.trips - before.trips} time(s) during '
                       'the test')
    return reasons
