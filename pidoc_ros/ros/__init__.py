"""What every node shares in rclpy: the graph contract (names, QoS, parameter tables),
GraphNode, parameter and diagnostics helpers, messages to arrays and back, flow control, and
the node runner. The nodes themselves are in `pidoc_ros/nodes`; `cli/record.py` and
`cli/episodes.py` hold nodes of the commands' own."""
