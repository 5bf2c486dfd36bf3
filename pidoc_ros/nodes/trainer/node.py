"""`pidoc`: trains PIDOC on windows of vdp/charge and publishes the controlled trajectory.

Thin by design: samples go into a `Windower`, full windows to a `TrainingWorker` thread,
and finished runs come back through a queue that a short timer empties to publish
pidoc/control and pidoc/desired (latched) and the node's status on /diagnostics. With
`objective = identify` a window's run identifies the plant instead, and what goes out is
pidoc/model (latched): the network's estimate of mu and the textbook estimators' beside it.
The textbook estimators run on a thread of their own, and their estimates go out as soon as
they are ready; the network's follows in a second message of the same window.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.desired import desired_trajectory
from pidoc_ros.core.identification import IdentifySettings, parse_estimators
from pidoc_ros.lifecycle import ExitCode
from pidoc_ros.nodes.trainer import status
from pidoc_ros.nodes.trainer.latched_outbox import ACK_WAIT_S, LatchedOutbox
from pidoc_ros.nodes.trainer.model_board import ModelBoard
from pidoc_ros.nodes.trainer.windowing import Window, Windower
from pidoc_ros.nodes.trainer.worker import Ending, Estimated, Job, Outcome, WindowWorkers
from pidoc_ros.online.rises import Rises
from pidoc_ros.online.samples import PENDING
from pidoc_ros.online.wire import JointStates
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.flow import flush_status
from pidoc_ros.ros.graph_node import GraphNode
from pidoc_ros.ros.messages import model_msg, sample_from, subscribe_joint_states, trajectory_msg
from pidoc_ros.ros.runner import run_node, steady_timer

COLLECT_PERIOD_S = 0.05
STATUS_PERIOD_S = 1.0
PROGRESS_LOG_PERIOD_S = 5.0
NO_WAIT = Duration(seconds=0)


def training_config(values: dict) -> PidocConfig:
    """The core's configuration from the node's parameters (raises ConfigError)."""
    return PidocConfig(**{name: values[name] for name in tables.PIDOC_CONFIG_PARAMETERS})


def identify_settings(values: dict) -> IdentifySettings | None:
    """The identification settings from the node's parameters; None for the pidoc objective."""
    if values["objective"] != "identify":
        return None
    return IdentifySettings(values["identify_from"], values["mu_initial"],
                            values["residual_weight"], values["savgol_window"],
                            parse_estimators(values["estimators"]), values["weak_form_support"],
                            values["output_error_segments"])


def training_job(window: Window, values: dict, full_at: float) -> Job:
    """A full window's run, with the settings as they are when it filled."""
    x_initial = window.x[0] if math.isnan(values["x0"]) else values["x0"]
    return Job(window, training_config(values), float(x_initial), values["warm_start"], full_at,
               identify_settings(values))


def _task(values: dict) -> str:
    cfg = training_config(values)
    task = (f"identifying mu from the {values['identify_from'].replace('_', ' ')} "
            f"(from mu = {values['mu_initial']:g}) by "
            f"{', '.join(parse_estimators(values['estimators']))} (the network "
            f"{cfg.layers}x{cfg.neurons})" if values["objective"] == "identify" else
            f"PIDOC {cfg.layers}x{cfg.neurons}, Lam={cfg.amplitude}, lam={cfg.lam}")
    return f"{task}, window={values['window']}, hop={values['hop']}"


def _config_problem(values: dict) -> str | None:
    if values["savgol_window"] % 2 == 0:
        return f"savgol_window must be odd (got {values['savgol_window']})"
    if 0 < values["weak_form_support"] < 5:
        return f"weak_form_support must be 0 or at least 5 (got {values['weak_form_support']})"
    try:
        parse_estimators(values["estimators"])
        training_config(values)
    except ValueError as error:          # ConfigError is one
        return str(error)
    return None


class PidocNode(GraphNode):
    NAME = tables.PIDOC_NODE
    PARAMETERS = tables.PIDOC_PARAMETERS
    CHECK_ALL = staticmethod(_config_problem)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        values = self.values()
        self._windower = Windower(values["window"], values["hop"])
        self._sample_bound = values["sample_bound"]
        self._workers = WindowWorkers()
        self._board = ModelBoard()
        self._outbox = LatchedOutbox()
        self._last = None               # the latest Outcome reported: published, or failed
        self._not_trained = {Ending.FAILED: 0, Ending.CANCELLED: 0}
        self._filled_at = -math.inf     # when the last window filled (time.monotonic())
        self._rises = Rises()
        name = self.get_fully_qualified_name()
        self._status_name = graph.status_name(name, graph.TRAINING_TASK)
        self._model_status = graph.status_name(name, graph.MODEL_TASK)
        self._identifying = values["objective"] == "identify"
        results = {graph.MODEL: DiagnosticArray} if self._identifying else \
            {graph.CONTROL: JointTrajectory, graph.DESIRED: JointTrajectory}
        self._results = [self.create_publisher(msg_type, topic, graph.LATCHED_QOS)
                         for topic, msg_type in results.items()]
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                                      graph.DIAGNOSTICS_QOS)
        subscribe_joint_states(self, graph.CHARGE, self._on_sample, graph.SAMPLE_QOS)
        self.create_service(Trigger, graph.CANCEL, self._on_cancel)
        steady_timer(self, COLLECT_PERIOD_S, self._collect)
        steady_timer(self, STATUS_PERIOD_S, self._status)
        self.get_logger().info(f"{_task(values)}; waiting for "
                               f"{self.resolve_topic_name(graph.CHARGE)}")

    def on_parameters_set(self, changed: set[str], values: dict) -> None:
        if changed & {"window", "hop"}:
            self._windower.resize(values["window"], values["hop"])
        self._sample_bound = values["sample_bound"]
        self.get_logger().info(f"parameters set: {', '.join(sorted(changed))} "
                               "(network and loss settings apply from the next window)")

    def _on_sample(self, msg: JointStates) -> None:
        sample = sample_from(msg, self._sample_bound)
        if isinstance(sample, str):
            self._windower.drop(sample)
            return
        for window in self._windower.add(sample):
            job = training_job(window, self.values(), time.monotonic())
            skipped, baselines_skipped = self._workers.submit(job)
            if skipped is not None or baselines_skipped:
                self.get_logger().warning(
                    status.skip_warning(skipped, job, job.full_at - self._filled_at, self._last,
                                        self._workers.network.skipped) if skipped else
                    status.baselines_skip_warning(job, self._workers.baselines.skipped),
                    throttle_duration_sec=PROGRESS_LOG_PERIOD_S)
            self._filled_at = job.full_at

    def _on_cancel(self, _request, response):
        response.success = self._workers.network.cancel_current()
        response.message = "cancelling the run in progress" if response.success \
            else "no training run in progress"
        return response

    def _collect(self) -> None:
        """Take finished runs from the worker; publish the next trained window when the
        outbox lets it go (`latched_outbox`)."""
        for outcome in self._workers.finished():
            self._take(outcome)
        if self._outbox and self._readers_matched():
            due = self._outbox.next_due(
                all(pub.wait_for_all_acked(NO_WAIT) for pub in self._results), time.monotonic())
            if due is not None:
                if due.over is not None:
                    self.get_logger().warning(
                        f"a reader has not acknowledged {status.span(due.over)} after "
                        f"{ACK_WAIT_S:g} s; publishing the next one over it")
                self._publish(due.item)
                self._status()

    def _take(self, outcome: Outcome | Estimated) -> None:
        log = self.get_logger()
        if isinstance(outcome, Estimated) or outcome.ending is Ending.TRAINED:
            if (dropped := self._outbox.add(outcome)) is not None:
                log.warning(status.dropped_line(dropped))
            return
        self._last = outcome
        self._not_trained[outcome.ending] += 1
        (log.warning if outcome.ending is Ending.CANCELLED else log.error)(
            status.untrained_line(outcome))
        self._status()

    def _readers_matched(self) -> bool:
        """Whether the readers asked for (`wait_for_readers`) of the first result topic are."""
        readers = self.get_parameter("wait_for_readers").value
        if self._results[0].get_subscription_count() >= readers:
            return True
        self.get_logger().info(f"waiting for {readers} readers of {self._results[0].topic_name}",
                               once=True)
        return False

    def _publish(self, outcome: Outcome | Estimated) -> None:
        window, log = outcome.job.window, self.get_logger()
        if self._identifying:
            settings = outcome.job.identify
            known, pending = self._board.add(window.index, outcome.estimates,
                                             settings.estimators)
            self._results[0].publish(model_msg(self._model_status, window.index, window.t,
                                               settings.identify_from, known, pending))
        else:
            self._results[0].publish(trajectory_msg(window.t, outcome.trajectory,
                                                    window.index))
            desired = np.array(desired_trajectory(window.t, outcome.job.cfg.amplitude))
            self._results[1].publish(trajectory_msg(window.t, desired, window.index))
        self._last = outcome if isinstance(outcome, Outcome) else self._last
        line, *problems = status.published_lines(outcome, self._outbox.published_at,
                                                 graph.MODEL_ESTIMATES)
        log.info(line)
        for problem in problems:
            log.warning(problem)

    def _status(self) -> None:
        training, progress = self._workers.network.training()
        values = status.counts(self._windower, self._outbox, self._workers.network.skipped,
                               self._not_trained, training is not None)
        if self._identifying:
            values.update(status.identification(self._board, self._workers.baselines.skipped,
                                                self._windower.without_effort))
        if progress is not None:
            iteration, loss = progress
            self.get_logger().info(f"window {training.window.index}: iteration {iteration}, "
                                   f"loss {loss:.6g}", throttle_duration_sec=PROGRESS_LOG_PERIOD_S)
            values.update(status.progress(training, iteration, loss))
        if self._last is not None:
            values.update(status.last_window(self._last))
        level, message = status.level(
            self._last, self._rises.since_last(*status.rising_counts(values)), values["state"])
        self._diagnostics_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(),
            [diagnostic_status(self._status_name, level, message, values)]))

    def close(self) -> ExitCode:
        """Stop and join the training thread before the node goes, and leave a last status
        with the final counts; the exit code."""
        code = ExitCode.OK if self._workers.close() else ExitCode.FAILED
        if pending := self._windower.timeline.pending:
            self.get_logger().warning(f"stopping with {pending} samples {PENDING} "
                                      "(samples_pending)")
        self._status()
        flush_status(self.get_logger(), self._diagnostics_pub)
        return code


def main(args=None) -> int:
    return run_node(PidocNode, args)


if __name__ == "__main__":
    sys.exit(main())
