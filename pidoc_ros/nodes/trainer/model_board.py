"""What pidoc/model says of each window: every estimator's answer as it comes in.

The baselines of a window are ready in a fraction of a second and the network's estimate
seconds later; each goes out as soon as it is ready, in a message that carries everything
known of that window so far and names the estimators still to come, so that a reader that
joins late (the topic is latched) still reads the whole window.
"""
from __future__ import annotations

from pidoc_ros.core.identification import ESTIMATORS, Estimate

KEPT_WINDOWS = 8                # windows remembered for estimators still to come


class ModelBoard:
    def __init__(self):
        self._windows: dict[int, dict[str, Estimate | str]] = {}
        self.latest: dict[str, Estimate | str] = {}     # each estimator's, of any window
        self.windows = 0                                # windows with an estimate out

    def add(self, window: int, estimates: dict[str, Estimate | str], expected: tuple[str, ...]
            ) -> tuple[dict[str, Estimate | str], tuple[str, ...]]:
        """Take some estimators' answers on `window`: all of that window's so far, in
        ESTIMATORS' order, and those of `expected` still to come."""
        self.windows += window not in self._windows
        known = self._windows.setdefault(window, {})
        known.update(estimates)
        self.latest.update(estimates)
        while len(self._windows) > KEPT_WINDOWS:
            del self._windows[min(self._windows)]
        return ({name: known[name] for name in ESTIMATORS if name in known},
                tuple(name for name in expected if name not in known))
