import subprocess
import sys

import numpy as np
import yaml
from rosgraph import Listener
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.cli.echo import TRUNCATE, message_to_dict, select_field, to_yaml
from pidoc_ros.ros.graph import LATCHED_QOS
from pidoc_ros.ros.messages import trajectory_msg

POINTS = 200


def trajectory():
    t = np.linspace(0.0, 2.0, POINTS)
    return trajectory_msg(t, np.array([np.sin(t), np.cos(t), -np.sin(t)]))


def test_yaml_follows_ros2_topic_echo():
    text = to_yaml(message_to_dict(trajectory()))
    document = yaml.safe_load(text)
    assert list(document) == ["header", "joint_names", "points"]
    assert document["joint_names"] == ["vdp"]
    assert len(document["points"]) == TRUNCATE + 1 and document["points"][-1] == "..."
    assert text.startswith("header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\n")
    assert "- positions:\n  - 0.0\n  velocities:\n  - 1.0\n" in text
    assert len(message_to_dict(trajectory(), None)["points"]) == POINTS


def test_field_selection():
    document = message_to_dict(trajectory())
    assert select_field(document, "header.stamp") == {"sec": 0, "nanosec": 0}
    try:
        select_field(document, "header.nope")
    except KeyError as error:
        assert "no field 'nope'" in error.args[0]
    else:
        raise AssertionError("an unknown field must be refused")


def echo(*args):
    return subprocess.run([sys.executable, "-m", "pidoc_ros.cli.echo", *args], capture_output=True,
                          text=True, timeout=60)


def test_echo_replays_a_latched_topic_to_a_late_reader():
    listener = Listener("latched_publisher")
    try:
        publisher = listener.node.create_publisher(JointTrajectory, "/pidoc/control", LATCHED_QOS)
        listener.subscribe(JointTrajectory, "/pidoc/control", LATCHED_QOS)
        publisher.publish(trajectory())
        # out and latched: a reader of the graph has it (echo is the late one)
        listener.wait_for(lambda messages: messages["/pidoc/control"], 30, "the trajectory")
        done = echo("/pidoc/control", "--once", "--timeout", "30")
        assert done.returncode == 0, done.stderr
        assert done.stdout.endswith("---\n")
        document = yaml.safe_load(done.stdout.split("---\n")[0])
        assert len(document["points"]) == TRUNCATE + 1
        full = echo("/pidoc/control", "--once", "--full-length", "--timeout", "30")
        assert len(yaml.safe_load(full.stdout.split("---\n")[0])["points"]) == POINTS
        field = echo("/pidoc/control", "--once", "--field", "joint_names", "--timeout", "30")
        assert field.stdout == "- vdp\n---\n"
    finally:
        listener.close()


def test_echo_gives_up_on_a_topic_nobody_publishes():
    done = echo("/nobody/here", "--timeout", "2")
    assert done.returncode == 1 and "no publisher of /nobody/here" in done.stderr
