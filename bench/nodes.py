"""The nodes as child processes: their command lines, environment, start, watch, stop, reset.

What the real-time benchmarks (bench.realtime, bench.real_loop, bench.soak, the
investigations) and the tests that start node processes (test/node_procs.py) share.
A child runs the venv's python with :func:`clean_env`, so that the ROS wheels'
start-up re-exec sets LD_LIBRARY_PATH itself (an inherited
``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` without LD_LIBRARY_PATH breaks rclpy's import).
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
CONTROLLER_YAML = ROOT / 'config' / 'aftc_controller.yaml'
SIMULATOR_YAML = ROOT / 'config' / 'els_simulator.yaml'
RT_ARGS: tuple[str, ...] = ('-p', 'realtime.priority:=50', '-p', 'realtime.lock_memory:=true')
"""The real-time settings of a node (SCHED_FIFO 50, memory locked; where not permitted
the node says so and runs on)."""
PROFILES = {'rt': CONTROLLER_YAML, 'no_rt': CONTROLLER_YAML.with_name('aftc_controller_no_rt.yaml')}
"""--profile: the shipped controller parameter files."""

TRANSPORTS = ('default', 'shm')
"""--transport: the package's DDS default (ptss_aftc.ros.dds: UDP on the loopback) or
Fast DDS's shared memory + UDP, which rmw_fastrtps sets for LOCALHOST discovery
(PTSS_DDS_DEFAULTS=0, passed to every child)."""


SCHEDULING = ('fifo', 'default')
"""``--scheduling``: ``fifo``, both nodes with :data:`RT_ARGS` (SCHED_FIFO 50, memory
locked: what a standard kernel gives a process allowed real-time priority, without a
real-time kernel); ``default``, both on the default scheduler, as an unprivileged user
runs them."""


def scheduling_text(scheduling: str) -> str:
    """How :func:`rt_nodes` runs the nodes under ``scheduling``, for a report:
    ``with `realtime.priority:=50 ...``` or ``on the default scheduler``."""
    return (f'with `{" ".join(RT_ARGS[1::2])}`' if scheduling == 'fifo'
            else 'on the default scheduler')


def rt_nodes(profile: str, scheduling: str = 'fifo') -> list[list[str]]:
    """The command lines of the controller (``profile``'s parameter file) and the
    simulator as their entry points, both with the real-time settings :data:`RT_ARGS`
    when ``scheduling`` is ``fifo``, with neither when it is ``default``. The profile
    chooses the controller's parameters only (``no_rt``: the latency-tolerant preset and
    the ``sensor_timeout`` of a machine without a real-time kernel). The controller plays
    xd (``reference.mode`` scenario), so the loading tests are played by the nodes and
    publish no set-point themselves."""
    rt = RT_ARGS if scheduling == 'fifo' else ()
    return [[sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args',
             '--params-file', str(PROFILES[profile]), '-p', 'reference.mode:=scenario', *rt],
            [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args',
             '--params-file', str(SIMULATOR_YAML), *rt]]


def use_transport(name: str) -> str:
    """Select ``name`` (:data:`TRANSPORTS`) for this process and, through
    :func:`clean_env`, its children; apply it to this process before its first
    participant (:func:`ptss_aftc.ros.dds.apply`). The choice's log line."""
    from ptss_aftc.ros import dds

    if name not in TRANSPORTS:
        raise ValueError(f'unknown transport {name!r}; known: {", ".join(TRANSPORTS)}')
    if name == 'shm':
        os.environ[dds.OPT_OUT] = '0'
    else:
        os.environ.pop(dds.OPT_OUT, None)
    return dds.apply().line()


def clean_env(domain: str | None = None) -> dict[str, str]:
    """The environment for a child node: PATH, HOME, LANG, TMPDIR and no inherited
    ROS-wheel bootstrap variables; ``domain`` or this process's ROS_DOMAIN_ID (0 when
    unset); localhost-only discovery; PTSS_DDS_DEFAULTS, the transport choice of
    :func:`use_transport` (the nodes apply it themselves)."""
    keep = ('PATH', 'HOME', 'LANG', 'TMPDIR', 'PTSS_DDS_DEFAULTS')
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env.update(ROS_DOMAIN_ID=domain or os.environ.get('ROS_DOMAIN_ID', '0'),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=str(ROOT),
               PYTHONUNBUFFERED='1')
    return env


def start_children(cmds: list[list[str]], first_env: dict[str, str] | None = None,
                   env: dict[str, str] | None = None) -> tuple[list[subprocess.Popen], list]:
    """Start each command line as a child in :func:`clean_env` with ``env`` added (the
    first one with ``first_env`` too), at the repository root, its output into a
    temporary file; the processes and the files."""
    logs = [tempfile.TemporaryFile('w+') for _ in cmds]
    envs = [{**clean_env(), **(env or {})} for _ in cmds]
    envs[0].update(first_env or {})
    procs = [subprocess.Popen(c, env=e, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                              text=True) for c, log, e in zip(cmds, logs, envs)]
    return procs, logs


def check_children(procs: list[subprocess.Popen], logs: list) -> None:
    """Raises:
        RuntimeError: a child has exited (with the end of its output).
    """
    for p, log in zip(procs, logs):
        if p.poll() is not None:
            log.seek(0)
            raise RuntimeError(f'{" ".join(p.args[1:4])} exited with {p.returncode}: '
                               f'{log.read()[-2000:]}')


def stop_children(procs: list[subprocess.Popen], timeout: float = 10.0,
                  sig: int = signal.SIGINT) -> None:
    """``sig`` to every child still running, then wait ``timeout`` s for each before
    killing it."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def stop_and_read_first_log(procs: list[subprocess.Popen], logs: list) -> str:
    """Stop ``procs`` (start_children's), close their logs, return the first one's text
    (the controller's, where it was started first)."""
    stop_children(procs)
    logs[0].seek(0)
    text = logs[0].read()
    for log in logs:
        log.close()
    return text


def reset_controller(node, attempts: int = 10, timeout: float = 5.0,
                     wait: float | None = None) -> bool:
    """Call the controller's ~/reset from ``node`` until it succeeds (it refuses while a
    sample is late): up to ``attempts`` calls 0.2 s apart, each reply awaited ``timeout``
    s on a private executor, the service ``wait`` s (default ``timeout``); whether a
    reset went through."""
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, '/aftc_controller/reset')
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        if not client.wait_for_service(timeout_sec=timeout if wait is None else wait):
            return False
        for _ in range(attempts):
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=timeout)
            if future.done() and future.result().success:
                return True
            time.sleep(0.2)
        return False
    finally:
        executor.remove_node(node)
        node.destroy_client(client)
