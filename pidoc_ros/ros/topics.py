"""A topic as `ros2 topic echo` reads it: its message class from the type's name, and a
reader's QoS that matches what its publishers offer (latched topics replay)."""
from __future__ import annotations

import importlib
from collections.abc import Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def message_class(type_name: str):
    """'trajectory_msgs/msg/JointTrajectory' -> the class."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def matching_qos(node: Node, topic: str, warn: Callable[[str], None]) -> QoSProfile:
    """As ros2 topic echo: reliable and transient local only when every publisher offers it,
    and a word to `warn` where only some do (the others' messages may then be missed)."""
    publishers = node.get_publishers_info_by_topic(topic)
    reliable = offered_by_all(publishers, "reliability", ReliabilityPolicy.RELIABLE,
                              "some reliable publishers' messages may be dropped", warn)
    latched = offered_by_all(publishers, "durability", DurabilityPolicy.TRANSIENT_LOCAL,
                             "the messages published before this reader joined are not "
                             "replayed", warn)
    return QoSProfile(
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def offered_by_all(publishers, policy: str, wanted, otherwise: str,
                   warn: Callable[[str], None]) -> bool:
    """Whether every publisher offers `wanted`; said to `warn`, with what follows
    (`otherwise`), where only some do."""
    offering = sum(getattr(p.qos_profile, policy) == wanted for p in publishers)
    if 0 < offering < len(publishers):
        warn(f"{offering} of {len(publishers)} publishers offer {policy} "
             f"{wanted.name.lower()}; reading at the others' level, so {otherwise}")
    return bool(publishers) and offering == len(publishers)
