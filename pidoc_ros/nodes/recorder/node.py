"""`pidoc-record OUT_DIR [TOPIC ...]`: the graph's topics into a rosbag2 bag (MCAP storage).

What `ros2 bag record` does, for machines without the ROS 2 command line: each topic's type
comes from the graph, its subscription matches what the publishers offer (reliable, and
transient local for the latched topics), and every message is written as the serialized
bytes that came, stamped with the time it was received, with the publishers' QoS as the
topic's offered_qos_profiles. The bag is written by rosbags in the format of Jazzy's rosbag2
(OUT_DIR/metadata.yaml and OUT_DIR/OUT_DIR.mcap), which `ros2 bag info` and `ros2 bag play`,
Foxglove and PlotJuggler read. A topic that has no publisher yet is picked up when one appears.

Nothing is lost unseen: the readers keep every message until it is taken (KEEP_ALL, which
paces a KEEP_ALL writer such as the samples', `flow`), what they hold when the stop comes is
taken before the bag is closed, and the messages received and written are counted, on
/diagnostics and in the last line.
"""
from __future__ import annotations

import functools
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy._rclpy_pybind11 import UnknownROSArgsError
from rclpy.qos import HistoryPolicy
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

from pidoc_ros.lifecycle import ExitCode, OneLineParser
from pidoc_ros.online.rises import Rises
from pidoc_ros.online.samples import NANO
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.flow import flush_status
from pidoc_ros.ros.graph_node import GraphNode
from pidoc_ros.ros.runner import StartupError, run_node, steady_timer
from pidoc_ros.ros.topics import matching_qos, message_class

from .bag import bag_problem
from .recordings import Recorded, Recordings, counts_text

NAME = tables.RECORDER_NODE
RECORDING_TASK = "recording"
# the project's topics (`graph`): /clock too, so that a replay into nodes with use_sim_time
# (`ros2 bag play` without --clock) gives them the simulated time the samples were stamped in;
# vdp/truth before vdp/charge, so that it is subscribed no later (`vdp_sim`)
DEFAULT_TOPICS = (graph.TRUTH, graph.CHARGE, graph.COMMAND, graph.FORCE, graph.CONTROL,
                  graph.DESIRED, graph.MODEL, graph.DIAGNOSTICS, graph.CLOCK)
BAG_VERSION = 9                      # the rosbag2 format of Jazzy
DISCOVERY_PERIOD_S = 0.1             # as ros2 bag record polls the graph for new topics
STATUS_PERIOD_S = 1.0
PROGRESS_PERIOD_S = 5.0
LOG_THROTTLE_S = 5.0
TAKE_WAITING_S = 2.0                 # longest the stop spends on what the readers still hold
# the definitions of the std, sensor, trajectory, diagnostic and rosgraph messages of Jazzy,
# which the MCAP schemas carry; each is checked against the publishers' type hash
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# the sample streams (vdp/charge, vdp/truth, vdp/command): their stamps tell what was missed
STREAM_TYPE = "sensor_msgs/msg/JointState"


def bag_qos(profile) -> Qos:
    """A publisher's offered QoS (rclpy's QoSProfile) as rosbag2 keeps it in the metadata; the
    policies' names are rmw's in both."""
    def period(duration) -> QosTime:
        return QosTime(*divmod(duration.nanoseconds, NANO))
    return Qos(QosHistory[profile.history.name], profile.depth,
               QosReliability[profile.reliability.name], QosDurability[profile.durability.name],
               period(profile.deadline), period(profile.lifespan),
               QosLiveliness[profile.liveliness.name], period(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


def definition_problem(publishers) -> str | None:
    """Why a topic with these publishers cannot go into the bag, or None: its one type must be
    in the typestore, with the type hash its publishers give."""
    type_names = sorted({p.topic_type for p in publishers})
    if len(type_names) != 1:
        return f"published with {len(type_names)} types ({', '.join(type_names)}); one is needed"
    type_name = type_names[0]
    if type_name not in TYPESTORE.fielddefs:
        return f"no definition of {type_name} in rosbags' Jazzy typestore"
    expected = TYPESTORE.hash_rihs01(type_name)
    offered = sorted({str(p.topic_type_hash) for p in publishers} - {expected})
    if offered:
        return (f"{type_name} is published with type hash {', '.join(offered)}, rosbags' Jazzy "
                f"definition has {expected}: the bag's schema would not describe the data")
    return None


class BagRecorder(GraphNode):
    """pidoc-record's node: a raw subscription per topic, each message into the bag's writer.
    Its bag and topics are the command's arguments; it has no parameters of its own."""

    NAME = NAME

    def __init__(self, bag: Path, topics: list[str]):
        super().__init__()
        self._bag = bag
        self._topics = Recordings([self.resolve_topic_name(t) for t in topics])
        self._rises = Rises()
        self._progress = (time.monotonic(), 0)
        self._status_name = graph.status_name(self.get_fully_qualified_name(), RECORDING_TASK)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                                      graph.DIAGNOSTICS_QOS)
        self._writer = Writer(bag, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except (OSError, WriterError) as error:
            raise StartupError(f"cannot write the bag {bag}: {error}") from None
        self._discovery = steady_timer(self, DISCOVERY_PERIOD_S, self._discover)
        steady_timer(self, STATUS_PERIOD_S, self._status)
        steady_timer(self, PROGRESS_PERIOD_S, self._report)
        self.get_logger().info(f"recording into {bag} (rosbag2, MCAP): "
                               f"{', '.join(self._topics.wanted)}, each once it has a publisher")

    def _discover(self) -> None:
        """Each wanted topic once another node publishes it (this one's own statuses are not
        a reason to record /diagnostics, and its QoS is no publisher's offer)."""
        for topic in self._topics.waiting():
            publishers = [p for p in self.get_publishers_info_by_topic(topic)
                          if (p.node_name, p.node_namespace) != (self.get_name(),
                                                                  self.get_namespace())]
            if publishers:
                self._start(topic, publishers)
        if not self._topics.waiting():
            self._discovery.cancel()

    def _start(self, topic: str, publishers) -> None:
        """Subscribe as the publishers offer, keeping every message until it is written."""
        type_name = publishers[0].topic_type
        problem = definition_problem(publishers)
        if problem is None:
            try:
                msg_type = message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                problem = f"no Python message class for {type_name} here"
        if problem is not None:
            self._topics.refused[topic] = problem
            self.get_logger().warning(f"not recording {topic}: {problem}")
            return
        # this node's statuses offer the most: no change
        qos = matching_qos(self, topic, self.get_logger().warning)
        qos.history = HistoryPolicy.KEEP_ALL
        record = Recorded(topic, self._writer.add_connection(
            topic, type_name, typestore=TYPESTORE,
            offered_qos_profiles=[bag_qos(p.qos_profile) for p in publishers]),
            stream=type_name == STREAM_TYPE)
        record.subscription = self.create_subscription(
            msg_type, topic, functools.partial(self._write, record), qos, raw=True)
        self._topics.recorded[topic] = record
        self.get_logger().info(f"recording {topic} ({type_name}; {len(publishers)} publishers "
                               f"offer {qos.reliability.name.lower()}, "
                               f"{qos.durability.name.lower()})")

    def _write(self, record: Recorded, data: bytes) -> None:
        """The bytes as they came, stamped with the time received (as rosbag2 does)."""
        record.receive(data)
        try:
            self._writer.write(record.connection, self.get_clock().now().nanoseconds, data)
        except (OSError, WriterError) as error:
            self._topics.last_failure = f"{record.topic}: {error}"
            self.get_logger().error(f"could not write a message of {record.topic}: {error} "
                                    f"({self._topics.unwritten()} not written so far)",
                                    throttle_duration_sec=LOG_THROTTLE_S)
            return
        record.written += 1

    def _status(self) -> None:
        values = self._topics.status_values(str(self._bag))
        level, message = self._topics.level(
            bool(self._rises.since_last(values["messages_unwritten"])[0]))
        self._diagnostics_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(),
            [diagnostic_status(self._status_name, level, message, values)]))

    def _report(self) -> None:
        then, before = self._progress
        now, written = time.monotonic(), sum(self._topics.written().values())
        if written != before:
            self.get_logger().info(f"{counts_text(self._topics.written())} written so far "
                                   f"({(written - before) / (now - then):.0f}/s)")
        self._progress = (now, written)

    def _take_waiting(self) -> None:
        """What the readers hold when the stop comes: their writers count it as delivered, so
        it would go with this process unless taken now (as rclpy's executors take it)."""
        deadline = time.monotonic() + TAKE_WAITING_S
        for record in self._topics.recorded.values():
            subscription = record.subscription
            while time.monotonic() < deadline:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                if taken is None:
                    break
                self._write(record, taken[0])

    def close(self) -> ExitCode:
        """The bag closed (metadata.yaml written), then the last status and line with the
        counts; the exit code: failed if a message received was not written or the bag could
        not be closed."""
        self._take_waiting()
        try:
            self._writer.close()
            self._topics.state = "closed"
        except (OSError, WriterError) as error:
            self._topics.state, self._topics.last_failure = "not closed", f"closing: {error}"
        self._status()
        flush_status(self.get_logger(), self._diagnostics_pub)
        level, line = self._topics.last_line(str(self._bag))
        log = self.get_logger()
        {"ERROR": log.error, "WARN": log.warning, "OK": log.info}[level](line)
        return ExitCode.FAILED if level == "ERROR" else ExitCode.OK


def build_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="pidoc-record", description=__doc__.splitlines()[0].replace("`", ""),
        epilog="ROS arguments follow --ros-args, e.g. -r __ns:=/robot1 to record a "
               "namespaced graph (relative topic names resolve in the namespace), or "
               "-p use_sim_time:=true to stamp messages in simulated time.")
    parser.add_argument("out_dir", metavar="OUT_DIR", type=Path,
                        help="the bag: a directory that does not exist yet")
    parser.add_argument("topics", metavar="TOPIC", nargs="*", default=list(DEFAULT_TOPICS),
                        help=f"the topics (default: {' '.join(DEFAULT_TOPICS)})")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else ["pidoc-record", *argv]
    parser = build_parser()
    try:
        args = parser.parse_args(remove_ros_args(argv)[1:])
    except UnknownROSArgsError as error:
        parser.error(f"unknown ROS arguments {error}")
    if (problem := bag_problem(args.out_dir)) is not None:
        parser.error(f"OUT_DIR {args.out_dir} {problem}")

    class Recording(BagRecorder):
        """This command's bag and topics: run_node makes the node from a class."""

        def __init__(self):
            super().__init__(args.out_dir, args.topics)
    return run_node(Recording, argv, arguments_parsed=True)


if __name__ == "__main__":
    sys.exit(main())
