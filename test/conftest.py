"""Test lanes (markers), the ROS-participant check, ROS domains and the per-test timeout.

Lanes: every test that starts DDS participants is marked ``ros``, every test that judges
wall time is marked ``realtime``, every test over about 5 s is marked ``slow``
(``MARKERS`` below is the one list; setup.cfg's ``--strict-markers`` refuses any other
name). ``make test-fast`` runs what is none of these.

The ``ros`` marker is checked, not trusted: a test not marked ``ros`` that initializes an
rclpy context or starts a child process that may start nodes fails at teardown, naming
what it started. ``pytest --lanes-report`` also lists unmarked tests that took over
``SLOW_S`` (a report only: durations depend on the machine's load).

Every test module runs on its own ROS domain with localhost-only discovery, set by a
module-scoped autouse fixture so that module-scoped fixtures that start nodes or
processes already see it; a module that runs its whole graph in this process sets
``ROS_AUTOMATIC_DISCOVERY_RANGE = 'OFF'`` at module level and the fixture applies it.
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading

import pytest

from ros_domains import next_domain

MARKERS = {
    'ros': 'starts DDS participants: an rclpy context in the test process, or a child '
           'process that may start nodes (checked: see conftest.py)',
    'realtime': 'judges wall time or real-time behaviour (make test-realtime)',
    'slow': 'takes more than about 5 s on a quiet 2-core machine',
}
SLOW_S = 5.0  # s, the ``slow`` marker's threshold
# s after pytest-timeout's limit: the test is stuck where SIGALRM cannot reach it (a wait
# in C with no timeout); its child processes are killed and the run ends.
TIMEOUT_BACKSTOP_S = 60.0

# python -c code that may start nodes: it imports rclpy or a module under a ros package.
_ROS_CODE = re.compile(r'\b(import|from)\s+rclpy\b|\bptss_(aftc|sim)\.ros\b')

_RUN = {'item': None}
_ROS_USE: dict[str, list[str]] = {}
_CHILDREN: list[subprocess.Popen] = []
_DURATIONS: dict[str, float] = {}


def pytest_addoption(parser):
    parser.addoption('--lanes-report', action='store_true',
                     help=f'list tests not marked slow that took over {SLOW_S:g} s')


def pytest_configure(config):
    for name, doc in MARKERS.items():
        config.addinivalue_line('markers', f'{name}: {doc}')
    _install_ros_check()


# The ros check -------------------------------------------------------------------------

def _python_child_may_start_nodes(args: list[str]) -> bool:
    """``python -c CODE`` may start nodes if CODE imports rclpy or a ROS module (else it is
    an import check); ``python -m MODULE`` if MODULE is one of this repository's (not ruff,
    pip); ``python SCRIPT`` if the script imports rclpy or a ROS module."""
    rest = args[1:]
    for flag in ('-c', '-m'):
        if flag in rest:
            i = rest.index(flag) + 1
            value = rest[i] if i < len(rest) else ''
            if flag == '-c':
                return bool(_ROS_CODE.search(value))
            return value.split('.')[0] in ('ptss_aftc', 'ptss_sim', 'bench')
    script = next((a for a in rest if not a.startswith('-')), None)
    try:
        text = Path(script).read_text(errors='replace') if script else ''
    except OSError:
        return True
    return bool(_ROS_CODE.search(text))


def _child_may_start_nodes(args) -> bool:
    argv = [str(a) for a in ([args] if isinstance(args, (str, bytes, os.PathLike)) else args)]
    if not argv:
        return False
    exe = os.path.basename(argv[0])
    if exe.startswith('python') or argv[0] == sys.executable:
        return _python_child_may_start_nodes(argv)
    # A shell, colcon or an entry point that names the workspace or the package (fc-list,
    # git and the like do not).
    return any(word in ' '.join(argv) for word in ('ptss', 'ros', 'colcon', 'setup.bash'))


def _record_ros_use(what: str) -> None:
    item = _RUN['item']
    if item is not None:
        _ROS_USE.setdefault(item.nodeid, []).append(what)


def _install_ros_check() -> None:
    from rclpy.context import Context

    if getattr(Context.init, '_lanes_checked', False):
        return
    context_init = Context.init
    popen_init = subprocess.Popen.__init__

    def checked_context_init(self, *args, **kwargs):
        _record_ros_use('an rclpy context (rclpy.init)')
        return context_init(self, *args, **kwargs)

    def checked_popen_init(self, args, *rest, **kwargs):
        popen_init(self, args, *rest, **kwargs)
        _CHILDREN[:] = [p for p in _CHILDREN if p.returncode is None] + [self]
        if _child_may_start_nodes(args):
            _record_ros_use(f'a child process {args!r:.120}')

    checked_context_init._lanes_checked = True
    Context.init = checked_context_init
    subprocess.Popen.__init__ = checked_popen_init


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _RUN['item'] = item
    yield
    _RUN['item'] = None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    _DURATIONS[item.nodeid] = _DURATIONS.get(item.nodeid, 0.0) + call.duration
    used = _ROS_USE.get(item.nodeid)
    if call.when == 'teardown' and used and item.get_closest_marker('ros') is None \
            and report.passed:
        report.outcome = 'failed'
        report.longrepr = (f'{item.nodeid} is not marked ros but started '
                           f'{"; ".join(sorted(set(used)))}: mark it (pytest.mark.ros)')


def pytest_terminal_summary(terminalreporter, config):
    if not config.getoption('--lanes-report'):
        return
    slow = sorted(((d, n) for n, d in _DURATIONS.items() if d > SLOW_S), reverse=True)
    items = {i.nodeid: i for i in getattr(config, '_lanes_items', [])}
    unmarked = [(d, n) for d, n in slow
                if n in items and items[n].get_closest_marker('slow') is None]
    terminalreporter.section('lanes report')
    terminalreporter.write_line(f'tests over {SLOW_S:g} s not marked slow: {len(unmarked)}')
    for d, n in unmarked:
        terminalreporter.write_line(f'  {d:6.1f} s  {n}')


def pytest_collection_finish(session):
    session.config._lanes_items = list(session.items)


# The timeout: pytest-timeout's signal method, with a backstop ---------------------------

@pytest.hookimpl(tryfirst=True)
def pytest_timeout_set_timer(item, settings):
    """SIGALRM at the limit (the test fails and its fixtures stop their processes), and a
    thread TIMEOUT_BACKSTOP_S later for a test that SIGALRM cannot interrupt: it kills the
    child processes still running (pytest-timeout's thread method would leave them
    behind, as orphans that keep their DDS participants) and ends the run."""
    if settings.method != 'signal' or threading.current_thread() is not threading.main_thread():
        return None
    import pytest_timeout

    def backstop():
        for p in _CHILDREN:
            if p.poll() is None:
                p.kill()
        pytest_timeout.timeout_timer(item, settings)

    timer = threading.Timer(settings.timeout + TIMEOUT_BACKSTOP_S, backstop)
    timer.daemon = True

    def cancel():
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        timer.cancel()

    item.cancel_timeout = cancel
    signal.signal(signal.SIGALRM,
                  lambda signum, frame: pytest_timeout.timeout_sigalrm(item, settings))
    signal.setitimer(signal.ITIMER_REAL, settings.timeout)
    timer.start()
    return True


# Real-time tests under SCHED_FIFO -------------------------------------------------------

REALTIME_FIFO_PRIORITY = 5
"""SCHED_FIFO priority of a ``realtime`` test's thread where permitted (root), and so of
the processes and threads it starts (they inherit it; a node given
``realtime.priority`` sets its own): other work on the machine, two CPU hogs say, then
cannot starve the loop the test judges. RT throttling keeps 5 % of each second for
everything else. Without the permission the test runs as it is."""


@pytest.fixture(autouse=True)
def realtime_fifo(request):
    if request.node.get_closest_marker('realtime') is None:
        yield
        return
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_FIFO_PRIORITY))
    except (PermissionError, AttributeError):
        yield
        return
    try:
        yield
    finally:
        os.sched_setscheduler(0, *before)


# ROS domains -----------------------------------------------------------------------------

@pytest.fixture(scope='module', autouse=True)
def ros_domain(request):
    discovery = getattr(request.module, 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with pytest.MonkeyPatch.context() as mp:
        domain = next_domain()
        mp.setenv('ROS_DOMAIN_ID', str(domain))
        mp.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', discovery)
        yield domain


@pytest.fixture(scope='session')
def demo_runs(tmp_path_factory):
    """Two short runs of the demo (ptss_sim.ros.demo_runs.run_one), for test_demo_runs.py
    and test_demo.py: the extra-torque test in open loop and with the AFTC
    (whose error plot overlays the open loop), and static loading at 6 Hz with PID.
    A session fixture is set up before any module's ros_domain: it takes its own domain,
    and no discovery outside this process (the graph runs in it)."""
    from ptss_aftc.loading.scenarios import get_scenario
    from ptss_sim.ros.demo_runs import CONTROLLERS, run_one

    out = tmp_path_factory.mktemp('demo')
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv('ROS_DOMAIN_ID', str(next_domain()))
        mp.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
        et = get_scenario('extra_torque').with_duration(1.0)
        ol = run_one(et, CONTROLLERS['open_loop'], out)
        aftc = run_one(et, CONTROLLERS['aftc'], out, open_loop=ol.recording.bag)
        pid = run_one(get_scenario('static_6hz').with_duration(0.5), CONTROLLERS['pid'], out)
    return {'open_loop': ol, 'aftc': aftc, 'pid': pid}
