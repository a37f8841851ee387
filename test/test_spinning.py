"""ptss_aftc.ros.spinning: the one spin loop stops on its condition, on a stop signal,
on a timeout and when its context shuts down; SIGINT and SIGTERM are only recorded,
and the previous handlers come back. Real nodes and timers on real DDS.
"""
from __future__ import annotations

import os
import signal
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ptss_aftc.ros.spinning import SPIN_STEP, StopSignals, spin, spin_until, spin_until_ticked

pytestmark = pytest.mark.ros


@pytest.fixture
def node():
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    n = Node('spinning_test', context=ctx)
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _executor(node: Node) -> EventsExecutor:
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    return executor


def test_spin_until_runs_the_timers_until_the_condition_holds(node):
    ticks: list[int] = []
    node.create_timer(0.001, lambda: ticks.append(1))
    assert spin_until(_executor(node), lambda: len(ticks) >= 20, timeout=10.0)
    assert len(ticks) == 20  # checked after every callback: not one tick more


@pytest.mark.realtime
def test_spin_until_gives_up_after_its_timeout(node):
    t0 = time.monotonic()
    assert not spin_until(_executor(node), lambda: False, timeout=0.2)
    assert time.monotonic() - t0 >= 0.2


class _Ticker:
    """A node's ticks (a 1 kHz timer) with the ``tick_hook`` spin_until_ticked sets, and
    a busy timer beside them that never lets the executor idle."""

    def __init__(self, node: Node) -> None:
        self.ticks = 0
        self.others = 0
        self.tick_hook = None
        self.create_timer = node.create_timer
        self.destroy_timer = node.destroy_timer
        node.create_timer(0.001, self._tick)
        node.create_timer(0.0002, self._other)

    def _tick(self) -> None:
        self.ticks += 1
        if self.tick_hook is not None:
            self.tick_hook()

    def _other(self) -> None:
        self.others += 1


def test_spin_until_ticked_stops_right_after_the_tick_that_makes_it_true(node):
    ticker = _Ticker(node)
    executor = _executor(node)
    assert spin_until_ticked(executor, ticker, lambda: ticker.ticks >= 50, 10.0)
    assert ticker.ticks == 50 and ticker.tick_hook is None
    assert spin_until_ticked(executor, ticker, lambda: ticker.ticks >= 50, 10.0)  # at once
    assert ticker.ticks == 50


@pytest.mark.realtime
def test_spin_until_ticked_gives_up_after_its_timeout_on_a_busy_executor(node):
    ticker = _Ticker(node)
    executor = _executor(node)
    t0 = time.monotonic()
    assert not spin_until_ticked(executor, ticker, lambda: False, 0.3)
    assert 0.3 <= time.monotonic() - t0 < 2.0
    assert ticker.others > 100 and ticker.tick_hook is None
    # And it leaves no timer behind: a second run times out on its own timer alone.
    t0 = time.monotonic()
    assert not spin_until_ticked(executor, ticker, lambda: False, 0.2)
    assert 0.2 <= time.monotonic() - t0 < 2.0


def test_a_signal_stops_the_loop_and_is_recorded_not_raised(node):
    def send() -> None:
        os.kill(os.getpid(), signal.SIGTERM)
    node.create_timer(0.05, send)
    with StopSignals() as stop:
        assert not spin_until(_executor(node), lambda: False, timeout=10.0, stop=stop)
        assert stop.stopped and stop.signum == signal.SIGTERM
        os.kill(os.getpid(), signal.SIGINT)  # a second signal: still no KeyboardInterrupt
        assert stop.signum == signal.SIGTERM  # the first one is kept
        assert node.context.ok()  # the node can still publish while it shuts down


def test_stop_signals_restores_the_previous_handlers():
    def mine(signum, frame):
        raise AssertionError('not called in this test')
    previous = signal.signal(signal.SIGTERM, mine)
    # Python's default_int_handler, or SIG_IGN where this run was started in the
    # background of a non-interactive shell: whichever it is comes back.
    sigint = signal.getsignal(signal.SIGINT)
    try:
        with StopSignals():
            assert signal.getsignal(signal.SIGTERM) is not mine
            assert signal.getsignal(signal.SIGINT) is not sigint
        assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGINT) is sigint
    finally:
        signal.signal(signal.SIGTERM, previous)


@pytest.mark.realtime
def test_a_context_shut_down_ends_the_loop(node):
    executor = _executor(node)
    node.create_timer(0.05, lambda: rclpy.try_shutdown(context=node.context))
    with pytest.raises(ExternalShutdownException):  # while it waited
        spin_until(executor, lambda: False, timeout=10.0)
    t0 = time.monotonic()
    assert not spin_until(executor, lambda: False, timeout=10.0)  # found shut down
    assert time.monotonic() - t0 < 1.0


@pytest.mark.realtime
def test_spin_ends_on_until_and_leaves_the_node_spinnable_again(node):
    ticks: list[int] = []
    node.create_timer(0.001, lambda: ticks.append(1))
    with StopSignals() as stop:
        spin(node, stop, until=lambda: len(ticks) >= 5)
        assert len(ticks) == 5
        spin(node, stop, until=lambda: len(ticks) >= 10)  # the node was removed: re-added
        assert len(ticks) == 10
        node.create_timer(0.01, lambda: os.kill(os.getpid(), signal.SIGINT))
        t0 = time.monotonic()
        spin(node, stop)  # no condition: only the signal ends it
        assert stop.signum == signal.SIGINT and time.monotonic() - t0 < 5.0 + SPIN_STEP


_RUN_NODE = '''
import sys, rclpy
from rclpy.node import Node
from ptss_aftc.params.spec import ParameterError
from ptss_aftc.ros.spinning import run_node
case = sys.argv[1]
seen = []
def make():
    if case == 'bad':
        raise ParameterError('parameter x = 1 rejected')
    return Node('run_node_test')
def run(node, stop):
    seen.append(('run', node.get_name(), stop.stopped))
    if case == 'raises':
        raise RuntimeError('boom')
def before(node):
    seen.append(('before_destroy', rclpy.ok()))
try:
    code = run_node('prog', make, run, [], before_destroy=before)
except RuntimeError as exc:
    code = f'raised {exc}'
print(code, seen, rclpy.ok())
'''


@pytest.mark.parametrize('case, out', [
    ('ok', "0 [('run', 'run_node_test', False), ('before_destroy', True)] False"),
    ('raises', "raised boom [('run', 'run_node_test', False), ('before_destroy', True)] False"),
    ('bad', '1 [] False'),
])
def test_run_node_builds_runs_and_always_shuts_down(case, out):
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, '-c', _RUN_NODE, case], capture_output=True,
                          text=True, timeout=60)
    assert proc.stdout.strip() == out, proc.stderr
    if case == 'bad':
        assert proc.stderr.strip() == 'prog: bad parameter: parameter x = 1 rejected'
