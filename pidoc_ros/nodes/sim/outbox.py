"""A step's messages on their way out: the truth first, then the sample as measured.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

STREAMS = ("truth", "charge")       # vdp/truth, vdp/charge: the order a step goes out in


class Outbox:
    """One step's messages until each is out, in order: a reader whose queue is full holds
    the rest back rather than lose them, and is counted, per stream, with the wall time the
    refused tries took (over the node's life: a reset clears what is unsent, not the counts)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self._unsent: deque = deque()
        self._clock = clock
        self.held_back = dict.fromkeys(STREAMS, 0)
        self.held_back_s = 0.0

    def __len__(self) -> int:
        return len(self._unsent)

    def load(self, messages: dict) -> None:
        """This step's message of each stream, by its name in STREAMS."""
        self._unsent = deque((stream, messages[stream]) for stream in STREAMS)

    def clear(self) -> None:
        self._unsent.clear()

    def send(self, publish: Callable[[str, object], bool]) -> str | None:
        """Publish what is left, in order (`publish(stream, message)`: False when a full
        reader refused it); the stream held back, it and those after it left for the next
        try, or None once the step is out."""
        while self._unsent:
            stream, message = self._unsent[0]
            started = self._clock()
            if not publish(stream, message):
                self.held_back[stream] += 1
                self.held_back_s += self._clock() - started
                return stream
            self._unsent.popleft()
        return None
