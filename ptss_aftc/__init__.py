"""ptss_aftc: adaptive fuzzy torque control of an electric load simulator (controller side).

Everything outside the ``ros`` subpackage imports no rclpy; the nodes there are thin
adapters over the law (``control``), the parameter tables (``params``) and the
loading-test tools (``loading``, ``lab``). docs/architecture.md has the floor plan.
"""
__version__ = '0.1.0'

import os

# One BLAS thread: the package's linear algebra is a few 5×5 matrices at start-up, and
# OpenBLAS's worker threads busy-wait after each call; in a node running SCHED_FIFO on
# one CPU (realtime.*) they starve the control loop and its DDS threads. Set before
# numpy loads OpenBLAS (this package is imported first by its nodes and commands); a
# value the user set stays.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
