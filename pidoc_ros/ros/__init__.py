"""The ROS 2 layer: the graph contract (names, QoS, parameter tables), parameter and
diagnostics helpers, messages to arrays, the node runner, and the nodes `pidoc`,
`pidoc_monitor` and `vdp_controller`. The only layer of the package that imports rclpy; it
may use `core`, `online` and `paper` (the monitor draws the paper's figure), never `cli`."""
