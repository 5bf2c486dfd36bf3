"""Arrays to and from the graph's messages (layouts in `graph`); no numerics beyond that."""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pidoc_ros.online.samples import Sample, read_command, read_sample

from .graph import JOINT, WINDOW_FRAME_PREFIX

NANO = 1_000_000_000


def to_time(seconds: float) -> Time:
    total = int(round(seconds * NANO))
    return Time(sec=total // NANO, nanosec=total % NANO)


def to_duration(seconds: float) -> Duration:
    total = int(round(seconds * NANO))
    return Duration(sec=total // NANO, nanosec=total % NANO)


def nanoseconds(stamp) -> int:
    """A Time as integer nanoseconds: an exact key for matching stamps."""
    return stamp.sec * NANO + stamp.nanosec


def seconds(stamp) -> float:
    """A Time or Duration as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sample_from(msg, bound: float) -> Sample | str:
    """A vdp/charge JointState as a Sample, or the reason it is dropped."""
    stamp = msg.header.stamp
    return read_sample(stamp.sec, stamp.nanosec, msg.name, msg.position, msg.velocity,
                       msg.effort, joint=JOINT, bound=bound)


def command_from(msg, limit: float) -> float | str:
    """A vdp/command JointState's force, or the reason it is refused."""
    stamp = msg.header.stamp
    return read_command(stamp.sec, stamp.nanosec, msg.name, msg.effort, joint=JOINT,
                        limit=limit)


def trajectory_msg(t: np.ndarray, trajectory: np.ndarray,
                   window: int | None = None) -> JointTrajectory:
    """One point per sample time; stamp = the first sample, time_from_start = t - t[0];
    frame_id names the window, if given."""
    x, x_dot, x_ddot = (np.asarray(row, dtype=float).tolist() for row in trajectory)
    msg = JointTrajectory(joint_names=[JOINT])
    msg.header.stamp = to_time(float(t[0]))
    msg.header.frame_id = "" if window is None else f"{WINDOW_FRAME_PREFIX}{window}"
    offsets = (np.asarray(t, dtype=float) - t[0]).tolist()
    msg.points = [JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a],
                                       time_from_start=to_duration(dt))
                  for p, v, a, dt in zip(x, x_dot, x_ddot, offsets)]
    return msg


def window_number(msg: JointTrajectory) -> int | None:
    """The window number pidoc put in the trajectory's frame_id, if any."""
    frame = msg.header.frame_id
    number = frame.removeprefix(WINDOW_FRAME_PREFIX)
    return int(number) if frame.startswith(WINDOW_FRAME_PREFIX) and number.isdigit() else None


def trajectory_arrays(msg: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """(t, (x, x', x'')) from a trajectory in the layout of `trajectory_msg`."""
    start = seconds(msg.header.stamp)
    t = start + np.array([seconds(p.time_from_start) for p in msg.points])
    trajectory = np.array([[p.positions[0] for p in msg.points],
                           [p.velocities[0] for p in msg.points],
                           [p.accelerations[0] for p in msg.points]])
    return t, trajectory
