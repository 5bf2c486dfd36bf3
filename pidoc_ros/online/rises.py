"""The rises of a status's counts, for every node's level rules (pure, so that they are
tested without ROS)."""
from __future__ import annotations


class Rises:
    """How much each count rose since the last status: a level warns of what is new, and
    settles once it stops happening."""

    def __init__(self):
        self._last: tuple = ()

    def since_last(self, *counts) -> tuple:
        rises = tuple(now - then for now, then in
                      zip(counts, self._last or (0,) * len(counts)))
        self._last = counts
        return rises
