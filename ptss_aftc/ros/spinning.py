"""Spinning nodes with the EventsExecutor in a ``spin_once`` loop.

``EventsExecutor.spin()`` does not work in the rclpy 7.1.6 wheels (its timers never
fire); ``spin_once`` does, and the EventsExecutor is the only executor here that
holds a 2 kHz loop (docs in /work/shared/notes/ros-environment.md).
"""
from __future__ import annotations

import signal
from typing import Callable

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node


def spin(node: Node, until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` until the context shuts down, Ctrl-C, or ``until()`` is true
    (checked at least every 0.1 s)."""
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        while rclpy.ok(context=node.context) and not (until is not None and until()):
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        executor.remove_node(node)


def stop_on_signals() -> Callable[[], bool]:
    """Install SIGINT and SIGTERM handlers that only record the signal; returns a
    predicate for :func:`spin`'s ``until``. For ``rclpy.init(signal_handler_options=
    SignalHandlerOptions.NO)``: the context stays valid after the signal, so the node
    can still publish (0 V) while it shuts down."""
    received: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: received.append(signum))
    return lambda: bool(received)
