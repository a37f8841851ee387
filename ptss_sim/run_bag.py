"""A batch run (``ptss_sim.batch.RunResult``) written as a loading-test bag, in the
message order of a lockstep ``loading_test`` recording, so that the bag tools
(``bag_report``, ``identify_actuator``, ``bandwidth_test --from-bag``) read it exactly
as they read a bag recorded through the ROS graph.

Timing, as in the lockstep graph (ptss_sim/ros/graph.py, simulator_node, scenario_driver):
sample k (scenario time s_k = k·T) is stamped on the clock τ_k = (k + 1)·T; then the
driver publishes θd(s_k + T) and xd(s_k + T), then the controller the voltage u_k.
``loading_test`` stamps receive times with the wall clock; here the receive times are
synthetic but in that order: sample k at τ_k, the set-points at τ_k + T/4, the voltage
at τ_k + T/2 (ns). The driver's last tick is not recorded (as record_lockstep stops
it), so the bag holds n samples and voltages and n − 1 set-points. No rclpy.
"""
from __future__ import annotations

import os
from typing import Any, Mapping

import numpy as np

from ptss_aftc.loading.bag_messages import FLOAT64, JOINT_STATE, float64_cdr, joint_state_cdr
from ptss_aftc.loading.bag_writer import BagRecorder
from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT, ACTUATOR_JOINT_STATES,
                                 ELS_JOINT_STATES, LOAD_MOTOR_JOINT, MOTOR_VOLTAGE,
                                 TORQUE_REFERENCE)

from ptss_sim.batch import RunResult


def write_run_bag(run: RunResult, path: str | os.PathLike[str],
                  parameters: Mapping[str, Any] | None = None, storage: str = 'mcap') -> None:
    """Write ``run`` into the new bag ``path`` (module docstring for the timing).

    els/joint_states carries the measured torque (effort, N·m) only: a RunResult holds
    no motor angle; actuator/joint_states carries θa (position, rad) and the true
    torque (effort). ``parameters`` (controller parameters) go into the
    self-description with the run's scenario.

    Raises:
        ptss_aftc.loading.bag_messages.BagError: the path exists or the bag cannot be written.
    """
    n = run.t.size
    period_ns = int(round((run.t[1] - run.t[0]) * 1e9))
    s_next = np.arange(1, n) * (period_ns * 1e-9)  # s_k + T for k = 0 .. n-2
    theta_d = np.asarray(run.scenario.theta_d(s_next), dtype=float)
    xd = np.asarray(run.scenario.xd(s_next), dtype=float)
    with BagRecorder(path, storage=storage, scenario=run.scenario,
                     parameters=dict(parameters or {'controller': run.controller})) as bag:
        for topic, msgtype in ((ELS_JOINT_STATES, JOINT_STATE), (ACTUATOR_JOINT_STATES, JOINT_STATE),
                               (ACTUATOR_COMMAND, FLOAT64), (TORQUE_REFERENCE, FLOAT64),
                               (MOTOR_VOLTAGE, FLOAT64)):
            bag.add_topic(topic, msgtype)
        for k in range(n):  # the messages' bytes packed directly (bag_messages)
            tau = (k + 1) * period_ns
            bag.write_raw(ELS_JOINT_STATES, tau, joint_state_cdr(
                tau, LOAD_MOTOR_JOINT, effort=float(run.torque[k])))
            bag.write_raw(ACTUATOR_JOINT_STATES, tau, joint_state_cdr(
                tau, ACTUATOR_JOINT, position=float(run.theta_a[k]),
                effort=float(run.torque_true[k])))
            if k < n - 1:
                bag.write_raw(ACTUATOR_COMMAND, tau + period_ns // 4, float64_cdr(theta_d[k]))
                bag.write_raw(TORQUE_REFERENCE, tau + period_ns // 4, float64_cdr(xd[k]))
            bag.write_raw(MOTOR_VOLTAGE, tau + period_ns // 2, float64_cdr(run.voltage[k]))
