import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import Listener
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.cli.echo import (
    TRUNCATE,
    field_problem,
    message_to_dict,
    select_field,
    to_yaml,
)
from pidoc_ros.lifecycle import ExitCode
from pidoc_ros.ros.graph import LATCHED_QOS
from pidoc_ros.ros.messages import trajectory_msg
from pidoc_ros.ros.topics import offered_by_all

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


def test_field_selection_and_the_fields_a_type_has_not():
    document = message_to_dict(trajectory())
    assert select_field(document, "header.stamp") == {"sec": 0, "nanosec": 0}
    assert field_problem(JointTrajectory, "header.stamp.sec") is None
    assert field_problem(JointTrajectory, "header.nope") == (
        "no field 'nope' in JointTrajectory.header (its fields: stamp, frame_id)")
    assert field_problem(JointTrajectory, "points.positions") == (
        "JointTrajectory.points is a list, with no field 'positions'")


def echo(*args):
    return subprocess.run([sys.executable, "-m", "pidoc_ros.cli.echo", *args], capture_output=True,
                          text=True, timeout=60)


@pytest.mark.graph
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
        wrong = echo("/pidoc/control", "--once", "--field", "header.nope", "--timeout", "30")
        assert (wrong.returncode, wrong.stdout) == (ExitCode.BAD_START, "")
        assert wrong.stderr == ("pidoc-echo: --field header.nope: no field 'nope' in "
                                "JointTrajectory.header (its fields: stamp, frame_id)\n")
    finally:
        listener.close()


def test_a_policy_only_some_publishers_offer_is_not_asked_for_and_that_is_said():
    def publishers(*reliabilities):
        return [SimpleNamespace(qos_profile=QoSProfile(depth=1, reliability=r))
                for r in reliabilities]

    said = []
    reliable, best_effort = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
    assert offered_by_all(publishers(reliable, reliable), "reliability", reliable, "lost",
                          said.append)
    assert not offered_by_all(publishers(best_effort), "reliability", reliable, "lost",
                              said.append)
    assert said == []
    assert not offered_by_all(publishers(reliable, best_effort), "reliability", reliable,
                              "some may be lost", said.append)
    assert said == ["1 of 2 publishers offer reliability reliable; reading at the others' "
                    "level, so some may be lost"]


@pytest.mark.graph
def test_echo_gives_up_on_a_topic_nobody_publishes():
    done = echo("/nobody/here", "--timeout", "2")
    assert done.returncode == 1 and "no publisher of /nobody/here" in done.stderr
