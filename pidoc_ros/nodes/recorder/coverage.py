"""What a reader missed of a stamped stream, from the stamps it got.

A sample stream is stamped k dt from the start of each episode (t = 0 again after a reset),
so a reader that joined late sees a first stamp after 0, and one that lost messages sees a
step of several dt. The stream's dt is its smallest step: the stamps alone tell it, whatever
the simulator's parameters were.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GAP_STEPS = 1.5                 # a step longer than this many dt left samples out


@dataclass(frozen=True)
class Missed:
    """Stamps a stream must have had but the reader never got, about (rounded to dt)."""
    at_start: int               # before the first stamp of an episode (joined late)
    in_gaps: int                # between two stamps it got
    first_stamp_s: float        # the first stamp it got, s
    episodes: int               # stretches that start again from an earlier stamp

    @property
    def total(self) -> int:
        return self.at_start + self.in_gaps


def missed_stamps(stamps_ns: np.ndarray) -> Missed | None:
    """What `stamps_ns` (in the order received) leave out; None until two distinct stamps
    give the spacing."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    steps = np.diff(stamps)
    forward = steps[steps > 0]
    if forward.size == 0:
        return None
    spacing = float(forward.min())
    starts = np.concatenate([stamps[:1], stamps[1:][steps < 0]])   # each episode's first
    long_steps = forward[forward > GAP_STEPS * spacing]
    return Missed(at_start=int(np.rint(starts / spacing).sum()),
                  in_gaps=int((np.rint(long_steps / spacing) - 1).sum()),
                  first_stamp_s=float(stamps[0]) / 1e9, episodes=int(starts.size))


def missed_text(topic: str, missed: Missed) -> str:
    """'/vdp/command: about 4 missed (the first stamp it got is t = 0.04 s)', the words
    of the recorder's status and last line."""
    parts = []
    if missed.at_start:
        parts.append(f"{missed.at_start} before its first stamp (t = "
                     f"{missed.first_stamp_s:.4g} s)" if missed.episodes == 1 else
                     f"{missed.at_start} before the first stamps of its {missed.episodes} "
                     "episodes")
    if missed.in_gaps:
        parts.append(f"{missed.in_gaps} in gaps between stamps")
    return f"{topic}: about {missed.total} missed ({', '.join(parts)})"
