"""The pidoc node's `pidoc: training` status and log lines, without a graph
(`online.training_status`)."""
import math

import numpy as np
import torch

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import ESTIMATORS, Estimate
from pidoc_ros.core.training import TrainResult
from pidoc_ros.nodes.trainer import status
from pidoc_ros.nodes.trainer.latched_outbox import LatchedOutbox
from pidoc_ros.nodes.trainer.model_board import ModelBoard
from pidoc_ros.nodes.trainer.windowing import Window, Windower
from pidoc_ros.nodes.trainer.worker import Ending, Estimated, Job, Outcome
from pidoc_ros.online.samples import Sample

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


def test_the_last_window_carries_its_span_spacing_and_result():
    values = status.last_window(outcome())
    assert np.allclose([values.pop("window_median_spacing_s"), values.pop("window_max_gap_s")],
                       [0.01, 0.03])
    assert values == {
        "window_index": 3, "window_start_s": 2.0, "latency_s": 1.75, "iterations": 120,
        "evaluations": 150, "stop_reason": "ftol", "loss": 2.5, "loss_nn": 1.0,
        "loss_ic": 0.5, "loss_desired": 1.0, "train_time_s": 1.5, "kernel": "c",
        "device": "cpu"}
    failed = status.last_window(outcome(Ending.FAILED, error="RuntimeError: boom"))
    assert "iterations" not in failed and failed["window_index"] == 3


def test_identification_carries_each_estimators_latest_or_nan_where_it_has_none():
    latest = {"pinn": Estimate(1.49, math.nan, 0.1, "ftol"),
              "output_error": Estimate(1.5001, 0.001, 0.05, "ftol"),
              "weak_form": "the window does not excite the damping term"}
    board = ModelBoard()
    board.add(0, {"weak_form": Estimate(1.4, 0.01, 0.1, "solved")}, ESTIMATORS)
    known, pending = board.add(1, latest, ESTIMATORS)
    assert (list(known), pending) == (["pinn", "weak_form", "output_error"], ("least_squares",))
    values = status.identification(board, 2, 7)
    assert [math.isnan(values.pop(key)) for key in ("mu_estimate_least_squares",
                                                     "mu_estimate_weak_form")] == [True, True]
    assert values == {"mu_estimate": 1.49, "mu_estimate_output_error": 1.5001,
                      "windows_published": 2, "windows_skipped_baselines": 2,
                      "samples_without_effort": 7}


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
    done = outcome(estimates={"pinn": Estimate(1.49, math.nan, 0.1, "ftol", 1.5)})
    keys = {"pinn": "mu_pinn", "least_squares": "mu_least_squares",
            "output_error": "mu_output_error"}
    assert status.span(done) == "window 3 [t 2.00-2.05 s]"
    assert status.published_line(done, 12.25, keys) == (
        "window 3 [t 2.00-2.05 s]: 120 iterations, loss 2.5 (nn 1, ic 0.5, desired 1), 1.50 s "
        "training on the c path; mu_pinn 1.49 (1.50 s); published 2.25 s after the window "
        "filled")
    baselines = Estimated(done.job, {"least_squares": "too few samples",
                                     "output_error": Estimate(1.5, 0.001, 0.05, "ftol", 0.25)},
                          10.0, 10.3)
    assert status.estimated_line(baselines, 10.5, keys) == (
        "window 3 [t 2.00-2.05 s]: textbook estimators; mu_least_squares none; "
        "mu_output_error 1.5 (0.25 s); published 0.50 s after the window filled")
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
