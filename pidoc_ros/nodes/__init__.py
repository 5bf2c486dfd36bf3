"""The graph's nodes, a folder each: in it, `node.py` is the rclpy node and the only module
that imports rclpy; beside it are the node's pure parts, tested directly."""
