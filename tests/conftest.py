"""Every test run gets its own ROS domain, with discovery kept on the loopback.

Set here, at import, before anything imports rclpy: child processes inherit it.
"""
import os
import time

os.environ["ROS_DOMAIN_ID"] = str(10 + (os.getpid() + int(time.time())) % 90)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
