"""ptss_sim: the electric load simulator (plant and actuator), the ROS-free batch
runner, and the closed-loop tools built on them; it imports ptss_aftc, never the
reverse (docs/architecture.md)."""
