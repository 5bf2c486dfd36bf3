"""A flood of samples into pidoc: its statuses keep coming and its parameters are answered
while the samples go in, and every sample is taken.

The executor takes each sample its reader holds before a timer or a service request that
came after them, so what a reader may hold untaken (`fastdds.xml`: 100 samples) bounds how
long a status or a reply waits; with Fast DDS's 5000 they waited 4-7 s on a busy 2-core
machine. The flood comes from a process of its own (`scripts/flood.py --publish`, which also
measures the flood into a training pidoc), so that this process only listens and asks.
"""
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import Listener, count, latest_status, reply, start_node, status_values, stop

from pidoc_ros.ros.graph import DIAGNOSTICS_QOS

pytestmark = pytest.mark.graph

FLOOD = 10000
FLOODER = Path(__file__).resolve().parent.parent / "scripts" / "flood.py"
STATUS = "pidoc: training"
WAIT_S = 120.0
# pidoc's status comes every second; the longest a status or a parameter reply may wait in
# the flood: above what a loaded machine gives (1.3 s), below the stalls of an unbounded
# reader (4-7 s)
BOUND_S = 2.5


class Arrivals:
    """pidoc's statuses as they come, each with the time it came."""

    def __init__(self, listener: Listener):
        self.statuses: list[tuple[float, dict]] = []
        self._lock = threading.Lock()
        listener.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_status,
                                          DIAGNOSTICS_QOS)

    def _on_status(self, msg) -> None:
        came = time.monotonic()
        with self._lock:
            self.statuses += [(came, status_values(s)) for s in msg.status if s.name == STATUS]

    def during_flood(self) -> list[float]:
        """When each status came, from the last one before the flood to the first that counts
        every sample."""
        with self._lock:
            statuses = list(self.statuses)
        first = max(k for k, (_, s) in enumerate(statuses) if count(s, "samples_accepted") == 0)
        last = next(k for k, (_, s) in enumerate(statuses)
                    if count(s, "samples_accepted") == FLOOD)
        return [came for came, _ in statuses[first:last + 1]]


def test_statuses_and_parameters_keep_coming_while_a_flood_goes_in():
    pidoc = start_node("pidoc", window=FLOOD + 1, hop=FLOOD + 1)
    listener = Listener("test_flood")
    flooder = None
    try:
        listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        arrivals = Arrivals(listener)
        parameters = AsyncParameterClient(listener.node, "pidoc")
        assert parameters.wait_for_services(timeout_sec=WAIT_S)
        listener.wait_for(lambda m: latest_status(m, STATUS), WAIT_S, "pidoc's first status")
        flooder = subprocess.Popen([sys.executable, str(FLOODER), "--publish", str(FLOOD)],
                                   env={**os.environ, "PYTHONUNBUFFERED": "1"})
        replies = []
        deadline = time.monotonic() + WAIT_S
        while count(latest_status(listener.messages, STATUS), "samples_accepted") < FLOOD:
            assert time.monotonic() < deadline, "the flood did not go in"
            assert flooder.poll() in (None, 0), f"the flood stopped: exit {flooder.returncode}"
            asked = time.monotonic()
            (window,) = reply(lambda: parameters.get_parameters(["window"]), timeout=WAIT_S,
                              what="pidoc's window parameter").values
            replies.append(time.monotonic() - asked)
            assert window.integer_value == FLOOD + 1
        assert flooder.wait(WAIT_S) == 0
        final = latest_status(listener.messages, STATUS)
        assert (final["samples_accepted"], final["samples_dropped"]) == (str(FLOOD), "0")
        came = arrivals.during_flood()
        gaps = [later - earlier for earlier, later in zip(came, came[1:])]
        assert max(gaps) < BOUND_S, f"pidoc's statuses stalled: gaps {gaps}"
        assert max(replies) < BOUND_S, f"parameter replies waited: {replies}"
    finally:
        if flooder is not None and flooder.poll() is None:
            flooder.kill()
            flooder.wait()
        stop(pidoc)
        listener.close()

