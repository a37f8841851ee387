"""ptss_sim: the electric load simulator (plant and actuator), the ROS-free batch
runner, and the closed-loop tools built on them; it imports ptss_aftc, never the
reverse (docs/architecture.md)."""

import os

# One BLAS thread: the package's linear algebra is a few 5×5 matrices at start-up, and
# OpenBLAS's worker threads busy-wait after each call; in a node running SCHED_FIFO on
# one CPU (realtime.*) they starve the control loop and its DDS threads. Set before
# numpy loads OpenBLAS (this package is imported first by its nodes and commands); a
# value the user set stays.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
