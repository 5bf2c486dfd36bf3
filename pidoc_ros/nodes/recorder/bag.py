"""A bag on disk, without rclpy: whether one can be made at a path, and what a closed one's
metadata lists."""
from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import Reader, ReaderError

from pidoc_ros.core.files import why_unwritable

from .recordings import counts_text


def bag_problem(path: Path) -> str | None:
    """Why no bag can be made at `path`, or None: a bag is a new directory, never one that
    exists (rosbag2 refuses to write into one too)."""
    if path.exists() or path.is_symlink():
        return "exists already: a bag is written into a new directory"
    problem = why_unwritable(path.parent, "directory")
    return None if problem is None else f"cannot be made in {path.parent}: {problem}"


def bag_summary(bag: Path) -> str:
    """What a closed bag's metadata lists, in the recorder's words; or that there is none."""
    try:
        with Reader(bag) as reader:
            return f"{bag}, {counts_text({c.topic: c.msgcount for c in reader.connections})}"
    except (OSError, ReaderError) as error:
        return f"no closed bag at {bag} ({error})"
