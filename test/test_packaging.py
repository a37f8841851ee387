"""The package builds with colcon and its installed ``aftc_controller`` comes up.

colcon is the venv's (colcon-core 0.21 needs setuptools < 80); build, install and
log go to a temporary directory. The entry script is started the way ``ros2 run``
would find it, after sourcing install/setup.bash, in a clean environment (the
venv's re-exec guard _ROS_WHEELS_BOOTSTRAP_COMPLETE must not leak into it), on a
test-unique ROS_DOMAIN_ID with localhost-only discovery.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
COLCON = Path(sys.executable).with_name('colcon')


def _voltages_heard(domain_id: int, wanted: int, timeout: float) -> int:
    """How many els/motor_voltage messages (0 V: no samples yet) arrive in time."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64

    from ptss_aftc.interface import MOTOR_VOLTAGE
    from ptss_aftc.ros.qos import SUBSCRIBER_QOS

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('packaging_probe', context=ctx)
        heard: list[float] = []
        node.create_subscription(Float64, MOTOR_VOLTAGE, lambda m: heard.append(m.data),
                                 SUBSCRIBER_QOS)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + timeout
        while len(heard) < wanted and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return len(heard)
    finally:
        rclpy.try_shutdown(context=ctx)


def _entry_point_declared(name: str) -> bool:
    return f'{name} = ' in (ROOT / 'setup.py').read_text()


@pytest.mark.skipif(not COLCON.exists(), reason='colcon is not installed in this venv')
def test_colcon_build_installs_an_aftc_controller_that_starts_with_the_params_file(tmp_path):
    if not _entry_point_declared('aftc_controller'):
        pytest.skip('setup.py does not declare the aftc_controller console script yet')
    build = subprocess.run(
        [str(COLCON), '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', str(ROOT),
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
         '--packages-select', 'ptss_aftc'],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert build.returncode == 0, build.stdout + build.stderr
    script = tmp_path / 'install' / 'ptss_aftc' / 'lib' / 'ptss_aftc' / 'aftc_controller'
    assert script.exists()
    share = tmp_path / 'install' / 'ptss_aftc' / 'share' / 'ptss_aftc' / 'config'
    params = share / 'aftc_controller.yaml'
    assert params.exists(), 'config/*.yaml not installed'
    profile = share / 'fastdds_udp_localhost.xml'
    assert profile.exists(), 'config/*.xml not installed'

    env = {'PATH': '/usr/bin:/bin', 'HOME': str(tmp_path),
           'ROS_DOMAIN_ID': os.environ['ROS_DOMAIN_ID'],
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1'}
    cmd = (f'source {tmp_path}/install/setup.bash && exec {script} --ros-args '
           f'--params-file {params} -p aftc.k1:=0.11')
    proc = subprocess.Popen([shutil.which('bash') or '/bin/bash', '-c', cmd], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert _voltages_heard(int(env['ROS_DOMAIN_ID']), 100, timeout=15.0) >= 100
        assert proc.poll() is None, f'aftc_controller exited: {proc.stdout.read()}'
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10.0)
        assert proc.returncode == 0, out
        assert 'Traceback' not in out, out
        # The installed package finds its own loopback profile (ptss_aftc.ros.dds).
        assert f'FASTRTPS_DEFAULT_PROFILES_FILE={profile}' in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# Third-party modules imported by the package → their rosdep key (None: not in rosdep,
# installed with pip as docs/lab-setup.md says).
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'rclpy': 'rclpy',
               'rcl_interfaces': 'rcl_interfaces', 'builtin_interfaces': 'builtin_interfaces',
               'std_msgs': 'std_msgs', 'sensor_msgs': 'sensor_msgs',
               'diagnostic_msgs': 'diagnostic_msgs', 'rosgraph_msgs': 'rosgraph_msgs',
               'std_srvs': 'std_srvs', 'lifecycle_msgs': 'lifecycle_msgs', 'rosbags': None,
               'distributed': 'python3-distributed', 'dask': 'python3-distributed',
               'numba': None}


def test_package_xml_has_a_rosdep_key_for_every_third_party_import():
    import ast
    import xml.etree.ElementTree as ET

    imported = set()
    for path in [*(ROOT / 'ptss_aftc').rglob('*.py'), *(ROOT / 'ptss_sim').rglob('*.py')]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported.update(a.name.split('.')[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split('.')[0])
    third_party = {m for m in imported if m not in sys.stdlib_module_names
                   and m not in ('ptss_aftc', 'ptss_sim', '__future__')}
    unknown = third_party - ROSDEP_KEYS.keys()
    assert not unknown, f'add the rosdep key of {sorted(unknown)} to package.xml and here'
    declared = {e.text for e in ET.parse(ROOT / 'package.xml').getroot().iter('exec_depend')}
    missing = {ROSDEP_KEYS[m] for m in third_party if ROSDEP_KEYS[m]} - declared
    assert not missing, f'package.xml lacks <exec_depend> {sorted(missing)}'
    lab_setup = (ROOT / 'docs' / 'lab-setup.md').read_text(encoding='utf8')
    pip_lines = [line for line in lab_setup.splitlines() if 'pip install' in line]
    for m in third_party:
        if ROSDEP_KEYS[m] is None:
            assert any(m in line for line in pip_lines), f'docs/lab-setup.md: pip install {m}'
