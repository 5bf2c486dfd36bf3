"""The monitor's windows on their way to a report: a control and a desired trajectory paired,
then held until the plant's samples over them have come.

Trajectories are paired in the order they came, not by their stamps alone: the windows of
successive episodes all start at t = 0, and two may arrive close together. Each
refusal comes back as its reason.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.online.trajectories import (
    Trajectory,
    desired_problem,
    pair_problem,
    placement_problem,
)

OTHER_HALF = {"control": "desired", "desired": "control"}


@dataclass(frozen=True)
class Pair:
    """One window's control and desired trajectories, from the stamp and window number
    (None where pidoc gave none) they share."""
    start: float
    window: int | None
    control: Trajectory
    desired: Trajectory


def covered_until(plant: PlantHistory, truth: PlantHistory,
                  references: ReferenceHistory) -> float:
    """How far the plant's samples reach, and with a controller its commands too, and its
    truth once any came."""
    latest = plant.latest
    if len(references):
        latest = min(latest, references.latest)
    if truth.t:
        latest = min(latest, truth.latest)
    return latest


class WindowPairs:
    """Each control trajectory with the first desired one of the same stamp and window
    number; a pair whose points differ is refused, both halves. At most `limit` of each kind
    wait for their other half (past it the oldest goes, counted), and at most `limit` pairs
    for the plant's samples over them: a pair is due once they cover its window, or `wait_s`
    after it was paired (no simulator, a restart), or when more than `limit` wait."""

    def __init__(self, limit: int, wait_s: float):
        self.limit, self.wait_s = limit, wait_s
        self.received = self.unpaired_dropped = 0
        self.refused = Counter()
        self._unpaired: dict[str, list[tuple[tuple[float, int | None], Trajectory]]] = {
            kind: [] for kind in OTHER_HALF}
        self._waiting: list[tuple[Pair, float]] = []       # the pairs, and when each was paired

    @property
    def waiting(self) -> int:
        return len(self._waiting)

    def add_trajectory(self, kind: str, start: float, window: int | None,
                       trajectory: Trajectory | str, plant: PlantHistory,
                       now: float) -> tuple[bool, str | None]:
        """(whether the trajectory was taken, what was refused and why, for the log); a
        trajectory (or the reason read_trajectory refused it) that came at `now`."""
        problem = trajectory if isinstance(trajectory, str) else \
            _trajectory_problem(kind, trajectory, plant)
        if problem is not None:
            return False, self._refuse(problem, f"a {kind} trajectory")
        self.received += 1
        waiting = self._unpaired[kind]
        waiting.append(((start, window), trajectory))
        if len(waiting) > self.limit:          # its other half was lost: bounded, and counted
            waiting.pop(0)
            self.unpaired_dropped += 1
        # only this one can complete a pair: no earlier one has its other half waiting
        others = self._unpaired[OTHER_HALF[kind]]
        match = next((i for i, (key, _) in enumerate(others) if key == (start, window)), None)
        if match is None:
            return True, None
        waiting.pop()
        other = others.pop(match)[1]
        control, desired = (trajectory, other) if kind == "control" else (other, trajectory)
        problem = pair_problem(control, desired)
        if problem is not None:
            return True, self._refuse(problem, f"window {window}'s control and desired", 2)
        self._waiting.append((Pair(start, window, control, desired), now))
        return True, None

    def due(self, covered: float, now: float) -> list[Pair]:
        """The pairs to report now, in the order they were paired: the plant's streams
        reach `covered` (`covered_until`)."""
        due = []
        while self._waiting:
            pair, since = self._waiting[0]
            if covered < pair.control.end - 1e-9 and now - since <= self.wait_s and \
                    len(self._waiting) <= self.limit:
                break
            self._waiting.pop(0)
            due.append(pair)
        return due

    def _refuse(self, reason: str, what: str, count: int = 1) -> str:
        self.refused[reason] += count
        return f"{what}: {reason} ({sum(self.refused.values())} refused in all)"


def _trajectory_problem(kind: str, trajectory: Trajectory, plant: PlantHistory) -> str | None:
    """Why a well-formed trajectory cannot be measured: a desired that grades nothing, or
    no window of the plant's samples."""
    problem = desired_problem(trajectory) if kind == "desired" else None
    return problem or placement_problem(trajectory, plant.latest, plant.oldest)
