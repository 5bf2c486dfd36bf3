"""pidoc-record as a real process on a real graph, its bag read back with rosbags."""
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from rosgraph import Listener, start_node, status_values, statuses, stop
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.cli.processes import STOP_GRACE_S, tie_to_parent
from pidoc_ros.nodes.recorder.node import TYPESTORE
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, FORCE_QOS, LATCHED_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import nanoseconds, to_time, trajectory_msg

pytestmark = pytest.mark.graph

DT, DURATION = 0.01, 15.0
SAMPLES = int(round(DURATION / DT)) + 1
FORCES = (0.5, -0.25, 0.125)
WAIT_S = 60.0
RECORDER_STATUS = "pidoc_record: recording"


def recorder(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pidoc_ros.nodes.recorder.node", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=tie_to_parent, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_until(condition, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {WAIT_S} s waiting for {what}"
        time.sleep(0.05)


def trajectory() -> JointTrajectory:
    t = np.linspace(0.0, 1.0, 50)
    return trajectory_msg(t, np.array([np.sin(t), np.cos(t), -np.sin(t)]))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A latched trajectory and a latched model published before the recorder starts, the
    simulator at full speed that waits for it, and forces on a topic that appears once the
    samples are all out; the simulator stopped, then the recorder."""
    bag = tmp_path_factory.mktemp("record") / "bag"
    listener = Listener("record_test")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    latched = listener.node.create_publisher(JointTrajectory, "/pidoc/control", LATCHED_QOS)
    latched.publish(trajectory())
    model = listener.node.create_publisher(DiagnosticArray, "/pidoc/model", LATCHED_QOS)
    model.publish(model_array())
    started = time.time_ns()
    processes = {"pidoc_record": recorder(str(bag))}
    try:
        processes["vdp_sim"] = start_node("vdp_sim", dt=DT, duration=DURATION,
                                          real_time_factor=0.0, wait_for_subscribers=1)
        listener.wait_for(lambda m: any(s["state"] == "finished" for s in
                                        statuses(m, "vdp_sim: plant")), WAIT_S,
                          "the simulator to finish")
        forces = listener.node.create_publisher(Float64, "/vdp/force", FORCE_QOS)
        wait_until(lambda: forces.get_subscription_count() >= 2, "the recorder on /vdp/force")
        for value in FORCES:
            forces.publish(Float64(data=value))
        for publisher in (latched, model, forces):
            assert publisher.wait_for_all_acked(Duration(seconds=WAIT_S))
        sim = stop(processes.pop("vdp_sim"), timeout=sum(STOP_GRACE_S))
        code, output = stop(processes.pop("pidoc_record"), timeout=sum(STOP_GRACE_S))
        stopped = time.time_ns()
        listener.wait_for(lambda m: any(s["state"] == "closed" for s in
                                        statuses(m, RECORDER_STATUS)), WAIT_S,
                          "the recorder's last status")
        yield {"bag": bag, "code": code, "output": output, "sim": sim,
               "span": (started, stopped), "diagnostics": listener.messages}
    finally:
        for process in processes.values():
            stop(process)
        listener.close()


def model_array() -> DiagnosticArray:
    return diagnostic_array(to_time(0.0), [diagnostic_status(
        "pidoc: model", "OK", "identified", {"mu_pinn": repr(1.25)})])


def read_back(bag):
    """{topic: [(receive time, serialized bytes, message), ...]} and the connections."""
    with Reader(bag) as reader:
        messages = {c.topic: [] for c in reader.connections}
        for connection, timestamp, data in reader.messages():
            messages[connection.topic].append(
                (timestamp, bytes(data), TYPESTORE.deserialize_cdr(data, connection.msgtype)))
        return messages, {c.topic: c for c in reader.connections}


def test_the_recorder_and_the_simulator_stop_cleanly(recording):
    for code, output in (recording["sim"], (recording["code"], recording["output"])):
        assert code == 0, output
        assert "Traceback" not in output, output


@pytest.mark.parametrize("topic", ["/vdp/charge", "/vdp/truth"])
def test_every_sample_the_simulator_published_is_in_the_bag_in_order(recording, topic):
    messages, _ = read_back(recording["bag"])
    samples = [msg for _, _, msg in messages[topic]]
    # the simulator's last status, in the bag too: it was stopped before the recorder
    plant = [status_values(s) for _, _, array in messages["/diagnostics"] for s in array.status
             if s.name == "vdp_sim: plant"]
    assert int(plant[-1]["samples_published"]) == len(samples) == SAMPLES
    stamps = np.array([nanoseconds(s.header.stamp) for s in samples])
    assert np.all(np.diff(stamps) > 0)
    np.testing.assert_allclose(stamps * 1e-9, DT * np.arange(SAMPLES), rtol=0, atol=1e-9)
    assert all(s.name == ["vdp"] and len(s.position) == 1 for s in samples)


def test_metadata_counts_equal_what_is_read_back(recording):
    messages, _ = read_back(recording["bag"])
    metadata = yaml.safe_load((recording["bag"] / "metadata.yaml").read_text())
    information = metadata["rosbag2_bagfile_information"]
    listed = {t["topic_metadata"]["name"]: t["message_count"]
              for t in information["topics_with_message_count"]}
    assert listed == {topic: len(found) for topic, found in messages.items()}
    assert information["message_count"] == sum(listed.values())
    assert information["storage_identifier"] == "mcap"
    assert information["relative_file_paths"] == ["bag.mcap"]


def test_a_latched_topic_and_one_that_appears_later_are_recorded_as_published(recording):
    messages, _ = read_back(recording["bag"])
    [(_, data, control)] = messages["/pidoc/control"]
    # the bytes as they came, which rclpy reads as it sent them (CDR padding is not compared)
    assert deserialize_message(data, JointTrajectory) == trajectory()
    assert len(control.points) == 50 and control.joint_names == ["vdp"]
    assert [msg.data for _, _, msg in messages["/vdp/force"]] == list(FORCES)
    [(_, data, _)] = messages["/pidoc/model"]
    assert deserialize_message(data, DiagnosticArray) == model_array()
    assert "/vdp/command" not in messages and "/pidoc/desired" not in messages    # no publisher


def test_each_topic_keeps_its_type_and_the_qos_its_publishers_offered(recording):
    _, connections = read_back(recording["bag"])
    expected = {"/vdp/charge": ("sensor_msgs/msg/JointState", "reliable", "volatile"),
                "/vdp/truth": ("sensor_msgs/msg/JointState", "reliable", "volatile"),
                "/pidoc/model": ("diagnostic_msgs/msg/DiagnosticArray", "reliable",
                                 "transient_local"),
                "/pidoc/control": ("trajectory_msgs/msg/JointTrajectory", "reliable",
                                   "transient_local"),
                "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", "reliable",
                                 "transient_local"),
                "/clock": ("rosgraph_msgs/msg/Clock", "best_effort", "volatile"),
                "/vdp/force": ("std_msgs/msg/Float64", "reliable", "volatile")}
    for topic, (type_name, reliability, durability) in expected.items():
        connection = connections[topic]
        assert connection.msgtype == type_name
        assert connection.digest == TYPESTORE.hash_rihs01(type_name)
        offered = connection.ext.offered_qos_profiles
        assert offered and all(q.reliability.name.lower() == reliability and
                               q.durability.name.lower() == durability for q in offered), topic


def test_messages_are_stamped_with_the_time_they_were_received(recording):
    messages, _ = read_back(recording["bag"])
    started, stopped = recording["span"]
    for topic, found in messages.items():
        times = [timestamp for timestamp, _, _ in found]
        assert started <= min(times) and max(times) <= stopped, topic


def test_the_recorder_reports_every_message_received_as_written(recording):
    final = [s for s in statuses(recording["diagnostics"], RECORDER_STATUS)
             if s["state"] == "closed"][-1]
    assert final["messages_unwritten"] == "0"
    assert final["messages_written"] == final["messages_received"]
    assert final["/vdp/charge"] == final["/vdp/truth"] == str(SAMPLES)
    last_line = recording["output"].strip().splitlines()[-1]
    assert "every message received was written" in last_line
    assert f"/vdp/charge {SAMPLES}" in last_line
    assert "not recorded: /vdp/command (no publisher)" in last_line
    assert "never received" not in last_line and "missed /vdp/charge" not in final


def test_a_recorder_that_joins_late_says_how_many_samples_it_never_received(tmp_path):
    """The simulator is already publishing when the recorder starts: the bag lacks the
    first samples, and the recorder says so, counted from the stamps."""
    bag = tmp_path / "bag"
    listener = Listener("late_record_test")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    processes = {"vdp_sim": start_node("vdp_sim", dt=DT, real_time_factor=1.0,
                                       wait_for_subscribers=1)}

    def closed(messages):
        return [s for s in statuses(messages, RECORDER_STATUS) if s["state"] == "closed"]
    try:
        listener.wait_for(lambda m: len(m["/vdp/charge"]) >= 50, WAIT_S, "the first samples")
        processes["pidoc_record"] = recorder(str(bag), "/vdp/charge")
        listener.wait_for(lambda m: any(int(s.get("/vdp/charge", 0)) >= 20 for s in
                                        statuses(m, RECORDER_STATUS)), WAIT_S,
                          "the recorder to write samples")
        stop(processes.pop("vdp_sim"))
        code, output = stop(processes.pop("pidoc_record"), timeout=sum(STOP_GRACE_S))
        final = closed(listener.wait_for(closed, WAIT_S, "the recorder's last status"))[-1]
    finally:
        for process in processes.values():
            stop(process)
        listener.close()
    messages, _ = read_back(bag)
    first = nanoseconds(messages["/vdp/charge"][0][2].header.stamp) * 1e-9
    missed = round(first / DT)
    assert missed >= 50 and code == 0, output
    assert final["missed /vdp/charge"] == str(missed)
    assert (f"never received, by their stamps (the recorder joined late, or they were lost): "
            f"/vdp/charge: about {missed} missed ({missed} before its first stamp "
            f"(t = {first:.4g} s))") in output.strip().splitlines()[-1]


def test_an_existing_out_dir_is_refused_in_one_line(tmp_path):
    (tmp_path / "bag").mkdir()
    done = subprocess.run([sys.executable, "-m", "pidoc_ros.nodes.recorder.node",
                           str(tmp_path / "bag")], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "exists already" in done.stderr, done.stderr
    assert list((tmp_path / "bag").iterdir()) == []


def test_an_out_dir_that_cannot_be_made_is_refused_in_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    done = subprocess.run([sys.executable, "-m", "pidoc_ros.nodes.recorder.node",
                           str(tmp_path / "file" / "bag")], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "it is not a directory" in done.stderr, done.stderr
