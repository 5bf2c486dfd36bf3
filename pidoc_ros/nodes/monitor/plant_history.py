"""The plant's streams as the monitor keeps them: its samples, a bounded history in time
order that a reset of the simulator starts again, and the times of any span of it; and the
references a controller says it followed, by their stamps, to measure the plant against what
it was asked to follow at each of its samples."""
from __future__ import annotations

import bisect
import math
from collections import Counter

import numpy as np

from pidoc_ros.online.samples import Sample, Timeline, to_nanoseconds


class _Stream:
    """What came of one stream, what was refused (by its reason) and its time base."""

    def __init__(self, kept: int):
        self.kept = kept
        self.timeline = Timeline()
        self.rejected = Counter()
        self.received = 0

    @property
    def dropped(self) -> Counter:
        return self.rejected + self.timeline.dropped

    def _admit(self, sample: Sample | str) -> tuple[bool, list[Sample]]:
        """(whether time started over before them, the samples to use now); none from a
        refused message."""
        self.received += 1
        if isinstance(sample, str):
            self.rejected[sample] += 1
            return False, []
        return self.timeline.admit(sample)


class PlantHistory(_Stream):
    """One stream of the plant's samples (the monitor's vdp/charge, or vdp/truth): its time
    base, what was dropped, and its latest `kept` samples, in order."""

    def __init__(self, kept: int):
        super().__init__(kept)
        self.accepted = 0
        self.t: list[float] = []
        self._values: list[tuple[float, float, float]] = []      # x, x', applied u

    @property
    def latest(self) -> float:
        return self.t[-1] if self.t else -math.inf

    @property
    def oldest(self) -> float:
        return self.t[0] if self.t else -math.inf

    def add_sample(self, sample: Sample | str) -> bool:
        """Whether a message's sample (or the reason it was refused) gave samples to use."""
        restarted, samples = self._admit(sample)
        if restarted:                                     # the simulator was reset
            self.t.clear()
            self._values.clear()
        for s in samples:
            self.accepted += 1
            self.t.append(s.t)
            self._values.append((s.x, s.x_dot, 0.0 if math.isnan(s.effort) else s.effort))
        if len(self.t) > self.kept:                      # the oldest tenth goes
            del self.t[:self.kept // 10], self._values[:self.kept // 10]
        return bool(samples)

    def over(self, start: float, end: float) -> tuple[np.ndarray, np.ndarray]:
        """The samples from `start` to `end`: their times, and (x, x', u) as rows."""
        lo = bisect.bisect_left(self.t, start - 1e-9)
        hi = bisect.bisect_right(self.t, end + 1e-9)
        return np.array(self.t[lo:hi]), np.array(self._values[lo:hi]).reshape(-1, 3).T


class ReferenceHistory(_Stream):
    """A controller's vdp/command answers: the reference r of each (where one was in force)
    by its stamp in ns, the latest `kept`, and what was dropped. Commands follow the samples'
    time base, so a stray stamp does not end an episode; a new time base starts it again."""

    def __init__(self, kept: int):
        super().__init__(kept)
        self.latest = -math.inf                  # the latest command's stamp, r or none
        self._by_stamp: dict[int, float] = {}

    def __len__(self) -> int:
        return len(self._by_stamp)

    def add_reference(self, command: Sample | str) -> bool:
        """Whether a message's command (or the reason it was refused) gave commands to use."""
        restarted, commands = self._admit(command)
        if restarted:                                     # a new episode
            self._by_stamp.clear()
        for answer in commands:
            self.latest = answer.t
            if math.isfinite(answer.x):
                self._by_stamp[to_nanoseconds(answer.t)] = answer.x
        while len(self._by_stamp) > self.kept:          # oldest first: insertion order
            del self._by_stamp[next(iter(self._by_stamp))]
        return bool(commands)

    def at(self, times) -> list[float]:
        """The reference in force at each of the samples' times; nan where none was."""
        return [self._by_stamp.get(to_nanoseconds(t), math.nan) for t in times]
