"""PIDOC for ROS 2: a physics-informed network whose output is the controlled trajectory.

The numeric core (config, network, loss, training, metrics, offline) imports no rclpy; the
nodes in `pidoc_node` and `monitor_node` only wrap it.
"""
