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

from pidoc_ros.core.control import Gains, control, desired_reference
from pidoc_ros.ros.graph import COMMAND_QOS, DIAGNOSTICS_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import seconds

pytestmark = pytest.mark.graph

DT, DURATION, AMPLITUDE = 0.01, 12.0, 2.0
SAMPLES = int(round(DURATION / DT)) + 1


@pytest.fixture
def listener():
    node = Listener()
    node.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    node.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    node.subscribe(JointState, "/vdp/command", COMMAND_QOS)
    yield node
    node.close()


def test_lock_step_feedback_linearisation_tracks_the_desired_within_two_per_mille(listener):
    """From I = (1, 0) the error starts at e0 = -1, e0' = 2 and on the exact model decays as
    e'' + 10 e' + 25 e = 0 does: e = (-1 - 3 t) exp(-5 t). The zero-order hold of each
    command over dt = 0.01 s shifts it by at most 0.005 (0.003 in the stepper alone)."""
    # the commands' readers: the simulator and this test, which checks every one
    processes = {"vdp_controller": start_node("vdp_controller", wait_for_readers=2),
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
        early = t <= 3.0
        predicted = (-1.0 - 3.0 * t[early]) * np.exp(-5.0 * t[early])
        np.testing.assert_allclose(AMPLITUDE * np.sin(t[early]) - x[early], predicted, atol=0.005)
        assert samples[0].effort[0] == 0.0 and all(s.effort[0] != 0.0 for s in samples[1:])
        commands = listener.wait_for(lambda m: len(m["/vdp/command"]) >= SAMPLES, 10,
                                     "every command")["/vdp/command"]
        # each command answers its sample and says what it followed: r = 2 sin t, r' = 2 cos t
        assert [seconds(c.header.stamp) for c in commands] == list(t)
        np.testing.assert_allclose([c.position[0] for c in commands], AMPLITUDE * np.sin(t),
                                   atol=1e-12)
        np.testing.assert_allclose([c.velocity[0] for c in commands], AMPLITUDE * np.cos(t),
                                   atol=1e-12)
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


def test_the_controller_takes_samples_only_once_its_commands_have_a_reader():
    """Discovery may match a sample's publisher before the command's subscriber: had the
    controller answered then, that command would be lost (and a lock-step simulator wait)."""
    listener = Listener("test_late_command")
    controller = start_node("vdp_controller")
    try:
        listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        publisher = listener.node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
        listener.wait_for(lambda m: statuses(m, "vdp_controller: control"), 20,
                          "the controller to be up")
        assert publisher.get_subscription_count() == 0
        listener.subscribe(JointState, "/vdp/command", COMMAND_QOS)
        deadline = time.monotonic() + 20
        while publisher.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the controller did not subscribe"
            time.sleep(0.05)
        sample = JointState(name=["vdp"], position=[1.0], velocity=[0.0])
        sample.header.stamp.nanosec = 10_000_000
        publisher.publish(sample)
        command = listener.wait_for(lambda m: m["/vdp/command"], 20,
                                    "the command")["/vdp/command"][0]
        assert seconds(command.header.stamp) == 0.01
        expected, _ = control("feedback_linearization", desired_reference(0.01, AMPLITUDE),
                              1.0, 0.0, Gains())
        assert command.effort[0] == pytest.approx(expected, rel=1e-12)
        assert command.position[0] == pytest.approx(AMPLITUDE * math.sin(0.01), rel=1e-12)
    finally:
        try:
            stop_cleanly({"vdp_controller": controller})
        finally:
            listener.close()
