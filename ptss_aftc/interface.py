"""Topic names, joint names and QoS of the ROS interface (docs/interface.md).

All names are relative, so a namespace or a remap moves them. Publishers are
reliable and volatile: they serve reliable and best-effort subscribers alike (a bag
recorder may ask for either). Subscribers of the loop are best-effort and volatile,
depth 1: they match a reliable or a best-effort publisher (a rig driver publishing
with ``qos_profile_sensor_data``) and keep only the newest sample, which is all the
loop acts on. (``BEST_AVAILABLE`` would not do: rmw resolves it when the subscription
is created, to reliable and transient-local if no publisher is known yet, and then
refuses a volatile or best-effort publisher discovered later, measured here.)
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

ELS_JOINT_STATES = 'els/joint_states'
ACTUATOR_JOINT_STATES = 'actuator/joint_states'
ACTUATOR_COMMAND = 'actuator/command'
TORQUE_REFERENCE = 'load/torque_reference'
MOTOR_VOLTAGE = 'els/motor_voltage'
AFTC_INTERNAL = 'aftc/internal'
CLOCK = '/clock'

LOAD_MOTOR_JOINT = 'load_motor'
ACTUATOR_JOINT = 'actuator'

PUBLISHER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
SUBSCRIBER_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
# /clock: rclpy's own time-source subscription is best-effort, depth 1.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
