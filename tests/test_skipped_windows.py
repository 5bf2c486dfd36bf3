"""Windows that fill faster than pidoc trains them: skipped, said so, and numbered as filled."""
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph import Listener, start_node, statuses, stop
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, RESULT_READER_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import to_time

pytestmark = pytest.mark.graph

WINDOW, HOP, SAMPLES, DT = 2000, 10, 2200, 0.01
FILLED = (SAMPLES - WINDOW) // HOP + 1         # 21 windows, all within a tenth of a second
STATUS = "pidoc: training"


def sample(t: float) -> JointState:
    msg = JointState(name=["vdp"], position=[2 * math.sin(t)], velocity=[2 * math.cos(t)],
                     effort=[0.0])
    msg.header.stamp = to_time(t)
    return msg


def test_windows_that_come_while_one_trains_are_skipped_with_a_warning_and_the_reason():
    # 200 iterations on 2000 points take a second or more; the windows after the first fill
    # while it trains, and of those only the newest waits
    pidoc = start_node("pidoc", window=WINDOW, hop=HOP, max_iter=200, threads=1,
                       wait_for_readers=1)
    listener = Listener()
    try:
        listener.subscribe(JointTrajectory, "/pidoc/control", RESULT_READER_QOS)
        listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        samples = listener.node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
        listener.wait_for(lambda m: samples.get_subscription_count() >= 1, 30, "pidoc to match")
        for k in range(SAMPLES):
            samples.publish(sample(k * DT))

        def all_accounted(m):
            done = [s for s in statuses(m, STATUS) if s["windows_filled"] == str(FILLED)
                    and s["state"] == "buffering" and s["windows_waiting"] == "0"
                    and int(s["windows_published"]) + int(s["windows_skipped"]) == FILLED]
            return done and len(m["/pidoc/control"]) == int(done[-1]["windows_published"])
        messages = listener.wait_for(all_accounted, 60, f"{FILLED} windows trained or skipped")
        assert int(statuses(messages, STATUS)[-1]["windows_skipped"]) > 0
        # trajectories carry pidoc's window numbers, as filled: the first, maybe some that
        # came as one run ended, and the last (the newest waiting when the one before ended)
        numbers = [int(m.header.frame_id.removeprefix("window_"))
                   for m in messages["/pidoc/control"]]
        assert numbers[0] == 0 and numbers[-1] == FILLED - 1 and numbers == sorted(numbers)
        warned = [s for array in messages["/diagnostics"] for s in array.status
                  if s.name == STATUS and s.level == DiagnosticStatus.WARN]
        assert warned and all("windows skipped (training is slower than the windows arrive)"
                              in s.message for s in warned)
    finally:
        code, output = stop(pidoc)
        listener.close()
    assert code == 0, output
    assert "window 1 skipped: window 2 filled before training could start on it" in output
    assert "raise hop, lower max_iter, or feed the samples slower" in output
