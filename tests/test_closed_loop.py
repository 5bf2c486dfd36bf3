"""The closed loop on real processes: vdp_sim in lock-step with vdp_controller, a command
that never comes, and a reset."""
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph import Listener, start_node, statuses, stop_cleanly
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import seconds

DT, DURATION, AMPLITUDE = 0.01, 12.0, 2.0
SAMPLES = int(round(DURATION / DT)) + 1


@pytest.fixture
def listener():
    node = Listener()
    node.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    node.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    yield node
    node.close()


def test_lock_step_feedback_linearisation_tracks_the_desired_within_two_per_mille(listener):
    processes = {"vdp_controller": start_node("vdp_controller"),
                 "vdp_sim": start_node("vdp_sim", lockstep=True, real_time_factor=0.0,
                                       duration=DURATION, wait_for_subscribers=2)}
    try:
        messages = listener.wait_for(
            lambda m: any(s["state"] == "finished" for s in statuses(m, "vdp_sim: plant")),
            90, "the lock-step run to finish")
        listener.wait_for(lambda m: len(m["/vdp/charge"]) >= SAMPLES, 10, "every sample")
        sim = [s for s in statuses(messages, "vdp_sim: plant") if s["state"] == "finished"][-1]
        assert sim["commands_missed"] == "0" and sim["samples_published"] == str(SAMPLES)
        samples = listener.messages["/vdp/charge"]
        t = np.array([seconds(s.header.stamp) for s in samples])
        x = np.array([s.position[0] for s in samples])
        late = t >= 2 * math.pi
        rmse = math.sqrt(np.mean((x[late] - AMPLITUDE * np.sin(t[late])) ** 2))
        assert rmse <= 0.002 * AMPLITUDE
        assert samples[0].effort[0] == 0.0 and all(s.effort[0] != 0.0 for s in samples[1:])
        controller = listener.wait_for(
            lambda m: any(s["samples_answered"] == str(SAMPLES)
                          for s in statuses(m, "vdp_controller: control")), 10,
            "the controller's count")
        status = [s for s in statuses(controller, "vdp_controller: control")][-1]
        assert status["reference_missing"] == "0" and status["saturations"] == "0"
    finally:
        stop_cleanly(processes)


def test_a_missing_command_times_out_is_counted_and_the_sim_goes_on(listener):
    sim = start_node("vdp_sim", lockstep=True, lockstep_timeout=0.05, real_time_factor=0.0,
                     duration=0.2, wait_for_subscribers=1)
    try:
        messages = listener.wait_for(
            lambda m: any(s["state"] == "finished" for s in statuses(m, "vdp_sim: plant")),
            30, "the run without a controller to finish")
        status = [s for s in statuses(messages, "vdp_sim: plant") if s["state"] == "finished"][-1]
        assert status["samples_published"] == "21" and status["commands_missed"] == "20"
    finally:
        stop_cleanly({"vdp_sim": sim})


def test_a_reset_starts_a_new_episode_at_time_zero_from_the_initial_state(listener):
    sim = start_node("vdp_sim", x0=1.5, real_time_factor=20.0, wait_for_subscribers=1)
    try:
        listener.wait_for(lambda m: len(m["/vdp/charge"]) > 50, 30, "the first episode")
        client = listener.node.create_client(Trigger, "/vdp_sim/reset")
        assert client.wait_for_service(timeout_sec=10)
        before = len(listener.messages["/vdp/charge"])
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 10
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert future.result().success

        def restart(m):
            return next((s for s in m["/vdp/charge"][before:]
                         if seconds(s.header.stamp) == 0.0), None)
        first = restart(listener.wait_for(restart, 10, "a sample at t = 0 after the reset"))
        assert first.position[0] == 1.5 and first.velocity[0] == 0.0
    finally:
        stop_cleanly({"vdp_sim": sim})
