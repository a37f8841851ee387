"""The control laws on one step interface (the AFTC, its baselines), their registry, the
sampled-data margins the AFTC bounds its gains with, and the ROS-free supervisor."""
