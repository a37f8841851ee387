"""Every test module runs on its own ROS domain with localhost-only discovery.

Module scope (and autouse) so that module-scoped fixtures that start nodes or
processes already see it; the domains come from the ranges safe on Linux.
"""
import pytest

from ros_domains import next_domain


@pytest.fixture(scope='module', autouse=True)
def ros_domain():
    with pytest.MonkeyPatch.context() as mp:
        domain = next_domain()
        mp.setenv('ROS_DOMAIN_ID', str(domain))
        mp.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        yield domain
