"""Asking a console script for help has no side effect.

Every console script of setup.py (read from it, so a new one is covered) runs as a
child process, as its generated script does (``sys.exit(main())``), with ``--help``;
the two node executables also with ``-h`` and with arguments they must refuse. They
run side by side (their imports are most of the time), each in an empty directory,
while an observer node on the same ROS domain watches the graph: every one must exit
as expected (0 with its usage on stdout, or 2 with one line on stderr), no node but
the observer may ever appear, nobody may publish els/motor_voltage, and no file may be
written. The last test is the observer's positive control: ``--ros-args`` still reach
the node.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path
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

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RUN_TIMEOUT = 400.0  # s of wall time for all the runs side by side (imports) on a loaded machine
START_WAIT = 120.0  # s of wall time for a node process to come up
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
    """A node on the test's domain; :meth:`watch` polls the ROS graph while processes run."""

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

    def watch(self, procs: list[subprocess.Popen], timeout: float) -> tuple[set[str], int]:
        """Until every one of ``procs`` has exited, or one started something, or
        ``timeout`` s pass (then those still running are stopped): every other node seen
        and the most publishers seen on els/motor_voltage, in any namespace."""
        seen: set[str] = set()
        publishers = 0

        def look() -> None:
            nonlocal seen, publishers
            seen |= self.others()
            publishers = max(publishers, self._voltage_publishers())
            self.executor.spin_once(timeout_sec=0.01)
        deadline = time.monotonic() + timeout
        while (any(p.poll() is None for p in procs) and time.monotonic() < deadline
               and not seen and not publishers):
            look()
        stop([p for p in procs if p.poll() is None])
        # A participant that lived shortly may be announced late: look a little longer.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            look()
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


def _start(name: str, *args: str, cwd: Path) -> subprocess.Popen:
    module, function = SCRIPTS[name].split(':')
    code = f'import sys; from {module} import {function}; sys.exit({function}())'
    return subprocess.Popen([sys.executable, '-c', code, *args], env=clean_env(), cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


REFUSED = [
    ('aftc_controller', ('--colour',)),
    ('aftc_controller', ('-p', 'rate_hz:=500.0')),  # a ROS argument without --ros-args
    ('els_simulator', ('rig1', '--ros-args', '-r', '__ns:=/rig1')),
    ('els_simulator', ('--ros-args', '-p')),          # malformed: rclpy.init would raise
]
RUNS = ([(name, ('--help',)) for name in sorted(SCRIPTS)]
        + [(name, ('-h',)) for name in ('aftc_controller', 'els_simulator')] + REFUSED)


@dataclass
class Run:
    code: int | None
    out: str
    err: str
    files: list[Path]


@pytest.fixture(scope='module')
def runs(observer, tmp_path_factory):
    """Every run of RUNS, side by side under the observer: ({(name, args): Run}, the
    nodes seen, the most els/motor_voltage publishers seen)."""
    # A node stopped by an earlier test may take a moment to leave the graph.
    quiet = spin_until(observer.executor, lambda: not observer.others(), timeout=QUIET_WAIT)
    assert quiet, f'the domain is not quiet before the runs: {sorted(observer.others())}'
    dirs = {run: tmp_path_factory.mktemp(run[0]) for run in RUNS}
    procs = {run: _start(run[0], *run[1], cwd=dirs[run]) for run in RUNS}
    seen, publishers = observer.watch(list(procs.values()), RUN_TIMEOUT)
    out = {}
    for run, proc in procs.items():
        stdout, stderr = proc.communicate()
        out[run] = Run(proc.returncode, stdout, stderr, sorted(dirs[run].iterdir()))
    return out, seen, publishers


def test_every_console_script_of_setup_py_is_found():
    # The list is read, not written out: these are the ones the task was written for.
    assert {'aftc_controller', 'els_simulator', 'bag_report', 'paper_batch', 'loading_test',
            'ptss_demo', 'identify_actuator', 'bandwidth_test', 'lab_acceptance',
            'aftc_margins', 'robustness_study'} <= set(SCRIPTS)


def test_no_run_put_a_node_on_the_graph_or_published_a_voltage(runs):
    _, seen, publishers = runs
    assert not seen, f'asking for help put nodes on the graph: {sorted(seen)}'
    assert publishers == 0


@pytest.mark.parametrize('name', sorted(SCRIPTS))
def test_help_prints_the_usage_exits_0_and_writes_nothing(runs, name):
    run = runs[0][(name, ('--help',))]
    assert run.code == 0, run.err or f'exit status {run.code}: stopped once a node appeared'
    assert run.out.startswith(f'usage: {name} ') and not run.err
    assert not run.files, f'{name} --help wrote {run.files}'


@pytest.mark.parametrize('name, table', [('aftc_controller', controller_table()),
                                         ('els_simulator', SIMULATOR_PARAMS)])
def test_a_node_executables_short_help_lists_its_parameters_and_params_files(
        runs, name, table):
    run = runs[0][(name, ('-h',))]
    assert run.code == 0 and run.out == runs[0][(name, ('--help',))].out
    for needle in ('--ros-args --params-file FILE', '-p NAME:=VALUE', '-r __ns:=/rig1',
                   'share/ptss_aftc/config/', f'{name}.yaml', f'source tree: {ROOT}/config/'):
        assert needle in run.out
    listed = {line.split(' = ', 1)[0].strip() for line in run.out.splitlines()
              if line.startswith('  ') and ' = ' in line}
    assert set(table) <= listed


def test_loading_tests_help_says_how_to_set_the_namespace_and_what_it_looks_for(runs):
    out = runs[0][('loading_test', ('--help',))].out
    for needle in ('--ros-args -r __ns:=/rig1', 'NS/aftc_controller', '--controller-node NAME',
                   'NS/els/joint_states', '/clock', 'NS/loading_test'):
        assert needle in out


@pytest.mark.parametrize('name, args', REFUSED)
def test_a_node_executable_refuses_an_unknown_argument_in_one_line_and_exits_2(
        runs, name, args):
    run = runs[0][(name, args)]
    assert run.code == 2 and not run.out and not run.files
    assert run.err.startswith(f'{name}: error: ') and len(run.err.splitlines()) == 1, run.err


def test_ros_arguments_after_ros_args_still_reach_the_node(observer, runs, tmp_path):
    # The positive control, after the runs: the same start-up and observer see the node
    # and its parameters.
    proc = _start('aftc_controller', '--ros-args', '-r', '__ns:=/console_help', '-p',
                  'autostart:=false', '-p', 'voltage_limit:=7.5', cwd=tmp_path)
    try:
        assert spin_until(observer.executor,
                          lambda: '/console_help/aftc_controller' in observer.others(),
                          timeout=START_WAIT), proc.poll()
        client = AsyncParameterClient(observer.node, '/console_help/aftc_controller')
        assert client.wait_for_services(timeout_sec=30.0)
        got = client.get_parameters(['autostart', 'voltage_limit'])
        assert spin_until(observer.executor, got.done, timeout=30.0)
        assert [parameter_value_to_python(v) for v in got.result().values] == [False, 7.5]
        assert proc.poll() is None
    finally:
        stop([proc])
