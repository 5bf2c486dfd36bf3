"""Flow control on the graph's reliable streams: nothing overwritten unseen.

Samples and commands are KEEP_ALL on both sides (`graph`): a reader's history keeps every
message until its node takes it, and when it is full the reader stops acknowledging, so the
writer's history fills and `publish` blocks (Fast DDS's max_blocking_time, 100 ms) and then
fails. That failure is back-pressure, not loss: the writer keeps the message and tries again
later, and counts how often it was held back.

Readers acknowledge, and ask again for what they could not take, when a writer's heartbeat
comes: every 3 s by Fast DDS's default, every 100 ms with this package's profile
(`fastdds.xml`), which every node loads unless the user has named profiles of their own.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration

FINAL_ACK_S = 3.0           # how long a stopping node waits for its readers to take the last
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"      # as Fast DDS 2.14 reads it
PROFILES = Path(__file__).with_name("fastdds.xml")


def load_profiles() -> None:
    """Before rclpy.init: this package's Fast DDS profile, unless one is named already."""
    os.environ.setdefault(PROFILES_VARIABLE, str(PROFILES))


def try_publish(publisher, msg) -> bool:
    """Publish; False when a reader's full queue held the message back (try again later)."""
    try:
        publisher.publish(msg)
    except RCLError:
        return False
    return True


def flush(*publishers, timeout_s: float = FINAL_ACK_S) -> bool:
    """Wait, up to `timeout_s` in all, until every reader has what these publishers sent: what
    a writer still holds for a reader is lost with it, so a stopping node hands on its last
    samples, commands and status before it goes. An acknowledgement can take up to a
    writer's heartbeat period even from a reader that keeps up."""
    deadline = time.monotonic() + timeout_s
    return all([publisher.wait_for_all_acked(
        Duration(seconds=max(0.0, deadline - time.monotonic()))) for publisher in publishers])
