"""QoS profiles of the ROS interface (docs/interface.md).

Publishers are reliable and volatile: they serve reliable and best-effort
subscribers alike (a bag recorder may ask for either). Subscribers of the loop are
best-effort and volatile, depth 1: they match a reliable or a best-effort publisher (a rig driver publishing
with ``qos_profile_sensor_data``) and keep only the newest sample, which is all the
loop acts on. (``BEST_AVAILABLE`` would not do: rmw resolves it when the subscription
is created, to reliable and transient-local if no publisher is known yet, and then
refuses a volatile or best-effort publisher discovered later.)

The controller's inputs use :data:`INPUT_QOS`, of the same kind but depth
:data:`INPUT_DEPTH`: with depth 1 a bad sample that arrives in the same wake-up as a
valid one replaces it in the reader's queue before the callback reads it, and a
stream of valid samples each followed by a bad one never reaches the loop (in real
time, no valid sample is used and the loop trips on ``sensor_timeout``). With a
deeper queue every message reaches the callback, which validates it and keeps the
newest valid one.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

PUBLISHER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
SUBSCRIBER_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
# The controller's input subscriptions: every message since the last wake-up, up to
# INPUT_DEPTH (10 periods at 2 kHz, twice the default sensor_timeout), reaches the
# callback; the callback keeps the newest valid one.
INPUT_DEPTH = 10
INPUT_QOS = QoSProfile(depth=INPUT_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
# aftc/loop_record: a block every BLOCK_TICKS ticks; reliable, and 2 s of blocks kept
# for a recorder held up by its machine (never blocking the tick: keep-last).
LOOP_RECORD_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
# actuator/command_active: the newest state reaches a controller started later.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /clock, as the lockstep simulator publishes it: reliable, depth 1 (rclpy's own
# time-source subscription is best-effort, depth 1, and matches it).
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
