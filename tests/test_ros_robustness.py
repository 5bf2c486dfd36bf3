"""Bad input, diverging runs, refused parameters and signals: counted, reported, never fatal."""
import math
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph import listening, reply, start_node, statuses, stop
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, LATCHED_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import seconds, to_time


@pytest.fixture
def listener():
    with listening((DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS),
                   (JointTrajectory, "/pidoc/control", LATCHED_QOS)) as node:
        yield node


def sample(t, position=(1.0,), velocity=(0.0,)):
    msg = JointState(name=["vdp"], position=list(position), velocity=list(velocity))
    msg.header.stamp = to_time(t)
    return msg


def publish_when_matched(listener, messages):
    publisher = listener.node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
    deadline = time.monotonic() + 20
    while publisher.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "pidoc never subscribed to /vdp/charge"
        time.sleep(0.05)
    for msg in messages:
        publisher.publish(msg)
    return publisher


def last_pidoc_status(listener, predicate, timeout, what):
    messages = listener.wait_for(
        lambda m: any(predicate(s) for s in statuses(m, "pidoc: training")), timeout, what)
    return [s for s in statuses(messages, "pidoc: training") if predicate(s)][-1]


@pytest.mark.graph
def test_bad_samples_are_dropped_and_counted_and_a_restart_begins_a_new_buffer(listener):
    pidoc = start_node("pidoc", layers=1, neurons=4, window=40, hop=40, max_iter=5)
    good = [sample(0.1 * k, (math.sin(0.1 * k),)) for k in range(30)]
    bad = [sample(3.0, (math.nan,)), sample(3.1, (1.0,), (math.inf,)), sample(3.2, ()),
           sample(3.3, (1.0,), (0.0, 1.0)), sample(2.9, (1.0,))]       # 2.9 == last good stamp
    restarted = [sample(0.05 * k, (math.cos(0.05 * k),)) for k in range(40)]
    publish_when_matched(listener, good + bad + restarted)
    status = last_pidoc_status(listener, lambda s: s.get("windows_published") == "1", 60,
                               "the window after the restart")
    assert status["samples_accepted"] == str(30 + 40)
    assert status["dropped_not_finite"] == "2"
    assert status["dropped_malformed"] == "2"
    assert status["dropped_duplicate_stamp"] == "1"
    assert status["dropped_discarded_on_restart"] == "30"
    assert status["buffer_restarts"] == "1"
    assert status["samples_dropped"] == str(2 + 2 + 1 + 30)
    control = listener.messages["/pidoc/control"][-1]
    assert seconds(control.header.stamp) == 0.0 and len(control.points) == 40
    assert pidoc.poll() is None
    code, output = stop(pidoc)
    assert code == 0 and "Traceback" not in output


@pytest.mark.graph
def test_a_diverging_run_publishes_nothing_reports_error_and_the_node_goes_on(listener):
    # finite, and within a bound raised for the test, but not in float32
    pidoc = start_node("pidoc", layers=1, neurons=4, window=20, hop=20, max_iter=5,
                       sample_bound=1e40)
    huge = [sample(0.1 * k, (1e39,)) for k in range(20)]
    fine = [sample(2.0 + 0.1 * k, (math.sin(0.1 * k),)) for k in range(20)]
    publisher = publish_when_matched(listener, huge)
    status = last_pidoc_status(listener, lambda s: s.get("windows_filled") == "1"
                               and s["state"] == "buffering", 60, "the diverged window")
    errors = [s for array in listener.messages["/diagnostics"] for s in array.status
              if s.name == "pidoc: training" and s.level == s.ERROR]
    assert errors and "TrainingDiverged" in errors[-1].message
    assert status["windows_published"] == "0" and not listener.messages["/pidoc/control"]
    for msg in fine:
        publisher.publish(msg)
    last_pidoc_status(listener, lambda s: s.get("windows_published") == "1", 60,
                      "the next window, trained")
    code, output = stop(pidoc)
    assert code == 0 and "Traceback" not in output


@pytest.mark.graph
def test_a_training_run_can_be_cancelled(listener):
    # float64: in float32 L-BFGS-B may stop within a tenth of a second on a step that leaves
    # the rounded loss unchanged (67 iterations on this window on the C kernel), before a
    # status has seen it train; in float64 this window trains for seconds
    pidoc = start_node("pidoc", layers=4, neurons=30, window=2000, hop=2000, dtype="float64")
    try:
        publish_when_matched(listener, [sample(0.01 * k, (math.sin(0.01 * k),))
                                        for k in range(2000)])
        last_pidoc_status(listener, lambda s: s["state"] == "training", 60, "training to start")
        client = listener.node.create_client(Trigger, "/pidoc/cancel")
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 10
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert future.result().success
        status = last_pidoc_status(listener, lambda s: s.get("stop_reason") == "cancelled",
                                   20, "the cancelled run")
        assert status["windows_published"] == "0"
    finally:
        code, output = stop(pidoc)
    assert code == 0 and "Traceback" not in output


@pytest.mark.graph
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_every_node_exits_cleanly_on_a_signal_even_while_training(listener, sig):
    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    processes = {"pidoc_monitor": start_node("pidoc_monitor"),
                 "pidoc": start_node("pidoc", window=1500, hop=1500),
                 "vdp_sim": start_node("vdp_sim", real_time_factor=0.0, wait_for_subscribers=3)}
    try:
        last_pidoc_status(listener, lambda s: s["state"] == "training", 60, "pidoc to train")
        for name in list(processes):
            started = time.monotonic()
            code, output = stop(processes.pop(name), sig)
            took = time.monotonic() - started
            assert code == 0, f"{name} on {sig.name}: exit {code} after {took:.1f} s\n{output}"
            assert "Traceback" not in output, output
    finally:
        for process in processes.values():
            stop(process)


@pytest.mark.graph
def test_nodes_read_a_params_file(listener):
    import subprocess
    import sys
    from pathlib import Path

    from rclpy.parameter_client import AsyncParameterClient
    from rosgraph import NODES

    params_file = Path(__file__).resolve().parent.parent / "config" / "benchmark.yaml"
    process = subprocess.Popen([sys.executable, "-m", NODES["pidoc"], "--ros-args",
                                "--params-file", str(params_file), "-p", "lam:=10.0"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    try:
        client = AsyncParameterClient(listener.node, "pidoc")
        assert client.wait_for_services(timeout_sec=20.0)
        window, lam, x0, warm_start = reply(
            lambda: client.get_parameters(["window", "lam", "x0", "warm_start"])).values
        assert window.integer_value == 3000 and lam.double_value == 10.0
        assert math.isnan(x0.double_value) and warm_start.bool_value is True
    finally:
        code, output = stop(process)
    assert code == 0 and "Traceback" not in output


@pytest.mark.graph
def test_force_is_held_then_released_and_bad_forces_are_counted(listener):
    from std_msgs.msg import Float64

    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    sim = start_node("vdp_sim", real_time_factor=5.0, force_timeout=0.5, wait_for_subscribers=1)
    force = listener.node.create_publisher(Float64, "/vdp/force", 10)
    listener.wait_for(lambda m: len(m["/vdp/charge"]) > 10, 30, "samples")
    deadline = time.monotonic() + 20
    while force.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "vdp_sim never subscribed to /vdp/force"
        time.sleep(0.05)
    force.publish(Float64(data=0.5))
    listener.wait_for(lambda m: forced(m) is not None, 30, "a sample under the force")
    force.publish(Float64(data=math.nan))              # refused: the 0.5 stays, then expires
    listener.wait_for(lambda m: released(m), 30, "the force released after force_timeout")
    status = listener.wait_for(
        lambda m: any(s.get("forces_rejected") == "1" for s in statuses(m, "vdp_sim: plant")),
        10, "the rejected force to be reported")
    assert status
    code, output = stop(sim)
    assert code == 0 and "Traceback" not in output


def forced(messages) -> int | None:
    """The index of the first sample taken under the force 0.5, if one has come."""
    efforts = [list(msg.effort) for msg in messages["/vdp/charge"]]
    return efforts.index([0.5]) if [0.5] in efforts else None


def released(messages) -> bool:
    """After the samples under 0.5 (never under the refused NaN), one back at 0."""
    first = forced(messages)
    efforts = [list(msg.effort) for msg in messages["/vdp/charge"][first:]]
    return [0.0] in efforts and all(effort in ([0.5], [0.0]) for effort in efforts)


class FailingPublisher:
    topic_name = "/vdp/charge"

    def __init__(self, error):
        self.error = error

    def publish(self, msg):
        raise self.error


def test_only_back_pressure_holds_a_message_back_other_failures_are_counted_apart():
    from rclpy._rclpy_pybind11 import RCLError

    from pidoc_ros.ros.flow import PublishFailures, try_publish

    failures = PublishFailures()
    full = RCLError("Failed to publish: cannot publish data, at /project/src/rmw_publish.cpp:66")
    assert try_publish(FailingPublisher(full), None, failures) is False
    assert failures.count == 0
    gone = RCLError("publisher's context is invalid, at ./src/rcl/publisher.c:393")
    assert try_publish(FailingPublisher(gone), None, failures) is True
    assert failures.count == 1
    assert failures.last == "/vdp/charge: publisher's context is invalid, at " \
                            "./src/rcl/publisher.c:393"
