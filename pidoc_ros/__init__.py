"""PIDOC for ROS 2: a physics-informed network whose output is the controlled trajectory.

The numeric core (config, network, loss, training, metrics, offline) imports no rclpy; the
nodes in `pidoc_node` and `monitor_node` only wrap it.
"""

import os

# MKL (inside torch) otherwise picks its thread count and code path per call, by load and
# alignment, which sums products in another order from one process to the next: a source of
# seeded runs that differ between processes. MKL reads these once, at its first call.
os.environ.setdefault("MKL_DYNAMIC", "FALSE")
os.environ.setdefault("MKL_CBWR", "AUTO")
