"""PIDOC for ROS 2: a physics-informed network whose output is the controlled trajectory.

The folders are the layers; each imports only the ones below it (tests/test_layering.py):

    cli      entry points: pidoc-train, pidoc-reproduce, pidoc-demo, pidoc-compare,
             pidoc-identify, pidoc-hosts, pidoc-echo, pidoc-record
    nodes    a folder per node (sim, trainer, controller, monitor, recorder); node.py: rclpy
    ros      the graph contract and what every node shares in rclpy
    online   what several nodes share: samples, wire format, trajectories  (no rclpy)
    paper    the paper's experiments, sweep and report                    (no rclpy)
    plots    the figures: one run's, an experiment's, the closed loop's   (no rclpy)
    core     settings, plant model, network and kernel, loss, training, metrics (no rclpy)

A node's folder builds on `core`, `online` and `ros`; `cli` imports only its pure parts
(the simulator's lock-step loop in one process), never its node.
"""

import os

from pidoc_ros.lifecycle import guard_module_start

# `python -m pidoc_ros.nodes.trainer.node` (as the commands start the nodes): Ctrl-C while the
# module's imports load torch is one line and exit code 130, as for the console scripts
guard_module_start()

# MKL (inside torch) otherwise picks its thread count and code path per call, by load and
# alignment, which sums products in another order from one process to the next: a source of
# seeded runs that differ between processes. MKL reads these once, at its first call.
os.environ.setdefault("MKL_DYNAMIC", "FALSE")
os.environ.setdefault("MKL_CBWR", "AUTO")
