"""`pidoc-echo TOPIC`: print a topic's messages as YAML, the way `ros2 topic echo` does.

For machines without the ROS 2 command line. It finds the topic's type from the graph and
matches the publishers' QoS (so latched topics such as /pidoc/control replay their latest
message), cuts arrays at 128 elements unless --full-length, and separates messages by ---.
"""
from __future__ import annotations

import argparse
import array
import sys
import time

import numpy as np
import rclpy
import yaml
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from pidoc_ros.lifecycle import ExitCode, OneLineParser, stop_on_signals
from pidoc_ros.ros.topics import matching_qos, message_class

from .refusals import check_security

TRUNCATE = 128


def message_to_dict(msg, truncate: int | None = TRUNCATE):
    """Fields in declaration order; long arrays cut with a trailing '...' as ros2 does."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: message_to_dict(getattr(msg, name), truncate)
                for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array, np.ndarray)):
        items = list(msg)
        cut = truncate is not None and len(items) > truncate
        values = [message_to_dict(item, truncate) for item in items[:truncate if cut else None]]
        return values + ["..."] if cut else values
    if isinstance(msg, np.generic):
        return msg.item()
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def to_yaml(value) -> str:
    return yaml.safe_dump(value, default_flow_style=False, sort_keys=False, width=sys.maxsize,
                          allow_unicode=True)


def select_field(value, path: str | None):
    """One field of a message as `message_to_dict` gives it (`field_problem` checked the path)."""
    for name in path.split(".") if path else []:
        value = value[name]
    return value


def field_problem(msg_class, path: str) -> str | None:
    """Why `--field path` names no field of the type, in one line; None if it does."""
    value, where = msg_class(), msg_class.__name__
    for name in path.split("."):
        fields = value.get_fields_and_field_types() if hasattr(
            value, "get_fields_and_field_types") else {}
        if name not in fields:
            return (f"no field '{name}' in {where} (its fields: {', '.join(fields)})" if fields
                    else f"{where} is a {type(value).__name__}, with no field '{name}'")
        value, where = getattr(value, name), f"{where}.{name}"
    return None


def _warn(line: str) -> None:
    print(f"pidoc-echo: {line}", file=sys.stderr)


def wait_for_type(node: Node, executor, topic: str, timeout: float, stop) -> str | None:
    deadline = time.monotonic() + timeout if timeout > 0 else float("inf")
    while not stop() and time.monotonic() < deadline:
        types = dict(node.get_topic_names_and_types())
        if topic in types and node.get_publishers_info_by_topic(topic):
            return types[topic][0]
        executor.spin_once(timeout_sec=0.1)
    return None


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="pidoc-echo", description=__doc__.splitlines()[0])
    parser.add_argument("topic", help="the topic, e.g. /pidoc/control (relative: from /)")
    parser.add_argument("--once", action="store_true", help="print one message and exit")
    parser.add_argument("--field", help="print only this field (dots for nested: header.stamp)")
    parser.add_argument("--full-length", action="store_true", help="do not cut arrays at 128")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="give up after this many seconds without the topic or a message "
                             "(0: wait for ever)")
    return parser


def printer(args: argparse.Namespace, received: list[float]):
    """The subscription callback: the message (or one field of it) as YAML, then ---."""
    def on_message(msg) -> None:
        value = select_field(message_to_dict(msg, None if args.full_length else TRUNCATE),
                             args.field)
        sys.stdout.write(to_yaml(value) + "---\n")
        sys.stdout.flush()
        received.append(time.monotonic())
    return on_message


def subscribe_and_spin(node: Node, executor, args: argparse.Namespace, topic: str,
                       type_name: str, stop) -> int:
    """Print messages until stopped, --once is satisfied, or --timeout passes without one."""
    received: list[float] = []
    node.create_subscription(message_class(type_name), topic, printer(args, received),
                             matching_qos(node, topic, _warn))
    started = time.monotonic()
    while not stop() and not (args.once and received):
        executor.spin_once(timeout_sec=0.1)
        last = received[-1] if received else started
        if args.timeout > 0 and time.monotonic() - last > args.timeout:
            print(f"pidoc-echo: no message on {topic} for {args.timeout} s", file=sys.stderr)
            return ExitCode.FAILED
    return ExitCode.OK


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    check_security(parser)
    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    stopping = stop_on_signals()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node("pidoc_echo", start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        type_name = wait_for_type(node, executor, topic, args.timeout, stopping.is_set)
        if type_name is None:
            if stopping.is_set():
                return ExitCode.OK
            print(f"pidoc-echo: no publisher of {topic} within {args.timeout} s",
                  file=sys.stderr)
            return ExitCode.FAILED
        problem = args.field and field_problem(message_class(type_name), args.field)
        if problem:
            print(f"pidoc-echo: --field {args.field}: {problem}", file=sys.stderr)
            return ExitCode.BAD_START
        return subscribe_and_spin(node, executor, args, topic, type_name, stopping.is_set)
    except (ExternalShutdownException, BrokenPipeError):
        return ExitCode.OK
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
