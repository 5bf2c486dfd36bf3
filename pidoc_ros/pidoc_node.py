"""`pidoc`: trains PIDOC on windows of /vdp/charge and publishes the controlled trajectory.

Thin by design: samples go into a `Windower`, full windows to a `TrainingWorker` thread,
and finished runs come back through a queue that a short timer empties to publish
/pidoc/control and /pidoc/desired (latched) and the node's status on /diagnostics.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .config import DATA_SCALES, DTYPES, REDUCTIONS, ConfigError, PidocConfig
from .desired import desired_trajectory
from .messages import seconds, trajectory_msg
from .ros_common import (DIAGNOSTICS_QOS, EXIT_FAILED, EXIT_OK, LATCHED_QOS, SAMPLE_QOS,
                         ParamSpec, declare_parameters, diagnostic_array, diagnostic_status,
                         parameter_values, run_node, steady_timer)
from .windowing import Windower
from .worker import Job, TrainingWorker

COLLECT_PERIOD_S = 0.05
STATUS_PERIOD_S = 1.0
CONFIG_PARAMETERS = ("amplitude", "lam", "layers", "neurons", "max_iter", "reduction",
                     "data_scale", "dtype", "seed", "threads")


def _one_of(options):
    return lambda value: None if value in options else \
        f"must be one of {', '.join(options)} (got {value!r})"


PARAMETERS = [
    ParamSpec("amplitude", 2.0, "Lam of the desired trajectory x_D = Lam sin t", lower=0.0),
    ParamSpec("lam", 1.0, "weight of MSE_D; .inf = MSE_D alone, 0 = none", lower=0.0,
              allow_inf=True),
    ParamSpec("layers", 6, "hidden tanh layers (from the next window)", lower=1),
    ParamSpec("neurons", 30, "neurons per hidden layer (from the next window)", lower=1),
    ParamSpec("window", 3000, "samples per training window", lower=2),
    ParamSpec("hop", 3000, "samples between the starts of two windows", lower=1),
    ParamSpec("max_iter", 200_000, "L-BFGS-B iteration cap per window", lower=1),
    ParamSpec("reduction", "sum", "sum (reference code) or mean (paper text)",
              check=_one_of(REDUCTIONS)),
    ParamSpec("data_scale", "2/Lam", "factor on x_pred in MSE_NN: 2/Lam or 1/Lam",
              check=_one_of(DATA_SCALES)),
    ParamSpec("dtype", "float32", "network precision", check=_one_of(DTYPES)),
    ParamSpec("x0", math.nan, "position MSE_I pins the first point to; nan = the window's "
              "first sample", check=lambda v: None if not math.isinf(v) else "must not be inf"),
    ParamSpec("seed", 0, "weight initialisation seed", lower=0),
    ParamSpec("warm_start", True, "start each window from the previous window's weights"),
    ParamSpec("threads", 0, "torch threads for training; 0 = torch's default", lower=0,
              read_only=True),
]


def training_config(values: dict) -> PidocConfig:
    """The core's configuration from the node's parameters (raises ConfigError)."""
    return PidocConfig(**{name: values[name] for name in CONFIG_PARAMETERS})


def _config_problem(values: dict) -> str | None:
    try:
        training_config(values)
    except ConfigError as error:
        return str(error)
    return None


class PidocNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pidoc", **kwargs)
        declare_parameters(self, PARAMETERS, check_all=_config_problem)
        self.add_post_set_parameters_callback(self._apply)
        values = parameter_values(self, PARAMETERS)
        self._windower = Windower(values["window"], values["hop"])
        self._worker = TrainingWorker()
        self._last = None                       # the latest Outcome
        self._published = 0
        self._reported_drops = 0

        self._control_pub = self.create_publisher(JointTrajectory, "/pidoc/control", LATCHED_QOS)
        self._desired_pub = self.create_publisher(JointTrajectory, "/pidoc/desired", LATCHED_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics",
                                                      DIAGNOSTICS_QOS)
        self.create_subscription(JointState, "/vdp/charge", self._on_sample, SAMPLE_QOS)
        self.create_service(Trigger, "/pidoc/cancel", self._on_cancel)
        steady_timer(self, COLLECT_PERIOD_S, self._collect)
        steady_timer(self, STATUS_PERIOD_S, self._status)
        cfg = training_config(values)
        self.get_logger().info(
            f"PIDOC {cfg.layers}x{cfg.neurons}, Lam={cfg.amplitude}, lam={cfg.lam}, "
            f"window={values['window']}, hop={values['hop']}; waiting for /vdp/charge")

    def _apply(self, params) -> None:
        names = {p.name for p in params}
        if names & {"window", "hop"}:
            values = parameter_values(self, PARAMETERS)
            self._windower.resize(values["window"], values["hop"])
        self.get_logger().info(f"parameters set: {', '.join(sorted(names))} "
                               "(network and loss settings apply from the next window)")

    def _on_sample(self, msg: JointState) -> None:
        window = self._windower.add(seconds(msg.header.stamp), msg.position, msg.velocity)
        if window is None:
            return
        values = parameter_values(self, PARAMETERS)
        x_initial = window.x[0] if math.isnan(values["x0"]) else values["x0"]
        self._worker.submit(Job(window, training_config(values), float(x_initial),
                                values["warm_start"], time.monotonic()))

    def _on_cancel(self, _request, response):
        response.success = self._worker.cancel_current()
        response.message = "cancelling the run in progress" if response.success \
            else "no training run in progress"
        return response

    def _collect(self) -> None:
        while not self._worker.outcomes.empty():
            outcome = self._worker.outcomes.get_nowait()
            self._last = outcome
            window = outcome.job.window
            span = f"window {window.index} [t {window.t[0]:.2f}-{window.t[-1]:.2f} s]"
            if outcome.error is not None:
                log = self.get_logger().warn if outcome.error == "cancelled" else \
                    self.get_logger().error
                log(f"{span}: {outcome.error}; nothing published")
            else:
                self._publish(outcome, span)
            self._status()

    def _publish(self, outcome, span: str) -> None:
        window, result = outcome.job.window, outcome.result
        self._control_pub.publish(trajectory_msg(window.t, outcome.trajectory))
        desired = np.array(desired_trajectory(window.t, outcome.job.cfg.amplitude))
        self._desired_pub.publish(trajectory_msg(window.t, desired))
        self._published += 1
        terms = result.loss_terms
        self.get_logger().info(
            f"{span}: {result.iterations} iterations, loss {result.final_loss:.6g} (nn "
            f"{terms['nn']:.4g}, ic {terms['ic']:.3g}, desired {terms['desired']:.4g}), "
            f"{result.train_time_s:.2f} s training; published "
            f"{time.monotonic() - outcome.job.full_at:.2f} s after the window filled")

    def _status(self) -> None:
        worker, windower, last = self._worker, self._windower, self._last
        training, progress = worker.training()
        dropped = sum(windower.dropped.values())
        values = {
            "state": "training" if training else "buffering",
            "buffered": windower.buffered,
            "windows_filled": windower.windows,
            "windows_published": self._published,
            "windows_skipped": worker.skipped,
            "samples_accepted": windower.accepted,
            "samples_dropped": dropped,
            **{f"dropped_{reason}": count for reason, count in sorted(windower.dropped.items())},
            "buffer_restarts": windower.restarts,
        }
        if progress is not None:
            iteration, loss = progress
            values.update(training_window=training.window.index,
                          training_iteration=iteration, training_loss=loss)
            self.get_logger().info(f"window {training.window.index}: iteration "
                                   f"{iteration}, loss {loss:.6g}", throttle_duration_sec=5.0)
        level, message = "OK", values["state"]
        if last is not None:
            spacing = np.diff(last.job.window.t)
            values.update(window_index=last.job.window.index,
                          window_start_s=float(last.job.window.t[0]),
                          window_median_spacing_s=float(np.median(spacing)),
                          window_max_gap_s=float(spacing.max()),
                          latency_s=last.finished_at - last.job.full_at)
            if last.result is not None:
                values.update(iterations=last.result.iterations,
                              evaluations=last.result.evaluations,
                              stop_reason=last.result.stop_reason,
                              loss=last.result.final_loss,
                              **{f"loss_{k}": v for k, v in last.result.loss_terms.items()},
                              train_time_s=last.result.train_time_s)
            if last.error is not None and last.error != "cancelled":
                level, message = "ERROR", f"window {last.job.window.index} failed: {last.error}"
        if level == "OK" and dropped > self._reported_drops:
            level, message = "WARN", f"{dropped - self._reported_drops} samples dropped"
        self._reported_drops = dropped
        self._diagnostics_pub.publish(diagnostic_array(
            self, [diagnostic_status("pidoc: training", level, message, values)]))

    def close(self) -> int:
        """Stop and join the training thread before the node goes; the exit code."""
        return EXIT_OK if self._worker.close() else EXIT_FAILED


def main(args=None) -> int:
    return run_node(PidocNode, args)


if __name__ == "__main__":
    sys.exit(main())
