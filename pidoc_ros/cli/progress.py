"""Long work is never silent: pidoc's 1 Hz status, relayed to the console every few seconds.

A window trains for tens of seconds and fills for as long; the commands that run the graph
(`pidoc-demo`, its closed loop) print what pidoc is doing meanwhile, from the status it
publishes anyway, so the console and `ros2 topic echo /diagnostics` tell the same story.
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

PERIOD_S = 3.0


def _print(line: str) -> None:
    """On stderr, as progress bars are: the results on stdout stay clean for a file."""
    print(line, file=sys.stderr, flush=True)


def training_line(values: dict, window_size: int) -> str | None:
    """What pidoc is at, from its status: the window in training (iteration, loss) and the
    one filling (samples so far); None when neither is under way."""
    parts = []
    if values.get("state") == "training" and "training_window" in values:
        parts.append(f"window {values['training_window']:.0f} training: iteration "
                     f"{values['training_iteration']:.0f}, loss {values['training_loss']:.5g}")
    if values.get("buffered", 0) > 0 and "windows_filled" in values:
        parts.append(f"window {values['windows_filled']:.0f} filling: "
                     f"{values['buffered']:.0f} / {window_size} samples")
    return "  pidoc: " + "; ".join(parts) if parts else None


class TrainingProgress:
    """Prints `training_line` at most every `period_s`, and only when it changed."""

    def __init__(self, window_size: int, write: Callable[[str], None] = _print,
                 period_s: float = PERIOD_S, clock: Callable[[], float] = time.monotonic):
        self._window_size, self._write, self._period_s, self._clock = \
            window_size, write, period_s, clock
        self._printed_at = -math.inf
        self._printed: str | None = None

    def update(self, pidoc_status: dict) -> None:
        line = training_line(pidoc_status, self._window_size)
        now = self._clock()
        if line is None or line == self._printed or now - self._printed_at < self._period_s:
            return
        self._write(line)
        self._printed, self._printed_at = line, now
