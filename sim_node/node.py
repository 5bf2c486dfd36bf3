"""`vdp_sim`: the van der Pol circuit as a ROS 2 node.

Steps the plant by `dt` of simulated time, paced by `real_time_factor`, and publishes one
vdp/charge sample per step and the simulated time on /clock; applies the latest vdp/force
(zero-order hold, back to 0 when none has come for `force_timeout`).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pidoc_ros.core.plant import add_relative_noise
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.diagnostics import diagnostic_array, diagnostic_status
from pidoc_ros.ros.messages import to_time
from pidoc_ros.ros.parameters import declare_parameters, parameter_values
from pidoc_ros.ros.runner import EXIT_FAILED, EXIT_OK, run_node, steady_timer
from sim_node.vdp import VdpStepper

TICK_S = 0.01               # how often the executor hands the stepping loop a slice of time
SLICE_S = 0.008             # wall time one slice may take before other callbacks get their turn
REPORT_PERIOD_S = 5.0
STATUS_PERIOD_S = 1.0


class VdpSim(Node):
    NAME = tables.SIM_NODE
    PARAMETERS = tables.SIM_PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(self.NAME, **kwargs)
        declare_parameters(self, self.PARAMETERS)
        self.add_post_set_parameters_callback(self._apply)
        p = parameter_values(self, self.PARAMETERS)
        self._dt, self._duration, self._noise = p["dt"], p["duration"], p["noise"]
        self._stepper = VdpStepper(p["mu"], p["x0"], p["v0"])
        self._rng = np.random.default_rng(p["seed"])
        self._force_timeout = p["force_timeout"]
        self._force, self._force_received = 0.0, -math.inf
        self._forces_rejected = 0
        self._step = 0                      # samples published so far; the next is at step * dt
        self._finished = False
        self._error: str | None = None
        self._waiting_for = p["wait_for_subscribers"]
        self._set_pacing(p["real_time_factor"])

        self._status_name = graph.status_name(self.get_fully_qualified_name(), graph.PLANT_TASK)
        self._clock_pub = self.create_publisher(Clock, graph.CLOCK, graph.CLOCK_QOS)
        self._charge_pub = self.create_publisher(JointState, graph.CHARGE, graph.SAMPLE_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                                      graph.DIAGNOSTICS_QOS)
        self.create_subscription(Float64, graph.FORCE, self._on_force, graph.FORCE_QOS)
        steady_timer(self, TICK_S, self._tick)
        steady_timer(self, STATUS_PERIOD_S, self._status)
        self._reported = (time.monotonic(), 0)
        self.get_logger().info(
            f"simulating mu={p['mu']} from ({p['x0']}, {p['v0']}), dt={self._dt} s, "
            f"real_time_factor={self._real_time_factor}")

    @property
    def samples_published(self) -> int:
        return self._step

    def _set_pacing(self, real_time_factor: float) -> None:
        self._real_time_factor = real_time_factor
        self._anchor = (time.monotonic(), self._step)

    def _apply(self, params) -> None:
        for param in params:
            if param.name == "mu":
                self._stepper.mu = param.value
            elif param.name == "noise":
                self._noise = param.value
            elif param.name == "real_time_factor":
                self._set_pacing(param.value)
            elif param.name == "force_timeout":
                self._force_timeout = param.value

    def _on_force(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self._forces_rejected += 1
            self.get_logger().warning(f"ignoring non-finite force {msg.data} "
                                   f"({self._forces_rejected} so far)", throttle_duration_sec=5.0)
            return
        self._force, self._force_received = msg.data, time.monotonic()

    def _steps_due(self, now: float) -> int:
        if self._real_time_factor == 0.0:
            return sys.maxsize
        wall0, step0 = self._anchor
        return step0 + int((now - wall0) * self._real_time_factor / self._dt) + 1 - self._step

    def _tick(self) -> None:
        """Step as far as the pacing says, within one slice; then /clock once, at the time
        reached (a clock message per step would only multiply traffic at high rates)."""
        if self._finished or not self._subscribers_ready():
            return
        start = time.monotonic()
        due, stepped = self._steps_due(start), 0
        while stepped < due and time.monotonic() - start < SLICE_S:
            if self._duration and self._step * self._dt > self._duration + 1e-9:
                self._finished = True
                self.get_logger().info(f"duration {self._duration} s reached after "
                                       f"{self._step} samples; stepping stopped")
                self._status()
                break
            if not self._publish_next():
                break
            stepped += 1
        if stepped:
            self._clock_pub.publish(Clock(clock=self._time_reached()))
        self._report(time.monotonic())

    def _time_reached(self):
        """The simulated time of the latest sample, as a stamp."""
        return to_time(max(self._step - 1, 0) * self._dt)

    def _subscribers_ready(self) -> bool:
        if not self._waiting_for:
            return True
        if self._charge_pub.get_subscription_count() < self._waiting_for:
            self.get_logger().info(f"waiting for {self._waiting_for} "
                                   f"{self.resolve_topic_name(graph.CHARGE)} subscribers",
                                   once=True)
            return False
        self._waiting_for = 0
        self._set_pacing(self._real_time_factor)
        return True

    def _publish_next(self) -> bool:
        force = 0.0
        if self._step > 0:
            if time.monotonic() - self._force_received <= self._force_timeout:
                force = self._force
            try:
                self._stepper.advance_to(self._step * self._dt, force)
            except (RuntimeError, ValueError) as error:
                self._finished, self._error = True, str(error)
                self.get_logger().error(f"simulation stopped: {error}")
                return False
        t = self._step * self._dt
        x, x_dot = self._stepper.state
        charge = float(add_relative_noise(x, self._noise, self._rng))
        sample = JointState(name=[graph.JOINT], position=[charge], velocity=[x_dot],
                            effort=[force])
        sample.header.stamp = to_time(t)
        self._charge_pub.publish(sample)
        self._step += 1
        return True

    def _status(self) -> None:
        """Once a second: the plant's status, and /clock again, so that a node that joins
        late or missed the last one (best effort) has the time even when stepping stopped."""
        self._clock_pub.publish(Clock(clock=self._time_reached()))
        state = "finished" if self._finished else "waiting" if self._waiting_for else "running"
        values = {"state": state, "t": self._step * self._dt,
                  "samples_published": self._step, "mu": self._stepper.mu,
                  "real_time_factor": self._real_time_factor, "force": self._force,
                  "forces_rejected": self._forces_rejected}
        level, message = ("ERROR", self._error) if self._error else ("OK", state)
        self._diagnostics_pub.publish(diagnostic_array(
            self._time_reached(), [diagnostic_status(self._status_name, level, message, values)]))

    def _report(self, now: float) -> None:
        then, count = self._reported
        if now - then >= REPORT_PERIOD_S:
            rate = (self._step - count) / (now - then)
            self.get_logger().info(f"t = {self._step * self._dt:.2f} s, {self._step} samples "
                                   f"published ({rate:.0f}/s)")
            self._reported = (now, self._step)


    def close(self) -> int:
        """Non-zero when the integrator failed during the run."""
        return EXIT_FAILED if self._error else EXIT_OK


def main(args=None) -> int:
    return run_node(VdpSim, args)


if __name__ == "__main__":
    sys.exit(main())
