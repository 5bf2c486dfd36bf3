"""Arrays to and from the messages of DESIGN.md; no numerics beyond the conversion."""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

JOINT = "vdp"
NANO = 1_000_000_000


def to_time(seconds: float) -> Time:
    total = int(round(seconds * NANO))
    return Time(sec=total // NANO, nanosec=total % NANO)


def to_duration(seconds: float) -> Duration:
    total = int(round(seconds * NANO))
    return Duration(sec=total // NANO, nanosec=total % NANO)


def seconds(stamp) -> float:
    """A Time or Duration as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def trajectory_msg(t: np.ndarray, trajectory: np.ndarray) -> JointTrajectory:
    """One point per sample time; stamp = the first sample, time_from_start = t - t[0]."""
    x, x_dot, x_ddot = (np.asarray(row, dtype=float).tolist() for row in trajectory)
    msg = JointTrajectory(joint_names=[JOINT])
    msg.header.stamp = to_time(float(t[0]))
    offsets = (np.asarray(t, dtype=float) - t[0]).tolist()
    msg.points = [JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a],
                                       time_from_start=to_duration(dt))
                  for p, v, a, dt in zip(x, x_dot, x_ddot, offsets)]
    return msg


def trajectory_arrays(msg: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """(t, (x, x', x'')) from a trajectory of DESIGN.md's layout."""
    start = seconds(msg.header.stamp)
    t = start + np.array([seconds(p.time_from_start) for p in msg.points])
    trajectory = np.array([[p.positions[0] for p in msg.points],
                           [p.velocities[0] for p in msg.points],
                           [p.accelerations[0] for p in msg.points]])
    return t, trajectory
