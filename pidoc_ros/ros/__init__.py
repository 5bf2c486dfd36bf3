"""What every node shares in rclpy: the graph contract (names, QoS, parameter tables),
GraphNode, parameter and diagnostics helpers, messages to arrays and back, flow control, and
the node runner, and how a topic is read as `ros2 topic echo` reads it. The nodes are in
`pidoc_ros/nodes`; `cli/episodes.py` holds a node of the commands' own."""
