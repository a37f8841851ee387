"""Recording a loading test: :class:`BagTap` feeds every interface topic's raw messages
to a bag, :func:`fetch_parameters` gets the controller node's parameters for it.

The tap holds one ``raw=True`` subscription per topic (:data:`RECORDED_TOPICS`) and
hands the CDR bytes from the wire to a :class:`~ptss_aftc.loading.bag_writer.BagRecorder`,
stamped with the receive time on the system wall clock (ns since the epoch, like
``ros2 bag record`` without ``--use-sim-time``): receive order is what the report's
zero-order hold of xd, u and the internals against each sample relies on, and sim
time would stamp messages of one lockstep step alike. The ``loading_test`` command
records through it, and so does the simulator's one-process lockstep test
(``ptss_sim.ros.lockstep_test``).
"""
from __future__ import annotations

from array import array
from collections.abc import Callable, Sequence
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from ptss_aftc.errors import PtssError
from ptss_aftc.interface import (AFTC_LOOP_RECORD, ELS_JOINT_STATES, MOTOR_VOLTAGE,
                                 TORQUE_REFERENCE)
from ptss_aftc.loading.bag_messages import (DIAGNOSTIC_ARRAY, FLOAT64, FLOAT64_MULTI_ARRAY,
                                            JOINT_STATE, METADATA_TOPIC, TOPIC_TYPES,
                                            float64_multiarray_fields)
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.loading.loop_record import COLUMNS, HEADER, LABEL, LoopRecord, unpack_blocks
from ptss_aftc.ros.cdr import CdrError, header_stamp_ns
from ptss_aftc.ros.spinning import StopSignals, spin_until
from ptss_aftc.ros.watch import SaturationCounter

RECORDED_TOPICS: dict[str, str] = {k: v for k, v in TOPIC_TYPES.items() if k != METADATA_TOPIC}
"""The topics a loading test records (interface name → type); the bag adds its own
/loading_test/metadata."""

_MESSAGE_CLASSES = {JOINT_STATE: JointState, FLOAT64: Float64,
                    FLOAT64_MULTI_ARRAY: Float64MultiArray, DIAGNOSTIC_ARRAY: DiagnosticArray}
# Reliable, so a reliable publisher never drops for us; deep, so a burst of a 2 kHz
# topic waiting for the executor (0.5 s worth) is kept.
RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
DRAIN_QUIET = 0.05
"""Wall time (s) without a new message after which a finished test stops recording."""


class LoadingTestError(PtssError, RuntimeError):
    """The loading test cannot run as asked; the message is one line."""


class BagTap(Node):
    """Raw subscriptions of :data:`RECORDED_TOPICS` feeding a BagRecorder.

    Messages arriving while no bag is attached are counted in :attr:`ignored` only.
    ``counts`` holds the messages written per interface name. ``**kwargs`` go to
    rclpy's Node.
    """

    def __init__(self, name: str = 'loading_test', **kwargs) -> None:
        super().__init__(name, **kwargs)
        self.bag: BagRecorder | None = None
        self.names = {topic: self.resolve_topic_name(topic) for topic in RECORDED_TOPICS}
        self.counts = dict.fromkeys(RECORDED_TOPICS, 0)
        self.ignored = 0
        self.last_message = time.monotonic()
        self.saturation: SaturationCounter | None = None
        """When set, every recorded els/motor_voltage is counted into it (or, with
        :attr:`voltages_from_blocks`, every voltage of a recorded aftc/loop_record block)."""
        self.voltages_from_blocks = False
        self.referenced_stamps = array('q')
        """Header stamps (ns) of the els/joint_states recorded since the first recorded
        load/torque_reference (those the analysis can use; unreadable ones left out)."""
        self.joint_stamps, self.joint_received = array('q'), array('q')
        """Header stamps and receive times (ns) of every els/joint_states recorded."""
        self.voltage_received = array('q')
        """Receive times (ns) of every els/motor_voltage recorded (record_checks)."""
        self.blocks: list[tuple[float, ...]] = []
        """The data of every aftc/loop_record block recorded (:meth:`loop_record`)."""
        self.last_tick_ns = 0
        """Node time (ns) of the newest tick in a recorded block."""
        self._referenced = False
        self._only: frozenset[str] | None = None
        self._subs = {
            topic: self.create_subscription(_MESSAGE_CLASSES[msgtype], topic,
                                            self._callback(topic), RECORDER_QOS, raw=True)
            for topic, msgtype in RECORDED_TOPICS.items()}

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        name = self.names[topic]

        def on_message(data: bytes) -> None:
            self.last_message = time.monotonic()
            if self.bag is None or (self._only is not None and topic not in self._only):
                self.ignored += 1
                return
            received = time.time_ns()
            self.bag.write_raw(name, received, data)
            self.counts[topic] += 1
            if topic == MOTOR_VOLTAGE:
                self.voltage_received.append(received)
                if self.saturation is not None and not self.voltages_from_blocks:
                    self.saturation.update_raw(data)
            elif topic == ELS_JOINT_STATES:
                try:
                    stamp = header_stamp_ns(data)
                except CdrError:
                    return  # recorded as it came; the analysis rejects it
                self.joint_stamps.append(stamp)
                self.joint_received.append(received)
                if self._referenced:
                    self.referenced_stamps.append(stamp)
            elif topic == TORQUE_REFERENCE:
                self._referenced = True
            elif topic == AFTC_LOOP_RECORD:
                self._on_block(data)
        return on_message

    def _on_block(self, data: bytes) -> None:
        fields = float64_multiarray_fields(data)
        if fields is None or fields[0] != LABEL or len(fields[1]) < HEADER:
            return  # recorded as it came; unpack_blocks names what is wrong with it
        values = fields[1]
        self.blocks.append(values)
        n = len(COLUMNS)
        last = len(values) - n
        if last >= HEADER:
            self.last_tick_ns = max(self.last_tick_ns, int(values[4]) * 1_000_000_000
                                    + int(values[5]) + int(values[last + 1]))
        if self.saturation is not None and self.voltages_from_blocks:  # every tick's, in order
            for u in values[HEADER + COLUMNS.index('u')::n]:
                self.saturation.update(u)

    def loop_record(self) -> LoopRecord:
        """The aftc/loop_record blocks recorded so far, unpacked.

        Raises:
            LoopRecordError: a block of another layout.
        """
        return unpack_blocks(self.blocks)

    def attach(self, bag: BagRecorder) -> None:
        """Declare every topic in ``bag`` and record into it from now on.

        Raises:
            BagError: the bag is not open.
        """
        for topic, msgtype in RECORDED_TOPICS.items():
            if topic in self._subs:
                bag.add_topic(self.names[topic], msgtype)
        self.bag = bag
        self._only = None

    def drop(self, topics: Sequence[str]) -> None:
        """Unsubscribe ``topics`` (interface names) for good: neither received nor
        declared in a bag attached later (a real-time test that records the loop's own
        topics only)."""
        for topic in topics:
            sub = self._subs.pop(topic, None)
            if sub is not None:
                self.destroy_subscription(sub)

    def record_only(self, topics: Sequence[str]) -> None:
        """From now on record only ``topics`` (interface names) until the next attach."""
        self._only = frozenset(topics)

    def detach(self) -> None:
        """Stop recording (the bag stays open for its owner to close)."""
        self.bag = None
        self._referenced = False

    def quiet(self) -> bool:
        """Whether no message came for DRAIN_QUIET s: a finished test's last ones are in."""
        return time.monotonic() - self.last_message > DRAIN_QUIET

    def unmatched(self, topics: Sequence[str]) -> list[str]:
        """Those of ``topics`` (interface names) that no publisher serves yet."""
        return [t for t in topics if t in self._subs and self._subs[t].get_publisher_count() == 0]


def _json_value(value: Any) -> Any:
    """A parameter value as finite JSON data (arrays → lists, ±inf/NaN → strings)."""
    if isinstance(value, (str, bool, int)) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, bytes):
        return list(value)
    return [_json_value(v) for v in value]


def _not_found(node: Node, target: str, timeout: float) -> str:
    """Why node ``target`` (resolved in the namespace of ``node``) was not found: the
    namespace searched, and the nodes of that name the graph shows elsewhere (the usual
    slip: the rig in a namespace, the test in the root one, or the reverse)."""
    full = target if target.startswith('/') else f'{node.get_namespace().rstrip("/")}/{target}'
    namespace, _, name = full.rpartition('/')
    seen = sorted(f'{ns.rstrip("/")}/{n}' for n, ns in node.get_node_names_and_namespaces()
                  if n == name)
    head = (f'controller node {target!r} not found in namespace {namespace or "/"} (no '
            f'parameter services of {full} within {timeout:g} s)')
    if full in seen:
        return f'{head}; the node is on the graph but its parameter services do not answer'
    if seen:
        return (f'{head}; {name} seen in other namespaces: {", ".join(seen)}; pass --ros-args '
                f'-r __ns:=NAMESPACE (or --controller-node /NAMESPACE/{name})')
    return (f'{head}; no node named {name} on ROS domain {node.context.get_domain_id()}: '
            'start it or pass --controller-node')


def fetch_parameters(node: Node, executor: Executor | EventsExecutor, target: str,
                     timeout: float, stop: StopSignals | None = None) -> dict[str, Any]:
    """Every parameter of node ``target`` (name → value), through a parameter client
    on ``node``, which ``executor`` spins; a signal caught by ``stop`` cuts the waits short.

    Raises:
        LoadingTestError: the node's parameter services do not answer within ``timeout``
            s (or a signal came first).
    """
    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=timeout):
        raise LoadingTestError(_not_found(node, target, timeout))
    listed = client.list_parameters()
    done = spin_until(executor, listed.done, timeout=timeout, stop=stop)
    if not done or listed.result() is None:
        raise LoadingTestError(f'controller node {target!r} did not list its parameters')
    names = sorted(listed.result().result.names)
    got = client.get_parameters(names)
    done = spin_until(executor, got.done, timeout=timeout, stop=stop)
    if not done or got.result() is None:
        raise LoadingTestError(f'controller node {target!r} did not return its parameters')
    return {n: _json_value(parameter_value_to_python(v))
            for n, v in zip(names, got.result().values)}
