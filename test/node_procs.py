"""Starting and stopping node processes in tests, as their entry points run them.

The environment and the stop are bench.nodes' (what the benchmarks use), with what a
test needs on top: a child is on the test's own ROS domain, and on the package's DDS
default whatever transport the shell running pytest chose.
"""
from __future__ import annotations

import os
import signal
import subprocess

from bench import nodes

ROOT = nodes.ROOT


def clean_env(domain: str | None = None) -> dict[str, str]:
    """:func:`bench.nodes.clean_env` on the test's ROS domain (or ``domain``), without
    PTSS_DDS_DEFAULTS: a test that wants Fast DDS's transport sets it itself."""
    env = nodes.clean_env(domain or os.environ['ROS_DOMAIN_ID'])
    env.pop('PTSS_DDS_DEFAULTS', None)
    return env


def stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM every process, then SIGKILL what is still up after 5 s."""
    nodes.stop_children(procs, timeout=5.0, sig=signal.SIGTERM)
