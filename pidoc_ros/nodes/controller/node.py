"""`vdp_controller`: answers every vdp/charge sample with a force on vdp/command.

The law and the references are `pidoc_ros.core.control`; this node only turns the sample into
(t, x, x'), the latest trajectory on `reference_topic` into a `TrajectoryReference`, and the
force into a command stamped with the sample's time (what a lock-step simulator waits for),
with the reference it followed as the command's position and velocity (empty when none was in
force), so that a monitor can measure the plant against it. Outside a trajectory's span it
applies no force and counts the sample as reference_missing.

The model's mu in the laws is the `mu_model` parameter, or with `mu_source` = an estimator's
name the latest estimate of that estimator that pidoc published on `model_topic`, from the
next sample on (the parameter until one comes). An estimate that is not finite, negative or
above `model_mu_limit` (or not a number) is refused and counted, and the one in use stays.
Every estimate of every source that passes is kept, so that switching `mu_source` at run time
takes effect at once; with mu_source = parameter they change nothing. pidoc sends a window
again as more of its estimators finish: a message without mu_source's estimate (yet) changes
nothing, so a controller fed by a textbook estimator never waits for the network.

With `wait_for_model` = N > 0 (and mu_source an estimator) the answer to every N-th
sample taken is held until an estimate of mu_source has been accepted since that sample came,
or for `model_wait_timeout` (then the model in use answers, counted); the samples after it
wait behind it, in order. In lock-step, with pidoc's window = hop = N, each window's model is
then in force from the answer to the sample that ends it, however long pidoc takes.
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.core.control import Gains
from pidoc_ros.lifecycle import ExitCode
from pidoc_ros.nodes.controller.answers import Answers
from pidoc_ros.nodes.controller.held_commands import HeldCommands
from pidoc_ros.nodes.controller.model_choice import ModelChoice
from pidoc_ros.nodes.controller.model_waits import HeldAnswers
from pidoc_ros.nodes.controller.status import Latencies, status_level, status_values
from pidoc_ros.online.rises import Rises
from pidoc_ros.online.wire import JointStates
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.flow import FINAL_ACK_S, PublishFailures, flush, flush_status, try_publish
from pidoc_ros.ros.graph_node import GraphNode
from pidoc_ros.ros.messages import (
    joint_state_msg,
    model_estimate,
    sample_from,
    subscribe_joint_states,
    trajectory_from,
    window_number,
)
from pidoc_ros.ros.runner import run_node, steady_timer

STATUS_PERIOD_S = 1.0
HELD_CHECK_S = 0.005                 # how often held commands are retried
HELD_LIMIT = 20000                   # commands held at most; past it the oldest is dropped
LATENCY_WINDOW = 2000                # the latest latencies kept for the percentiles
REFUSED_LOG_PERIOD_S = 5.0           # at most one warning of a refused model or trajectory
                                     # per period
MODEL_CHECK_S = 0.01                 # how often a held answer checks model_wait_timeout


class VdpController(GraphNode):
    NAME = tables.CONTROLLER_NODE
    PARAMETERS = tables.CONTROLLER_PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        values = self.values()
        self._model = ModelChoice(values["mu_source"], values["mu_model"],
                                  values["model_mu_limit"])
        self._answers, self._held_answers = Answers(), HeldAnswers(self._model, HELD_LIMIT)
        self._read_parameters(values)
        self._held, self._latencies = HeldCommands(HELD_LIMIT), Latencies(LATENCY_WINDOW)
        self._publish_failures, self._rises = PublishFailures(), Rises()
        self._unacknowledged_at_stop: list[str] = []
        self._status_name = graph.status_name(self.get_fully_qualified_name(),
                                              graph.CONTROLLER_TASK)
        self._command_pub = self.create_publisher(JointState, graph.COMMAND, graph.COMMAND_QOS)
        self._publish = partial(try_publish, self._command_pub, failures=self._publish_failures)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                                      graph.DIAGNOSTICS_QOS)
        reference_topic = self.get_parameter("reference_topic").value
        self.create_subscription(JointTrajectory, reference_topic, self._on_trajectory,
                                 graph.RESULT_READER_QOS)
        self.create_subscription(DiagnosticArray, self.get_parameter("model_topic").value,
                                 self._on_model, graph.RESULT_READER_QOS)
        steady_timer(self, STATUS_PERIOD_S, self._status)
        self._retry = steady_timer(self, HELD_CHECK_S, self._send_held)
        self._retry.cancel()                                 # runs only while some are held
        self._model_check = steady_timer(self, MODEL_CHECK_S, self._answer_waiting)
        self._model_check.cancel()                           # runs only while one waits
        self._joining = steady_timer(self, HELD_CHECK_S, self._join)
        samples, commands, trajectories = (self.resolve_topic_name(topic) for topic in
                                           (graph.CHARGE, graph.COMMAND, reference_topic))
        self.get_logger().info(f"{self._answers.described(samples, commands, trajectories)}, "
                               f"mu_model {self._model}")

    def _join(self) -> None:
        """Take samples only once the command readers have matched: a simulator that waits
        for its subscribers (`wait_for_subscribers`) then never steps before this node can
        answer, which their discovery could delay past a lock-step's `lockstep_timeout`."""
        if self._readers_matched():
            self.destroy_timer(self._joining)
            subscribe_joint_states(self, graph.CHARGE, self._on_sample, graph.SAMPLE_QOS)
            self.get_logger().info(f"{self._command_pub.get_subscription_count()} readers of "
                                   f"{self._command_pub.topic_name} matched; answering samples")

    def _read_parameters(self, values: dict) -> None:
        self._wait_for_readers, self._sample_bound = (values["wait_for_readers"],
                                                      values["sample_bound"])
        self._answers.set(values["law"], values["reference"], values["amplitude"],
                          Gains(values["kp"], values["kd"], self._model.mu, values["u_max"]))
        self._held_answers.set(values["wait_for_model"], values["model_wait_timeout"])

    def on_parameters_set(self, changed: set[str], values: dict) -> None:
        note = self._model.set(values["mu_source"], values["mu_model"],
                               values["model_mu_limit"], changed)
        self._read_parameters(values)
        if note is not None:
            self.get_logger().info(note)
        self._answer_waiting()                   # waiting switched off, or a shorter timeout

    def _on_model(self, msg: DiagnosticArray) -> None:
        key = graph.MODEL_ESTIMATES.get(self._model.source)
        written = next((p.value for s in msg.status for p in s.values if p.key == key), "")
        taken, refused = self._model.keep_estimates(
            {source: model_estimate(msg, source) for source in graph.MODEL_ESTIMATES},
            written, window_number(msg))
        if refused is not None:
            self.get_logger().warning(refused, throttle_duration_sec=REFUSED_LOG_PERIOD_S)
        self._answers.gains = replace(self._answers.gains, mu_model=self._model.mu)
        self._answer_waiting()
        if taken is not None:
            self.get_logger().info(taken)
            self._status()                 # the model in force, and the answers it released

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        followed, refused = self._answers.follow(trajectory_from(msg))
        if refused is not None:
            self.get_logger().warning(refused, throttle_duration_sec=REFUSED_LOG_PERIOD_S)
            return
        self.get_logger().info(followed)
        self._status()                    # an episode runner waits for this before a reset

    def _on_sample(self, msg: JointStates) -> None:
        started = time.perf_counter()
        sample = self._answers.admit(sample_from(msg, self._sample_bound))
        if sample is None:
            return
        if self._held_answers.at_once((msg, sample), sample):
            self._answer(msg, sample, started)
        else:
            self._answer_waiting()

    def _answer_waiting(self) -> None:
        """Answer the samples waiting, in order, up to a held one that still waits."""
        answers, notes = self._held_answers.due(time.monotonic())
        for began_or_ended, timed_out in notes:
            self.get_logger().info(began_or_ended)
            if timed_out is not None:
                self.get_logger().warning(timed_out, throttle_duration_sec=REFUSED_LOG_PERIOD_S)
        for msg, sample in answers:
            self._answer(msg, sample, time.perf_counter())
        if not self._held_answers.waiting:
            self._model_check.cancel()
        elif self._model_check.is_canceled():
            self._model_check.reset()

    def _answer(self, msg: JointStates, sample, started: float) -> None:
        """Send the answer to a sample, stamped with its stamp."""
        command = joint_state_msg(msg.sec, msg.nanosec, *self._answers.answer(sample))
        if not self._held.send(command, self._readers_matched(), self._publish):
            self._retry.reset()
        self._latencies.add(time.perf_counter() - started)

    def _readers_matched(self) -> bool:
        return self._command_pub.get_subscription_count() >= self._wait_for_readers

    def _send_held(self) -> None:
        if self._readers_matched() and not self._held.retry(self._publish):
            self._retry.cancel()

    def _status(self) -> None:
        values = status_values(self._answers, self._model, self._held_answers, self._held,
                               self._latencies, self._publish_failures,
                               self._unacknowledged_at_stop, time.monotonic())
        level, message = status_level(values, self._rises.since_last, None if self._answers.seen
                                      else self.resolve_topic_name(graph.CHARGE))
        self._diagnostics_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(),
            [diagnostic_status(self._status_name, level, message, values)]))

    def close(self) -> ExitCode:
        """The commands sent, and the last status, taken by their readers before it goes;
        what did not get through is in that status (commands_held counts the unsent too)
        and the log."""
        log = self.get_logger()
        if self._held:
            log.warning(f"stopping with {len(self._held)} commands unsent (no reader matched, "
                        "or a full one)")
        if self._held_answers:
            log.warning(f"stopping with {len(self._held_answers)} samples unanswered "
                        "(waiting for a model)")
        self._unacknowledged_at_stop = flush(self._command_pub)
        if self._unacknowledged_at_stop:
            log.warning(f"stopping: readers of {self._command_pub.topic_name} had not "
                        f"acknowledged every command within {FINAL_ACK_S:g} s, and lose what "
                        "they had not")
        self._status()
        flush_status(log, self._diagnostics_pub)
        return ExitCode.OK


def main(args=None) -> int:
    return run_node(VdpController, args)


if __name__ == "__main__":
    sys.exit(main())
