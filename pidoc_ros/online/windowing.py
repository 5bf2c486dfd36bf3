"""Cutting a stream of plant samples into training windows, counting what is dropped.

Samples are kept by their stamps, so irregular spacing is fine (the network's input is
time). Bad samples are dropped with a reason; time going backwards means the simulator
restarted, and a new buffer begins.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Window:
    index: int
    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray


class Windower:
    """Buffers (t, x, x') samples and hands out a window of `size` every `hop` samples."""

    def __init__(self, size: int, hop: int):
        self.resize(size, hop)
        self._samples: list[tuple[float, float, float]] = []
        self._skip = 0                       # samples between windows when hop > size
        self._last_t = -math.inf
        self.accepted = 0
        self.dropped = Counter()
        self.restarts = 0
        self.windows = 0

    @property
    def buffered(self) -> int:
        return len(self._samples)

    def resize(self, size: int, hop: int) -> None:
        """New sizes apply from the next window; the samples buffered so far stay."""
        if size < 2:
            raise ValueError(f"window must be >= 2 samples (got {size})")
        if hop < 1:
            raise ValueError(f"hop must be >= 1 sample (got {hop})")
        self.size, self.hop = size, hop

    def add(self, t: float, positions, velocities) -> Window | None:
        """Take one sample; return the window it completes, if any."""
        reason = _problem(t, positions, velocities)
        if reason is None and t <= self._last_t:
            if t == self._last_t:
                reason = "duplicate_stamp"
            else:
                self.restarts += 1
                self.dropped["discarded_on_restart"] += len(self._samples)
                self._samples.clear()
                self._skip = 0
        if reason is not None:
            self.dropped[reason] += 1
            return None
        self._last_t = t
        self.accepted += 1
        if self._skip:
            self._skip -= 1
            return None
        self._samples.append((t, positions[0], velocities[0] if len(velocities) else math.nan))
        if len(self._samples) < self.size:
            return None
        t_arr, x_arr, v_arr = np.array(self._samples[:self.size]).T
        window = Window(self.windows, t_arr, x_arr, v_arr)
        self.windows += 1
        del self._samples[:self.hop]
        self._skip = max(0, self.hop - self.size)
        return window


def _problem(t, positions, velocities) -> str | None:
    """Why a sample cannot be used (the key it is counted under), or None."""
    if not math.isfinite(t):
        return "bad_stamp"
    if len(positions) == 0 or len(velocities) not in (0, len(positions)):
        return "malformed"
    if not all(math.isfinite(v) for v in (positions[0], *velocities[:1])):
        return "not_finite"
    return None
