"""`pidoc_monitor`: how well each controlled trajectory follows the desired one.

For every pidoc/control it computes the metrics (docs/graph.md, "The result format")
against pidoc/desired, and the same for the plant's vdp/charge samples over that window (with
a controller running: also against the reference its vdp/command says it followed), beside
them the plant's figures on its noise-free vdp/truth (`true_*`; NaN from a simulator that
publishes none), and publishes them on /diagnostics. With `output_dir` set it also writes
one JSON and one PNG per window, from a writer thread (matplotlib never runs inside an
executor callback). Once a second it reports what it received and dropped (`pidoc_monitor: input`).

Trajectories are paired and reported in the order they came, not by their stamps alone: the
windows of successive episodes all start at t = 0, and two may arrive close together.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.core.files import why_unwritable
from pidoc_ros.lifecycle import ExitCode
from pidoc_ros.nodes.monitor.monitor_input import drops, input_level, input_values
from pidoc_ros.nodes.monitor.pairing import WindowPairs, covered_until
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.nodes.monitor.report_writer import ReportWriter
from pidoc_ros.nodes.monitor.window_reports import WindowReports
from pidoc_ros.online.rises import Rises
from pidoc_ros.online.samples import PENDING
from pidoc_ros.online.wire import JointStates
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.flow import flush_status
from pidoc_ros.ros.graph_node import GraphNode
from pidoc_ros.ros.messages import (
    reference_from,
    sample_from,
    seconds,
    subscribe_joint_states,
    trajectory_from,
    window_number,
)
from pidoc_ros.ros.runner import StartupError, run_node, steady_timer

PLANT_HISTORY = 200_000          # samples of vdp/charge (and of vdp/truth) kept for comparison
PLANT_WAIT_S = 5.0               # longest a window waits for the plant's samples over it
PLANT_WAIT_CHECK_S = 0.5
UNPAIRED_LIMIT = 10              # trajectories kept waiting for their other half, or for
                                 # the plant's samples; past it the oldest goes (or is reported)
STATUS_PERIOD_S = 1.0
REFUSED_LOG_PERIOD_S = 5.0       # at most one warning of a refused trajectory per period


def _ordered(values):
    return None if values["rmse_warn"] <= values["rmse_error"] else \
        f"rmse_warn must be <= rmse_error (got {values['rmse_warn']} > {values['rmse_error']})"


class PidocMonitor(GraphNode):
    NAME = tables.MONITOR_NODE
    PARAMETERS = tables.MONITOR_PARAMETERS
    CHECK_ALL = staticmethod(_ordered)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        output_dir = self.get_parameter("output_dir").value
        if output_dir and (problem := why_unwritable(Path(output_dir), "directory")) is not None:
            raise StartupError(f"output_dir {str(Path(output_dir))!r} cannot be written: "
                               f"{problem}")
        self._writer = ReportWriter(Path(output_dir), self.get_logger()) if output_dir else None
        name = self.get_fully_qualified_name()
        self._report_statuses = [graph.status_name(name, task) for task in (
            graph.CONTROL_TASK, graph.PLANT_TRACKING_TASK)]
        self._input_status = graph.status_name(name, graph.MONITOR_INPUT_TASK)
        self._sample_bound = self.get_parameter("sample_bound").value
        self._plant, self._truth = PlantHistory(PLANT_HISTORY), PlantHistory(PLANT_HISTORY)
        self._references = ReferenceHistory(PLANT_HISTORY)
        self._windows = WindowPairs(UNPAIRED_LIMIT, PLANT_WAIT_S)
        self._reports = WindowReports()
        self._rises = Rises()
        self._pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                          graph.DIAGNOSTICS_QOS)
        # the truth first, so that it is matched no later than the samples (`vdp_sim`)
        subscribe_joint_states(self, graph.TRUTH, self._on_truth, graph.SAMPLE_QOS)
        subscribe_joint_states(self, graph.CHARGE, self._on_sample, graph.SAMPLE_QOS)
        subscribe_joint_states(self, graph.COMMAND, self._on_command, graph.COMMAND_QOS)
        self.create_subscription(JointTrajectory, graph.CONTROL, self._on_control,
                                 graph.RESULT_READER_QOS)
        self.create_subscription(JointTrajectory, graph.DESIRED, self._on_desired,
                                 graph.RESULT_READER_QOS)
        values = self.values()
        self.get_logger().info(
            f"measuring {self.resolve_topic_name(graph.CONTROL)} and the plant's "
            f"{self.resolve_topic_name(graph.CHARGE)} against "
            f"{self.resolve_topic_name(graph.DESIRED)} (WARN above rmse_x = "
            f"{values['rmse_warn']:g} Lam, ERROR above {values['rmse_error']:g} Lam); "
            + (f"reports in {output_dir}" if output_dir else "no output_dir: no report files"))
        steady_timer(self, PLANT_WAIT_CHECK_S, self._report_ready)
        steady_timer(self, STATUS_PERIOD_S, self._input)

    def on_parameters_set(self, changed: set[str], values: dict) -> None:
        self._sample_bound = values["sample_bound"]

    def _on_sample(self, msg: JointStates) -> None:
        if self._plant.add_sample(sample_from(msg, self._sample_bound)) and self._windows.waiting:
            self._report_ready()

    def _on_truth(self, msg: JointStates) -> None:
        if self._truth.add_sample(sample_from(msg, self._sample_bound)) and self._windows.waiting:
            self._report_ready()

    def _on_command(self, msg: JointStates) -> None:
        """A controller's answer to one sample: the reference it followed, when it had one."""
        if self._references.add_reference(reference_from(msg)) and self._windows.waiting:
            self._report_ready()

    def _on_desired(self, msg: JointTrajectory) -> None:
        self._take("desired", msg)

    def _on_control(self, msg: JointTrajectory) -> None:
        self._take("control", msg)

    def _take(self, kind: str, msg: JointTrajectory) -> None:
        taken, refused = self._windows.add_trajectory(
            kind, seconds(msg.header.stamp), window_number(msg), trajectory_from(msg),
            self._plant, time.monotonic())
        if refused is not None:
            self.get_logger().warning(f"refusing {refused}",
                                      throttle_duration_sec=REFUSED_LOG_PERIOD_S)
        if taken:
            self._report_ready()

    def _report_ready(self) -> None:
        """Report each pair once the plant's samples (and, with a controller, its commands)
        cover its window, and its truth too once any came: the executor may hand over a
        trajectory before the last samples of its window, which are still queued. A window
        whose samples never come (no simulator, a restart) is reported after PLANT_WAIT_S
        with what there is."""
        covered = covered_until(self._plant, self._truth, self._references)
        for pair in self._windows.due(covered, time.monotonic()):
            values = self.values()
            report = self._reports.report(pair, self._plant, self._truth, self._references,
                                          values["rmse_warn"], values["rmse_error"])
            self._pub.publish(diagnostic_array(self.get_clock().now().to_msg(), [
                diagnostic_status(name, *status)
                for name, status in zip(self._report_statuses, report.statuses)]))
            self.get_logger().info(report.summary)
            if self._writer is not None:
                self._writer.submit(report.name, report.stem, report.document, report.arrays)

    def _input(self) -> None:
        values = input_values(self._plant, self._truth, self._references, self._windows,
                              self._reports.reports, self._writer)
        level, message = input_level(self._rises.since_last(*drops(values)))
        self._pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(),
            [diagnostic_status(self._input_status, level, message, values)]))

    def close(self) -> ExitCode:
        """Finish the reports, and leave a last status with the final counts."""
        code = ExitCode.OK if self._writer is None or self._writer.close() else ExitCode.FAILED
        pending = {what: timeline.pending for what, timeline in (
            ("samples", self._plant.timeline), ("truth samples", self._truth.timeline),
            ("commands", self._references.timeline)) if timeline.pending}
        if pending:
            self.get_logger().warning(
                "stopping with " + ", ".join(f"{n} {what}" for what, n in pending.items())
                + f" {PENDING} (samples_pending, truth_pending, commands_pending)")
        self._input()
        flush_status(self.get_logger(), self._pub)
        return code


def main(args=None) -> int:
    return run_node(PidocMonitor, args)


if __name__ == "__main__":
    sys.exit(main())
