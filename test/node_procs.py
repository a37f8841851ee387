"""Starting and stopping node processes in tests, as their entry points run them.

The venv's python with a clean environment (see shared notes: an inherited
_ROS_WHEELS_BOOTSTRAP_COMPLETE without LD_LIBRARY_PATH breaks rclpy's import).
"""
from __future__ import annotations

import os
from pathlib import Path
import subprocess

ROOT = Path(__file__).resolve().parent.parent


def clean_env(domain: str | None = None) -> dict[str, str]:
    """PATH, HOME, LANG, TMPDIR, the test's ROS domain (or ``domain``), localhost only."""
    keep = ('PATH', 'HOME', 'LANG', 'TMPDIR')
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env.update(ROS_DOMAIN_ID=domain or os.environ['ROS_DOMAIN_ID'],
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=str(ROOT),
               PYTHONUNBUFFERED='1')
    return env


def stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM every process, then SIGKILL what is still up after 5 s."""
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
