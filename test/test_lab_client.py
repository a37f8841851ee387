"""A second program, written against the ROS interface alone (docs/interface.md), drives
the nodes.

The controller and the simulator run as separate processes, the simulator in
lockstep (it owns /clock) and the controller on simulated time, as a lab would run
them; `examples/lab_client.py` (which imports nothing of ptss_aftc) plays the
extra-torque command, changes a gain through the parameter service, has a bad one
refused, and reads aftc/internal.
"""
import json
import subprocess
import sys

import pytest

from node_procs import ROOT, clean_env, stop

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_interface_client_drives_controller_and_simulator():
    env = clean_env()
    nodes = [
        [sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args', '--params-file',
         str(ROOT / 'config' / 'aftc_controller.yaml'), '-p', 'use_sim_time:=true'],
        [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args', '--params-file',
         str(ROOT / 'config' / 'els_simulator.yaml'), '-p', 'lockstep:=true'],
    ]
    procs = [subprocess.Popen(c, env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for c in nodes]
    try:
        out = subprocess.run(
            [sys.executable, str(ROOT / 'examples' / 'lab_client.py'), '--duration', '1.0',
             '--ros-args', '-p', 'use_sim_time:=true'],
            env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
        result = json.loads(out.stdout.strip().splitlines()[-1])
        print(result)
        assert result['k2_set'] is True and result['k2_read'] == 0.4
        assert 'aftc.k2' in result['k2_refused_reason']
        assert result['samples'] > 1000                     # 1 s of 2 kHz samples
        assert result['lambda1_hat'] is not None and result['lambda1_hat'] > 0.0
        # Extra torque: open loop would leave an RMS of about 7 N·m (batch runner).
        assert result['rms_torque_error'] < 2.0
    finally:
        stop(procs)
