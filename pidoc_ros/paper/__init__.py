"""The paper's side: its six experiments and reported values, the sweep that reruns them,
the report of which findings hold, and the figures. Imports `core` only; no rclpy."""
