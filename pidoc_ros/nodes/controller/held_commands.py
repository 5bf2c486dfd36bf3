"""The commands a controller holds back, in order, while their readers cannot take them: a
command sent to nobody would be lost to them.
The send it is given publishes one command and says whether it went (False: a reader's full
queue held it back, `flow`).
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable

Send = Callable[[bytes], bool]


class HeldCommands:
    """Commands not sent yet, in order, at most `limit` (past it the oldest is dropped): one
    is held while any before it is, while the readers have not matched (fewer than the node
    wants: one left and is coming back), or while `send` says it did not go."""

    def __init__(self, limit: int):
        self._queue: deque[bytes] = deque()
        self._limit = limit
        self.held = self.dropped = 0                 # every command held, and those dropped

    def __len__(self) -> int:
        return len(self._queue)

    def send(self, command: bytes, matched: bool, send: Send) -> bool:
        """Send `command` now, or hold it behind the others; whether it went now."""
        if not self._queue and matched and send(command):
            return True
        if len(self._queue) == self._limit:
            self._queue.popleft()
            self.dropped += 1
        self._queue.append(command)
        self.held += 1
        return False

    def retry(self, send: Send) -> bool:
        """Send the held commands, in order, until one does not go; whether any is held."""
        while self._queue and send(self._queue[0]):
            self._queue.popleft()
        return bool(self._queue)
