"""A second publisher on els/joint_states and a controller on the wrong clock, with real
nodes on real DDS, launch-free.

The rogue is a node of its own that publishes a sample no rig would send (θm = 123 rad,
ωm = 45 rad/s, Tl = 200 N·m) at 20 Hz of wall time, like ``ros2 topic pub -r 20``,
stamped 0.1 ms after its /clock: in order with the simulator's stamps, so that only the
publisher count stops it (stamped "now" exactly it would repeat the simulator's stamps,
which the stamp check alone refuses). The law's inputs are read by wrapping the
supervisor's core (the object the ROS node steps), not by mocking ROS.
"""
from __future__ import annotations

import os
import random
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.clock import Clock as RclpyClock, ClockType  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from fake_rig import Probe, controller_process, spin_until  # noqa: E402
from node_procs import stop  # noqa: E402
from ros_domains import SAFE  # noqa: E402
from ptss_aftc.interface import CLOCK, ELS_JOINT_STATES, MOTOR_VOLTAGE  # noqa: E402
from ptss_aftc.loading.scenarios import get_scenario  # noqa: E402
from ptss_aftc.ros.controller_node import ControllerNode  # noqa: E402
from ptss_aftc.ros.input_watch import GRAPH_PERIOD, describe_publishers  # noqa: E402
from ptss_aftc.ros.qos import CLOCK_QOS, PUBLISHER_QOS  # noqa: E402
from ptss_sim.ros.graph import LockstepGraph  # noqa: E402
from ptss_sim.ros.simulator_node import SimulatorNode  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROGUE = (123.0, 45.0, 200.0)  # θm rad, ωm rad/s, Tl N·m
SIM_TIME = [Parameter('use_sim_time', value=True)]
# Control periods (node time) from the rogue's first sample to the trip or the hold: the
# count at arrival withholds that sample, and the next tick acts; one more for the
# order in which the executor hands over the sample and the next /clock. (It usually
# comes before: the count shows the rogue's publisher at the simulator's next sample.)
REACTION_TICKS = 2
LOADED = 90.0
"""s of wall time at most for what takes a second or two on an idle machine (a run of
1000 lockstep ticks, a child process's start): this 2-core machine is shared, and at a
load average of 30 such a run took 15 s."""


@pytest.fixture(autouse=True)
def quiet_domain(monkeypatch):
    """A domain where no other participant is seen for 1.5 s: the machine is shared, and
    another test's simulator on this test's domain is a second publisher (correctly
    refused, but not this test's rogue)."""
    for domain in random.sample(SAFE, len(SAFE)):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = Node('domain_check', context=ctx)
            executor = EventsExecutor(context=ctx)
            executor.add_node(node)
            busy = spin_until(executor, lambda n=node: len(n.get_node_names_and_namespaces()) > 1,
                              1.5)
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown()
        finally:
            rclpy.try_shutdown(context=ctx)
        if not busy:
            monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
            return domain
    pytest.skip('every safe ROS domain has participants on it')


class RecordingCore:
    """The supervisor's core, every input it is stepped with kept (``inputs``), resets
    counted."""

    def __init__(self, core) -> None:
        self.core, self.inputs, self.resets = core, [], 0

    def step(self, inp, dt):
        self.inputs.append(inp)
        return self.core.step(inp, dt)

    def internals(self):
        return self.core.internals()

    def reset(self) -> None:
        self.resets += 1
        self.core.reset()


class Rogue(Node):
    """A second els/joint_states publisher (see the module docstring); ``sent`` counts
    its samples, ``created`` is the wall time (monotonic s) it was made, ``first_tick``
    ``ticks()`` when it sent its first sample."""

    def __init__(self, ticks, **kwargs) -> None:
        super().__init__('rogue_rig', parameter_overrides=SIM_TIME, **kwargs)
        self.pub = self.create_publisher(JointState, ELS_JOINT_STATES, PUBLISHER_QOS)
        self.sent, self.created, self.first_tick, self._ticks = 0, time.monotonic(), None, ticks
        self.timer = self.create_timer(0.05, self._send,
                                       clock=RclpyClock(clock_type=ClockType.STEADY_TIME))

    def leave(self) -> None:
        """Stop and take the publisher off the graph (the node stays, without it)."""
        self.timer.cancel()
        self.destroy_publisher(self.pub)
        self.pub = None

    def _send(self) -> None:
        if self.pub is None:  # a timer event queued before leave()
            return
        ns = self.get_clock().now().nanoseconds + 100_000
        msg = JointState(name=['load_motor'], position=[ROGUE[0]], velocity=[ROGUE[1]],
                         effort=[ROGUE[2]])
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        self.pub.publish(msg)
        self.sent += 1
        if self.first_tick is None:
            self.first_tick = self._ticks()


def _rogue_reached_the_law(core: RecordingCore) -> list:
    return [i for i in core.inputs if (i.theta_m, i.omega_m, i.torque) == ROGUE
            or i.torque == ROGUE[2]]


def _controller_statuses(diagnostics: list) -> list:
    return [st for msg in diagnostics for st in msg.status
            if st.name == 'aftc_controller: torque loop']


def _call(graph: LockstepGraph, client) -> Trigger.Response:
    future = client.call_async(Trigger.Request())
    assert graph.spin_until(future.done, 10.0)
    return future.result()


def _graph(mode: str):
    graph = LockstepGraph(get_scenario('static_1hz').with_duration(60.0),
                          {'input_conflict': mode}, record=False,
                          domain_id=int(os.environ['ROS_DOMAIN_ID']))
    sup = graph.controller.supervisor
    core = RecordingCore(sup.core)
    sup.core = core
    helper = graph.add_node(Node('conflict_probe', context=graph.context))
    diagnostics: list = []
    helper.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                               PUBLISHER_QOS)
    reset = helper.create_client(Trigger, 'aftc_controller/reset')
    graph.start()
    graph.run(1000, timeout=LOADED)
    assert sup.trip is None and len(core.inputs) > 900, sup.trip
    assert reset.wait_for_service(timeout_sec=10.0)
    return graph, sup, core, diagnostics, reset


def test_a_rogue_publisher_trips_input_conflict_named_and_none_of_its_samples_reach_the_law():
    graph, sup, core, diagnostics, reset = _graph('trip')
    with graph:
        rogue = graph.add_node(Rogue(lambda: sup.ticks, context=graph.context))
        assert graph.spin_until(lambda: sup.trip is not None, LOADED), 'no trip'
        reaction = time.monotonic() - rogue.created
        assert sup.trip[0] == 'input_conflict', sup.trip
        trip_tick = sup.ticks - sup.tripped_ticks
        assert rogue.first_tick is None or trip_tick <= rogue.first_tick + REACTION_TICKS, \
            (trip_tick, rogue.first_tick)
        # Named (node and gid) in the trip detail on /diagnostics within a graph check.
        n = len(diagnostics)
        assert graph.spin_until(lambda: any(
            '/rogue_rig (gid ' in st.message and '/els_simulator (gid ' in st.message
            for st in _controller_statuses(diagnostics[n:])), 10.0), \
            [st.message for st in _controller_statuses(diagnostics)][-3:]
        status = _controller_statuses(diagnostics)[-1]
        values = {kv.key: kv.value for kv in status.values}
        assert values['trip_cause'] == 'input_conflict'
        assert '/rogue_rig (gid ' in values['publishers./els/joint_states']
        # ~/reset is refused while the rogue is there, and says why.
        answer = _call(graph, reset)
        assert not answer.success and 'input_conflict' in answer.message
        assert '/rogue_rig' in answer.message, answer.message
        assert rogue.sent >= 3 and sup.rejected['joint_states.conflict'] >= 3
        rogue.leave()
        deadline = time.monotonic() + 10.0
        while not (answer := _call(graph, reset)).success and time.monotonic() < deadline:
            graph.spin_until(lambda: False, GRAPH_PERIOD / 2)
        assert answer.success, answer.message
        assert 'was tripped by input_conflict' in answer.message
        stepped = len(core.inputs)
        graph.run(500, timeout=LOADED)
        assert sup.trip is None and len(core.inputs) >= stepped + 450
        assert _rogue_reached_the_law(core) == []
        print(f'input_conflict trip at tick {trip_tick} ({reaction * 1e3:.0f} ms of wall time '
              f'after the rogue came), its first sample sent at tick {rogue.first_tick}; '
              f'{rogue.sent} rogue samples sent, {sup.rejected["joint_states.conflict"]} '
              'samples withheld')


def test_hold_gives_0_V_while_the_rogue_publishes_and_resumes_from_rest_once_it_is_gone():
    graph, sup, core, diagnostics, _ = _graph('hold')
    with graph:
        resets = core.resets
        rogue = graph.add_node(Rogue(lambda: sup.ticks, context=graph.context))
        assert graph.spin_until(lambda: sup.conflict.active, LOADED)
        graph.run(1, timeout=LOADED)
        held = sup.conflict_ticks
        hold_tick = sup.ticks - held + 1  # held since, every tick
        assert rogue.first_tick is None or hold_tick <= rogue.first_tick + REACTION_TICKS, \
            (hold_tick, rogue.first_tick)
        stepped = len(core.inputs)
        graph.run(1000, timeout=LOADED)  # 0.5 s of simulated time with the rogue there
        assert sup.trip is None and sup.conflict.active
        assert sup.conflict_ticks >= held + 1000 and len(core.inputs) == stepped
        assert graph.spin_until(lambda: any('holding 0 V (input_conflict hold)' in st.message
                                            and '/rogue_rig (gid ' in st.message
                                            for st in _controller_statuses(diagnostics)), 10.0)
        rogue.leave()
        assert graph.spin_until(lambda: len(core.inputs) > stepped, 10.0), 'did not resume'
        assert core.resets == resets + 1  # from rest
        graph.run(500, timeout=LOADED)
        assert sup.trip is None and not sup.conflict.active
        assert _rogue_reached_the_law(core) == []


def test_describe_publishers_names_node_namespace_and_gid():
    with Probe('lister') as probe:
        other = probe.add(Node('talker', namespace='/rig7', context=probe.context))
        other.create_publisher(JointState, '/rig7/els/joint_states', PUBLISHER_QOS)
        assert probe.spin_until(lambda: probe.node.count_publishers('/rig7/els/joint_states'))
        (one,) = describe_publishers(probe.node, '/rig7/els/joint_states')
        name, gid = one.split(' (gid ')
        assert name == '/rig7/talker' and len(gid.rstrip(')')) == 32


def test_a_wall_clock_controller_on_a_lockstep_simulator_names_use_sim_time():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    executor = EventsExecutor(context=ctx)
    try:
        sim = SimulatorNode(context=ctx, parameter_overrides=[Parameter('lockstep', value=True)])
        ctl = ControllerNode(context=ctx)  # use_sim_time not set: the mistake
        # A loading test's driver is on /clock; the simulator starts once it is there.
        driver = Node('driver', context=ctx, parameter_overrides=SIM_TIME)
        diagnostics: list = []
        driver.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                   PUBLISHER_QOS)
        reset = driver.create_client(Trigger, 'aftc_controller/reset')
        for node in (sim, ctl, driver):
            executor.add_node(node)
        sup = ctl.supervisor
        assert spin_until(executor, lambda: sup.trip is not None, LOADED), 'no trip'
        cause, detail = sup.trip
        assert cause == 'sensor_timeout' and 's old > sensor_timeout' in detail
        hint = 'the simulator publishes /clock (lockstep); start the controller with ' \
               'use_sim_time:=true'
        future = reset.call_async(Trigger.Request())
        assert spin_until(executor, future.done, 10.0)
        answer = future.result()
        assert not answer.success and hint in answer.message, answer.message
        assert spin_until(executor, lambda: any(
            'use_sim_time:=true' in st.message for st in _controller_statuses(diagnostics)),
            10.0)
        print(f'trip detail: {detail}')
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)


def test_a_sim_time_controller_without_clock_says_it_waits_for_clock_then_runs_on_it():
    proc = controller_process('-p', 'use_sim_time:=true')
    try:
        with Probe('clock_source') as probe:
            statuses = probe.record('/diagnostics', DiagnosticArray)
            volts = probe.record(MOTOR_VOLTAGE)
            assert probe.spin_until(lambda: any(
                st.message.startswith('waiting for /clock (use_sim_time is true)')
                for st in statuses), LOADED), [st.message for st in statuses]
            status = next(st for st in statuses if st.message.startswith('waiting for /clock'))
            values = {kv.key: kv.value for kv in status.values}
            assert values['state'] == 'active' and values['clock_publishers'] == '0'
            assert volts == []  # nothing published on its clock, which does not run
            clock = probe.node.create_publisher(Clock, CLOCK, CLOCK_QOS)
            assert probe.spin_until(lambda: clock.get_subscription_count() >= 1, 10.0)
            # The clock runs from here, 1 ms per 2 ms of wall time: ticks (0 V, no sample)
            # and, after a graph check (GRAPH_PERIOD), the line that it came.
            deadline = time.monotonic() + 3 * GRAPH_PERIOD
            k = 0
            while time.monotonic() < deadline:
                k += 1
                clock.publish(Clock(clock=Time(nanosec=k * 1_000_000)))
                probe.spin_until(lambda: False, 0.002)
            assert volts and volts[-1] == 0.0
    finally:
        stop([proc])
        out = proc.stdout.read()
    lines = [x for x in out.splitlines() if 'waiting for /clock' in x]
    assert lines and 'use_sim_time is true' in lines[0] and '/clock has 0 publisher' in lines[0]
    assert len(lines) <= 4, out  # once, then every 10 s, not at every check
    assert '/clock arrived after' in out, out
