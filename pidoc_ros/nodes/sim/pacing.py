"""How fast the simulator steps: `real_time_factor` simulated seconds to the wall second.
Given the wall time and the step reached, it says how many steps are due.
"""
from __future__ import annotations

import sys


class Pacing:
    """The steps due by a wall time, counted from an anchor (a wall time and the step reached
    then) that each change of pace sets again, so that a new pace does not make up for the
    old one; a real_time_factor of 0 steps as fast as it goes."""

    def __init__(self, dt: float, real_time_factor: float):
        self.dt = dt
        self.real_time_factor = real_time_factor
        self._anchor = (0.0, 0)

    def restart(self, now: float, step: int, real_time_factor: float | None = None) -> None:
        """Count from `step` at `now`, at the pace given (or the same one)."""
        if real_time_factor is not None:
            self.real_time_factor = real_time_factor
        self._anchor = (now, step)

    def steps_due(self, now: float, step: int) -> int:
        """How many steps past `step` the pace has reached by `now`: the one at the anchor at
        once, and one each dt / real_time_factor wall seconds after it."""
        if self.real_time_factor == 0.0:
            return sys.maxsize
        wall0, step0 = self._anchor
        return step0 + int((now - wall0) * self.real_time_factor / self.dt) + 1 - step
