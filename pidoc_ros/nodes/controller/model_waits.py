"""The answers a controller holds back until the plant's model has come (`wait_for_model`).
A wait released hands back the answers it held, in order.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from pidoc_ros.nodes.controller.model_choice import PARAMETER, ModelChoice
from pidoc_ros.online.samples import Sample, Timeline


@dataclass(frozen=True)
class Hold:
    """The hold on the answer to the sample at `t` began (held_s None), or ended after held_s
    seconds, `by` "model" (a new estimate), "timeout" or "off" (waiting was switched off)."""
    t: float
    held_s: float | None = None
    by: str = ""


class ModelWaits:
    """The samples whose answers wait for a model, in order: a held one until the count of
    accepted estimates has risen past what it was when the sample came, or `timeout` has
    passed since its hold began; those after it behind it, at most `limit` in all (past it
    the oldest behind the held one is dropped). Pure: the node says what came and when,
    answers what this hands back and logs the holds."""

    def __init__(self, limit: int):
        self._queue: deque[tuple[object, float, int | None]] = deque()
        self._limit = limit
        self._began: float | None = None            # when the head's hold began; None: none
        self.waits = self.timed_out = self.dropped = 0
        self._held_s = 0.0                           # of the holds that ended

    def __len__(self) -> int:
        return len(self._queue)

    @property
    def waiting(self) -> bool:
        return self._began is not None

    def held_s(self, now: float) -> float:
        """Wall seconds held in all, the hold going on included."""
        return self._held_s + (now - self._began if self._began is not None else 0.0)

    def add(self, item, t: float, updates: int | None = None) -> None:
        """Queue `item`, the sample at `t`; to hold it, `updates`: the estimates accepted."""
        if len(self._queue) == self._limit:
            del self._queue[1]
            self.dropped += 1
        self._queue.append((item, t, updates))

    def due(self, updates: int, now: float, timeout: float | None) -> tuple[list, list[Hold]]:
        """The items to answer now, in order, and the holds that began or ended on the way;
        `timeout` None: waiting is off (mu_source parameter, or wait_for_model 0)."""
        items, holds = [], []
        while self._queue:
            item, t, came_with = self._queue[0]
            if came_with is not None:
                by = self._ended_by(updates > came_with, now, timeout)
                if not by:
                    if not self.waiting:
                        self._began, self.waits = now, self.waits + 1
                        holds.append(Hold(t))
                    break
                if self.waiting:
                    held, self._began = now - self._began, None
                    self._held_s += held
                    self.timed_out += by == "timeout"
                    holds.append(Hold(t, held, by))
            self._queue.popleft()
            items.append(item)
        return items, holds

    def _ended_by(self, new_model: bool, now: float, timeout: float | None) -> str:
        """Why the hold on the head ends now; "" while it stays."""
        if new_model:
            return "model"
        if timeout is None:
            return "off"
        return "timeout" if self.waiting and now - self._began >= timeout else ""


class WindowEnds:
    """Which samples end one of pidoc's windows, counted as pidoc counts them: the samples its
    Timeline hands on since time last started over. A controller answers every sample, but a
    stray or a duplicate stamp, which pidoc drops, must not shift the count, or the hold would
    fall on a sample before the window's last, which pidoc waits for."""

    def __init__(self):
        self.timeline = Timeline()
        self._counted = 0

    def ends_window(self, sample: Sample, every: int) -> bool:
        """Whether the count passes a multiple of `every` with `sample` (a jump's confirmed
        samples come together, with the last of them)."""
        restarted, taken = self.timeline.admit(sample)
        before = 0 if restarted else self._counted
        self._counted = before + len(taken)
        return every > 0 and self._counted // every > before // every


class HeldAnswers:
    """The answers a controller holds for its `model`: with `wait_for_model` = N > 0 and an
    estimator as the model's source, the answer to every N-th sample as pidoc counts them
    waits until an estimate has been accepted since the sample came, or for `timeout`
    seconds (as `set` last gave them); the answers after it wait behind it."""

    wait_for_model: int
    timeout: float

    def __init__(self, model: ModelChoice, limit: int):
        self.model = model
        self.window_ends, self.waits = WindowEnds(), ModelWaits(limit)

    def set(self, wait_for_model: int, timeout: float) -> None:
        self.wait_for_model, self.timeout = wait_for_model, timeout

    def __len__(self) -> int:
        return len(self.waits)

    @property
    def waiting(self) -> bool:
        """Whether a held answer waits."""
        return self.waits.waiting

    @property
    def _every(self) -> int:
        return self.wait_for_model if self.model.source != PARAMETER else 0

    def at_once(self, item, sample: Sample) -> bool:
        """Whether to answer `sample` at once; if not, `item` waits, until `due` hands it
        back."""
        hold = self.window_ends.ends_window(sample, self._every)
        if not hold and not self.waits:
            return True
        self.waits.add(item, sample.t, self.model.updates if hold else None)
        return False

    def due(self, now: float) -> tuple[list, list[tuple[str, str | None]]]:
        """The items to answer now, in order, and what to log of the holds that began or
        ended on the way: an info, and a warning or None."""
        items, holds = self.waits.due(self.model.updates, now,
                                      self.timeout if self._every else None)
        return items, [self._notes(hold) for hold in holds]

    def _notes(self, hold: Hold) -> tuple[str, str | None]:
        model = self.model
        if hold.held_s is None:
            return (f"holding the answer to t = {hold.t:.2f} s until a new {model.source} "
                    "estimate comes"), None
        estimate = model.estimate
        by = {"model": f"by window {estimate[1]}'s estimate" if estimate else "by an estimate",
              "timeout": f"by model_wait_timeout ({self.timeout:g} s)",
              "off": "as waiting for models is off"}[hold.by]
        ended = (f"the answer to t = {hold.t:.2f} s released after {hold.held_s:.1f} s {by}; "
                 f"mu_model {model}")
        if hold.by != "timeout":
            return ended, None
        return ended, (f"no new {model.source} estimate came within model_wait_timeout: "
                       f"answered t = {hold.t:.2f} s with mu_model {model} "
                       f"({self.waits.timed_out} timed out in all)")
