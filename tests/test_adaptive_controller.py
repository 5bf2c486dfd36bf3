"""Adaptive control on real processes: a vdp_controller with mu_source = pinn or least_squares
takes pidoc's estimates of mu from pidoc/model as its model, from the next sample on; refuses
estimates that no circuit has (counted, the one in use stays); switches source at run time at
once; and with mu_source = parameter ignores the models, as before.

The test plays pidoc and the simulator: it publishes the models and the samples itself, and
waits for each effect (a command, a status) before the next step."""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import Listener, assert_alive, reply, start_node, status_values, stop
from sensor_msgs.msg import JointState

from pidoc_ros.core.control import Gains, control, desired_reference
from pidoc_ros.core.identification import Estimate
from pidoc_ros.ros.graph import (
    COMMAND_QOS,
    CONTROLLER_TASK,
    DIAGNOSTICS,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    MODEL_ESTIMATES,
    MODEL_TASK,
    SAMPLE_QOS,
    status_name,
)
from pidoc_ros.ros.messages import model_msg, nanoseconds, seconds, to_time

AMPLITUDE, DT = 2.0, 0.01
X, X_DOT = 0.5, 1.0                  # (1 - x^2) x' = 0.75: each mu gives its own command
WAIT_S = 30.0                        # bounds on hangs, not speed checks
LAW = "feedback_linearization"


def estimate(mu: float) -> Estimate:
    return Estimate(mu, 0.01, 0.1)


class Controller:
    """A vdp_controller in `namespace`, and the test's ends of its topics and parameters."""

    def __init__(self, namespace: str, **params):
        self.namespace = namespace
        self.status_name = status_name(f"{namespace}/vdp_controller", CONTROLLER_TASK)
        self.listener = Listener("test_adaptive")
        self.listener.subscribe(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.listener.subscribe(JointState, f"{namespace}/vdp/command", COMMAND_QOS,
                                key="command")
        node = self.listener.node
        self.samples = node.create_publisher(JointState, f"{namespace}/vdp/charge", SAMPLE_QOS)
        self.models = node.create_publisher(DiagnosticArray, f"{namespace}/pidoc/model",
                                            LATCHED_QOS)
        self.process = start_node("vdp_controller", namespace, law=LAW, reference="desired",
                                  amplitude=AMPLITUDE, **params)
        self.parameters = AsyncParameterClient(node, f"{namespace}/vdp_controller")
        self.next = 1                                    # the next sample's number
        self.stopped = False
        self.windows = 0                                 # models published
        self.listener.wait_for(lambda m: self.publisher_matched(self.samples), WAIT_S,
                               "the controller to take samples")
        assert self.parameters.wait_for_services(timeout_sec=WAIT_S)

    @staticmethod
    def publisher_matched(publisher) -> bool:
        return publisher.get_subscription_count() >= 1

    def statuses(self) -> list[DiagnosticStatus]:
        return [s for array in self.listener.messages[DIAGNOSTICS] for s in array.status
                if s.name == self.status_name]

    def status_where(self, predicate, what: str) -> DiagnosticStatus:
        """The first status whose values satisfy `predicate`, waited for."""
        def found(_messages):
            return next((s for s in self.statuses() if predicate(status_values(s))), None)
        self.listener.wait_for(found, WAIT_S, what)
        return found(None)

    def status_after(self, status: DiagnosticStatus) -> DiagnosticStatus:
        """The status published next after `status`, waited for."""
        def found(_messages):
            listed = self.statuses()
            index = next(i for i, s in enumerate(listed) if s is status) + 1
            return listed[index] if index < len(listed) else None
        self.listener.wait_for(found, WAIT_S, "the next status")
        return found(None)

    def command(self) -> tuple[float, float]:
        """Publish the next sample at (X, X_DOT); the force of its command, and its time."""
        sample = JointState(name=["vdp"], position=[X], velocity=[X_DOT], effort=[0.0])
        sample.header.stamp = to_time(self.next * DT)
        self.next += 1
        stamp, t = nanoseconds(sample.header.stamp), seconds(sample.header.stamp)

        def answer(messages):
            return next((c for c in messages["command"] if nanoseconds(c.header.stamp) == stamp),
                        None)
        self.samples.publish(sample)
        self.listener.wait_for(answer, WAIT_S, f"the command for t = {t:.2f}")
        command = answer(self.listener.messages)
        assert command.position[0] == pytest.approx(AMPLITUDE * math.sin(t), rel=1e-12)
        return command.effort[0], t

    def assert_command_uses(self, mu: float) -> None:
        u, t = self.command()
        expected, _ = control(LAW, desired_reference(t, AMPLITUDE), X, X_DOT, Gains(mu_model=mu))
        assert u == pytest.approx(expected, rel=1e-12, abs=1e-12), f"not mu_model = {mu}"

    def publish_model(self, estimates: dict, edit=None) -> int:
        """A pidoc/model message for the next window; `edit` changes it before it goes.
        Returns once the controller's reader has it (acknowledged)."""
        window = self.windows
        self.windows += 1
        t = np.arange(10) * DT + window
        msg = model_msg(status_name("pidoc", MODEL_TASK), window, t, "charge_and_current",
                        estimates)
        if edit is not None:
            edit(msg)
        self.models.publish(msg)
        assert self.models.wait_for_all_acked(Duration(seconds=WAIT_S))
        return window

    def set(self, name: str, value) -> None:
        """Set a parameter through the parameter service; its callbacks have run on return."""
        (result,) = reply(self.parameters.set_parameters([Parameter(name, value=value)]),
                          what=f"setting {name}").results
        assert result.successful, result.reason

    def stop(self) -> str:
        """Stop the controller (it must exit cleanly) and the listener; its output."""
        if self.stopped:
            return ""
        self.stopped = True
        try:
            code, output = stop(self.process)
        finally:
            self.listener.close()
        assert code == 0 and "Traceback" not in output, output
        return output


@pytest.fixture
def adaptive():
    controller = Controller("/adaptive", mu_source="pinn")
    try:
        yield controller
    finally:
        controller.stop()


def not_a_number(msg: DiagnosticArray) -> None:
    for pair in msg.status[0].values:
        if pair.key in MODEL_ESTIMATES.values():
            pair.value = "fast"


# each refused model: what it carries for both sources, how it is changed, and the reason
REFUSED = [
    ({"pinn": estimate(math.nan), "least_squares": estimate(math.nan)}, None, "not_finite"),
    ({"pinn": estimate(-1.0), "least_squares": estimate(-1.0)}, None, "negative"),
    ({"pinn": estimate(1e6), "least_squares": estimate(1e6)}, None, "beyond_limit"),
    ({"least_squares": None}, None, "no_estimate"),
    ({"pinn": estimate(1.5), "least_squares": estimate(1.2)}, not_a_number, "not_a_number"),
]


def test_the_controller_follows_the_estimates_of_its_source_and_refuses_impossible_ones(
        adaptive):
    ctl = adaptive
    # until an estimate comes: the mu_model parameter
    ctl.assert_command_uses(1.0)
    first = ctl.status_where(lambda s: True, "the first status")
    assert status_values(first)["mu_source"] == "pinn"
    assert status_values(first)["model_window"] == "-1"

    window = ctl.publish_model({"pinn": estimate(1.5), "least_squares": estimate(1.2)})
    accepted = status_values(ctl.status_where(lambda s: s["model_updates"] == "1",
                                              "the estimate accepted"))
    assert accepted["mu_model"] == "1.5" and accepted["model_window"] == str(window)
    assert accepted["model_rejected"] == "0"
    ctl.assert_command_uses(1.5)

    for rejected, (estimates, edit, reason) in enumerate(REFUSED, start=1):
        ctl.publish_model(estimates, edit)
        status = ctl.status_where(lambda s, n=rejected: s["model_rejected"] == str(n),
                                  f"the {reason} estimate refused")
        values = status_values(status)
        assert status.level == DiagnosticStatus.WARN, (reason, status.message)
        assert values["mu_model"] == "1.5" and values["model_window"] == str(window), reason
        assert values["model_updates"] == "1", reason
        ctl.assert_command_uses(1.5)
        assert_alive({"vdp_controller": ctl.process})
    # the warning is of what is new: once nothing more is refused, the level settles
    settled = ctl.status_after(status)
    assert settled.level == DiagnosticStatus.OK, settled.message

    # the parameter, set now, does not override the estimate in use
    ctl.set("mu_model", 2.0)
    ctl.assert_command_uses(1.5)
    # switched at run time: the latest estimate of least_squares that passed, at once
    ctl.set("mu_source", "least_squares")
    ctl.assert_command_uses(1.2)
    switched = status_values(ctl.status_where(lambda s: s["mu_source"] == "least_squares",
                                              "the switch to least_squares"))
    assert switched["mu_model"] == "1.2" and switched["model_window"] == str(window)
    # and back to the parameter
    ctl.set("mu_source", "parameter")
    ctl.assert_command_uses(2.0)
    back = status_values(ctl.status_where(lambda s: s["mu_source"] == "parameter",
                                          "the switch to parameter"))
    assert back["mu_model"] == "2" and back["model_window"] == "-1"

    output = ctl.stop()
    assert f"mu_model 1 -> 1.5 (pinn, window {window})" in output
    assert "refused the pinn estimate 'nan' of window 1: not_finite" in output
    assert "not in use while mu_source = pinn" in output


def test_with_mu_source_parameter_the_models_change_nothing():
    ctl = Controller("/fixed", mu_model=1.3)
    try:
        ctl.publish_model({"pinn": estimate(1.5), "least_squares": estimate(1.2)})
        ctl.publish_model({"pinn": estimate(math.nan), "least_squares": estimate(-1.0)})
        # the controller has both models before this sample (acknowledged, and its executor
        # takes events in the order they came)
        ctl.assert_command_uses(1.3)
        status = ctl.status_where(lambda s: s["samples_answered"] == "1", "the answer counted")
        values = status_values(status)
        assert status.level == DiagnosticStatus.OK, status.message
        assert (values["mu_source"], values["mu_model"], values["model_window"]) \
            == ("parameter", "1.3", "-1")
        assert values["model_updates"] == "0" and values["model_rejected"] == "0"
    finally:
        ctl.stop()
