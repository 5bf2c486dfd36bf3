"""A controller's status on /diagnostics: its values, from the parts that keep them, and its
level.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

from pidoc_ros.nodes.controller.answers import Answers
from pidoc_ros.nodes.controller.held_commands import HeldCommands
from pidoc_ros.nodes.controller.model_choice import ModelChoice
from pidoc_ros.nodes.controller.model_waits import HeldAnswers

# the counts whose rise since the last status is a WARN, and how its message names them
RECENT_TROUBLE = {"samples_dropped": "samples dropped",
                  "reference_missing": "samples without a reference",
                  "trajectories_rejected": "trajectories refused",
                  "model_rejected": "models refused",
                  "model_waits_timed_out": "model waits timed out",
                  "publish_failures": "commands given up (publish failed)"}


class Latencies:
    """The latest `kept` latencies of the answers, in seconds: the percentiles say how the
    controller answers now, not since it started."""

    def __init__(self, kept: int):
        self._seconds: deque[float] = deque(maxlen=kept)

    def add(self, seconds: float) -> None:
        self._seconds.append(seconds)

    def percentiles_ms(self, *q: float) -> tuple[float, ...]:
        """In milliseconds; nan while none has been answered."""
        milliseconds = np.array(self._seconds) * 1e3
        return tuple(float(np.percentile(milliseconds, p)) if milliseconds.size else math.nan
                     for p in q)


def status_values(answers: Answers, model: ModelChoice, held_answers: HeldAnswers,
                  held: HeldCommands, latencies: Latencies, publish_failures,
                  unacknowledged: list[str], now: float) -> dict:
    """`publish_failures`: the count and last of the commands given up (`flow`);
    `unacknowledged`: the topics whose readers had not acknowledged every command at a stop;
    `now`: monotonic seconds, for the wait going on."""
    waits, window_ends = held_answers.waits, held_answers.window_ends
    p50, p99 = latencies.percentiles_ms(50, 99)
    return {"law": answers.law, "reference": answers.reference,
            "samples_answered": answers.answered, "samples_dropped": answers.dropped,
            **{f"samples_out_of_sequence_{reason}": count for reason, count in
               sorted(window_ends.timeline.dropped.items())},
            "saturations": answers.saturations, "reference_missing": answers.reference_missing,
            "trajectories_received": answers.trajectories,
            "trajectories_rejected": sum(answers.trajectories_rejected.values()),
            **{f"trajectories_rejected_{reason}": count
               for reason, count in sorted(answers.trajectories_rejected.items())},
            "commands_held": held.held, "commands_dropped": held.dropped + waits.dropped,
            "publish_failures": publish_failures.count,
            "last_publish_failure": publish_failures.last,
            "unacknowledged_at_stop": " ".join(unacknowledged),
            "mu_source": model.source, "mu_model": float(model.mu),
            "model_updates": model.updates, "model_rejected": model.rejected,
            "model_window": model.window,
            "model_waits": waits.waits, "model_waits_timed_out": waits.timed_out,
            "model_wait_s": waits.held_s(now),
            "waiting_for_model": "true" if waits.waiting else "false",
            "latency_p50_ms": p50, "latency_p99_ms": p99}


def status_level(values: dict, rises: Callable[..., tuple],
                 no_sample_on: str | None) -> tuple[str, str]:
    """WARN while no sample has come (on the topic `no_sample_on`), and while samples were
    dropped or had no reference, trajectories or models were refused, or a wait for a model
    timed out since the last status (the values count them since the start; `rises` gives
    how much counts rose since it last saw them, `online.rises.Rises`); OK otherwise."""
    troubles = [f"{what}: {rise}" for what, rise in
                zip(RECENT_TROUBLE.values(), rises(*(values[key] for key in RECENT_TROUBLE)))
                if rise]
    if no_sample_on is not None:
        troubles.insert(0, f"no sample has come on {no_sample_on}")
    if values["unacknowledged_at_stop"]:
        troubles.append("stopped before every command was acknowledged")
    message = ", ".join([f"{values['law']}, {values['reference']}, "
                         f"mu_model {values['mu_model']:g}", *troubles])
    return ("WARN" if troubles else "OK"), message
