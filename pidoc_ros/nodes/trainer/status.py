"""What the pidoc node says of its windows: the status values and level, and its log lines.

Pure, so that the rules of the `pidoc: training` status (docs/graph.md) are tested without a
graph: which counts it carries, when it warns, and what each line of the log says.
"""
from __future__ import annotations

import math

from pidoc_ros.core.identification import BASELINES, Estimate
from pidoc_ros.nodes.trainer.latched_outbox import WAITING_LIMIT, LatchedOutbox
from pidoc_ros.nodes.trainer.model_board import ModelBoard
from pidoc_ros.nodes.trainer.windowing import Windower
from pidoc_ros.nodes.trainer.worker import Ending, Estimated, Job, Outcome

RISES = ("samples dropped", "samples missing",
         "windows skipped (training is slower than the windows arrive)")


def span(outcome: Outcome | Estimated | Job) -> str:
    window = (outcome if isinstance(outcome, Job) else outcome.job).window
    return f"window {window.index} [t {window.t[0]:.2f}-{window.t[-1]:.2f} s]"


def counts(windower: Windower, outbox: LatchedOutbox, skipped: int, not_trained: dict[Ending, int],
           training: bool) -> dict:
    dropped = windower.dropped
    return {
        "state": "training" if training else "buffering",
        "buffered": windower.buffered,
        "windows_filled": windower.windows,
        "windows_published": outbox.published,
        "windows_waiting": len(outbox),
        "windows_dropped_unpublished": outbox.dropped,
        "windows_unacknowledged": outbox.unacknowledged,
        "windows_skipped": skipped,
        "windows_failed": not_trained[Ending.FAILED],
        "windows_cancelled": not_trained[Ending.CANCELLED],
        "samples_accepted": windower.accepted,
        "samples_missing": windower.timeline.missing,
        "samples_pending": windower.timeline.pending,
        "samples_dropped": sum(dropped.values()),
        **{f"dropped_{reason}": count for reason, count in sorted(dropped.items())},
        "buffer_restarts": windower.restarts,
    }


def rising_counts(values: dict) -> tuple[int, int, int]:
    """The counts whose rise since the last status is a WARN, in the order of RISES."""
    return values["samples_dropped"], values["samples_missing"], values["windows_skipped"]


def progress(training: Job, iteration: int, loss: float) -> dict:
    return {"training_window": training.window.index, "training_iteration": iteration,
            "training_loss": loss}


def last_window(last: Outcome) -> dict:
    window, result = last.job.window, last.result
    median_spacing, widest_gap = window.spacing()
    values = {"window_index": window.index, "window_start_s": float(window.t[0]),
              "window_median_spacing_s": median_spacing, "window_max_gap_s": widest_gap,
              "latency_s": last.finished_at - last.job.full_at}
    if result is not None:
        values.update(iterations=result.iterations, evaluations=result.evaluations,
                      stop_reason=result.stop_reason, loss=result.final_loss,
                      **{f"loss_{k}": v for k, v in result.loss_terms.items()},
                      train_time_s=result.train_time_s, kernel=result.kernel,
                      device=result.device)
    return values


def _mu(estimate: Estimate | str | None) -> float:
    return estimate.mu if isinstance(estimate, Estimate) else math.nan


def identification(board: ModelBoard, baselines_skipped: int, without_effort: int) -> dict:
    """Each estimator's latest estimate (nan: none yet, or its last window gave none), the
    windows with an estimate out (each goes out once per estimator that finishes), the
    windows the textbook estimators skipped, and the samples that carried no force."""
    latest = board.latest
    return {"mu_estimate": _mu(latest.get("pinn")),
            **{f"mu_estimate_{name}": _mu(latest.get(name)) for name in BASELINES},
            "windows_published": board.windows,
            "windows_skipped_baselines": baselines_skipped,
            "samples_without_effort": without_effort}


def baselines_skip_warning(newer: Job, skipped_in_all: int) -> str:
    return (f"{span(newer)}: the textbook estimators are still on an older window; the one "
            f"waiting was skipped ({skipped_in_all} in all)")


def level(last: Outcome | None, rises: tuple[int, int, int], state: str) -> tuple[str, str]:
    """ERROR while the last window failed; WARN once for samples dropped, or missing from the
    stream (a gap in the stamps), or windows skipped, since the last status; OK otherwise."""
    if last is not None and last.ending is Ending.FAILED:
        return "ERROR", f"window {last.job.window.index} failed: {last.error}"
    if any(rises):
        return "WARN", ", ".join(f"{count} {what}" for count, what in zip(rises, RISES)
                                 if count)
    return "OK", state


def skip_warning(skipped: Job, newer: Job, filled_every_s: float, last: Outcome | None,
                 skipped_in_all: int) -> str:
    """Why a window was never trained, and what to change so that each one is."""
    result = last.result if last is not None else None
    pace = f"windows fill every {filled_every_s:.2f} s" + (
        f", the last one trained in {result.train_time_s:.2f} s" if result is not None else "")
    return (f"window {skipped.window.index} skipped: window {newer.window.index} filled before "
            f"training could start on it ({pace}; {skipped_in_all} skipped in all). "
            "Training is slower than the windows arrive: to train every window, raise hop, "
            "lower max_iter, or feed the samples slower (the sim's real_time_factor)")


def untrained_line(outcome: Outcome) -> str:
    """A run that ended without a result: cancelled (a warning), or failed (an error)."""
    why = "cancelled" if outcome.ending is Ending.CANCELLED else outcome.error
    return f"{span(outcome)}: {why}; nothing published"


def dropped_line(dropped: Outcome) -> str:
    return (f"{span(dropped)}: dropped unpublished, {WAITING_LIMIT} newer windows are waiting "
            "for a reader that does not take them")


def _estimates_text(estimates: dict[str, Estimate | str], estimate_keys: dict[str, str]) -> str:
    return "".join(f"; {estimate_keys[name]} "
                   + (f"{estimate.mu:.6g} ({estimate.seconds:.2f} s)"
                      if isinstance(estimate, Estimate) else "none")
                   for name, estimate in estimates.items())


def published_line(outcome: Outcome, published_at: float, estimate_keys: dict[str, str]) -> str:
    """`estimate_keys`: each estimate's name on pidoc/model (mu_pinn, ...), as the log names it."""
    result = outcome.result
    terms = ", ".join(f"{name} {value:.4g}" for name, value in result.loss_terms.items())
    return (f"{span(outcome)}: {result.iterations} iterations, loss {result.final_loss:.6g} "
            f"({terms}), {result.train_time_s:.2f} s training on the {result.kernel} path"
            + _estimates_text(outcome.estimates or {}, estimate_keys)
            + f"; published {published_at - outcome.job.full_at:.2f} s after the window "
            "filled")


def estimated_line(estimated: Estimated, published_at: float,
                   estimate_keys: dict[str, str]) -> str:
    """A window's textbook estimates, as they go out."""
    return (f"{span(estimated)}: textbook estimators"
            + _estimates_text(estimated.estimates, estimate_keys)
            + f"; published {published_at - estimated.job.full_at:.2f} s after the window "
            "filled")


def published_lines(outcome: Outcome | Estimated, published_at: float,
                    estimate_keys: dict[str, str]) -> list[str]:
    """What to log of a window that went out: the published line (info), then a warning for
    each estimator that gave no estimate."""
    line = (estimated_line if isinstance(outcome, Estimated) else published_line)(
        outcome, published_at, estimate_keys)
    return [line] + [f"{span(outcome)}: no {name} estimate: {problem}"
                     for name, problem in (outcome.estimates or {}).items()
                     if isinstance(problem, str)]
