"""The floor of the lockstep benchmark: what rclpy and Fast DDS alone cost per step.

Three bare nodes on one EventsExecutor and a private context, wired as the lockstep
graph (``ptss_sim.ros.graph.LockstepGraph``) is, with the same topics, types, QoS and
message sizes, the same clocks and the same way of spinning, and no work of their
own:

* ``floor_simulator`` takes els/motor_voltage and actuator/command raw and, once it
  has both for a step, publishes both joint states and /clock as prepared bytes (no
  plant);
* ``floor_controller`` (``use_sim_time``) ticks on a 2 kHz timer of the simulated
  clock, takes the three inputs raw without parsing them, and publishes the voltage
  and aftc/internal as prepared bytes (no law, no supervisor);
* ``floor_driver`` (``use_sim_time``) publishes the two set-points as prepared bytes
  on its own 2 kHz timer (no scenario).

:func:`floor_lockstep` returns its wall seconds per simulated second; the bench
reports the lockstep graph's as a ratio to it, measured in the same run, as the
real-time rows do with ``bench.floor``. The floor is the fastest the graph's design
(three nodes, seven messages and ten Python callbacks per step) can run here.
"""
from __future__ import annotations

import time

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from ptss_aftc.control.control_input import INTERNAL_LABELS
from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT, ACTUATOR_JOINT_STATES,
                                 AFTC_INTERNAL, CLOCK, ELS_JOINT_STATES, LOAD_MOTOR_JOINT,
                                 MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.ros.cdr import PreparedDoubles, PreparedJointState, PreparedTime
from ptss_aftc.ros.qos import CLOCK_QOS, INPUT_QOS, PUBLISHER_QOS, SUBSCRIBER_QOS
from ptss_aftc.ros.spinning import spin_until, spin_until_ticked

PERIOD_NS = 500_000  # 2 kHz, as the graph runs
PERIOD = PERIOD_NS * 1e-9


class FloorSimulator(Node):
    """Steps when a voltage and a command came in since the last step; publishes the
    step's joint states and /clock."""

    def __init__(self, **kwargs) -> None:
        super().__init__('floor_simulator', **kwargs)
        self.steps = 0
        self._voltage = self._command = False
        self._els_pub = self.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        self._act_pub = self.create_publisher(JointState, ACTUATOR_JOINT_STATES, PUBLISHER_QOS)
        self._clock_pub = self.create_publisher(Clock, CLOCK, CLOCK_QOS)
        self.create_subscription(Float64, MOTOR_VOLTAGE, self._on_voltage, SUBSCRIBER_QOS,
                                 raw=True)
        self.create_subscription(Float64, ACTUATOR_COMMAND, self._on_command, SUBSCRIBER_QOS,
                                 raw=True)
        self._els = PreparedJointState(LOAD_MOTOR_JOINT)
        self._act = PreparedJointState(ACTUATOR_JOINT)
        self._clock = PreparedTime(Clock())

    def _on_voltage(self, cdr: bytes) -> None:
        self._voltage = True
        self._try_advance()

    def _on_command(self, cdr: bytes) -> None:
        self._command = True
        self._try_advance()

    def _try_advance(self) -> None:
        if self._voltage and self._command:
            self.steps += 1
            self.publish_step()

    def publish_step(self) -> None:
        """Publish the current step's samples and its /clock, (steps + 1)·T."""
        self._voltage = self._command = False
        ns = (self.steps + 1) * PERIOD_NS
        self._els_pub.publish(self._els.pack(ns, 0.0, 0.0, 0.0))
        self._act_pub.publish(self._act.pack(ns, 0.0, 0.0, 0.0))
        self._clock_pub.publish(self._clock.pack(ns))


class FloorController(Node):
    """A 2 kHz timer on the node's clock that publishes 0 V and an aftc/internal."""

    def __init__(self, **kwargs) -> None:
        super().__init__('floor_controller', **kwargs)
        self.ticks = 0
        self.tick_hook = None
        self._voltage_pub = self.create_publisher(Float64, MOTOR_VOLTAGE, PUBLISHER_QOS)
        self._internal_pub = self.create_publisher(Float64MultiArray, AFTC_INTERNAL,
                                                   PUBLISHER_QOS)
        self._voltage = PreparedDoubles(Float64(), 1)
        n = len(INTERNAL_LABELS)
        self._internal = PreparedDoubles(Float64MultiArray(data=[0.0] * n), n)
        self._zeros = (0.0,) * n
        self.last = b''
        for msg_type, topic in ((JointState, ELS_JOINT_STATES), (Float64, ACTUATOR_COMMAND),
                                (Float64, TORQUE_REFERENCE)):
            self.create_subscription(msg_type, topic, self._take, INPUT_QOS, raw=True)
        self.create_timer(PERIOD, self._tick)

    def _take(self, cdr: bytes) -> None:
        self.last = cdr

    def _tick(self) -> None:
        self._voltage_pub.publish(self._voltage.pack(0.0))
        self._internal_pub.publish(self._internal.pack(*self._zeros))
        self.ticks += 1
        if self.tick_hook is not None:
            self.tick_hook()


class FloorDriver(Node):
    """A 2 kHz timer on the node's clock that publishes the two set-points."""

    def __init__(self, **kwargs) -> None:
        super().__init__('floor_driver', **kwargs)
        self._cmd_pub = self.create_publisher(Float64, ACTUATOR_COMMAND, PUBLISHER_QOS)
        self._ref_pub = self.create_publisher(Float64, TORQUE_REFERENCE, PUBLISHER_QOS)
        self._value = PreparedDoubles(Float64(), 1)
        self.create_timer(PERIOD, self._tick)

    def _tick(self) -> None:
        self._cmd_pub.publish(self._value.pack(0.0))
        self._ref_pub.publish(self._value.pack(0.0))


class FloorGraph:
    """The three floor nodes on one EventsExecutor and a private context; a context
    manager. :meth:`run` spins ``steps`` controller ticks, as ``LockstepGraph.run``."""

    def __init__(self, domain_id: int | None = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = EventsExecutor(context=self.context)
        sim_time = [Parameter('use_sim_time', value=True)]
        self.simulator = FloorSimulator(context=self.context)
        self.controller = FloorController(context=self.context, parameter_overrides=sim_time)
        self.driver = FloorDriver(context=self.context, parameter_overrides=sim_time)
        for node in (self.simulator, self.controller, self.driver):
            self.executor.add_node(node)

    def _matched(self) -> bool:
        pubs = [p for n in (self.simulator, self.controller, self.driver) for p in n.publishers]
        need = {CLOCK: 2, ELS_JOINT_STATES: 1, MOTOR_VOLTAGE: 1, ACTUATOR_COMMAND: 2,
                TORQUE_REFERENCE: 1}
        resolve = self.simulator.resolve_topic_name
        return all(sum(p.get_subscription_count() for p in pubs
                       if p.topic_name == resolve(topic)) >= count
                   for topic, count in need.items())

    def start(self, timeout: float = 10.0) -> None:
        """Wait until the loop's connections are matched, then publish step 0.

        Raises:
            RuntimeError: not matched within ``timeout`` s.
        """
        if not spin_until(self.executor, self._matched, timeout=timeout):
            raise RuntimeError(f'the lockstep floor graph did not connect within {timeout} s')
        self.simulator.publish_step()

    def run(self, steps: int, timeout: float = 60.0) -> None:
        """Spin until ``steps`` more controller ticks.

        Raises:
            RuntimeError: the loop stopped before that, within ``timeout`` s.
        """
        target = self.controller.ticks + steps
        if not spin_until_ticked(self.executor, self.controller,
                                 lambda: self.controller.ticks >= target, timeout):
            raise RuntimeError(f'the lockstep floor graph stopped at tick '
                               f'{self.controller.ticks} of {target}')

    def __enter__(self) -> 'FloorGraph':
        return self

    def __exit__(self, *exc: object) -> None:
        for node in (self.simulator, self.controller, self.driver):
            self.executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def floor_lockstep(duration: float) -> float:
    """Wall s per simulated s of the floor graph over ``duration`` simulated s (set-up
    not counted)."""
    with FloorGraph() as graph:
        graph.start()
        t0 = time.monotonic()
        graph.run(int(round(duration / PERIOD)))
        wall = time.monotonic() - t0
    return wall / duration
