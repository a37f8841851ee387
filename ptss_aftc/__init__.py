"""ptss_aftc: adaptive fuzzy torque control of an electric load simulator (controller side).

The control law, the scenarios and the metrics here import no rclpy; the ROS nodes
(``*_node`` modules) are thin adapters over them.
"""
__version__ = '0.1.0'
