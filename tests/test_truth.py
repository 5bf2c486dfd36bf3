"""vdp/truth: the simulator's noise-free state beside every sample, `noise_current` on the
published current, and the monitor's figures on the truth beside the measured ones."""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import (
    Listener,
    latest_status,
    reply,
    start_node,
    statuses,
    stop_cleanly,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.cli.episodes import Episode
from pidoc_ros.core.metrics import plant_tracking, trajectory_metrics
from pidoc_ros.core.plant import add_noise, simulate
from pidoc_ros.ros.graph import COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import nanoseconds, seconds, to_time, trajectory_msg

DT, DURATION, NOISE = 0.01, 2.0, 0.05
SAMPLES = int(round(DURATION / DT)) + 1
WAIT_S = 60.0                          # bounds on hangs, not speed checks
PLANT = "vdp_sim: plant"


def listener_of_the_plant(name: str) -> Listener:
    """The truth subscribed before the samples: matched no later than they are (`vdp_sim`)."""
    listener = Listener(name)
    listener.subscribe(JointState, "/vdp/truth", SAMPLE_QOS)
    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    return listener


def run_sim(**params) -> tuple[list[JointState], list[JointState], dict]:
    """A whole run at full speed: its samples, their truth, and the simulator's last status."""
    listener = listener_of_the_plant("test_truth")
    sim = start_node("vdp_sim", dt=DT, duration=DURATION, real_time_factor=0.0,
                     wait_for_subscribers=1, **params)
    try:
        messages = listener.wait_for(
            lambda m: len(m["/vdp/charge"]) >= SAMPLES and len(m["/vdp/truth"]) >= SAMPLES
            and any(s["state"] == "finished" for s in statuses(m, PLANT)), WAIT_S,
            f"{SAMPLES} samples, their truth and the end of the run")
        status = [s for s in statuses(messages, PLANT) if s["state"] == "finished"][-1]
        return list(messages["/vdp/charge"]), list(messages["/vdp/truth"]), status
    finally:
        try:
            stop_cleanly({"vdp_sim": sim})
        finally:
            listener.close()


def columns(msgs: list[JointState]) -> tuple[np.ndarray, ...]:
    """stamps (ns), x, x', u"""
    return (np.array([nanoseconds(m.header.stamp) for m in msgs]),
            *(np.array([getattr(m, field)[0] for m in msgs])
              for field in ("position", "velocity", "effort")))


def assert_truth_is_the_batch_solution(charge, truth, status) -> None:
    """One truth per sample, stamp for stamp, named as the samples; the state odeint gives."""
    assert len(charge) == len(truth) == SAMPLES
    assert status["samples_published"] == str(SAMPLES) and status["truth_held_back"] == "0"
    stamps, x, x_dot, u = columns(truth)
    assert stamps.tolist() == columns(charge)[0].tolist()
    np.testing.assert_allclose(stamps * 1e-9, DT * np.arange(SAMPLES), rtol=0, atol=1e-9)
    assert all(m.name == ["vdp"] for m in truth)
    _, x_batch, x_dot_batch = simulate(1.0, 1.0, 0.0, DT * np.arange(SAMPLES))
    assert np.max(np.abs(x - x_batch)) < 1e-6 and np.max(np.abs(x_dot - x_dot_batch)) < 1e-6
    assert u.tolist() == columns(charge)[3].tolist() == [0.0] * SAMPLES


@pytest.mark.graph
def test_truth_comes_with_every_sample_and_both_channels_carry_their_noise():
    charge, truth, status = run_sim(noise=NOISE, noise_current=NOISE)
    assert_truth_is_the_batch_solution(charge, truth, status)
    _, x, x_dot, _ = columns(truth)
    _, measured_x, measured_x_dot, _ = columns(charge)
    for measured, true in ((measured_x, x), (measured_x_dot, x_dot)):
        some = np.abs(true) > 1e-6                          # x'(0) = v0 = 0
        assert np.std(measured[some] / true[some] - 1.0) == pytest.approx(NOISE, rel=0.2)
    # draw for draw: each sample's charge, then its current, from the one seeded generator
    z = np.random.default_rng(0).standard_normal(2 * SAMPLES)
    assert measured_x.tolist() == (x * (1.0 + NOISE * z[0::2])).tolist()
    assert measured_x_dot.tolist() == (x_dot * (1.0 + NOISE * z[1::2])).tolist()


@pytest.mark.graph
def test_with_noise_alone_the_samples_are_the_batch_runs_noisy_data_and_the_current_is_true():
    """noise_current = 0 draws nothing: the charge's noise is add_noise's on the
    whole trajectory with the same seed, as before noise_current existed."""
    charge, truth, status = run_sim(noise=NOISE, seed=7)
    assert_truth_is_the_batch_solution(charge, truth, status)
    _, x, x_dot, _ = columns(truth)
    _, measured_x, measured_x_dot, _ = columns(charge)
    expected = add_noise(x, NOISE, np.random.default_rng(7))
    assert measured_x.tolist() == expected.tolist()
    assert measured_x_dot.tolist() == x_dot.tolist()


@pytest.mark.graph
def test_noise_current_set_at_run_time_applies_from_the_next_sample():
    """In lock-step the simulator steps only on this test's command: sample 0 before the
    change, sample 1 after it. With noise = 0 the current's is the generator's first draw."""
    listener = listener_of_the_plant("test_truth_run_time")
    sim = start_node("vdp_sim", lockstep=True, lockstep_timeout=600.0, force_timeout=600.0,
                     real_time_factor=0.0, wait_for_subscribers=1)
    try:
        command = listener.node.create_publisher(JointState, "/vdp/command", COMMAND_QOS)
        listener.wait_for(lambda m: command.get_subscription_count() and m["/vdp/charge"]
                          and m["/vdp/truth"], WAIT_S, "the first sample, its truth, and the "
                          "simulator on vdp/command")
        client = AsyncParameterClient(listener.node, "vdp_sim")
        assert client.wait_for_services(timeout_sec=WAIT_S)
        (result,) = reply(lambda: client.set_parameters([Parameter("noise_current", value=0.1)]),
                          what="setting noise_current").results
        assert result.successful, result.reason
        msg = JointState(name=["vdp"], effort=[0.0])
        msg.header.stamp = listener.messages["/vdp/charge"][0].header.stamp
        command.publish(msg)
        messages = listener.wait_for(lambda m: len(m["/vdp/charge"]) >= 2
                                     and len(m["/vdp/truth"]) >= 2, WAIT_S, "sample 1")
        (first, second), (first_true, second_true) = \
            messages["/vdp/charge"][:2], messages["/vdp/truth"][:2]
        assert seconds(second.header.stamp) == seconds(second_true.header.stamp) == \
            pytest.approx(DT)
        assert first.velocity[0] == first_true.velocity[0]
        z = np.random.default_rng(0).standard_normal()
        assert second.velocity[0] == second_true.velocity[0] * (1.0 + 0.1 * z)
        assert second.position[0] == second_true.position[0]         # noise = 0
    finally:
        try:
            stop_cleanly({"vdp_sim": sim})
        finally:
            listener.close()


# --- pidoc_monitor: the plant's figures on the truth beside the measured ones -------------

AMPLITUDE, MONITOR_DT, WINDOW_S = 2.0, 0.02, 8.0
TRUE_KEYS = ("true_rmse_x", "true_plant_rmse_x", "true_plant_max_abs_error",
             "true_plant_reference_rmse_x")
MONITOR_INPUT = "pidoc_monitor: input"
PLANT_REPORT = "pidoc_monitor: plant vs desired"


class Feed:
    """This test as the rest of the graph around a real monitor: samples, truth, commands
    (whose reference is x_D) and each window's trajectories."""

    def __init__(self, listener):
        node = listener.node
        self.listener = listener
        self.truth = node.create_publisher(JointState, "/vdp/truth", SAMPLE_QOS)
        self.charge = node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
        self.command = node.create_publisher(JointState, "/vdp/command", COMMAND_QOS)
        self.control = node.create_publisher(JointTrajectory, "/pidoc/control", LATCHED_QOS)
        self.desired = node.create_publisher(JointTrajectory, "/pidoc/desired", LATCHED_QOS)
        self.rng = np.random.default_rng(3)
        publishers = (self.truth, self.charge, self.command, self.control, self.desired)
        listener.wait_for(lambda _m: all(p.get_subscription_count() for p in publishers),
                          WAIT_S, "the monitor on every topic")

    @staticmethod
    def sample(t: float, x: float, x_dot: float, u: float) -> JointState:
        msg = JointState(name=["vdp"], position=[x], velocity=[x_dot], effort=[u])
        msg.header.stamp = to_time(t)
        return msg

    def window(self, number: int, with_truth: bool) -> dict:
        """One window of a plant slightly off x_D, measured with 5 % noise on the charge;
        its truth first (the monitor waits for truth once any came), then the samples, the
        commands and the trajectories. The plant's arrays as the monitor reads them."""
        t = WINDOW_S * number + MONITOR_DT * np.arange(int(round(WINDOW_S / MONITOR_DT)))
        t = np.array([seconds(to_time(stamp)) for stamp in t])
        x, x_dot = AMPLITUDE * np.sin(t) + 0.1 * np.cos(t), AMPLITUDE * np.cos(t)
        measured = x * (1.0 + NOISE * self.rng.standard_normal(t.size))
        u = np.full_like(t, 0.25)
        if with_truth:
            self.truth.publish(self.sample(t[0], math.nan, 0.0, 0.0))      # dropped, counted
            for values in zip(t, x, x_dot, u):
                self.truth.publish(self.sample(*values))
            self.listener.wait_for(
                lambda m: int(latest_status(m, MONITOR_INPUT).get("truth_received", 0))
                >= t.size + 1, WAIT_S, "the monitor to take the truth")
        for values in zip(t, measured, x_dot, u):
            self.charge.publish(self.sample(*values))
        for stamp in t:
            self.command.publish(JointState(header=self.sample(stamp, 0, 0, 0).header,
                                            name=["vdp"], position=[AMPLITUDE * math.sin(stamp)],
                                            effort=[0.25]))
        desired = np.array([AMPLITUDE * np.sin(t), AMPLITUDE * np.cos(t),
                            -AMPLITUDE * np.sin(t)])
        self.control.publish(trajectory_msg(t, desired, window=number))
        self.desired.publish(trajectory_msg(t, desired, window=number))
        return {"t": t, "x": x, "x_dot": x_dot, "measured": measured, "u": u,
                "reference": AMPLITUDE * np.sin(t)}


def figures(t, x, x_dot, u, reference) -> dict[str, float]:
    return {"rmse_x": trajectory_metrics(t, x, x_dot, None, AMPLITUDE)["rmse_x"],
            **plant_tracking(t, x, u, AMPLITUDE, reference)}


def report(listener, number: int) -> dict[str, str]:
    messages = listener.wait_for(
        lambda m: any(s["report"] == str(number) for s in statuses(m, PLANT_REPORT)), WAIT_S,
        f"the monitor's plant report {number}")
    return next(s for s in statuses(messages, PLANT_REPORT) if s["report"] == str(number))


@pytest.mark.graph
def test_the_monitor_reports_the_plant_on_its_truth_beside_the_measured_samples():
    listener = Listener("test_truth_monitor")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    monitor = start_node("pidoc_monitor")
    try:
        feed = Feed(listener)
        # no truth yet (a simulator of another make): reported at once, the true figures NaN
        feed.window(0, with_truth=False)
        plain = report(listener, 0)
        assert all(math.isnan(float(plain[key])) for key in TRUE_KEYS)
        assert math.isfinite(float(plain["plant_rmse_x"]))

        window = feed.window(1, with_truth=True)
        status = report(listener, 1)
        true = figures(window["t"], window["x"], window["x_dot"], window["u"],
                       window["reference"])
        measured = figures(window["t"], window["measured"], window["x_dot"], window["u"],
                           window["reference"])
        for key in TRUE_KEYS:
            figure = key.removeprefix("true_")
            assert float(status[key]) == pytest.approx(true[figure], rel=1e-5), key
            assert float(status[figure]) == pytest.approx(measured[figure], rel=1e-5), figure
        # the truth is 0.1 cos t off x_D; the noise adds to what the samples show
        assert true["plant_rmse_x"] == pytest.approx(0.1 / math.sqrt(2), rel=0.05)
        assert float(status["plant_rmse_x"]) > 1.2 * float(status["true_plant_rmse_x"])
        listener.wait_for(lambda m: int(latest_status(m, MONITOR_INPUT).get("reports", 0)) >= 2,
                          WAIT_S, "the input status after both reports")
        counts = latest_status(listener.messages, MONITOR_INPUT)
        assert (counts["truth_received"], counts["truth_dropped"]) == \
            (str(window["t"].size + 1), "1")
    finally:
        try:
            stop_cleanly({"pidoc_monitor": monitor})
        finally:
            listener.close()



@pytest.mark.graph
def test_what_a_full_reader_refuses_holds_the_step_back_and_goes_out_in_order(sim_in_process):
    """Each step's truth goes first, then its sample; a refused one is tried again, and the
    next step waits until both are out: none is lost, none sent twice."""
    sim, sent, refuse = sim_in_process
    stepping = sim._stepping
    assert stepping.advance()
    refuse += ["/vdp/truth", "/vdp/truth"]
    assert [stepping.advance() for _ in range(3)] == [False, False, True]
    refuse += ["/vdp/charge"]
    assert [stepping.advance() for _ in range(2)] == [False, True]
    assert sent == [("/vdp/truth", 0), ("/vdp/charge", 0), ("/vdp/truth", 1),
                    ("/vdp/charge", 1), ("/vdp/truth", 2), ("/vdp/charge", 2)]
    assert (stepping.episode.step, stepping.outbox.held_back) == (3, {"truth": 2, "charge": 1})


def test_an_episode_gives_the_plant_on_its_truth_and_nan_where_none_came():
    t = DT * np.arange(1000)
    x_true = AMPLITUDE * np.sin(t) + 0.1
    x = x_true + 0.05 * np.random.default_rng(1).standard_normal(t.size)
    nothing = np.full_like(t, math.nan)
    episode = Episode(0, t, x, np.zeros_like(t), np.zeros_like(t), nothing, x_true, 1.0, {})
    found = episode.figures(AMPLITUDE)
    truth = plant_tracking(t, x_true, np.zeros_like(t), AMPLITUDE)
    assert {k: v for k, v in found.items() if k.startswith("true_")} == {
        "true_plant_rmse_x": truth["plant_rmse_x"],
        "true_plant_max_abs_error": truth["plant_max_abs_error"]}
    assert found["true_plant_rmse_x"] == pytest.approx(0.1)
    assert found["plant_rmse_x"] > found["true_plant_rmse_x"]
    episode.x_true = nothing
    found = episode.figures(AMPLITUDE)
    assert math.isnan(found["true_plant_rmse_x"]) and math.isnan(found["true_plant_max_abs_error"])
