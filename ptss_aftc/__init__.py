"""ptss_aftc: adaptive fuzzy torque control of an electric load simulator (controller side).

Everything outside the ``ros`` subpackage imports no rclpy; the nodes there are thin
adapters over the law (``control``), the parameter tables (``params``) and the
loading-test tools (``loading``, ``lab``). docs/architecture.md has the floor plan.
"""
__version__ = '0.1.0'
