"""Asking a console script for help has no side effect.

Every console script of setup.py (read from it, so a new one is covered) runs as a
child process, as its generated script does (``sys.exit(main())``), with ``--help``;
an observer node on the same ROS domain watches the graph for the whole run. The
script must print its usage and exit 0, no other node may appear, nobody may publish
els/motor_voltage and no file may be written. The two node executables also take
``-h``, refuse an unknown argument (exit 2, one line, nothing started) and still pass
``--ros-args`` to the node: the last test is the observer's positive control.
"""
from __future__ import annotations

import ast
import os
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from node_procs import ROOT, clean_env, stop
from ros_domains import next_domain
from ptss_aftc.interface import MOTOR_VOLTAGE
from ptss_aftc.params.controller_params import controller_table
from ptss_aftc.ros.spinning import spin_until
from ptss_sim.parameters import SIMULATOR_PARAMS

RUN_TIMEOUT = 180.0  # s of wall time for one script's --help: imports on a loaded machine
PROBE = 2.0  # s a domain must show no other node to be taken
QUIET_WAIT = 30.0  # s of wall time for the graph to be empty before a run
OBSERVER = 'console_help_observer'


def console_scripts() -> dict[str, str]:
    """name → 'module:function', from setup.py's entry_points."""
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            entries = ast.literal_eval(node.value)['console_scripts']
            return dict(tuple(p.strip() for p in e.split('=', 1)) for e in entries)
    raise AssertionError('no entry_points in setup.py')


SCRIPTS = console_scripts()


class Observer:
    """A node on the test's domain; :meth:`watch` polls the ROS graph while a process runs."""

    def __init__(self, domain: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node(OBSERVER, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def others(self) -> set[str]:
        """Every node of the graph but the observer, as /namespace/name."""
        return {f'{ns.rstrip("/")}/{n}' for n, ns in self.node.get_node_names_and_namespaces()
                if n != OBSERVER}

    def watch(self, proc: subprocess.Popen, timeout: float) -> tuple[set[str], int]:
        """Until ``proc`` exits, or starts something, or ``timeout`` s pass (then it is
        stopped): every other node seen and the most publishers seen on
        els/motor_voltage, in any namespace."""
        seen: set[str] = set()
        publishers = 0
        deadline = time.monotonic() + timeout
        while (proc.poll() is None and time.monotonic() < deadline
               and not seen and not publishers):
            seen |= self.others()
            publishers = max(publishers, self._voltage_publishers())
            self.executor.spin_once(timeout_sec=0.01)
        if proc.poll() is None:
            stop([proc])
        # A participant that lived shortly may be announced late: look a little longer.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            seen |= self.others()
            publishers = max(publishers, self._voltage_publishers())
            self.executor.spin_once(timeout_sec=0.01)
        return seen, publishers

    def _voltage_publishers(self) -> int:
        names = {name for name, _ in self.node.get_topic_names_and_types()
                 if name.endswith('/' + MOTOR_VOLTAGE)}
        return sum(self.node.count_publishers(n) for n in names | {'/' + MOTOR_VOLTAGE})

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def observer(ros_domain):
    """The observer, on a domain where it saw no other node for PROBE s (another test
    session on the machine may share the module's domain; the children get the same)."""
    domain = ros_domain
    for _ in range(10):
        obs = Observer(domain)
        if not spin_until(obs.executor, obs.others, timeout=PROBE):
            break
        obs.close()
        domain = next_domain()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv('ROS_DOMAIN_ID', str(domain))
        yield obs
    obs.close()


def _start(name: str, *args: str, cwd) -> subprocess.Popen:
    module, function = SCRIPTS[name].split(':')
    code = f'import sys; from {module} import {function}; sys.exit({function}())'
    return subprocess.Popen([sys.executable, '-c', code, *args], env=clean_env(), cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _run_watched(observer: Observer, name: str, *args: str, cwd):
    """Run script ``name`` with ``args`` under the observer: (exit status, stdout,
    stderr, nodes seen, most els/motor_voltage publishers seen)."""
    # A node stopped by an earlier test may take a moment to leave the graph.
    quiet = spin_until(observer.executor, lambda: not observer.others(), timeout=QUIET_WAIT)
    assert quiet, f'the domain is not quiet before the run: {sorted(observer.others())}'
    proc = _start(name, *args, cwd=cwd)
    seen, publishers = observer.watch(proc, RUN_TIMEOUT)
    out, err = proc.communicate()
    return proc.returncode, out, err, seen, publishers


def test_every_console_script_of_setup_py_is_found():
    # The list is read, not written out: these are the ones the task was written for.
    assert {'aftc_controller', 'els_simulator', 'bag_report', 'paper_batch', 'loading_test',
            'ptss_demo', 'identify_actuator', 'bandwidth_test', 'lab_acceptance',
            'aftc_margins', 'robustness_study'} <= set(SCRIPTS)


@pytest.mark.parametrize('name', sorted(SCRIPTS))
def test_help_prints_the_usage_and_starts_nothing(observer, name, tmp_path):
    code, out, err, seen, publishers = _run_watched(observer, name, '--help', cwd=tmp_path)
    assert code == 0, err
    assert out.startswith(f'usage: {name} ') and not err
    assert not seen, f'{name} --help put nodes on the graph: {sorted(seen)}'
    assert publishers == 0
    assert not list(tmp_path.iterdir()), f'{name} --help wrote files'


@pytest.mark.parametrize('name, table', [('aftc_controller', controller_table()),
                                         ('els_simulator', SIMULATOR_PARAMS)])
def test_a_node_executables_short_help_lists_its_parameters_and_params_files(
        observer, name, table, tmp_path):
    code, out, _, seen, publishers = _run_watched(observer, name, '-h', cwd=tmp_path)
    assert code == 0 and not seen and publishers == 0
    for needle in ('--ros-args --params-file FILE', '-p NAME:=VALUE', '-r __ns:=/rig1',
                   'share/ptss_aftc/config/', f'{name}.yaml', f'source tree: {ROOT}/config/'):
        assert needle in out
    listed = {line.split(' = ', 1)[0].strip() for line in out.splitlines()
              if line.startswith('  ') and ' = ' in line}
    assert set(table) <= listed


@pytest.mark.parametrize('name, args', [
    ('aftc_controller', ('--colour',)),
    ('aftc_controller', ('-p', 'rate_hz:=500.0')),   # a ROS argument without --ros-args
    ('els_simulator', ('rig1', '--ros-args', '-r', '__ns:=/rig1')),
    ('els_simulator', ('--ros-args', '-p')),           # malformed: rclpy.init would raise
])
def test_a_node_executable_refuses_an_unknown_argument_and_starts_nothing(
        observer, name, args, tmp_path):
    code, out, err, seen, publishers = _run_watched(observer, name, *args, cwd=tmp_path)
    assert code == 2 and not out
    assert err.startswith(f'{name}: error: ') and len(err.splitlines()) == 1, err
    assert not seen and publishers == 0


def test_ros_arguments_after_ros_args_still_reach_the_node(observer, tmp_path):
    # The positive control: the same start-up and observer see the node and its parameters.
    proc = _start('aftc_controller', '--ros-args', '-r', '__ns:=/console_help', '-p',
                  'autostart:=false', '-p', 'voltage_limit:=7.5', cwd=tmp_path)
    try:
        assert spin_until(observer.executor,
                          lambda: '/console_help/aftc_controller' in observer.others(),
                          timeout=RUN_TIMEOUT), proc.poll()
        client = AsyncParameterClient(observer.node, '/console_help/aftc_controller')
        assert client.wait_for_services(timeout_sec=30.0)
        got = client.get_parameters(['autostart', 'voltage_limit'])
        assert spin_until(observer.executor, got.done, timeout=30.0)
        assert [parameter_value_to_python(v) for v in got.result().values] == [False, 7.5]
        assert proc.poll() is None
    finally:
        stop([proc])
