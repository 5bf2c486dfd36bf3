"""Reading pidoc/control and pidoc/desired as the contract has them (docs/graph.md, "Topics"):
a trajectory the monitor measures or a controller follows, or the reason it is refused,
named by the key it is counted under on /diagnostics.

A refused trajectory never replaces the one a controller follows, and never reaches a
metric: a desired of zero amplitude would divide every grade by zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .samples import stamp_problem


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray          # the points' times: the stamp plus their time_from_start
    values: np.ndarray     # (x, x', x'') as rows, one column per point

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])


def read_trajectory(stamp, offsets, joint_names, positions, velocities, accelerations, *,
                    joint: str) -> Trajectory | str:
    """The joint's trajectory, or why it is refused. `stamp` and each point's `offsets`
    (time_from_start) are (sec, nanosec); positions, velocities and accelerations hold one
    sequence per point, each as long as the joint names."""
    if stamp_problem(*stamp) or any(stamp_problem(*offset) for offset in offsets):
        return "bad_stamp"
    if not offsets:
        return "no_points"
    if joint not in joint_names:
        return "no_joint"
    if any(len(point) != len(joint_names)
           for points in (positions, velocities, accelerations) for point in points) or \
            not len(offsets) == len(positions) == len(velocities) == len(accelerations):
        return "malformed"
    index = list(joint_names).index(joint)
    values = np.array([[point[index] for point in points]
                       for points in (positions, velocities, accelerations)], dtype=float)
    if not np.all(np.isfinite(values)):
        return "not_finite"
    t = stamp[0] + stamp[1] * 1e-9 + np.array([sec + nanosec * 1e-9
                                               for sec, nanosec in offsets])
    if not np.all(np.diff(t) > 0):
        return "time_not_increasing"
    return Trajectory(t, values)


def desired_amplitude(desired: Trajectory) -> float:
    """Lam of x_D = Lam sin t, x_D' = Lam cos t: exactly, at every point."""
    return float(np.median(np.hypot(desired.values[0], desired.values[1])))


def desired_problem(desired: Trajectory) -> str | None:
    """Why a trajectory cannot be the desired one that control is graded against."""
    amplitude = desired_amplitude(desired)
    return None if amplitude > 0.0 and math.isfinite(amplitude) else "zero_amplitude"


def pair_problem(control: Trajectory, desired: Trajectory) -> str | None:
    """Why a control and a desired of the same window cannot be measured together: the
    desired is x_D on the control's own points."""
    same = control.t.shape == desired.t.shape and np.allclose(control.t, desired.t,
                                                              rtol=0.0, atol=1e-9)
    return None if same else "mismatched_points"


def placement_problem(trajectory: Trajectory, latest_sample: float,
                      oldest_sample: float = -math.inf) -> str | None:
    """Why a trajectory cannot be a window of the samples a node has taken (by their first
    and last stamps; none taken yet: it cannot be judged). A window is trained on samples
    already published, so it can start after the latest sample a reader has only while that
    reader's queue still holds them: by less than the window's own length. One that ends
    more than its length before the oldest sample is none of them either."""
    length = trajectory.end - trajectory.start
    if trajectory.start > latest_sample + length:
        return "ahead_of_samples" if math.isfinite(latest_sample) else None
    return "behind_samples" if trajectory.end < oldest_sample - length else None
