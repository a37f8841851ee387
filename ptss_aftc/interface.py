"""Topic names and joint names of the ROS interface (docs/interface.md); ROS-free.

All names are relative, so a namespace or a remap moves them. Their QoS profiles
are in :mod:`ptss_aftc.ros.qos`.
"""
from __future__ import annotations

__all__ = ['ELS_JOINT_STATES', 'ACTUATOR_JOINT_STATES', 'ACTUATOR_COMMAND',
           'TORQUE_REFERENCE', 'COMMAND_ACTIVE', 'MOTOR_VOLTAGE', 'AFTC_INTERNAL', 'AFTC_LOOP_RECORD',
           'CLOCK',
           'LOAD_MOTOR_JOINT', 'ACTUATOR_JOINT']

ELS_JOINT_STATES = 'els/joint_states'
ACTUATOR_JOINT_STATES = 'actuator/joint_states'
ACTUATOR_COMMAND = 'actuator/command'
TORQUE_REFERENCE = 'load/torque_reference'
COMMAND_ACTIVE = 'actuator/command_active'
"""std_msgs/Bool, latched: true while a test's command source runs (the controller's
command watchdog is armed), false once it has ended orderly (set-points ramped to 0
and held): the controller then holds the last θd and xd and does not trip on the pause."""
MOTOR_VOLTAGE = 'els/motor_voltage'
AFTC_INTERNAL = 'aftc/internal'
AFTC_LOOP_RECORD = 'aftc/loop_record'
"""std_msgs/Float64MultiArray, the controller's record of its own ticks in blocks
(layout: ptss_aftc.loading.loop_record)."""
CLOCK = '/clock'

LOAD_MOTOR_JOINT = 'load_motor'
ACTUATOR_JOINT = 'actuator'
