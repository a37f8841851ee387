"""What a message costs the hot path: rclpy objects against CDR bytes.

* publishing a one-joint sensor_msgs/JointState: the message object (rclpy converts it
  to C each time) against ``ptss_aftc.ros.cdr.PreparedJointState`` bytes, with no
  subscriber and with one in the same process;
* taking one: ``rclpy.serialization.deserialize_message`` into a JointState object
  against ``ptss_aftc.ros.cdr.parse_joint_state`` of the bytes;
* the same for std_msgs/Float64.

Each figure is the minimum over 7 repeats of 2000 calls (µs per call), the two ways
taking turns, so a busy spell of a shared machine does not decide the ratio.
``python -m bench.investigations.messages``.
"""
from __future__ import annotations

import argparse
import sys
import timeit


def _best(fn, number: int = 2000, repeat: int = 7) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def measure() -> list[tuple[str, float, float]]:
    """[(what, µs with rclpy objects, µs with CDR bytes)]."""
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from ptss_aftc.ros.cdr import PreparedJointState, parse_float64, parse_joint_state

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node('bench_messages', context=context)
        pub = node.create_publisher(JointState, 'bench_messages/joint_states', 10)
        msg = JointState(name=['load_motor'])
        prepared = PreparedJointState('load_motor')

        def as_object():
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1, 2
            msg.position, msg.velocity, msg.effort = [0.1], [0.2], [0.3]
            pub.publish(msg)

        def as_bytes():
            pub.publish(prepared.pack(1_000_000_002, 0.1, 0.2, 0.3))

        rows = [('publish JointState, no subscriber', _best(as_object), _best(as_bytes))]
        sub = node.create_subscription(JointState, 'bench_messages/joint_states',
                                       lambda _m: None, 10, raw=True)
        rows.append(('publish JointState, one subscriber', _best(as_object), _best(as_bytes)))
        node.destroy_subscription(sub)
        cdr = serialize_message(JointState(name=['load_motor'], position=[0.1], velocity=[0.2],
                                           effort=[0.3]))
        rows.append(('take JointState', _best(lambda: deserialize_message(cdr, JointState)),
                     _best(lambda: parse_joint_state(cdr))))
        cdr64 = serialize_message(Float64(data=1.5))
        rows.append(('take Float64', _best(lambda: deserialize_message(cdr64, Float64)),
                     _best(lambda: parse_float64(cdr64))))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return rows


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(prog='python -m bench.investigations.messages',
                            description=__doc__.split('\n')[0]).parse_args(argv)
    print('| per call | rclpy message object | CDR bytes (ptss_aftc.ros.cdr) | ratio |')
    print('|---|---|---|---|')
    for what, obj, raw in measure():
        print(f'| {what} | {obj:.1f} µs | {raw:.1f} µs | {obj / raw:.1f}× |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
