"""One offline PIDOC run, no ROS graph: simulate the free plant, train, measure.

This is what `pidoc-train`, `pidoc-reproduce` and the benchmark share, and it fixes the
result format (docs/graph.md, "The result format").
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import PidocConfig
from .desired import desired_trajectory
from .files import to_json
from .metrics import trajectory_metrics
from .plant import add_noise, simulate
from .training import PidocFit, Progress, TrainResult, train


@dataclass
class OfflineRun:
    cfg: PidocConfig
    t: np.ndarray
    x_data: np.ndarray
    x_free: np.ndarray
    v_free: np.ndarray
    trajectory: np.ndarray          # (3, N): x, x', x''
    result: TrainResult

    def summary(self) -> dict:
        """The result format: every setting, which path computed the network, the run, the
        metrics."""
        x, x_dot, x_ddot = self.trajectory
        return {
            "config": self.cfg.to_dict(),
            "kernel": self.result.kernel,
            "iterations": self.result.iterations,
            "evaluations": self.result.evaluations,
            "stop_reason": self.result.stop_reason,
            "train_time_s": self.result.train_time_s,
            "evaluation_time_s": self.result.evaluation_time_s,
            "mean_loss": self.result.mean_loss,
            "final_loss": self.result.final_loss,
            "loss_terms": self.result.loss_terms,
            "metrics": trajectory_metrics(self.t, x, x_dot, x_ddot, self.cfg.amplitude),
        }

    def write_json(self, path) -> None:
        Path(path).write_text(to_json(self.summary()))

    def write_arrays(self, path) -> None:
        x, x_dot, x_ddot = self.trajectory
        np.savez(path, t=self.t, x_data=self.x_data, x=x, x_dot=x_dot, x_ddot=x_ddot,
                 x_desired=desired_trajectory(self.t, self.cfg.amplitude)[0],
                 x_free=self.x_free, v_free=self.v_free, loss_history=self.result.loss_history)


def run_offline(cfg: PidocConfig, progress: Progress | None = None, cancel=None) -> OfflineRun:
    t, x_free, v_free = simulate(cfg.mu, cfg.x0, cfg.v0)
    x_data = add_noise(x_free, cfg.noise, np.random.default_rng(cfg.seed))
    fit = PidocFit(cfg, t, x_data, x_initial=cfg.x0)
    result = train(fit, progress=progress, cancel=cancel)
    return OfflineRun(cfg, t, x_data, x_free, v_free, fit.trajectory(result.theta), result)
