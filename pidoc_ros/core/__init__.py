"""The numeric core: settings, the plant model, the network and its kernel, the loss,
training and the metrics. Plain Python, numpy, scipy and torch; imports nothing else of the
project and never rclpy, so it is used and tested without a ROS graph."""
