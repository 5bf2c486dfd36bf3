"""The pidoc node's `pidoc: training` status and log lines, without a graph
(`online.training_status`)."""
import math

import numpy as np
import torch

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import Estimate
from pidoc_ros.core.training import TrainResult
from pidoc_ros.online import training_status as status
from pidoc_ros.online.latched_outbox import LatchedOutbox
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.windowing import Window, Windower
from pidoc_ros.online.worker import Ending, Job, Outcome

NOT_TRAINED = {Ending.FAILED: 0, Ending.CANCELLED: 0}


def window(index=3, t0=2.0):
    t = t0 + np.array([0.0, 0.01, 0.02, 0.05])
    return Window(index, t, np.ones(4), np.zeros(4), np.zeros(4))


def outcome(ending=Ending.TRAINED, estimates=None, error=None, full_at=10.0):
    result = None if ending is Ending.FAILED else TrainResult(
        torch.zeros(1), 120, 150, "ftol", 1.5, np.array([9.0, 2.5]),
        {"nn": 1.0, "ic": 0.5, "desired": 1.0}, "c", "cpu", 1.2)
    return Outcome(Job(window(), PidocConfig(), 1.0, False, full_at), result, None, ending,
                   full_at + 0.1, full_at + 1.75, error=error, estimates=estimates)


def test_counts_come_from_the_windower_the_outbox_and_the_runs():
    windower = Windower(3, 3)
    for k in range(4):
        windower.add(Sample(k * 0.01, 1.0, 0.0, math.nan))
    windower.drop("not_finite")
    outbox = LatchedOutbox(limit=1)
    outbox.add("w0")
    outbox.add("w1")
    values = status.counts(windower, outbox, 2, {Ending.FAILED: 1, Ending.CANCELLED: 4}, True)
    assert values == {
        "state": "training", "buffered": 1, "windows_filled": 1, "windows_published": 0,
        "windows_waiting": 1, "windows_dropped_unpublished": 1, "windows_unacknowledged": 0,
        "windows_skipped": 2, "windows_failed": 1, "windows_cancelled": 4,
        "samples_accepted": 4, "samples_missing": 0, "samples_pending": 0,
        "samples_dropped": 1, "dropped_not_finite": 1, "buffer_restarts": 0}
    assert status.rising_counts(values) == (1, 0, 2)
    idle = status.counts(Windower(3, 3), LatchedOutbox(), 0, NOT_TRAINED, False)
    assert idle["state"] == "buffering"


def test_the_last_window_carries_its_span_spacing_result_and_estimates():
    values = status.last_window(outcome(estimates={"pinn": Estimate(1.49, math.nan, 0.1),
                                                   "least_squares": None}))
    assert np.allclose([values.pop("window_median_spacing_s"), values.pop("window_max_gap_s")],
                       [0.01, 0.03])
    assert math.isnan(values.pop("mu_estimate_least_squares"))
    assert values == {
        "window_index": 3, "window_start_s": 2.0, "latency_s": 1.75, "iterations": 120,
        "evaluations": 150, "stop_reason": "ftol", "loss": 2.5, "loss_nn": 1.0,
        "loss_ic": 0.5, "loss_desired": 1.0, "train_time_s": 1.5, "kernel": "c",
        "device": "cpu", "mu_estimate": 1.49}
    failed = status.last_window(outcome(Ending.FAILED, error="RuntimeError: boom"))
    assert "iterations" not in failed and failed["window_index"] == 3


def test_a_failed_last_window_is_an_error_whatever_else_rose():
    failed = outcome(Ending.FAILED, error="RuntimeError: boom")
    assert status.level(failed, (5, 0, 0), "buffering") == \
        ("ERROR", "window 3 failed: RuntimeError: boom")


def test_what_rose_since_the_last_status_warns_and_settles():
    assert status.level(outcome(), (2, 0, 1), "training") == \
        ("WARN", "2 samples dropped, 1 windows skipped (training is slower than the windows "
                 "arrive)")
    assert status.level(outcome(), (0, 0, 0), "training") == ("OK", "training")
    assert status.level(None, (0, 7, 0), "buffering") == ("WARN", "7 samples missing")


def test_progress_names_the_window_in_training():
    assert status.progress(outcome().job, 40, 3.5) == {
        "training_window": 3, "training_iteration": 40, "training_loss": 3.5}


def test_the_log_lines_say_what_happened_to_a_window():
    done = outcome(estimates={"pinn": Estimate(1.49, math.nan, 0.1), "least_squares": None})
    assert status.span(done) == "window 3 [t 2.00-2.05 s]"
    assert status.published_line(done, 12.25, {"pinn": "mu_pinn",
                                              "least_squares": "mu_least_squares"}) == (
        "window 3 [t 2.00-2.05 s]: 120 iterations, loss 2.5 (nn 1, ic 0.5, desired 1), 1.50 s "
        "training on the c path; mu_pinn 1.49; mu_least_squares none; published 2.25 s after "
        "the window filled")
    assert status.untrained_line(outcome(Ending.CANCELLED)) == \
        "window 3 [t 2.00-2.05 s]: cancelled; nothing published"
    assert status.untrained_line(outcome(Ending.FAILED, error="ValueError: nan")) == \
        "window 3 [t 2.00-2.05 s]: ValueError: nan; nothing published"
    assert status.dropped_line(done).startswith(
        "window 3 [t 2.00-2.05 s]: dropped unpublished, 5 newer windows are waiting")


def test_a_skipped_window_says_how_fast_they_fill_and_train():
    skipped, newer = outcome().job, Job(window(4), PidocConfig(), 1.0, False, 20.0)
    assert status.skip_warning(skipped, newer, 0.5, outcome(), 7).startswith(
        "window 3 skipped: window 4 filled before training could start on it (windows fill "
        "every 0.50 s, the last one trained in 1.50 s; 7 skipped in all). ")
    assert "the last one trained" not in status.skip_warning(skipped, newer, 0.5, None, 1)
