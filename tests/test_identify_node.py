"""pidoc with objective = identify, as real processes: a simulator with mu = 1.5 feeds it,
pidoc/model carries both estimates per window, the status carries them too, and a window
whose identification diverges publishes nothing and is an ERROR while the node goes on."""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph import Listener, listening, start_node, statuses, stop_cleanly
from sensor_msgs.msg import JointState

from pidoc_ros.core.baselines import baseline_estimates
from pidoc_ros.core.identification import IdentifySettings
from pidoc_ros.core.plant import simulate
from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, RESULT_READER_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import seconds, to_time

pytestmark = pytest.mark.graph

MU, DT, WINDOW = 1.5, 0.01, 400
IDENTIFY = {"objective": "identify", "layers": 2, "neurons": 16, "dtype": "float64",
            "max_iter": 400, "window": WINDOW, "hop": WINDOW, "threads": 1}


def model_values(msg):
    return {pair.key: pair.value for status in msg.status for pair in status.values}


@pytest.fixture
def listener():
    with listening((DiagnosticArray, "/pidoc/model", RESULT_READER_QOS),
                   (DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)) as node:
        yield node


def complete(messages) -> list:
    """The pidoc/model messages with every estimator in (the last of each window)."""
    return [m for m in messages["/pidoc/model"] if model_values(m)["estimators_pending"] == ""]


def test_each_window_goes_out_by_the_baselines_first_then_whole_with_the_network(listener):
    processes = {"pidoc": start_node("pidoc", wait_for_readers=1, **IDENTIFY)}
    processes["vdp_sim"] = start_node("vdp_sim", mu=MU, real_time_factor=0.0, dt=DT,
                                      duration=(2 * WINDOW - 1) * DT, wait_for_subscribers=1)
    try:
        messages = listener.wait_for(lambda m: len(complete(m)) >= 2, 120,
                                     "two identified windows")
        for number, msg in enumerate(complete(messages)[:2]):
            values = model_values(msg)
            assert msg.header.frame_id == f"window_{number}"
            assert seconds(msg.header.stamp) == pytest.approx(number * WINDOW * DT, abs=1e-9)
            assert values["identify_from"] == "charge_and_current"
            assert int(values["samples"]) == WINDOW
            # the free plant from (1, 0), clean: each estimator within 2x of its worse window
            # here (least squares 0.64%: its cubics bend round the sharp turns; the weak form
            # 0.00016%, output error 0.00038%, this small network 0.023%)
            errors = {name: abs(float(values[f"mu_{name}"]) - MU) / MU
                      for name in ("least_squares", "weak_form", "output_error", "pinn")}
            assert errors["least_squares"] < 0.0128, values
            assert errors["weak_form"] < 3.2e-6, values
            assert errors["output_error"] < 7.6e-6, values
            assert errors["pinn"] < 4.6e-4, values
            # output error states a standard error; the others none (it would not hold)
            assert float(values["mu_output_error_standard_error"]) > 0
            for name in ("least_squares", "weak_form", "pinn"):
                assert values[f"mu_{name}_standard_error"] == "nan", name
            for name in ("least_squares", "weak_form", "output_error"):
                assert values[f"mu_{name}_stop_reason"], name
            assert math.isfinite(float(values["mu_pinn_residual_rms"]))
            assert values["mu_pinn_stop_reason"]
            # the same window went out before, as soon as the network or the baselines had
            # finished (whichever came first), naming the others still to come
            first = next(m for m in messages["/pidoc/model"] if m.header.frame_id ==
                         msg.header.frame_id)
            early = model_values(first)
            pending = early["estimators_pending"].split(",")
            assert pending in (["pinn"], ["least_squares", "weak_form", "output_error"])
            for name in ("pinn", "least_squares", "weak_form", "output_error"):
                assert (f"mu_{name}" not in early) if name in pending else \
                    early[f"mu_{name}"] == values[f"mu_{name}"], name
        final = model_values(complete(messages)[1])

        def carries_the_last_window(s: dict) -> bool:
            return s.get("windows_published") == "2" and all(
                s.get(key) == format(float(final[value]), ".6g")
                for key, value in [("mu_estimate", "mu_pinn"),
                                   *((f"mu_estimate_{name}", f"mu_{name}")
                                     for name in ("least_squares", "weak_form",
                                                  "output_error"))])
        last = listener.wait_for(
            lambda m: any(carries_the_last_window(s) for s in statuses(m, "pidoc: training")),
            30, "the status with both windows' estimates")
        status = next(s for s in statuses(last, "pidoc: training") if carries_the_last_window(s))
        assert status["samples_without_effort"] == "0"
    finally:
        stop_cleanly(processes)


def test_a_diverging_window_publishes_nothing_and_the_next_is_identified(listener):
    """Samples of 1e160 are within this pidoc's sample_bound, and their squares overflow
    float64, the identification's precision."""
    window = 60
    processes = {"pidoc": start_node("pidoc", objective="identify", layers=1, neurons=4,
                                     max_iter=50, window=window, hop=window,
                                     sample_bound=1e300, savgol_window=11)}
    publisher_node = Listener("test_samples")
    publisher = publisher_node.node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
    try:
        listener.wait_for(lambda m: publisher.get_subscription_count() >= 1, 30,
                          "pidoc to subscribe")
        t, x, v = simulate(MU, 1.0, 0.0, DT * np.arange(2 * window))
        for k in range(2 * window):
            scale = 1e160 if k < window else 1.0
            msg = JointState(name=["vdp"], position=[scale * x[k]], velocity=[v[k]],
                             effort=[0.0])
            msg.header.stamp = to_time(t[k])
            publisher.publish(msg)
            if k == window - 1:
                listener.wait_for(lambda m: any(s.get("windows_failed") == "1"
                                                for s in statuses(m, "pidoc: training")),
                                  60, "the diverged window to be counted")
        messages = listener.wait_for(lambda m: len(complete(m)) >= 1, 60,
                                     "the next window's model")
        assert complete(messages)[0].header.frame_id == "window_1"
        # the node's baselines are the core's on the samples it was sent, to the last bit
        expected = baseline_estimates(
            np.array([seconds(to_time(time)) for time in t[window:]]), x[window:], v[window:],
            np.zeros(window), IdentifySettings(savgol_window=11))
        whole = model_values(complete(messages)[0])
        assert {name: whole[f"mu_{name}"] for name in expected} == \
            {name: repr(estimate.mu) for name, estimate in expected.items()}
        # the diverged window's baselines went out, each with why it has no estimate
        diverged = [model_values(m) for m in messages["/pidoc/model"]
                    if m.header.frame_id == "window_0"]
        assert diverged and all("mu_pinn" not in values for values in diverged)
        failed = [array for array in messages["/diagnostics"] for s in array.status
                  if s.name == "pidoc: training" and s.level == b"\x02"]
        assert failed and "window 0 failed: TrainingDiverged" in failed[0].status[0].message
        assert processes["pidoc"].poll() is None
    finally:
        publisher_node.close()
        stop_cleanly(processes)
