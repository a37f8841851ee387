"""The one spin loop of the package: an executor's ``spin_once`` until a condition, a
timeout, a stop signal or the end of its context.

``EventsExecutor.spin()`` does not work in the rclpy 7.1.6 wheels (its timers never
fire); ``spin_once`` does, and the EventsExecutor is the only executor here that
holds a 2 kHz loop. Every process of the package (the controller and simulator
nodes, the loading test, the benchmark's nodes) handles SIGINT and SIGTERM the same
way: ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)`` and a
:class:`StopSignals` that only records the signal, so the context stays valid after
it and a node can still publish (0 V, the end of a test) while it shuts down.
"""
from __future__ import annotations

from argparse import ArgumentParser
from collections.abc import Callable
import signal
import sys
import time
from typing import Any, TypeVar

import rclpy
import rclpy.logging
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from ptss_aftc.params.spec import ParameterError
from ptss_aftc.ros import dds

N = TypeVar('N', bound=Node)

SPIN_STEP = 0.02
"""Longest wait (s) of one ``spin_once``: how often the loop's checks run when idle."""


class StopSignals:
    """Within ``with``: SIGINT and SIGTERM set :attr:`signum` (the first one received
    is kept) instead of raising or shutting rclpy down; the previous handlers come
    back on exit."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    @property
    def stopped(self) -> bool:
        """Whether a stop signal arrived."""
        return self.signum is not None

    def __enter__(self) -> StopSignals:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is None:
            self.signum = signum


def spin_until(executor: Executor | EventsExecutor, done: Callable[[], bool], *,
               timeout: float | None = None, stop: StopSignals | None = None) -> bool:
    """Spin ``executor`` until ``done()`` (True), or (False) ``timeout`` s of wall time,
    a signal caught by ``stop``, or the executor's context found shut down. ``done`` is
    checked after every callback, and at least every :data:`SPIN_STEP` s.

    Raises:
        rclpy.executors.ExternalShutdownException: the context was shut down while the
            executor waited (from a callback or another thread).
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    context = executor.context
    while not done():
        if ((stop is not None and stop.stopped) or not context.ok()
                or (deadline is not None and time.monotonic() > deadline)):
            return False
        executor.spin_once(timeout_sec=SPIN_STEP)
    return True


def spin_until_ticked(executor: EventsExecutor, node: Any, done: Callable[[], bool],
                      timeout: float) -> bool:
    """As :func:`spin_until` without a stop, with ``done`` checked only after the ticks of
    ``node`` (a node with a ``tick_hook`` attribute: the controller, the scenario
    driver), inside one ``spin_until_future_complete``: the executor stops right after
    the tick that makes ``done()`` true, as spin_until would, without returning to
    Python after every other callback, which slows a lockstep graph, where every
    callback is short.

    Raises:
        rclpy.executors.ExternalShutdownException: as :func:`spin_until`.
    """
    if done():
        return True
    future = Future()

    def check() -> None:
        if not future.done() and done():
            future.set_result(True)

    def expire() -> None:
        if not future.done():
            future.set_result(False)
    node.tick_hook = check
    # The executor's own timeout is seen only when it is idle, which a lockstep graph
    # never is: a timer on the steady clock is an event in its queue like the others.
    timer = node.create_timer(timeout, expire, clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        executor.spin_until_future_complete(future, timeout_sec=timeout + 1.0)
    finally:
        node.tick_hook = None
        node.destroy_timer(timer)
    return future.done() and future.result()


def spin(node: Node, stop: StopSignals, until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` on its own EventsExecutor until a signal caught by ``stop``, its
    context is found shut down, or ``until()`` is true.

    Raises:
        rclpy.executors.ExternalShutdownException: as :func:`spin_until`.
    """
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        spin_until(executor, until or (lambda: False), stop=stop)
    finally:
        executor.remove_node(node)


def parse_own_args(parser: ArgumentParser, args: list[str] | None) -> int | None:
    """``args`` (default: ``sys.argv[1:]``) without its ROS arguments, parsed by
    ``parser``: None when they are fine; else the exit status, after ``parser`` has
    printed the help (0) or a usage error (2, malformed ROS arguments too)."""
    try:
        try:
            own = remove_ros_args(list(sys.argv[1:] if args is None else args))
        except RuntimeError as exc:  # RCLInvalidROSArgsError, as rclpy.init would raise
            parser.exit(2, f'{parser.prog}: error: bad ROS arguments: {exc}\n')
        parser.parse_args(own)
    except SystemExit as exc:
        return int(exc.code or 0)
    return None


def run_node(prog: str, make_node: Callable[[], N], run: Callable[[N, StopSignals], None],
             args: list[str] | None = None,
             before_destroy: Callable[[N], None] | None = None,
             parser: ArgumentParser | None = None) -> int:
    """The ``main`` of a node executable: ``args`` (default: ``sys.argv[1:]``) without
    the ROS arguments (those after ``--ros-args``) parsed by ``parser`` first, so that
    ``--help`` (exit status 0) and a usage error (2) start nothing; then ``rclpy.init``
    without rclpy's signal handlers, the node built by ``make_node`` (exit status 1 and
    one line on stderr, ``<prog>: bad parameter: …``, if a start-up parameter is
    refused), ``run(node, stop)`` within :class:`StopSignals`, then
    ``before_destroy(node)``, the node destroyed and the context shut down, whatever
    ``run`` raised. Exit status 0.

    With ``args`` None (the process's own command line: an entry point, before any
    participant of its own) the package's DDS transport default is applied before
    ``rclpy.init`` (:mod:`ptss_aftc.ros.dds`) and logged once; a caller that passes
    ``args`` may already have participants, and keeps its environment."""
    if parser is not None and (code := parse_own_args(parser, args)) is not None:
        return code
    choice = dds.apply() if args is None else None
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    if choice is not None:
        rclpy.logging.get_logger(prog).info(choice.line())
    with StopSignals() as stop:
        try:
            node = make_node()
        except (ParameterException, ParameterError) as exc:
            print(f'{prog}: bad parameter: {exc}', file=sys.stderr)
            rclpy.try_shutdown()
            return 1
        try:
            run(node, stop)
        finally:
            if before_destroy is not None:
                before_destroy(node)
            node.destroy_node()
            rclpy.try_shutdown()
    return 0
