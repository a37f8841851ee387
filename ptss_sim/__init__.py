"""ptss_sim: the electric load simulator (plant and actuator), the ROS-free batch
runner, and the closed-loop tools built on them; it imports ptss_aftc, never the
reverse (docs/architecture.md)."""

# ptss_aftc's __init__ sets the process's BLAS threading before numpy loads; this
# package's modules load numpy, so it is imported first.
import ptss_aftc  # noqa: F401
