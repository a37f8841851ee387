"""The package's DDS transport default (ptss_aftc.ros.dds): the decision from the
environment (the user's settings and the opt-out win), its application, the shipped
loopback-only Fast DDS profile, and on real DDS a node started through its entry point
with the default talking to a plain LOCALHOST (shared-memory) node of this process."""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from ptss_aftc.ros import dds

ROOT = Path(__file__).resolve().parent.parent
PROFILE = ROOT / 'config' / dds.PROFILE
UDP = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
LOOPBACK = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
            'FASTRTPS_DEFAULT_PROFILES_FILE': str(PROFILE)}


@pytest.mark.parametrize('env, transport, changes', [
    ({}, 'udp (package default)', UDP),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 'udp (package default)', UDP),
    ({'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}, 'udp (package default)', UDP),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, 'udp loopback (package default)', LOOPBACK),
    # rcl honours ROS_LOCALHOST_ONLY over the range: it must go, or rmw forces shared memory.
    ({'ROS_LOCALHOST_ONLY': '1'}, 'udp loopback (package default)',
     {**LOOPBACK, 'ROS_LOCALHOST_ONLY': None}),
    ({'ROS_LOCALHOST_ONLY': '1', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
     'udp loopback (package default)', {**LOOPBACK, 'ROS_LOCALHOST_ONLY': None}),
    ({'ROS_LOCALHOST_ONLY': '0'}, 'udp (package default)', UDP),
    # The user's choices win.
    ({'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'}, "user's", {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml'},
     "user's", {}),
    ({'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml'}, "user's", {}),
    ({'RMW_FASTRTPS_USE_QOS_FROM_XML': '1'}, "user's", {}),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, "rmw_cyclonedds_cpp's", {}),
    ({'PTSS_DDS_DEFAULTS': '0', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, "Fast DDS's", {}),
    ({'PTSS_DDS_DEFAULTS': '1'}, 'udp (package default)', UDP),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, "Fast DDS's", {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}, "Fast DDS's", {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'},
     "Fast DDS's (shared memory on)", {}),
    ({'PTSS_DDS_TRANSPORT': 'udp loopback (package default)', **LOOPBACK},
     'udp loopback (package default)', {}),
])
def test_choice_from_the_environment(env, transport, changes):
    choice = dds.choose(env, PROFILE)
    assert (choice.transport, choice.changes) == (transport, changes), choice.reason


def test_localhost_without_the_profile_keeps_fast_dds_and_says_why():
    choice = dds.choose({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, None)
    assert choice.changes == {} and 'shared memory on' in choice.transport
    assert dds.PROFILE in choice.reason


def test_apply_changes_the_environment_records_the_choice_and_a_child_inherits_it():
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_LOCALHOST_ONLY': '1'}
    choice = dds.apply(env, participants=lambda: False)
    assert env == {**LOOPBACK, 'PTSS_DDS_TRANSPORT': 'udp loopback (package default)'}
    assert dds.transport(env) == choice.transport
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE=' in choice.line() and 'PTSS_DDS_DEFAULTS=0' in choice.line()
    child = dict(env)
    assert dds.apply(child, participants=lambda: False).reason == 'inherited from the parent process'
    assert child == env


def test_apply_in_a_process_that_had_a_participant_changes_nothing():
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    choice = dds.apply(env, participants=lambda: True)
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}  # not even recorded
    assert choice.transport == 'unchanged' and 'participant' in choice.reason
    assert dds.transport(env).startswith('not chosen')


def test_a_participant_is_told_by_its_dds_threads(tmp_path):
    for tid, name in ((1, 'python'), (2, 'dds.shm.wdog')):
        (tmp_path / str(tid)).mkdir()
        (tmp_path / str(tid) / 'comm').write_text(name + '\n')
    assert dds.had_participant(tmp_path)
    (tmp_path / '2' / 'comm').write_text('python\n')
    assert not dds.had_participant(tmp_path)
    assert not dds.had_participant(tmp_path / 'missing')


def test_the_profile_is_found_beside_the_package_and_installed_by_setup():
    assert dds.find_profile() == PROFILE
    assert dds.find_profile((ROOT / 'test',)) is None
    assert "glob('config/*.xml')" in (ROOT / 'setup.py').read_text(encoding='utf8')


def test_the_profile_is_udpv4_on_the_loopback_only_with_loopback_discovery():
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(PROFILE).getroot()
    transports = root.findall('f:transport_descriptors/f:transport_descriptor', ns)
    assert [t.findtext('f:type', namespaces=ns) for t in transports] == ['UDPv4']
    assert [a.text for a in transports[0].findall('f:interfaceWhiteList/f:address', ns)] == [
        '127.0.0.1']
    assert int(transports[0].findtext('f:maxInitialPeersRange', namespaces=ns)) >= 32
    participant = root.find('f:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find('f:rtps', ns)
    assert rtps.findtext('f:useBuiltinTransports', namespaces=ns) == 'false'
    assert rtps.findtext('f:userTransports/f:transport_id', namespaces=ns) == transports[
        0].findtext('f:transport_id', namespaces=ns)
    for where in ('metatrafficUnicastLocatorList', 'initialPeersList'):
        addresses = [a.text for a in rtps.findall(f'f:builtin/f:{where}//f:address', ns)]
        assert addresses == ['127.0.0.1'], where
    assert rtps.find('f:builtin/f:metatrafficMulticastLocatorList', ns) is None


def _threads(pid: int) -> set[str]:
    names = set()
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            names.add((task / 'comm').read_text().strip())
        except OSError:
            pass
    return names


@pytest.mark.parametrize('opt_out', [False, True])
@pytest.mark.ros
def test_a_node_entry_point_and_a_plain_localhost_node_exchange_messages(opt_out):
    """The simulator as its entry point runs (LOCALHOST, as the tests' nodes) on UDP only,
    or with PTSS_DDS_DEFAULTS=0 on shared memory; either way this process's plain
    LOCALHOST node hears its samples and gets an answer from its parameter service."""
    from rcl_interfaces.srv import GetParameters
    from sensor_msgs.msg import JointState

    from fake_rig import Probe
    from node_procs import clean_env, stop

    env = clean_env()
    if opt_out:
        env['PTSS_DDS_DEFAULTS'] = '0'
    proc = subprocess.Popen([sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args',
                             '--params-file', str(ROOT / 'config' / 'els_simulator.yaml')],
                            env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
        with Probe('dds_probe') as probe:
            samples = probe.record('els/joint_states', JointState, 'header')
            assert probe.spin_until(lambda: len(samples) >= 10, timeout=60.0), 'no samples'
            client = probe.node.create_client(GetParameters, '/els_simulator/get_parameters')
            future = client.call_async(GetParameters.Request(names=['rate_hz']))
            assert probe.spin_until(future.done, timeout=60.0), 'no parameter answer'
            assert future.result().values[0].double_value > 0.0
            threads = _threads(proc.pid)
    finally:
        stop([proc])
    log = proc.stdout.read()
    assert any(t.startswith('dds.udp') for t in threads), threads
    if opt_out:
        assert any(t.startswith('dds.shm') for t in threads), threads
        assert "DDS transport: Fast DDS's; PTSS_DDS_DEFAULTS=0" in log
    else:
        assert not any(t.startswith('dds.shm') for t in threads), threads
        assert 'DDS transport: udp loopback (package default)' in log
