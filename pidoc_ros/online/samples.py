"""Reading the graph's samples and commands as its contract has them, and following the
samples' time base.

pidoc (to fill windows) and the monitor (to measure the plant) both read vdp/charge: they
drop the same samples for the same reasons, and agree on when time has really started over.
The simulator reads forces and commands with the same rules. What is refused is named by the
key it is counted under on /diagnostics.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

NANO = 1_000_000_000


def to_nanoseconds(seconds: float) -> int:
    """A time in seconds as the integer nanoseconds of its stamp, what stamps are matched by."""
    return int(round(seconds * NANO))
CONFIRM_SAMPLES = 5      # samples that must agree on a jump (a gap, a new time base) before it
                         # is believed
JUMP_SPACINGS = 100      # a jump ahead believed up to this many spacings is a gap; beyond, a
                         # new time base
GAP_SPACINGS = 1.5       # a spacing this many times the usual one means samples are missing,
                         # and must be confirmed
PENDING = "held unused: a jump in their stamps that nothing after it confirmed"  # at a stop


@dataclass(frozen=True)
class Sample:
    t: float
    x: float
    x_dot: float         # nan when the message carries no velocities
    effort: float        # nan when the message carries no efforts


def stamp_problem(sec: int, nanosec: int) -> str | None:
    """A builtin_interfaces/Time that cannot be a simulated time (t = 0 is the first sample
    of every episode, so a zero stamp is valid)."""
    return "bad_stamp" if sec < 0 or not 0 <= nanosec < NANO else None


def joint_values(names, arrays, joint: str) -> tuple[float, ...] | str:
    """The joint's entry of each JointState array (nan for an empty one), or why not: the
    joint is found by name, and every array is empty or as long as the names."""
    if joint not in names:
        return "no_joint"
    if any(len(array) not in (0, len(names)) for array in arrays):
        return "malformed"
    index = list(names).index(joint)
    return tuple(float(array[index]) if len(array) else math.nan for array in arrays)


def read_sample(sec: int, nanosec: int, names, positions, velocities, efforts, *,
                joint: str, bound: float) -> Sample | str:
    """The joint's sample, or the reason it is dropped: a sample must carry a position, and
    |x| and |x'| beyond `bound` are no physical state of the circuit (a finite 1e39 would
    make the whole window diverge)."""
    problem = stamp_problem(sec, nanosec)
    if problem is not None:
        return problem
    values = joint_values(names, (positions, velocities, efforts), joint)
    if isinstance(values, str):
        return values
    x, x_dot, effort = values
    if not len(positions):
        return "malformed"
    if not all(math.isfinite(value) for value, array in zip(values, (positions, velocities,
                                                                    efforts)) if len(array)):
        return "not_finite"
    if abs(x) > bound or abs(x_dot) > bound:
        return "out_of_range"
    return Sample(sec + nanosec * 1e-9, x, x_dot, effort)


def force_problem(u: float, limit: float) -> str | None:
    """A force the circuit cannot be driven with: not finite, or beyond `limit` (LSODA fails
    on a finite but absurd one, 1e300 say)."""
    if not math.isfinite(u):
        return "not_finite"
    return "out_of_range" if abs(u) > limit else None


def _stamped_entry(sec: int, nanosec: int, names, array, joint: str) -> float | str:
    """The joint's entry of a stamped message's array (nan when it is empty), or why not."""
    problem = stamp_problem(sec, nanosec)
    if problem is not None:
        return problem
    values = joint_values(names, (array,), joint)
    return values if isinstance(values, str) else values[0]


def read_command(sec: int, nanosec: int, names, efforts, *, joint: str,
                 limit: float) -> float | str:
    """The joint's commanded force, or the reason it is refused."""
    u = _stamped_entry(sec, nanosec, names, efforts, joint)
    if isinstance(u, str):
        return u
    if not len(efforts):
        return "malformed"
    return force_problem(u, limit) or u


def read_reference(sec: int, nanosec: int, names, positions, *, joint: str) -> Sample | str:
    """A vdp/command's stamp and the reference r it says the controller followed (nan when
    none was in force: an empty position), or the reason it is dropped."""
    r = _stamped_entry(sec, nanosec, names, positions, joint)
    if isinstance(r, str):
        return r
    if len(positions) and not math.isfinite(r):
        return "not_finite"
    return Sample(sec + nanosec * 1e-9, r, math.nan, math.nan)


class Timeline:
    """Follows the stamps of one stream and decides, sample by sample, what each one is.

    A stamp up to GAP_SPACINGS spacings after the last one continues the time base. Any other
    stamp (one that goes back, or jumps ahead) is held: when CONFIRM_SAMPLES samples in a row
    follow it, it is believed, and they are handed on; when the old time base goes on
    instead, the held samples were strays, and are dropped and counted. A believed jump of up
    to JUMP_SPACINGS spacings ahead is a gap (its missing samples are counted); any other is
    a new time base (a reset): time has started over. So one stray message never restarts a
    buffer, never fills one with made-up missing samples, and never ends or starts a window.
    """

    def __init__(self):
        self.dropped = Counter()
        self.restarts = 0
        self.missing = 0
        self._last: float | None = None
        self._spacing: float | None = None
        self._held: list[Sample] = []

    @property
    def pending(self) -> int:
        """Samples held until the samples after them confirm or refute their jump: neither
        used nor dropped yet (at the end of a stream, never either)."""
        return len(self._held)

    def admit(self, sample: Sample) -> tuple[bool, list[Sample]]:
        """(whether time started over before them, the samples to use now, in order)."""
        if self._last is None:
            return self._continue([sample])
        if sample.t == self._last or (self._held and sample.t == self._held[-1].t):
            self.dropped["duplicate_stamp"] += 1
            return False, []
        if self._follows(self._last, sample.t, GAP_SPACINGS):
            self._drop_held()
            return self._continue([sample])
        if self._held and self._follows(self._held[-1].t, sample.t, JUMP_SPACINGS):
            self._held.append(sample)
        else:
            self._drop_held()
            self._held = [sample]
        if len(self._held) < CONFIRM_SAMPLES:
            return False, []
        held, self._held = self._held, []
        if self._follows(self._last, held[0].t, JUMP_SPACINGS):      # a gap in the stream
            return self._continue(held)
        self.restarts += 1
        self._last = self._spacing = None
        return True, self._continue(held)[1]

    def _follows(self, previous: float, t: float, spacings: float) -> bool:
        """Whether t comes after `previous` within this many spacings."""
        return previous < t and (self._spacing is None
                                 or t - previous <= spacings * self._spacing)

    def _continue(self, samples: list[Sample]) -> tuple[bool, list[Sample]]:
        """Take samples on the current time base, learning its spacing as they come."""
        for sample in samples:
            if self._last is not None:
                spacing = sample.t - self._last
                if self._spacing is None:
                    self._spacing = spacing
                elif spacing > GAP_SPACINGS * self._spacing:
                    self.missing += round(spacing / self._spacing) - 1
                elif spacing >= self._spacing / GAP_SPACINGS:
                    self._spacing = spacing
            self._last = sample.t
        return False, samples

    def _drop_held(self) -> None:
        if self._held:
            self.dropped["stray_stamp"] += len(self._held)
            self._held = []
