"""ptss_aftc.ros.realtime: real-time settings of a node process, applied and refused, in
child processes (a SCHED_FIFO or locked pytest would change every test after it), and
the nodes' fallback reported on /diagnostics."""
from __future__ import annotations

import gc
import os
import shutil
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
import pytest

from node_procs import ROOT, clean_env, stop
from ptss_aftc.params.spec import ParameterError
from ptss_aftc.ros.realtime import GcControl, parse_cpus

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('text, cpus', [('', ()), ('1', (1,)), ('0,1', (0, 1)),
                                        ('2-4', (2, 3, 4)), (' 3, 0-1 ', (0, 1, 3))])
def test_cpus_parse_lists_and_ranges(text, cpus):
    assert parse_cpus(text) == cpus


@pytest.mark.parametrize('text', ['a', '1-', '3-1', '-1', '1.5', '0;1'])
def test_bad_cpus_are_refused_naming_the_parameter(text):
    with pytest.raises(ParameterError, match='realtime.cpus'):
        parse_cpus(text)


UNPRIVILEGED = ['setpriv', '--bounding-set=-sys_nice,-ipc_lock', '--inh-caps=-sys_nice,-ipc_lock']


def _child(code: str, unprivileged: bool = False) -> str:
    """Run ``code`` (with ptss_aftc.ros.realtime imported) in a child python; its stdout.
    ``unprivileged``: without CAP_SYS_NICE and CAP_IPC_LOCK (as a lab user without the
    rtprio and memlock limits of the PREEMPT_RT set-up)."""
    pre = UNPRIVILEGED if unprivileged else []
    out = subprocess.run([*pre, sys.executable, '-c', 'from ptss_aftc.ros.realtime import *\n' + code],
                         env=clean_env('0'), cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.skipif(os.geteuid() != 0, reason='needs the permission to set SCHED_FIFO')
def test_priority_affinity_and_memory_lock_apply_to_every_thread():
    out = _child(
        'import os, threading, time\n'
        'threading.Thread(target=time.sleep, args=(2,), daemon=True).start()\n'
        'print(apply(RealtimeSettings(priority=10, cpus=(0,), lock_memory=True)))\n'
        'tids = [int(t) for t in os.listdir("/proc/self/task")]\n'
        'print(len(tids), {os.sched_getscheduler(t) for t in tids} == {os.SCHED_FIFO},'
        ' {tuple(os.sched_getaffinity(t)) for t in tids} == {(0,)},'
        ' "VmLck" in open("/proc/self/status").read())\n'
        'print([l for l in open("/proc/self/status") if l.startswith("VmLck")][0].split()[1])')
    refused, checks, locked_kb = out.splitlines()
    assert refused == '[]'
    n, *ok = checks.split()
    assert int(n) >= 2 and ok == ['True', 'True', 'True']
    assert int(locked_kb) > 1000


@pytest.mark.skipif(shutil.which('setpriv') is None, reason='setpriv drops the capabilities')
def test_refused_settings_fall_back_with_one_sentence_each():
    out = _child('for r in apply(RealtimeSettings(priority=50, lock_memory=True)): print(r)\n'
                 'import os; print(os.sched_getscheduler(0) == os.SCHED_OTHER)\n'
                 'import numpy, rclpy  # the process runs on, unlocked', unprivileged=True)
    lines = out.splitlines()
    assert lines[0].startswith('realtime.priority 50: SCHED_FIFO not permitted')
    assert lines[1].startswith('realtime.lock_memory: mlockall failed')
    assert lines[2] == 'True'
    assert 'affinity not set' in _child('print(apply(RealtimeSettings(cpus=(1023,)))[0])')


def test_manual_gc_freezes_the_start_up_heap_stops_automatic_collection_and_restores_it():
    assert gc.isenabled()
    a, b = GcControl('manual'), GcControl('manual')
    try:
        a.start()
        b.start()
        assert not gc.isenabled() and gc.get_freeze_count() > 1000
        a.collect()
        a.stop()
        assert not gc.isenabled()  # b still runs
        b.stop()
        assert gc.isenabled() and gc.get_freeze_count() == 0
        GcControl('auto').start()
        assert gc.isenabled()
    finally:
        gc.enable()
        gc.unfreeze()


FIRST_STATUS_WAIT = 150.0
"""s to wait for a node's first /diagnostics status. A node publishes it within a second
of its start once its law is compiled; on a fresh clone the first process compiles
(numba, no cache yet), which on a loaded 2-core machine took over 30 s. The wait ends at
the first status, so a long one costs nothing when the node is quick."""


def _diagnostics_of(args: list[str], module: str, name: str, seconds: float):
    """Start a node process; the /diagnostics statuses of node ``name`` that carry its
    ``realtime`` key (its loop's status, not its scenario player's) it publishes within
    ``seconds``, and its process id."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from diagnostic_msgs.msg import DiagnosticArray

    from ptss_aftc.ros.qos import PUBLISHER_QOS

    proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args],
                            env=clean_env(), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    executor = EventsExecutor(context=ctx)
    statuses = []
    node = Node('rt_probe', context=ctx)
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: statuses.extend(
                                 s for s in m.status if s.name.startswith(name)
                                 and any(kv.key == 'realtime' for kv in s.values)),
                             PUBLISHER_QOS)
    executor.add_node(node)
    deadline = time.monotonic() + seconds
    tids = []
    try:
        while time.monotonic() < deadline and not statuses:
            executor.spin_once(timeout_sec=0.05)
        if proc.poll() is None:
            tids = [int(t) for t in os.listdir(f'/proc/{proc.pid}/task')]
            policies = {os.sched_getscheduler(t) for t in tids}
            affinities = {tuple(os.sched_getaffinity(t)) for t in tids}
        else:
            policies = affinities = set()
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
        stop([proc])
    return statuses, policies, affinities, proc.stdout.read()


@pytest.mark.skipif(os.geteuid() != 0, reason='needs the permission to set SCHED_FIFO')
@pytest.mark.parametrize('module, name', [('ptss_aftc.ros.controller_node', 'aftc_controller'),
                                          ('ptss_sim.ros.simulator_node', 'els_simulator')])
def test_both_nodes_run_every_thread_sched_fifo_on_the_given_cpu(module, name):
    statuses, policies, affinities, out = _diagnostics_of(
        ['-p', 'realtime.priority:=10', '-p', 'realtime.cpus:=0',
         '-p', 'realtime.lock_memory:=true'], module, name, FIRST_STATUS_WAIT)
    assert statuses, out
    assert {kv.key: kv.value for kv in statuses[0].values}['realtime'] == 'applied'
    assert policies == {os.SCHED_FIFO} and affinities == {(0,)}


@pytest.mark.parametrize('module, name', [('ptss_aftc.ros.controller_node', 'aftc_controller'),
                                          ('ptss_sim.ros.simulator_node', 'els_simulator')])
def test_a_refused_setting_is_a_warn_on_diagnostics_and_one_log_line(module, name):
    statuses, _, _, out = _diagnostics_of(['-p', 'realtime.cpus:=1000'], module, name,
                                        FIRST_STATUS_WAIT)
    assert statuses, out
    st = statuses[0]
    assert st.level == DiagnosticStatus.WARN and 'realtime.cpus 1000: affinity not set' in st.message
    assert 'affinity not set' in {kv.key: kv.value for kv in st.values}['realtime']
    assert out.count('real-time settings not applied') == 1, out
