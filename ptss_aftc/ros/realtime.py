"""Real-time settings of a node's process: SCHED_FIFO priority, CPU affinity, memory
lock and garbage-collector handling (the ``realtime.*`` parameters of both nodes).

What ros2_control's controller_manager offers (thread priority, CPU affinity, memory
lock), for a Python node: :func:`apply` sets the policy and affinity of every thread
the process has at that moment (the DDS threads rclpy.init started included; threads
started later inherit them from their creator), and locks memory with mlockall. A
setting the OS refuses is not fatal: the node runs on without it and :func:`apply`
returns one sentence per refusal, which the node logs once and keeps on /diagnostics
as a WARN.

GC: the cyclic collector runs when allocations pass a threshold, that is inside
whichever callback happens to allocate, the tick included (a full collection of a
node's heap takes milliseconds). With ``realtime.gc: manual`` the heap built at
start-up is frozen (``gc.freeze``: never traversed again), automatic collection is
off, and :meth:`GcControl.collect` runs the young generations from a slow timer,
outside the tick, with a full collection every ``FULL_EVERY`` calls, so no cyclic
garbage is kept.

This module imports no rclpy.
"""
from __future__ import annotations

import ctypes
import ctypes.util
from dataclasses import dataclass
import gc
import os

from ptss_aftc.params.spec import parse_cpus

MCL_CURRENT, MCL_FUTURE = 1, 2  # <sys/mman.h> on Linux
GC_MODES = ('manual', 'auto')
FULL_EVERY = 20  # GcControl.collect calls per full collection (10 s at 2 Hz)


@dataclass(frozen=True)
class RealtimeSettings:
    """``priority``: SCHED_FIFO priority 1-99, 0 = leave the policy alone; ``cpus``:
    the CPUs the process may run on, () = unchanged; ``lock_memory``: mlockall;
    ``gc``: 'manual' or 'auto' (Python's default)."""

    priority: int = 0
    cpus: tuple[int, ...] = ()
    lock_memory: bool = False
    gc: str = 'manual'

    @classmethod
    def from_values(cls, values) -> 'RealtimeSettings':
        """From a node's parameter values (``realtime.*``).

        Raises:
            ParameterError: a bad ``realtime.cpus``.
        """
        return cls(int(values['realtime.priority']), parse_cpus(values['realtime.cpus']),
                   bool(values['realtime.lock_memory']), values['realtime.gc'])


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [0]


def apply(settings: RealtimeSettings) -> list[str]:
    """Apply priority, affinity and memory lock to this process; returns what was not
    permitted or failed, one sentence each (empty: all applied)."""
    refused: list[str] = []
    if settings.priority > 0:
        try:
            for tid in _threads():
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(settings.priority))
        except (OSError, AttributeError) as exc:
            refused.append(f'realtime.priority {settings.priority}: SCHED_FIFO not permitted '
                           f'({exc}); running with the default scheduler')
    if settings.cpus:
        try:
            for tid in _threads():
                os.sched_setaffinity(tid, settings.cpus)
        except (OSError, AttributeError) as exc:
            refused.append(f'realtime.cpus {",".join(map(str, settings.cpus))}: affinity not '
                           f'set ({exc}); running on all CPUs')
    if settings.lock_memory:
        try:
            libc = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                err = ctypes.get_errno()
                raise OSError(err, os.strerror(err))
        except (OSError, AttributeError) as exc:
            refused.append(f'realtime.lock_memory: mlockall failed ({exc}; RLIMIT_MEMLOCK or '
                           f'CAP_IPC_LOCK); memory may be paged out')
    return refused


class GcControl:
    """The garbage collector for ``realtime.gc: manual``: :meth:`start` after start-up,
    :meth:`collect` from a slow timer, :meth:`stop` when the node goes. Automatic
    collection stays off while any node of the process has started it."""

    _users = 0

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self._started = False
        self._calls = 0

    def start(self) -> None:
        """Freeze the start-up heap and switch automatic collection off ('manual')."""
        if self.mode != 'manual' or self._started:
            return
        gc.collect()
        gc.freeze()
        gc.disable()
        GcControl._users += 1
        self._started = True

    def collect(self) -> None:
        """The young generations; every FULL_EVERY-th call a full collection."""
        if not self._started:
            return
        self._calls += 1
        gc.collect(2 if self._calls % FULL_EVERY == 0 else 1)

    def stop(self) -> None:
        """Automatic collection back on, and the frozen heap collectable again, once no
        node of the process needs it off (a process that makes nodes one after another,
        a test run, would otherwise keep every frozen object, DDS participants included,
        that became garbage later)."""
        if not self._started:
            return
        self._started = False
        GcControl._users -= 1
        if GcControl._users == 0:
            gc.unfreeze()
            gc.enable()
