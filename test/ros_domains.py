"""ROS domain IDs for tests: one per test, from the ranges that are safe on Linux.

Domains 0-101 and 215-232 keep the DDS ports below the ephemeral port range
(rclpy's domain-ID guidance); a domain per test keeps a test's nodes, and any
process it started, from hearing another test's.
"""
from __future__ import annotations

import itertools
import os

SAFE = tuple(range(1, 102)) + tuple(range(215, 233))
_counter = itertools.count(os.getpid() % len(SAFE))


def next_domain() -> int:
    """A domain ID no test in this session has used for the last len(SAFE) tests."""
    return SAFE[next(_counter) % len(SAFE)]
