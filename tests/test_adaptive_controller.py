"""Adaptive control on real processes: a vdp_controller with mu_source = pinn or least_squares
takes pidoc's estimates of mu from pidoc/model as its model, from the next sample on; refuses
estimates that no circuit has (counted, the one in use stays); switches source at run time at
once; and with mu_source = parameter ignores the models, as before. With wait_for_model = N
it holds the answer to every N-th sample (and those after it, in order) until a new estimate
is accepted, or model_wait_timeout passes.

The test plays pidoc and the simulator: it publishes the models and the samples itself, and
waits for each effect (a command, a status) before the next step."""
import math
import re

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
from pidoc_ros.nodes.controller.model_waits import Hold, ModelWaits, WindowEnds
from pidoc_ros.online.samples import Sample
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
    return Estimate(mu, 0.01, 0.1, "solved")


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

    def publish_sample(self, acked: bool = True) -> float:
        """Publish the next sample at (X, X_DOT), without waiting for its command; its time.
        `acked`: return once the controller's reader has it (acknowledged)."""
        sample = JointState(name=["vdp"], position=[X], velocity=[X_DOT], effort=[0.0])
        sample.header.stamp = to_time(self.next * DT)
        self.next += 1
        self.samples.publish(sample)
        if acked:
            assert self.samples.wait_for_all_acked(Duration(seconds=WAIT_S))
        return seconds(sample.header.stamp)

    def answered(self, t: float) -> JointState | None:
        """The command for the sample at `t`, if it has come."""
        stamp = nanoseconds(to_time(t))
        return next((c for c in self.listener.messages["command"]
                     if nanoseconds(c.header.stamp) == stamp), None)

    def answer(self, t: float) -> float:
        """The force of the command for the sample at `t`, waited for."""
        self.listener.wait_for(lambda _messages: self.answered(t), WAIT_S,
                               f"the command for t = {t:.2f}")
        command = self.answered(t)
        assert command.position[0] == pytest.approx(AMPLITUDE * math.sin(t), rel=1e-12)
        return command.effort[0]

    def command(self) -> tuple[float, float]:
        """Publish the next sample; the force of its command, and its time."""
        t = self.publish_sample(acked=False)
        return self.answer(t), t

    def assert_command_uses(self, mu: float, t: float | None = None) -> None:
        """The command for the next sample (or for the one at `t`, published) uses mu."""
        u, t = self.command() if t is None else (self.answer(t), t)
        expected, _ = control(LAW, desired_reference(t, AMPLITUDE), X, X_DOT, Gains(mu_model=mu))
        assert u == pytest.approx(expected, rel=1e-12, abs=1e-12), f"not mu_model = {mu}"

    def assert_held(self, holds: int, *times: float,
                    after: DiagnosticStatus | None = None) -> DiagnosticStatus:
        """The controller holds its `holds`-th answer, and none for `times` has come: checked
        on the status after one already waiting (or after `after`), so that the samples
        acknowledged before are taken (the executor takes every ready event before the next
        timer period)."""
        if after is None:
            after = self.status_where(lambda s: s["waiting_for_model"] == "true"
                                      and s["model_waits"] == str(holds), "an answer held")
        status = self.status_after(after)
        assert status_values(status)["model_waits"] == str(holds)
        assert status_values(status)["waiting_for_model"] == "true"
        assert all(self.answered(t) is None for t in times), "an answer came while held"
        return status

    def publish_model(self, estimates: dict, edit=None, pending=(), again=False) -> int:
        """A pidoc/model message for the next window (`again`: the last one again, as pidoc
        sends a window once more when more estimators have finished); `edit` changes it
        before it goes. Returns once the controller's reader has it (acknowledged)."""
        self.windows += not again
        window = self.windows - 1
        t = np.arange(10) * DT + window
        msg = model_msg(status_name("pidoc", MODEL_TASK), window, t, "charge_and_current",
                        estimates, pending)
        if edit is not None:
            edit(msg)
        self.models.publish(msg)
        assert self.models.wait_for_all_acked(Duration(seconds=WAIT_S))
        return window

    def set(self, name: str, value) -> None:
        """Set a parameter through the parameter service; its callbacks have run on return."""
        (result,) = reply(lambda: self.parameters.set_parameters([Parameter(name, value=value)]),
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
    ({"pinn": estimate(1.5), "least_squares": estimate(1.2)}, not_a_number, "not_a_number"),
]


@pytest.mark.graph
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


@pytest.mark.graph
def test_a_baseline_fed_controller_takes_its_window_before_the_network_and_once():
    ctl = Controller("/baseline", mu_source="output_error", wait_for_model=1)
    try:
        ctl.publish_sample()                    # held: its window's model has not come
        window = ctl.publish_model({"output_error": estimate(1.5)}, pending=("pinn",))
        taken = status_values(ctl.status_where(lambda s: s["model_updates"] == "1",
                                               "the output-error estimate taken"))
        assert (taken["mu_model"], taken["model_window"]) == ("1.5", str(window))
        assert taken["waiting_for_model"] == "false"
        # the network's estimate of the same window, with the output error's again
        ctl.publish_model({"pinn": estimate(1.4), "output_error": estimate(1.5)}, again=True)
        ctl.publish_model({"pinn": estimate(1.3), "output_error": estimate(1.6)})
        later = status_values(ctl.status_where(lambda s: s["model_window"] == str(window + 1),
                                               "the next window's estimate"))
        assert (later["mu_model"], later["model_updates"], later["model_rejected"]) == \
            ("1.6", "2", "0")
    finally:
        ctl.stop()


@pytest.mark.graph
def test_with_mu_source_parameter_the_models_change_nothing():
    ctl = Controller("/fixed", mu_model=1.3, wait_for_model=1)        # never waits here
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
        assert values["model_waits"] == "0" and values["waiting_for_model"] == "false"
    finally:
        ctl.stop()


def command_times(ctl: Controller) -> list[float]:
    return [round(seconds(c.header.stamp), 6) for c in ctl.listener.messages["command"]]


@pytest.mark.graph
def test_every_third_answer_waits_for_a_new_estimate_and_those_after_it_wait_behind_it():
    ctl = Controller("/waiting", mu_source="pinn", wait_for_model=3)
    try:
        # samples 1 and 2 at once, with the parameter
        ctl.assert_command_uses(1.0)
        ctl.assert_command_uses(1.0)
        # sample 3 ends pidoc's window: held; sample 4 waits behind it
        third, fourth = ctl.publish_sample(), ctl.publish_sample()
        values = status_values(ctl.assert_held(1, third, fourth))
        assert values["samples_answered"] == "2"

        window = ctl.publish_model({"pinn": estimate(1.5), "least_squares": estimate(1.2)})
        ctl.assert_command_uses(1.5, third)
        ctl.assert_command_uses(1.5, fourth)
        assert command_times(ctl)[-2:] == [round(third, 6), round(fourth, 6)]
        released = status_values(ctl.status_where(
            lambda s: s["samples_answered"] == "4" and s["waiting_for_model"] == "false",
            "the held answers sent"))
        assert released["model_waits"] == "1" and released["model_waits_timed_out"] == "0"
        assert float(released["model_wait_s"]) > 0.0

        # an estimate refused does not release the next hold (sample 6); one accepted does
        ctl.assert_command_uses(1.5)
        sixth = ctl.publish_sample()
        ctl.assert_held(2, sixth)
        ctl.publish_model({"pinn": estimate(math.nan), "least_squares": estimate(1.2)})
        refused = ctl.status_where(lambda s: s["model_rejected"] == "1", "the NaN refused")
        values = status_values(ctl.assert_held(2, sixth, after=refused))
        assert values["mu_model"] == "1.5" and values["samples_answered"] == "5"
        ctl.publish_model({"pinn": estimate(1.7), "least_squares": estimate(1.2)})
        ctl.assert_command_uses(1.7, sixth)

        # switched off at run time: the answer held (sample 9) goes at once
        ctl.assert_command_uses(1.7)
        ctl.assert_command_uses(1.7)
        ninth = ctl.publish_sample()
        ctl.assert_held(3, ninth)
        ctl.set("wait_for_model", 0)
        ctl.assert_command_uses(1.7, ninth)
        for _ in range(3):                              # samples 10 to 12: none held
            ctl.assert_command_uses(1.7)
        assert command_times(ctl) == [round(k * DT, 6) for k in range(1, 13)]
    finally:
        output = ctl.stop()
    assert "holding the answer to t = 0.03 s until a new pinn estimate comes" in output
    released = r"the answer to t = {} s released after \d+\.\d s {}"
    assert re.search(released.format("0.03", f"by window {window}'s estimate"), output)
    assert re.search(released.format("0.06", f"by window {window + 2}'s estimate"), output)
    assert re.search(released.format("0.09", "as waiting for models is off"), output)


@pytest.mark.graph
def test_a_stray_is_answered_but_not_counted_so_the_hold_stays_on_the_windows_last_sample():
    ctl = Controller("/stray_wait", mu_source="pinn", wait_for_model=3)
    try:
        ctl.assert_command_uses(1.0)
        ctl.assert_command_uses(1.0)
        ctl.next += 50                                  # a stray 50 spacings ahead ...
        ctl.assert_command_uses(1.0)                    # ... is answered, not held
        ctl.next -= 51
        third = ctl.publish_sample()                    # pidoc's window ends here, as before
        values = status_values(ctl.assert_held(1, third))
        assert values["samples_out_of_sequence_stray_stamp"] == "1"
        ctl.publish_model({"pinn": estimate(1.5), "least_squares": estimate(1.2)})
        ctl.assert_command_uses(1.5, third)
    finally:
        ctl.stop()


def test_window_ends_count_the_samples_pidoc_keeps():
    ends = WindowEnds()
    t = [DT * k for k in range(8)]
    stream = [t[0], t[1], t[2] + 50 * DT, t[2], t[2], t[3], t[4], t[5]]   # a stray, a duplicate
    assert [ends.ends_window(Sample(s, 0.0, 0.0, 0.0), 3) for s in stream] == [
        False, False, False, True, False, False, False, True]
    # a reset: the new time base is believed with its 5th sample, which counts them all
    assert [ends.ends_window(Sample(k * DT, 0.0, 0.0, 0.0), 3) for k in range(6)] == [
        False, False, False, False, True, True]


@pytest.mark.graph
def test_past_model_wait_timeout_the_held_answer_goes_with_the_model_in_use():
    ctl = Controller("/timeout", mu_source="pinn", wait_for_model=3, model_wait_timeout=0.5)
    try:
        ctl.publish_model({"pinn": estimate(1.5), "least_squares": estimate(1.2)})
        ctl.assert_command_uses(1.5)
        ctl.assert_command_uses(1.5)
        ctl.assert_command_uses(1.5)                     # held, then sent with the old model
        status = ctl.status_where(lambda s: s["model_waits_timed_out"] == "1",
                                  "the wait timed out")
        values = status_values(status)
        assert status.level == DiagnosticStatus.WARN, status.message
        assert values["model_waits"] == "1" and values["waiting_for_model"] == "false"
        assert float(values["model_wait_s"]) >= 0.5
    finally:
        output = ctl.stop()
    assert re.search(r"t = 0\.03 s released after \d+\.\d s by model_wait_timeout \(0\.5 s\)",
                     output)
    assert "no new pinn estimate came within model_wait_timeout: answered t = 0.03 s" in output


def test_model_waits_keep_the_order_and_bound_what_waits_behind_a_held_answer():
    waits = ModelWaits(limit=3)
    waits.add("a", 0.01, updates=0)                  # held
    for item in "bcd":
        waits.add(item, 0.02)
    assert (len(waits), waits.dropped) == (3, 1)     # b, the oldest behind a, dropped
    assert waits.due(0, now=10.0, timeout=1.0) == ([], [Hold(0.01)])
    assert waits.waiting and waits.waits == 1
    assert waits.due(0, now=10.5, timeout=1.0) == ([], [])       # neither model nor timeout
    assert waits.due(1, now=12.0, timeout=1.0) == (["a", "c", "d"], [Hold(0.01, 2.0, "model")])
    assert not waits.waiting and waits.held_s(99.0) == 2.0 and waits.timed_out == 0
