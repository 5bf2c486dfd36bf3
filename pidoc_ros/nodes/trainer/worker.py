"""Training windows on a thread beside the ROS executor, and the textbook estimators on
another.

The executor hands over windows and collects results through queues and never waits on
either; the training worker owns the network weights (for warm starts). When windows arrive
faster than a worker gets through them, the newest pending one wins and the others are
counted as skipped.

A job trains PIDOC (the published objective) or, with `identify` settings, identifies the
plant's mu on its window: the network on the training worker, and the baselines (least
squares, the weak form, output error) on the baseline worker, so that their estimates go out
in a fraction of a second whatever the network does: trains, diverges, is cancelled or
skipped.
"""
from __future__ import annotations

import enum
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np
import torch

from pidoc_ros.core.baselines import baseline_estimates
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import BASELINES, Estimate, IdentifySettings
from pidoc_ros.core.inverse import IdentifyFit
from pidoc_ros.core.training import PidocFit, TrainResult, train
from pidoc_ros.nodes.trainer.windowing import Window


@dataclass
class Job:
    window: Window
    cfg: PidocConfig
    x_initial: float
    warm_start: bool
    full_at: float                   # time.monotonic() when the window filled
    identify: IdentifySettings | None = None     # None: the pidoc objective

    @property
    def trains_network(self) -> bool:
        return self.identify is None or "pinn" in self.identify.estimators

    @property
    def runs_baselines(self) -> bool:
        return self.identify is not None and bool(set(BASELINES) & set(self.identify.estimators))

    def fit(self):
        window = self.window
        if self.identify is None:
            return PidocFit(self.cfg, window.t, window.x, self.x_initial)
        return IdentifyFit(self.cfg, window.t, window.x, window.x_dot, window.effort,
                           identify_from=self.identify.identify_from,
                           mu_initial=self.identify.mu_initial,
                           residual_weight=self.identify.residual_weight)


class Ending(enum.Enum):
    """How a window's run ended."""
    TRAINED = "trained"
    CANCELLED = "cancelled"          # the cancel service, or the node stopping: nothing to send
    FAILED = "failed"                # it raised: `Outcome.error` says what


@dataclass
class Outcome:
    job: Job
    result: TrainResult | None
    trajectory: np.ndarray | None    # (3, N): x, x', x''
    ending: Ending
    started_at: float
    finished_at: float
    error: str | None = None         # what a failed run raised
    # identify: "pinn" -> the network's estimate
    estimates: dict[str, Estimate | str] | None = None


@dataclass
class Estimated:
    """The baselines of one window: each one's estimate, or why it gave none."""
    job: Job
    estimates: dict[str, Estimate | str]
    started_at: float
    finished_at: float


class OneAtATime:
    """A thread that runs one job at a time; a job that comes while idle starts at once, and
    of those that come while busy only the newest waits (the others are counted as skipped).
    A subclass says what a job's run gives (`_work`), which goes on `outcomes`."""

    def __init__(self, name: str):
        self.outcomes: queue.Queue = queue.Queue()
        self._wakeup = threading.Condition()
        self._current: Job | None = None
        self._next: Job | None = None
        self._cancel = threading.Event()
        self._stopping = False
        self.skipped = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Job) -> Job | None:
        """Start `job` or let it wait; the waiting job it replaces (now skipped), if any."""
        with self._wakeup:
            replaced = None
            if self._current is None:
                self._start(job)
            else:
                replaced, self._next = self._next, job
                self.skipped += replaced is not None
            self._wakeup.notify()
            return replaced

    def cancel_current(self) -> bool:
        """Stop the run in progress after its current iteration; True if there was one."""
        with self._wakeup:
            if self._current is None:
                return False
            self._cancel.set()
            return True

    def close(self, timeout: float = 10.0) -> bool:
        """Cancel, stop and join; True if the thread ended in time."""
        with self._wakeup:
            self._stopping = True
            self._cancel.set()
            self._wakeup.notify()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while True:
            with self._wakeup:
                while self._current is None and not self._stopping:
                    self._wakeup.wait()
                if self._stopping:
                    return
                job = self._current
            outcome = self._work(job)
            with self._wakeup:
                self.outcomes.put(outcome)
                self._current = None
                if self._next is not None:
                    self._start(self._next)
                    self._next = None

    def _start(self, job: Job) -> None:
        """Make `job` the current run (under the lock); a cancel from now on is its own."""
        self._current = job
        self._cancel.clear()

    def _work(self, job: Job):
        """The run of one job: what goes on `outcomes`."""
        raise NotImplementedError


class BaselineWorker(OneAtATime):
    def __init__(self):
        super().__init__("pidoc-baselines")

    def _work(self, job: Job) -> Estimated:
        started, window = time.monotonic(), job.window
        estimates = baseline_estimates(window.t, window.x, window.x_dot, window.effort,
                                       job.identify)
        return Estimated(job, estimates, started, time.monotonic())


class TrainingWorker(OneAtATime):
    def __init__(self):
        self._warm: tuple[tuple, torch.Tensor] | None = None
        self.progress: tuple[int, float] | None = None      # (iteration, loss) of the current run
        super().__init__("pidoc-training")

    def training(self) -> tuple[Job | None, tuple[int, float] | None]:
        """The run in progress, if any, and its latest (iteration, loss), read together."""
        with self._wakeup:
            return self._current, self.progress if self._current is not None else None

    def _start(self, job: Job) -> None:
        super()._start(job)
        self.progress = None

    def _work(self, job: Job) -> Outcome:
        started = time.monotonic()
        cfg = job.cfg
        shape = (cfg.layers, cfg.neurons, cfg.dtype, job.identify is None)
        warm = job.warm_start and self._warm is not None and self._warm[0] == shape
        theta0 = self._warm[1] if warm else None
        # whatever a window does, the next one still trains
        try:
            fit = job.fit()
            result = train(fit, theta0=theta0, cancel=self._cancel,
                           progress=lambda i, loss: setattr(self, "progress", (i, loss)))
            if result.cancelled:
                return Outcome(job, result, None, Ending.CANCELLED, started, time.monotonic())
            trajectory = fit.trajectory(result.theta)
            estimates = None if job.identify is None else {"pinn": fit.estimate(result)}
        except Exception as error:
            return Outcome(job, None, None, Ending.FAILED, started, time.monotonic(),
                           error=f"{type(error).__name__}: {error}")
        self._warm = (shape, result.theta)
        return Outcome(job, result, trajectory, Ending.TRAINED, started, time.monotonic(),
                       estimates=estimates)


class WindowWorkers:
    """The network's worker and the baselines' side by side: each window goes to those its
    job runs, and what they finish comes back in one stream."""

    def __init__(self):
        self.network = TrainingWorker()
        self.baselines = BaselineWorker()

    def submit(self, job: Job) -> tuple[Job | None, bool]:
        """The network's waiting job that `job` replaced (skipped), if any, and whether the
        baselines skipped one."""
        baselines_skipped = job.runs_baselines and self.baselines.submit(job) is not None
        return (self.network.submit(job) if job.trains_network else None), baselines_skipped

    def finished(self) -> list[Outcome | Estimated]:
        """What the workers finished since the last call, the baselines' first."""
        done = []
        for worker in (self.baselines, self.network):
            while not worker.outcomes.empty():
                done.append(worker.outcomes.get_nowait())
        return done

    def close(self) -> bool:
        """Stop both; True if both threads ended in time."""
        return all([self.network.close(), self.baselines.close()])
