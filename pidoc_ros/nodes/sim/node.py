"""`vdp_sim`: the van der Pol circuit as a ROS 2 node.

Steps the plant by `dt` of simulated time, paced by `real_time_factor`, and publishes one
vdp/charge sample per step (the charge and current as measured: `noise`, `noise_current`),
its noise-free state on vdp/truth with the same stamp (for evaluation only), and the
simulated time on /clock. The applied force is a
controller's vdp/command plus the external vdp/force (each a zero-order hold, back to 0 when
none has come for `force_timeout`). With `lockstep` the step after sample k waits for the
command stamped with sample k's time (up to `lockstep_timeout`, then the last command is held
and counted as missed); running free, a command applies if it answers a sample of this
episode, none newer than the latest and none older than the one applied. The service
vdp_sim/reset starts a new episode from (x0, v0) at t = 0.

Nothing it is sent stops it: parameters beyond what LSODA can step (`vdp.STEPPABLE`) are
refused with the reason, forces and commands beyond `force_limit` (or not finite, or without
the joint) are refused and counted, and a step the integrator fails on is taken again from
the state before it, without the inputs that made it fail. A reader that cannot keep up
holds stepping back (`flow`) rather than losing samples or their truth; that is counted too.
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from pidoc_ros.lifecycle import ExitCode
from pidoc_ros.nodes.sim.status import Stop, status_level, status_values
from pidoc_ros.nodes.sim.stepping import Stepping
from pidoc_ros.nodes.sim.vdp import stepping_problem
from pidoc_ros.online.rises import Rises
from pidoc_ros.online.wire import JointStates
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.flow import FINAL_ACK_S, PublishFailures, flush, flush_status, try_publish
from pidoc_ros.ros.graph_node import GraphNode
from pidoc_ros.ros.messages import (
    command_from,
    joint_state_msg,
    stamp_parts,
    subscribe_joint_states,
    to_time,
)
from pidoc_ros.ros.runner import run_node, steady_timer

TICK_S = 0.01               # how often the executor hands the stepping loop a slice of time
SLICE_S = 0.008             # wall time one slice may take before other callbacks get their turn
STATUS_PERIOD_S = 1.0
LOG_THROTTLE_S = 5.0


class VdpSim(GraphNode):
    NAME = tables.SIM_NODE
    PARAMETERS = tables.SIM_PARAMETERS
    CHECK_ALL = staticmethod(stepping_problem)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        p = self.values()
        self._status_name = graph.status_name(self.get_fully_qualified_name(), graph.PLANT_TASK)
        self._clock_pub = self.create_publisher(Clock, graph.CLOCK, graph.CLOCK_QOS)
        # the truth first: a reader that subscribes to it before vdp/charge has it matched
        # before a first sample can go (`wait_for_subscribers` counts vdp/charge's)
        self._sample_pubs = {
            "truth": self.create_publisher(JointState, graph.TRUTH, graph.SAMPLE_QOS),
            "charge": self.create_publisher(JointState, graph.CHARGE, graph.SAMPLE_QOS)}
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                                      graph.DIAGNOSTICS_QOS)
        self._publish_failures, self._rises, self._stop = PublishFailures(), Rises(), Stop()
        self._waiting_for = p["wait_for_subscribers"]
        self._stepping = Stepping(p, self._publish, self._on_stepping)
        self.create_subscription(Float64, graph.FORCE, self._on_force, graph.FORCE_QOS)
        subscribe_joint_states(self, graph.COMMAND, self._on_command, graph.COMMAND_QOS)
        self.create_service(Trigger, graph.RESET, self._on_reset)
        steady_timer(self, TICK_S, self._tick)
        steady_timer(self, STATUS_PERIOD_S, self._status)
        self.get_logger().info(
            f"simulating mu={p['mu']} from ({p['x0']}, {p['v0']}), dt={p['dt']} s, "
            f"real_time_factor={p['real_time_factor']}")

    def on_parameters_set(self, changed: set[str], values: dict) -> None:
        self._stepping.configure(changed, values)

    def _on_reset(self, _request, response):
        self._stepping.reset()
        self._clock_pub.publish(Clock(clock=to_time(0.0)))
        episode, (x0, v0) = self._stepping.episodes, self._stepping.initial
        self.get_logger().info(f"reset: episode {episode} starts at t = 0 from ({x0}, {v0})")
        response.success, response.message = True, f"episode {episode} started"
        return response

    def _on_force(self, msg: Float64) -> None:
        inputs = self._stepping.inputs
        problem = inputs.take_force(msg.data, time.monotonic())
        if problem is not None:
            self.get_logger().warning(f"refusing force {msg.data:g}: {problem} (|u| <= "
                                      f"force_limit {inputs.force_limit:g}; "
                                      f"{inputs.forces_rejected} refused so far)",
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _on_command(self, msg: JointStates) -> None:
        inputs = self._stepping.inputs
        command = command_from(msg, inputs.force_limit)
        self._stepping.take_command(command, msg.stamp_nanoseconds)
        if isinstance(command, str):
            self.get_logger().warning(f"refusing a command: {command} (effort "
                                      f"{list(msg.effort)}; {inputs.commands_rejected} refused "
                                      "so far)", throttle_duration_sec=LOG_THROTTLE_S)

    def _tick(self) -> None:
        """Step as far as the pacing says, within one slice (in lock-step: one step per command,
        or past `lockstep_timeout`); then /clock once, at the time reached (a clock message per
        step would only multiply traffic at high rates)."""
        if not self._stepping.episode.finished and self._subscribers_ready():
            self._stepping.step_on(SLICE_S)
        if self._stepping.clock_due():
            self._clock_pub.publish(Clock(clock=to_time(self._stepping.episode.latest_s)))
        self._stepping.report_progress()

    def _subscribers_ready(self) -> bool:
        if not self._waiting_for:
            return True
        if self._sample_pubs["charge"].get_subscription_count() < self._waiting_for:
            self.get_logger().info(f"waiting for {self._waiting_for} "
                                   f"{self.resolve_topic_name(graph.CHARGE)} subscribers",
                                   once=True)
            return False
        self._waiting_for = 0
        self._stepping.pace(self._stepping.pacing.real_time_factor)
        return True

    def _publish(self, stream: str, values: tuple) -> bool:
        """A step's message on vdp/truth or vdp/charge; False while a full reader refuses it."""
        t, x, x_dot, force = values
        failed = self._publish_failures.count
        sent = try_publish(self._sample_pubs[stream],
                           joint_state_msg(*stamp_parts(t), (x,), (x_dot,), (force,)),
                           self._publish_failures)
        if self._publish_failures.count > failed:
            self.get_logger().error(f"gave a message up: {self._publish_failures.last} "
                                    f"({self._publish_failures.count} so far)",
                                    throttle_duration_sec=LOG_THROTTLE_S)
        return sent

    def _on_stepping(self, event: str, detail) -> None:
        """What stepping met on the way (`Stepping`), in the log."""
        log, stepping = self.get_logger(), self._stepping
        if event == "finished":
            log.info(f"duration {stepping.duration} s reached after {stepping.episode.step} "
                     "samples; stepping stopped")
            self._status()
        elif event == "missed":
            log.warning(f"no command for t = {stepping.episode.latest_s:.4f} s within "
                        f"{stepping.inputs.lockstep_timeout:g} s; holding the last one "
                        f"({stepping.inputs.commands_missed} missed)", throttle_duration_sec=5.0)
        elif event == "failed":
            log.error(f"{detail}; refusing the force and command that caused it and stepping "
                      f"on from there ({stepping.inputs.integrator_failures} failures so far)",
                      throttle_duration_sec=LOG_THROTTLE_S)
        elif event == "held":
            log.warning(f"a reader of {self._sample_pubs[detail].topic_name} is not taking "
                        "samples (its queue is full); stepping waits for it (held back "
                        f"{stepping.outbox.held_back_s:.1f} s so far)",
                        throttle_duration_sec=LOG_THROTTLE_S)
        else:
            log.info(f"t = {stepping.episode.step * stepping.dt:.2f} s, "
                     f"{stepping.episode.step} samples published ({detail:.0f}/s)")

    def _status(self) -> None:
        """Once a second: the plant's status, and /clock again, so that a node that joins
        late or missed the last one (best effort) has the time even when stepping stopped."""
        reached = to_time(self._stepping.episode.latest_s)     # the time of the latest sample
        self._clock_pub.publish(Clock(clock=reached))
        values = status_values(self._stepping, bool(self._waiting_for), self._publish_failures,
                               self._stop)
        level = status_level(values, self._rises, self._stop)
        self._diagnostics_pub.publish(diagnostic_array(
            reached, [diagnostic_status(self._status_name, *level, values)]))

    def close(self) -> ExitCode:
        """Every sample, then the last status, taken by their readers before the node goes (a
        demo reports the final count from that status); what did not get through is in that
        status and the log."""
        self._stop = Stop(len(self._stepping.outbox), tuple(flush(
            self._sample_pubs["charge"], self._sample_pubs["truth"])), FINAL_ACK_S)
        if self._stop:
            self.get_logger().warning(f"stopping: {self._stop.losses()}")
        self._status()
        flush_status(self.get_logger(), self._diagnostics_pub)
        return ExitCode.OK


def main(args=None) -> int:
    return run_node(VdpSim, args)


if __name__ == "__main__":
    sys.exit(main())
