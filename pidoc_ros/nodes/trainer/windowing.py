"""Cutting a stream of plant samples into training windows, counting what is dropped.

Samples are kept by their stamps, so irregular spacing is fine (the network's input is
time). Samples that cannot be read are dropped by the caller with a reason (`drop`); the
`Timeline` drops strays and says when time has really started over, and a new buffer begins.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from pidoc_ros.online.samples import Sample, Timeline


@dataclass(frozen=True)
class Window:
    index: int
    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    effort: np.ndarray     # the force each sample reports; nan where a sample carries none

    def spacing(self) -> tuple[float, float]:
        """(the median spacing of its stamps, the widest gap between two), in seconds."""
        spacing = np.diff(self.t)
        return float(np.median(spacing)), float(spacing.max())


class Windower:
    """Buffers samples and hands out a window of `size` every `hop` samples."""

    def __init__(self, size: int, hop: int):
        self.resize(size, hop)
        self.timeline = Timeline()
        self._samples: list[tuple[float, float, float, float]] = []
        self._skip = 0                       # samples between windows when hop > size
        self._rejected = Counter()
        self.accepted = 0
        self.windows = 0
        self.without_effort = 0              # buffered with no force: identification refuses them

    @property
    def buffered(self) -> int:
        return len(self._samples)

    @property
    def dropped(self) -> Counter:
        """Every sample not used, by reason."""
        return self._rejected + self.timeline.dropped

    @property
    def restarts(self) -> int:
        return self.timeline.restarts

    def resize(self, size: int, hop: int) -> None:
        """New sizes apply from the next window; the samples buffered so far stay."""
        if size < 2:
            raise ValueError(f"window must be >= 2 samples (got {size})")
        if hop < 1:
            raise ValueError(f"hop must be >= 1 sample (got {hop})")
        self.size, self.hop = size, hop

    def drop(self, reason: str) -> None:
        self._rejected[reason] += 1

    def add(self, sample: Sample) -> list[Window]:
        """Take one sample; the windows it completes (a new time base can hand on several
        held samples at once)."""
        restarted, samples = self.timeline.admit(sample)
        if restarted:
            self._rejected["discarded_on_restart"] += len(self._samples)
            self._samples.clear()
            self._skip = 0
        return [window for s in samples if (window := self._take(s)) is not None]

    def _take(self, sample: Sample) -> Window | None:
        self.accepted += 1
        if self._skip:
            self._skip -= 1
            return None
        self.without_effort += math.isnan(sample.effort)
        self._samples.append((sample.t, sample.x, sample.x_dot, sample.effort))
        if len(self._samples) < self.size:
            return None
        window = Window(self.windows, *np.array(self._samples[:self.size]).T)
        self.windows += 1
        del self._samples[:self.hop]
        self._skip = max(0, self.hop - self.size)
        return window
