"""What several nodes share, without rclpy: samples and the time base, the wire format,
trajectories and their checks, the rises of a status's counts; and the recorder's books
(what it holds of each topic, what the stamps say it missed)."""
