"""What a recorder holds of each topic it wants, and what its status and last line say.

Pure, so that the words of `pidoc-record` (received, written, refused, never received by the
stamps) are tested without a graph or a bag; the node only subscribes and writes.
"""
from __future__ import annotations

import struct
from array import array
from dataclasses import dataclass, field

import numpy as np

from pidoc_ros.online.samples import NANO

from .coverage import Missed, missed_stamps, missed_text


@dataclass
class Recorded:
    """One topic in the bag, and its counts."""
    topic: str
    connection: object                   # the bag writer's connection for the topic
    stream: bool = False                 # its header stamps tell what was missed
    received: int = 0
    written: int = 0
    subscription: object = None
    stamps: array = field(default_factory=lambda: array("q"))   # a stream's, ns, as received

    def receive(self, data: bytes) -> None:
        self.received += 1
        if self.stream:
            self.stamps.append(header_stamp_ns(data))


def header_stamp_ns(data: bytes) -> int:
    """The stamp of a serialized message whose first field is a std_msgs/Header: CDR puts
    its sec (int32) and nanosec (uint32) right after the 4-byte encapsulation header, whose
    second byte says the byte order."""
    sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return sec * NANO + nanosec


def counts_text(counts: dict[str, int]) -> str:
    """"1000 messages: /vdp/charge 1000, ..."; the same words for a recorder and a bag."""
    listed = ", ".join(f"{topic} {count}" for topic, count in counts.items())
    return f"{sum(counts.values())} messages" + (f": {listed}" if listed else "")


class Recordings:
    """The topics wanted, in order: each recorded, refused with the reason, or waiting for a
    publisher."""

    def __init__(self, wanted: list[str]):
        self.wanted = list(dict.fromkeys(wanted))
        self.recorded: dict[str, Recorded] = {}
        self.refused: dict[str, str] = {}
        self.state = "recording"
        self.last_failure = ""

    def waiting(self) -> list[str]:
        return [t for t in self.wanted if t not in self.recorded and t not in self.refused]

    def written(self) -> dict[str, int]:
        return {r.topic: r.written for r in self.recorded.values()}

    def unwritten(self) -> int:
        return sum(r.received - r.written for r in self.recorded.values())

    def missed(self) -> dict[str, Missed]:
        """Per stream, what its stamps say was never received (joined late, or lost)."""
        found = {}
        for record in self.recorded.values():
            missed = missed_stamps(np.frombuffer(record.stamps, np.int64)) \
                if record.stream else None
            if missed is not None and missed.total:
                found[record.topic] = missed
        return found

    def status_values(self, bag: str) -> dict:
        return {"state": self.state, "bag": bag,
                "messages_received": sum(r.received for r in self.recorded.values()),
                "messages_written": sum(self.written().values()),
                "messages_unwritten": self.unwritten(), "last_write_failure": self.last_failure,
                "topics_waiting": " ".join(self.waiting()),
                **{f"refused {topic}": why for topic, why in self.refused.items()},
                **{f"missed {topic}": m.total for topic, m in self.missed().items()},
                **self.written()}

    def level(self, unwritten_rose: bool) -> tuple[str, str]:
        """ERROR while messages went unwritten since the last status, WARN while a topic is
        refused or a stream's stamps say messages were never received, OK otherwise."""
        if unwritten_rose:
            return "ERROR", f"{self.state}; messages not written: {self.last_failure}"
        if self.refused:
            return "WARN", f"{self.state}; {len(self.refused)} topics refused"
        if missed := self.missed():
            return "WARN", f"{self.state}; never received: " + "; ".join(
                missed_text(t, m) for t, m in missed.items())
        return "OK", self.state

    def last_line(self, bag: str) -> tuple[str, str]:
        """(level, line) of the recorder's last word: ERROR where a message received was not
        written or the bag was not closed, WARN where a stream's stamps say some never came."""
        unwritten, missed = self.unwritten(), self.missed()
        missing = [f"{t} ({why})" for t, why in self.refused.items()] + \
            [f"{t} (no publisher)" for t in self.waiting()]
        line = (f"bag {bag} {self.state}: {counts_text(self.written())}; "
                + (f"{unwritten} received messages NOT written ({self.last_failure})"
                   if unwritten else "every message received was written")
                + (f"; not recorded: {', '.join(missing)}" if missing else "")
                + ("; never received, by their stamps (the recorder joined late, or they were "
                   "lost): " + "; ".join(missed_text(t, m) for t, m in missed.items())
                   if missed else ""))
        closed = self.state == "closed"
        return ("ERROR" if unwritten or not closed else "WARN" if missed else "OK"), line
