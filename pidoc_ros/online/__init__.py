"""What several nodes share, without rclpy: samples and the time base, the wire format,
trajectories and their checks, the rises of a status's counts."""
