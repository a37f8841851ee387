"""The private rclpy internals the nodes need, in one place, each with why; checked
against rclpy 7.1.5 (Jazzy).

rclpy 7.1.x has no public API for these four needs; everything else the nodes use
is public. On an rclpy upgrade, this module is the one to check (test_rclpy_shim.py
exercises each function on a real node):

* :data:`RCLError`, raised by ``rclpy_implementation`` (``rclpy.impl.
  implementation_singleton``) for an invalid lifecycle transition: an invalid
  transition requested through ``~/change_state`` raises it inside the executor,
  which then stops; :func:`refuse_invalid_transitions` answers it with
  ``success = false`` instead.
* :func:`lifecycle_state`: ``LifecycleNode._state_machine.current_state`` is the only
  way to read the node's state in-process (the public way is the ``~/get_state``
  service, which a node cannot call on itself from its own callbacks).
* :func:`parameter_overrides`: ``Node._parameter_overrides``, the ``--ros-args`` and
  params-file values not yet declared. ``declare_parameter`` refuses an INTEGER
  override for a DOUBLE parameter (``-p k1:=1``) before any callback can convert
  it, so the override is converted in this dict before the declaration.
* :func:`clock_reader`: ``Clock.handle``, the C++ clock, read directly. The public
  ``clock.now().nanoseconds`` builds a ``Time`` object per read, which costs more than
  the read itself; the lockstep graph reads a clock about seven times a step.
"""
from __future__ import annotations

from typing import Callable

from lifecycle_msgs.srv import ChangeState
from rclpy.clock import Clock
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter

RCLError: type[Exception] = rclpy_implementation.RCLError


def lifecycle_state(node: LifecycleNode) -> str:
    """The node's lifecycle state label: 'unconfigured', 'inactive', 'active',
    'finalized' or a transition state ('configuring', ...)."""
    return node._state_machine.current_state[1]  # noqa: SLF001 - no public accessor


def refuse_invalid_transitions(node: LifecycleNode,
                               on_refused: Callable[[ChangeState.Request, Exception], None]
                               ) -> None:
    """Make ``~/change_state`` answer ``success = false`` to a transition invalid in the
    current state instead of raising RCLError in the executor; ``on_refused`` is told
    the request and the error (to log it)."""
    service = node._service_change_state  # noqa: SLF001 - the service rclpy made
    callback = service.callback

    def change_state(request: ChangeState.Request,
                     response: ChangeState.Response) -> ChangeState.Response:
        try:
            return callback(request, response)
        except RCLError as exc:
            on_refused(request, exc)
            response.success = False
            return response

    service.callback = change_state


def parameter_overrides(node: Node) -> dict[str, Parameter]:
    """The node's startup parameter overrides by name (the dict itself: a value
    replaced here is the one ``declare_parameter`` takes)."""
    return node._parameter_overrides  # noqa: SLF001 - no public access


def clock_reader(clock: Clock) -> Callable[[], int]:
    """A function returning ``clock``'s time in ns, as ``clock.now().nanoseconds`` (the
    same clock, simulated time included) without a ``Time`` object per call."""
    handle = clock.handle  # noqa: SLF001 - the rclpy::Clock the public now() reads

    def now_ns() -> int:
        with handle:
            return handle.get_now().nanoseconds
    return now_ns
