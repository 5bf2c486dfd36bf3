"""The three nodes as real processes in this run's domain, read through real topics."""
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import Listener, reply, start_node, status_values, statuses, stop_cleanly
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.core.plant import simulate
from pidoc_ros.ros.graph import (
    CLOCK_QOS,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    RESULT_READER_QOS,
    SAMPLE_QOS,
)
from pidoc_ros.ros.messages import seconds

pytestmark = pytest.mark.graph

DT, DURATION, WINDOW, AMPLITUDE = 0.01, 12.0, 400, 3.0
SAMPLES = int(round(DURATION / DT)) + 1
METRIC_KEYS = {"abs_mean_rel_error", "paper_error_as_published", "rmse_x", "rmse_xdot",
               "rmse_xddot", "amplitude", "radius_mean", "period_s", "phase_lag_s"}


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    output_dir = tmp_path_factory.mktemp("monitor")
    listener = Listener()
    for msg_type, topic, qos in [(JointState, "/vdp/charge", SAMPLE_QOS),
                                 (Clock, "/clock", CLOCK_QOS),
                                 (JointTrajectory, "/pidoc/control", RESULT_READER_QOS),
                                 (JointTrajectory, "/pidoc/desired", RESULT_READER_QOS),
                                 (DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)]:
        listener.subscribe(msg_type, topic, qos)
    processes = {
        "pidoc_monitor": start_node("pidoc_monitor", output_dir=str(output_dir),
                                    use_sim_time=True),
        # the monitor and this listener read the trajectories: each gets every window
        "pidoc": start_node("pidoc", layers=1, neurons=8, window=WINDOW, hop=WINDOW, max_iter=40,
                            amplitude=AMPLITUDE, wait_for_readers=2),
    }
    processes["vdp_sim"] = start_node("vdp_sim", mu=2.0, x0=1.5, real_time_factor=50.0,
                                      duration=DURATION, wait_for_subscribers=3)
    try:
        listener.wait_for(lambda m: len(statuses(m, "pidoc_monitor: control vs desired")) >= 1
                          and len(m["/vdp/charge"]) >= SAMPLES, 90, "a trained, measured window")
        yield listener, processes, output_dir
    finally:
        try:
            stop_cleanly(processes)
        finally:
            listener.close()


def test_samples_equal_the_batch_solution(graph):
    listener, _, _ = graph
    samples = listener.messages["/vdp/charge"][:SAMPLES]
    t = np.array([seconds(s.header.stamp) for s in samples])
    np.testing.assert_allclose(t, DT * np.arange(SAMPLES), rtol=0, atol=1e-9)
    _, x, v = simulate(2.0, 1.5, 0.0, DT * np.arange(SAMPLES))
    assert np.max(np.abs([s.position[0] for s in samples] - x)) < 1e-6
    assert np.max(np.abs([s.velocity[0] for s in samples] - v)) < 1e-6
    assert all(s.name == ["vdp"] and list(s.effort) == [0.0] for s in samples)
    # /clock is best effort, once per stepping slice and once a second: it reaches the end too
    listener.wait_for(lambda m: m["/clock"] and abs(seconds(m["/clock"][-1].clock) - DURATION)
                      < 1e-9, 10, "the clock at the end of the run")


def test_no_samples_lost_between_sim_and_pidoc(graph):
    listener, _, _ = graph
    messages = listener.wait_for(
        lambda m: any(s.get("samples_published") == str(SAMPLES)
                      for s in statuses(m, "vdp_sim: plant"))
        and any(s.get("samples_accepted") == str(SAMPLES)
                for s in statuses(m, "pidoc: training")),
        20, f"{SAMPLES} samples sent and accepted")
    pidoc = statuses(messages, "pidoc: training")[-1]
    assert pidoc["samples_dropped"] == "0"
    assert len(listener.messages["/vdp/charge"]) == SAMPLES


def test_control_trajectory_has_the_documented_layout(graph):
    listener, _, _ = graph
    messages = listener.wait_for(lambda m: m["/pidoc/control"] and m["/pidoc/desired"], 20,
                                 "a control and a desired trajectory")
    control, desired = messages["/pidoc/control"][0], messages["/pidoc/desired"][0]
    for msg in (control, desired):
        assert msg.joint_names == ["vdp"] and len(msg.points) == WINDOW
        assert seconds(msg.header.stamp) == 0.0
        offsets = np.array([seconds(p.time_from_start) for p in msg.points])
        np.testing.assert_allclose(offsets, DT * np.arange(WINDOW), atol=1e-9)
        for point in msg.points:
            assert len(point.positions) == len(point.velocities) == len(point.accelerations) == 1
    t = DT * np.arange(WINDOW)
    np.testing.assert_allclose([p.positions[0] for p in desired.points], AMPLITUDE * np.sin(t),
                               atol=1e-12)
    np.testing.assert_allclose([p.accelerations[0] for p in desired.points],
                               -AMPLITUDE * np.sin(t), atol=1e-12)
    assert np.all(np.isfinite([p.positions[0] for p in control.points]))


def test_a_late_subscriber_still_gets_the_latest_trajectory(graph):
    listener, _, _ = graph

    def all_published(m):
        """Every window filled is trained and published (or skipped, when windows came faster
        than they trained), and here."""
        done = [s for s in statuses(m, "pidoc: training") if s["state"] == "buffering"
                and s["windows_filled"] == str(SAMPLES // WINDOW) and s["windows_waiting"] == "0"
                and int(s["windows_published"]) + int(s["windows_skipped"]) == SAMPLES // WINDOW]
        return done and int(done[-1]["windows_published"]) == len(m["/pidoc/control"])
    listener.wait_for(all_published, 30, "every window trained and received")
    latest = listener.messages["/pidoc/control"][-1]
    late = Listener("late_listener")
    try:
        late.subscribe(JointTrajectory, "/pidoc/control", LATCHED_QOS)
        messages = late.wait_for(lambda m: m["/pidoc/control"], 20, "the latched trajectory")
        assert messages["/pidoc/control"][0].header.stamp == latest.header.stamp
        assert len(messages["/pidoc/control"][0].points) == WINDOW
    finally:
        late.close()


def test_diagnostics_carry_the_documented_keys(graph):
    listener, _, _ = graph
    messages = listener.wait_for(
        lambda m: any("iterations" in s for s in statuses(m, "pidoc: training")), 20,
        "a pidoc status after training")
    pidoc = [s for s in statuses(messages, "pidoc: training") if "iterations" in s][-1]
    assert {"state", "window_index", "window_start_s", "iterations", "evaluations", "loss",
            "loss_nn", "loss_ic", "loss_desired", "train_time_s", "stop_reason", "latency_s",
            "buffered", "samples_accepted", "samples_dropped", "windows_skipped",
            "kernel"} <= set(pidoc)
    assert pidoc["kernel"] in ("c", "torch")
    assert int(pidoc["iterations"]) <= 40
    control = statuses(messages, "pidoc_monitor: control vs desired")[0]
    plant = statuses(messages, "pidoc_monitor: plant vs desired")[0]
    for status in (control, plant):
        assert METRIC_KEYS | {"window_start_s", "window_end_s", "points"} <= set(status)
    assert float(control["amplitude_desired"]) == pytest.approx(AMPLITUDE)
    assert int(plant["points"]) == WINDOW
    assert math.isnan(float(plant["rmse_xddot"]))
    assert {"plant_rmse_x", "plant_max_abs_error", "effort_rms", "effort_max"} <= set(plant)
    assert plant["effort_max"] == "0"                    # the free plant: no force
    sim = statuses(messages, "vdp_sim: plant")[-1]
    assert {"state", "t", "samples_published", "mu", "real_time_factor"} <= set(sim)


def test_monitor_writes_a_report_and_figure_per_window(graph):
    listener, _, output_dir = graph
    deadline = time.monotonic() + 20
    while not (output_dir / "window_0000.png").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert (output_dir / "window_0000.json").exists()
    assert (output_dir / "window_0000.png").read_bytes()[:4] == b"\x89PNG"


def set_parameter(listener, node_name, name, value):
    client = AsyncParameterClient(listener.node, node_name)
    assert client.wait_for_services(timeout_sec=10.0)
    return reply(lambda: client.set_parameters([Parameter(name, value=value)]),
                 what=f"setting {name}").results[0]


# every refusal is tested in process (test_node_parameters); these go through the real
# parameter services, as `ros2 param set` does
@pytest.mark.parametrize("node, name, value, reason", [
    ("pidoc", "window", 1, "out of range"),
    ("pidoc", "reduction", "max", "reduction: must be one of sum, mean (got 'max')"),
    ("vdp_sim", "dt", 0.02, "read-only"),
    ("pidoc_monitor", "rmse_warn", 5.0, "rmse_warn must be <= rmse_error"),
])
def test_invalid_parameters_are_refused_at_run_time(graph, node, name, value, reason):
    listener, _, _ = graph
    result = set_parameter(listener, node, name, value)
    assert not result.successful
    assert reason in result.reason


def test_valid_parameters_apply_at_run_time(graph):
    listener, processes, _ = graph
    assert set_parameter(listener, "pidoc", "lam", math.inf).successful
    assert set_parameter(listener, "vdp_sim", "noise", 0.05).successful
    assert set_parameter(listener, "pidoc", "max_iter", 10).successful
    client = AsyncParameterClient(listener.node, "pidoc")
    lam, max_iter = reply(lambda: client.get_parameters(["lam", "max_iter"])).values
    assert lam.type == ParameterType.PARAMETER_DOUBLE and lam.double_value == math.inf
    assert max_iter.integer_value == 10
    assert all(p.poll() is None for p in processes.values())


def test_diagnostics_are_stamped_in_simulated_time(graph):
    listener, _, _ = graph
    messages = listener.wait_for(
        lambda m: any(s.get("state") == "finished" for s in statuses(m, "vdp_sim: plant")), 20,
        "the simulator to finish")
    stamps = {status.name: seconds(array.header.stamp)
              for array in messages["/diagnostics"] for status in array.status}
    assert stamps["vdp_sim: plant"] == pytest.approx(DURATION, abs=1e-9)
    # the monitor runs on /clock (use_sim_time): its reports carry a time of this run
    control = [array for array in messages["/diagnostics"]
               if array.status[0].name == "pidoc_monitor: control vs desired"][0]
    window_end = float(status_values(control.status[0])["window_end_s"])
    assert window_end <= seconds(control.header.stamp) <= DURATION
