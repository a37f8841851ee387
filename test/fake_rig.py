"""Test helper: the controller node against a fake rig, on real DDS, launch-free.

:class:`Rig` runs the controller on a /clock owned by the test and plays the rig
driver: each step publishes a sample (good or bad) stamped with the step's time, then
the /clock, then waits for the controller's voltage, so node time is exact and
latencies are counted in control periods. :class:`Probe` is a node of the test's own
(its own context and executor) for talking to a controller process started with
:func:`controller_process`. Every wait is bounded. Each test module runs on its own
ROS domain (conftest.py), passed explicitly here.
"""
from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import time
from typing import Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from node_procs import ROOT, clean_env
from ptss_aftc.interface import (ACTUATOR_COMMAND, CLOCK, ELS_JOINT_STATES, MOTOR_VOLTAGE,
                                 TORQUE_REFERENCE)
from ptss_aftc.ros.controller_node import ControllerNode
from ptss_aftc.ros.qos import CLOCK_QOS, PUBLISHER_QOS

T_NS = 500_000  # 2 kHz
T = T_NS * 1e-9
_RIGS = itertools.count()


def stamp(ns: int) -> Time:
    """A header stamp of ``ns`` nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample(ns: int, torque: float = 10.0, name=('load_motor',), position=(0.0,),
           velocity=(0.0,), effort=None) -> JointState:
    """An els/joint_states sample stamped ``ns`` (effort [torque] unless given)."""
    msg = JointState(name=list(name), position=list(position), velocity=list(velocity),
                     effort=[torque] if effort is None else list(effort))
    msg.header.stamp = stamp(ns)
    return msg


def spin_until(executor: EventsExecutor, done: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``done()`` or ``timeout`` s of wall time; ``done()``."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.005)
    return True


def close(context: Context, executor: EventsExecutor) -> None:
    """Destroy the executor's nodes and the executor itself (its timer thread would keep
    firing a wall-clock timer of a node left behind, loading the machine for the tests
    that follow), then shut the context down."""
    for node in list(executor.get_nodes()):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)


class Probe:
    """A context, an executor and one node ``name`` in ``namespace`` (a context manager);
    :meth:`close` destroys every node added."""

    def __init__(self, name: str, namespace: str = '/') -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
        self.executor = EventsExecutor(context=self.context)
        self.node = self.add(Node(name, context=self.context, namespace=namespace))

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        return node

    def spin_until(self, done: Callable[[], bool], timeout: float = 5.0) -> bool:
        return spin_until(self.executor, done, timeout)

    def record(self, topic: str, msg_type=Float64, field: str = 'data') -> list:
        """Every ``field`` of ``topic`` from now on (``status`` items for /diagnostics,
        but the scenario players': a node's loop status is what the tests read)."""
        got: list = []
        if msg_type is DiagnosticArray:
            self.node.create_subscription(msg_type, topic, lambda m: got.extend(
                s for s in m.status if not s.name.endswith(': scenario player')),
                PUBLISHER_QOS)
        else:
            self.node.create_subscription(msg_type, topic,
                                          lambda m: got.append(getattr(m, field)),
                                          PUBLISHER_QOS)
        return got

    def close(self) -> None:
        close(self.context, self.executor)

    def __enter__(self) -> 'Probe':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def controller_process(*ros_args: str) -> subprocess.Popen:
    """``python -m ptss_aftc.ros.controller_node --ros-args *ros_args`` on the test's
    domain, stdout and stderr together in ``.stdout`` (text)."""
    return subprocess.Popen(
        [sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args', *ros_args],
        env=clean_env(), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


class Rig(Probe):
    """The controller on a test-owned /clock; this node publishes what a rig driver would.

    ``params`` are controller parameters; the controller runs on ``use_sim_time``. Each
    rig has its own namespace, so endpoints of an earlier test's (closed) participants
    that discovery still lists do not count here.
    """

    def __init__(self, params: dict | None = None) -> None:
        self.namespace = f'/rig{next(_RIGS)}'
        over = [Parameter(k, value=v) for k, v in (params or {}).items()]
        over.append(Parameter('use_sim_time', value=True))
        super().__init__('rig', self.namespace)
        self.ctl = self.add(ControllerNode(context=self.context, namespace=self.namespace,
                                           parameter_overrides=over))
        self.sup = self.ctl.supervisor
        n = self.node
        self.joint_pub = n.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        self.command_pub = n.create_publisher(Float64, ACTUATOR_COMMAND, PUBLISHER_QOS)
        self.reference_pub = n.create_publisher(Float64, TORQUE_REFERENCE, PUBLISHER_QOS)
        self.clock_pub = n.create_publisher(Clock, CLOCK, CLOCK_QOS)
        self.volts: list[float] = self.record(MOTOR_VOLTAGE)
        self.diagnostics: list[DiagnosticStatus] = self.record('/diagnostics', DiagnosticArray)
        self.reset_client = n.create_client(Trigger, 'aftc_controller/reset')
        self.lifecycle_client = n.create_client(ChangeState, 'aftc_controller/change_state')
        self.k = 0
        assert self.spin_until(lambda: self.clock_pub.get_subscription_count() >= 1
                               and self.reset_client.service_is_ready()
                               and self.lifecycle_client.service_is_ready(), 10.0)
        if self.ctl.lifecycle_state == 'active':
            self.wait_inputs_matched()

    def wait_inputs_matched(self) -> None:
        """Until the controller's subscriptions (made at configure) match this rig."""
        assert self.spin_until(lambda: self.joint_pub.get_subscription_count() >= 1
                               and self.command_pub.get_subscription_count() >= 1
                               and self.reference_pub.get_subscription_count() >= 1, 10.0)

    @property
    def now_ns(self) -> int:
        return self.k * T_NS

    def wait_voltage_matched(self) -> None:
        assert self.spin_until(lambda: self.node.count_publishers(MOTOR_VOLTAGE) >= 1, 5.0)

    def tick_at(self, clock_ns: int) -> float:
        """Publish /clock = ``clock_ns``; the voltage of the tick it causes."""
        n = len(self.volts)
        self.clock_pub.publish(Clock(clock=stamp(clock_ns)))
        assert self.spin_until(lambda: len(self.volts) > n), f'no voltage at {clock_ns} ns'
        return self.volts[-1]

    def step(self, torque: float | None = 10.0, *, bad=(), command: float | None = None,
             reference: float | None = None, voltage: bool = True) -> float | None:
        """One control period: the sample stamped with the new clock time (None: no
        sample), then ``bad`` (pairs of publisher and message, each to be rejected),
        then the /clock; returns the voltage of the tick (None if ``voltage`` is false)."""
        self.k += 1
        sup = self.sup
        if command is not None:
            self.command_pub.publish(Float64(data=command))
            assert self.spin_until(lambda: sup.theta_d == command)
        if reference is not None:
            self.reference_pub.publish(Float64(data=reference))
            assert self.spin_until(lambda: sup.xd == reference)
        if torque is not None:
            self.joint_pub.publish(sample(self.now_ns, torque))
            assert self.spin_until(lambda: sup.sample is not None
                                   and sup.sample[0] == self.now_ns)
        rejected = sum(sup.rejected.values()) + len(bad)
        for pub, msg in bad:
            pub.publish(msg)
        assert self.spin_until(lambda: sum(sup.rejected.values()) == rejected)
        if not voltage:
            self.clock_pub.publish(Clock(clock=stamp(self.now_ns)))
            self.spin_until(lambda: False, 0.02)
            return None
        return self.tick_at(self.now_ns)

    def reset(self) -> Trigger.Response:
        future = self.reset_client.call_async(Trigger.Request())
        assert self.spin_until(future.done)
        return future.result()

    def transition(self, transition_id: int) -> bool:
        future = self.lifecycle_client.call_async(
            ChangeState.Request(transition=Transition(id=transition_id)))
        assert self.spin_until(future.done)
        return future.result().success

    def set_parameters(self, params: list[Parameter], atomically: bool = False):
        """Set ``params`` on the controller through its parameter service, one by one
        (a result each) or ``atomically`` (one result)."""
        client = AsyncParameterClient(self.node, f'{self.namespace}/aftc_controller')
        assert client.wait_for_services(5.0)
        future = (client.set_parameters_atomically if atomically else client.set_parameters)(
            params)
        assert self.spin_until(future.done, 5.0)
        result = future.result()
        return result.result if atomically else result.results


def feed(probe: Probe, period: float, *, reference: float | None = None,
         bad_after_each: bool = False) -> None:
    """From the probe's timer every ``period`` s: a sample at rest with Tl = 0 stamped
    with the probe's clock, then one with -Inf velocity if ``bad_after_each``, then
    xd = ``reference`` if given."""
    node = probe.node
    joint = node.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
    ref = node.create_publisher(Float64, TORQUE_REFERENCE, PUBLISHER_QOS)

    def one() -> None:
        ns = node.get_clock().now().nanoseconds
        joint.publish(sample(ns, 0.0))
        if bad_after_each:
            joint.publish(sample(ns, 0.0, velocity=[-math.inf]))
        if reference is not None:
            ref.publish(Float64(data=reference))

    node.create_timer(period, one)
