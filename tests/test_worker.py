import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import IdentifySettings
from pidoc_ros.core.plant import simulate
from pidoc_ros.nodes.trainer import worker as worker_module
from pidoc_ros.nodes.trainer.windowing import Window
from pidoc_ros.nodes.trainer.worker import Ending, Job, TrainingWorker

SMALL = PidocConfig(layers=1, neurons=6, max_iter=30)
BENCHMARK = PidocConfig()


def job(index, cfg=SMALL, points=200, warm_start=False):
    t, x, v = simulate(cfg.mu, cfg.x0, cfg.v0, np.linspace(0.0, 10.0, points))
    return Job(Window(index, t, x, v, np.zeros_like(t)), cfg, cfg.x0, warm_start, time.monotonic())


def outcome(worker, timeout=60.0):
    return worker.outcomes.get(timeout=timeout)


@pytest.fixture
def worker():
    training = TrainingWorker()
    yield training
    assert training.close()


def test_a_window_trains_and_comes_back_with_its_trajectory(worker):
    assert worker.training() == (None, None)
    worker.submit(job(0))
    done = outcome(worker)
    assert done.ending is Ending.TRAINED and done.job.window.index == 0
    assert done.result.iterations == 30
    assert done.trajectory.shape == (3, 200) and np.all(np.isfinite(done.trajectory))
    assert done.finished_at >= done.started_at
    assert worker.training() == (None, None)


def test_only_the_newest_waiting_window_trains(worker, monkeypatch):
    release, real_train = threading.Event(), worker_module.train

    def held_train(*args, **kwargs):
        release.wait(30)
        return real_train(*args, **kwargs)
    monkeypatch.setattr(worker_module, "train", held_train)
    replaced = [worker.submit(job(index)) for index in range(4)]
    assert [r and r.window.index for r in replaced] == [None, None, 1, 2]
    assert worker.training()[0].window.index == 0
    assert worker.skipped == 2
    release.set()
    assert [outcome(worker).job.window.index for _ in range(2)] == [0, 3]
    assert worker.outcomes.empty()


def test_a_cancel_right_after_submit_stops_that_run(worker):
    worker.submit(job(0, BENCHMARK, points=3000))       # many seconds if not cancelled
    assert worker.cancel_current()
    done = outcome(worker, timeout=20)
    assert done.ending is Ending.CANCELLED and done.trajectory is None
    assert done.result.iterations < 100
    assert not worker.cancel_current()


def test_any_error_in_a_window_is_reported_and_the_next_one_trains(worker, monkeypatch):
    real_train = worker_module.train
    calls = []

    def failing_once(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise MemoryError("out of memory for the network kernel's buffers")
        return real_train(*args, **kwargs)
    monkeypatch.setattr(worker_module, "train", failing_once)
    worker.submit(job(0))
    failed = outcome(worker)
    assert failed.ending is Ending.FAILED
    assert failed.error == "MemoryError: out of memory for the network kernel's buffers"
    assert failed.result is None and failed.trajectory is None
    worker.submit(job(1))
    assert outcome(worker).ending is Ending.TRAINED


def test_an_error_in_the_network_estimate_fails_that_window_and_the_next_one_trains(
        worker, monkeypatch):
    """The estimate of an identifying window is taken inside the run's guard too: a raise
    there is that window's failure, not the end of the training thread."""
    real_estimate = worker_module.IdentifyFit.estimate
    calls = []

    def failing_once(fit, result):
        calls.append(1)
        if len(calls) == 1:
            raise FloatingPointError("the residual overflowed")
        return real_estimate(fit, result)
    monkeypatch.setattr(worker_module.IdentifyFit, "estimate", failing_once)
    identifying = IdentifySettings(estimators=("pinn",))
    worker.submit(replace(job(0), identify=identifying))
    failed = outcome(worker)
    assert (failed.ending, failed.error) == (Ending.FAILED,
                                             "FloatingPointError: the residual overflowed")
    worker.submit(replace(job(1), identify=identifying))
    trained = outcome(worker)
    assert trained.ending is Ending.TRAINED and set(trained.estimates) == {"pinn"}


def test_a_warm_start_begins_from_the_previous_windows_weights(worker):
    worker.submit(job(0))
    first = outcome(worker)
    worker.submit(job(1, warm_start=True))
    warm = outcome(worker)
    worker.submit(job(2, warm_start=False))
    cold = outcome(worker)
    assert warm.result.loss_history[0] < 0.5 * first.result.loss_history[0]
    assert cold.result.loss_history[0] == pytest.approx(first.result.loss_history[0])
