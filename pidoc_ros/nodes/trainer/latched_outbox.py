"""Trained windows on their way to latched topics, one at a time.

A latched topic keeps one message, so a new one would overwrite what a slow reader has not
taken yet: the next window goes once every reader has acknowledged the last. A reader that
never does must not stop the node, though: `ack_wait_s` after the last went out, the next
goes over it, and that is counted. Windows that pile up meanwhile are bounded, the oldest
dropped (counted too).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

WAITING_LIMIT = 5               # trained windows kept for slow readers; past it the oldest goes
ACK_WAIT_S = 10.0               # longest a trained window waits for readers to take the last


@dataclass(frozen=True)
class Due:
    item: object
    over: object | None         # the last one out, where a reader has not taken it yet


class LatchedOutbox:
    def __init__(self, limit: int = WAITING_LIMIT, ack_wait_s: float = ACK_WAIT_S):
        self._limit, self._ack_wait_s = limit, ack_wait_s
        self._waiting: deque = deque()
        self.published = 0
        self.published_at = -math.inf   # time.monotonic() of the last one out
        self.dropped = 0                # waited past the limit: never published
        self.unacknowledged = 0         # published over a reader that had not taken the last
        self._last = None

    def __len__(self) -> int:
        return len(self._waiting)

    def add(self, item) -> object | None:
        """Queue a trained window; the oldest waiting one it pushed out, if any."""
        self._waiting.append(item)
        if len(self._waiting) <= self._limit:
            return None
        self.dropped += 1
        return self._waiting.popleft()

    def next_due(self, last_acknowledged: bool, now: float) -> Due | None:
        """The next window to publish now, if one waits and may go: the readers have the last
        (`last_acknowledged`), or it has been out `ack_wait_s`. The caller publishes it."""
        if not self._waiting:
            return None
        if not last_acknowledged and now - self.published_at < self._ack_wait_s:
            return None
        due = Due(self._waiting.popleft(), None if last_acknowledged else self._last)
        self.unacknowledged += not last_acknowledged
        self.published += 1
        self.published_at, self._last = now, due.item
        return due
