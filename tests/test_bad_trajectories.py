"""The catalogue of bad trajectories and commands (see test_bad_inputs): pidoc_monitor and a
trajectory-following vdp_controller refuse each with its reason, count it on their status,
live, and take the good trajectory sent after it.

One graph in a namespace of its own: this test publishes the samples (once), the
trajectories on pidoc/control and pidoc/desired, and commands on vdp/command.
"""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph import (
    Listener,
    assert_alive,
    count,
    latest_status,
    start_node,
    stop_cleanly_together,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.online.samples import CONFIRM_SAMPLES
from pidoc_ros.ros.graph import COMMAND_QOS, DIAGNOSTICS_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import to_time, trajectory_msg

pytestmark = pytest.mark.graph

NS, DT, AMPLITUDE, START = "/bad_trajectories", 0.01, 2.0, 100.0
SAMPLES, POINTS = 40, 11              # the samples sent; the points of a good trajectory
WAIT_S = 30.0
MONITOR, CONTROLLER = "bad_trajectories/pidoc_monitor", "bad_trajectories/vdp_controller"
INPUT, CONTROL = f"{MONITOR}: input", f"{CONTROLLER}: control"
# a writer deep enough that a bad trajectory is never overwritten by the good one after it
WRITER_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def sample(t: float) -> JointState:
    msg = JointState(name=["vdp"], position=[AMPLITUDE * math.sin(t)],
                     velocity=[AMPLITUDE * math.cos(t)], effort=[0.0])
    msg.header.stamp = to_time(t)
    return msg


def good(window: int, start: float = START, points: int = POINTS,
         amplitude: float = AMPLITUDE) -> JointTrajectory:
    """x_D on `points` sample times from `start`, numbered `window`."""
    t = start + DT * np.arange(points)
    values = amplitude * np.array([np.sin(t), np.cos(t), -np.sin(t)])
    return trajectory_msg(t, values, window)


def edited(edit):
    def make(window):
        msg = good(window)
        edit(msg)
        return msg
    return make


def point_field(field, index, value):
    return edited(lambda msg: setattr(msg.points[index], field, value))


class Graph:
    def __init__(self, listener, processes):
        self.listener, self.processes = listener, processes
        node = listener.node
        self.charge = node.create_publisher(JointState, f"{NS}/vdp/charge", SAMPLE_QOS)
        self.command = node.create_publisher(JointState, f"{NS}/vdp/command", COMMAND_QOS)
        self.topics = {kind: node.create_publisher(JointTrajectory, f"{NS}/pidoc/{kind}",
                                                   WRITER_QOS)
                       for kind in ("control", "desired")}
        self.window = 0

    def latest(self) -> dict:
        return {node: latest_status(self.listener.messages, name)
                for node, name in (("monitor", INPUT), ("controller", CONTROL))}

    def settled(self, predicate, what) -> dict:
        try:
            self.listener.wait_for(lambda _m: predicate(self.latest()), WAIT_S, what)
        except AssertionError as error:
            raise AssertionError(f"{error}; latest statuses: {self.latest()}") from None
        assert_alive(self.processes)
        return self.latest()

    def publish(self, kind, msg) -> None:
        self.topics[kind].publish(msg)

    def next_window(self) -> int:
        self.window += 1
        return self.window


@pytest.fixture(scope="module")
def graph():
    listener = Listener("test_bad_trajectories")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    processes = {"pidoc_monitor": start_node("pidoc_monitor", namespace=NS),
                 "vdp_controller": start_node("vdp_controller", namespace=NS,
                                              reference="trajectory")}
    try:
        g = Graph(listener, processes)
        listener.wait_for(lambda _m: g.charge.get_subscription_count() >= 2
                          and all(p.get_subscription_count() for p in g.topics.values()),
                          WAIT_S, "the monitor and the controller to subscribe")
        g.settled(lambda s: s["controller"], "the controller's status")
        g.before_samples_level = statuses_levels(listener, CONTROL)[-1]
        for k in range(SAMPLES):
            g.charge.publish(sample(START + k * DT))
        g.settled(lambda s: count(s["monitor"], "samples_accepted") == SAMPLES
                  and count(s["monitor"], "commands_received") == SAMPLES
                  and count(s["controller"], "samples_answered") == SAMPLES,
                  "both to take every sample, and the monitor every answer")
        yield g
    finally:
        stop_cleanly_together(processes)
        listener.close()


def statuses_levels(listener, name) -> list[tuple[int, str]]:
    return [(s.level, s.message) for array in listener.messages["/diagnostics"]
            for s in array.status if s.name == name]


def rejected(status: dict) -> dict[str, int]:
    prefix = "trajectories_rejected_"
    return {k.removeprefix(prefix): int(v) for k, v in status.items() if k.startswith(prefix)}


def rises(after: dict, before: dict) -> dict[str, int]:
    return {k: n - before.get(k, 0) for k, n in after.items() if n - before.get(k, 0)}


def stamp(sec, nanosec):
    return edited(lambda msg: setattr(msg.header, "stamp", Time(sec=sec, nanosec=nanosec)))


def times_from_start(offsets):
    def edit(msg):
        for point, (sec, nanosec) in zip(msg.points, offsets):
            point.time_from_start = DurationMsg(sec=sec, nanosec=nanosec)
    return edited(edit)


def truncated(msg):
    del msg.points[3:]


# (id, the bad message's kinds, how it is made from its window number, its reason at the
# monitor, at a following controller (None: it takes it))
CASES = [
    ("no_points", ("control", "desired"), edited(lambda m: m.points.clear()), "no_points",
     "no_points"),
    ("wrong_joint", ("control", "desired"), edited(lambda m: setattr(m, "joint_names",
                                                                     ["other"])),
     "no_joint", "no_joint"),
    ("no_joint_names", ("control",), edited(lambda m: setattr(m, "joint_names", [])),
     "no_joint", "no_joint"),
    ("positions_longer_than_joints", ("control",), point_field("positions", 4, [1.0, 2.0]),
     "malformed", "malformed"),
    ("no_accelerations", ("control", "desired"), point_field("accelerations", 0, []),
     "malformed", "malformed"),
    ("position_nan", ("control", "desired"), point_field("positions", 2, [math.nan]),
     "not_finite", "not_finite"),
    ("velocity_inf", ("control",), point_field("velocities", 5, [math.inf]), "not_finite",
     "not_finite"),
    ("time_from_start_going_back", ("control", "desired"),
     times_from_start([(0, 0), (0, 20_000_000), (0, 10_000_000)]), "time_not_increasing",
     "time_not_increasing"),
    ("time_from_start_repeated", ("control",), times_from_start([(0, 0), (0, 0)]),
     "time_not_increasing", "time_not_increasing"),
    ("time_from_start_nanoseconds_1e9", ("control",), times_from_start([(0, 1_000_000_000)]),
     "bad_stamp", "bad_stamp"),
    ("stamp_negative", ("control", "desired"), stamp(-1, 0), "bad_stamp", "bad_stamp"),
    ("stamp_far_ahead", ("control", "desired"), stamp(1_000_000, 0), "ahead_of_samples",
     "ahead_of_samples"),
    ("stamp_far_behind", ("control", "desired"), stamp(1, 0), "behind_samples", None),
    ("desired_of_zero_amplitude", ("desired",), lambda w: good(w, amplitude=0.0),
     "zero_amplitude", None),
]


@pytest.mark.parametrize("kinds, make, monitor_reason, controller_reason",
                         [pytest.param(*case[1:], id=case[0]) for case in CASES])
def test_a_bad_trajectory_is_refused_counted_and_the_good_one_after_it_taken(
        graph, kinds, make, monitor_reason, controller_reason):
    before = graph.latest()
    window = graph.next_window()
    for kind in kinds:
        graph.publish(kind, make(window))
    bad_control = "control" in kinds
    taken_by_controller = 1 + (bad_control and controller_reason is None)
    window = graph.next_window()
    for kind in ("control", "desired"):
        graph.publish(kind, good(window))
    received = {"monitor": 2, "controller": taken_by_controller}
    after = graph.settled(lambda s: all(
        count(s[node], "trajectories_received") >= count(before[node], "trajectories_received")
        + n for node, n in received.items()), "the good trajectories taken")
    expected = {"monitor": {monitor_reason: len(kinds)},
                "controller": {controller_reason: 1} if bad_control and controller_reason
                else {}}
    for node in ("monitor", "controller"):
        assert rises(rejected(after[node]), rejected(before[node])) == expected[node], node
        assert count(after[node], "trajectories_received") \
            == count(before[node], "trajectories_received") + received[node], node
    # the good pair is reported
    graph.settled(lambda s: count(s["monitor"], "reports") >= count(before["monitor"],
                                                                    "reports") + 1,
                  "the good pair's report")


def test_a_control_and_desired_of_mismatched_lengths_are_refused_both(graph):
    before = graph.latest()
    window = graph.next_window()
    graph.publish("control", good(window))
    graph.publish("desired", good(window, points=POINTS - 3))
    after = graph.settled(lambda s: count(s["monitor"], "trajectories_rejected")
                          >= count(before["monitor"], "trajectories_rejected") + 2,
                          "the pair refused")
    assert rises(rejected(after["monitor"]), rejected(before["monitor"])) \
        == {"mismatched_points": 2}
    assert count(after["monitor"], "reports") == count(before["monitor"], "reports")


def command(t: float, name=("vdp",), position=(0.5,), stamp=None) -> JointState:
    msg = JointState(name=list(name), position=list(position), effort=[0.0])
    msg.header.stamp = to_time(t) if stamp is None else stamp
    return msg


def commands_dropped(status: dict) -> dict[str, int]:
    prefix = "commands_dropped_"
    return {k.removeprefix(prefix): int(v) for k, v in status.items() if k.startswith(prefix)}


class CommandStream:
    """Good commands after the samples' answers, one every DT."""
    next = SAMPLES


@pytest.mark.parametrize("make, reason", [
    (lambda t: command(t, name=["other"]), "no_joint"),
    (lambda t: command(t, position=[0.5, 1.0]), "malformed"),
    (lambda t: command(t, position=[math.nan]), "not_finite"),
    (lambda t: command(t, stamp=Time(sec=-1)), "bad_stamp"),
    (lambda t: command(t - 2 * DT), "stray_stamp"),
    (lambda t: command(t + 50 * DT), "stray_stamp"),
], ids=["no_joint", "position_longer_than_names", "reference_nan", "stamp_negative",
        "stamp_behind", "stamp_50_spacings_ahead"])
def test_a_bad_command_is_dropped_and_counted_on_the_monitors_input(graph, make, reason):
    before = graph.latest()["monitor"]
    t = START + CommandStream.next * DT
    graph.command.publish(make(t))
    for k in range(2):
        graph.command.publish(command(t + k * DT))
    CommandStream.next += 2
    after = graph.settled(lambda s: count(s["monitor"], "commands_received")
                          >= count(before, "commands_received") + 3,
                          "the monitor to count the commands")["monitor"]
    assert rises(commands_dropped(after), commands_dropped(before)) == {reason: 1}
    assert count(after, "commands_dropped") == count(before, "commands_dropped") + 1
    assert count(after, "commands_pending") == 0


def test_a_command_jump_awaiting_confirmation_is_pending_in_the_last_status(graph):
    """Run last: the stream ends with commands ahead that nothing confirmed."""
    before = graph.latest()["monitor"]
    t = START + (CommandStream.next + 50) * DT
    for k in range(CONFIRM_SAMPLES - 1):
        graph.command.publish(command(t + k * DT))
    after = graph.settled(lambda s: count(s["monitor"], "commands_received")
                          >= count(before, "commands_received") + CONFIRM_SAMPLES - 1,
                          "the monitor to count the commands")["monitor"]
    assert count(after, "commands_pending") == CONFIRM_SAMPLES - 1
    assert count(after, "commands_dropped") == count(before, "commands_dropped")


def test_the_controller_warns_while_no_sample_has_come(graph):
    level, message = graph.before_samples_level
    assert level == DiagnosticStatus.WARN, message
    assert "no sample has come on /bad_trajectories/vdp/charge" in message
