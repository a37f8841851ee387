"""Every test module runs on its own ROS domain with localhost-only discovery.

Module scope (and autouse) so that module-scoped fixtures that start nodes or
processes already see it; the domains come from the ranges safe on Linux. A module that
runs its whole graph in this process sets ``ROS_AUTOMATIC_DISCOVERY_RANGE = 'OFF'`` at
module level and the fixture applies it.
"""
import pytest

from ros_domains import next_domain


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
