"""Online training on a stream of samples: windows cut from the stream (drops counted) and a
worker thread that trains them beside an executor. Imports `core` only; no rclpy, so the
nodes stay thin and this is tested directly."""
