"""What a controller answers each sample with: its law's force toward the reference in force,
the desired one (amplitude sin t) or the latest trajectory it accepted, and that reference.
Outside a trajectory's span there is no reference: no force, counted as reference_missing.
"""
from __future__ import annotations

import math
from collections import Counter

from pidoc_ros.core.control import (
    Gains,
    Reference,
    TrajectoryReference,
    control,
    desired_reference,
)
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.trajectories import Trajectory, placement_problem


class Answers:
    """The law and reference a controller answers with, as `set` last gave them, and the
    counts of what it took, followed and answered, for its status."""

    law: str
    reference: str                                       # "desired" or "trajectory"
    amplitude: float
    gains: Gains

    def __init__(self):
        self.trajectory: TrajectoryReference | None = None
        self.trajectories = 0
        self.trajectories_rejected = Counter()
        self.latest_sample = -math.inf                   # the stamp of the latest sample taken
        self.taken = self.dropped = 0                    # taken: answered, or waiting to be
        self.answered = self.saturations = self.reference_missing = 0

    def set(self, law: str, reference: str, amplitude: float, gains: Gains) -> None:
        self.law, self.reference, self.amplitude, self.gains = law, reference, amplitude, gains

    @property
    def seen(self) -> bool:
        """Whether any sample has come, taken or dropped."""
        return bool(self.taken + self.dropped)

    def described(self, samples: str, commands: str, trajectories: str) -> str:
        """"pd on /vdp/charge -> /vdp/command, reference desired (1 sin t)", or with
        "reference trajectory (/pidoc/control)": the topics as the node resolved them."""
        follows = trajectories if self.reference == "trajectory" else f"{self.amplitude:g} sin t"
        return f"{self.law} on {samples} -> {commands}, reference {self.reference} ({follows})"

    def admit(self, sample: Sample | str) -> Sample | None:
        """The sample to answer, or None: it was dropped (the laws need x')."""
        if isinstance(sample, str) or math.isnan(sample.x_dot):
            self.dropped += 1
            return None
        self.taken += 1
        self.latest_sample = sample.t
        return sample

    def follow(self, trajectory: Trajectory | str) -> tuple[str | None, str | None]:
        """Follow `trajectory` from the next sample on, or refuse it (counted), which leaves
        the one followed in force; what to log of it, as info (followed) or as a warning
        (refused)."""
        problem = trajectory if isinstance(trajectory, str) else \
            placement_problem(trajectory, self.latest_sample)
        if problem is not None:
            self.trajectories_rejected[problem] += 1
            return None, (f"refusing a reference trajectory: {problem} "
                          f"({sum(self.trajectories_rejected.values())} refused in all); "
                          + ("following the last one" if self.trajectory else "no reference"))
        self.trajectory = TrajectoryReference(trajectory.t, *trajectory.values)
        self.trajectories += 1
        return (f"following trajectory {self.trajectories} over "
                f"t = {trajectory.start:.2f}-{trajectory.end:.2f} s"), None

    def answer(self, sample: Sample) -> tuple[tuple, tuple, tuple]:
        """The command's positions, velocities and efforts: the reference followed, empty
        when none is in force, and the force."""
        self.answered += 1
        ref = self._reference_at(sample.t)
        if ref is None:
            self.reference_missing += 1
            return (), (), (0.0,)
        u, saturated = control(self.law, ref, sample.x, sample.x_dot, self.gains)
        self.saturations += saturated
        return (ref.r,), (ref.r_dot,), (u,)

    def _reference_at(self, t: float) -> Reference | None:
        if self.reference == "desired":
            return desired_reference(t, self.amplitude)
        return self.trajectory.at(t) if self.trajectory is not None else None
