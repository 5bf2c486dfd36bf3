"""Three complete graphs side by side in one domain: one in the root namespace, one under /a
on the same plant, one under /b on another plant. Namespaced names keep them apart: /a's
windows equal the lone graph's to the last digit, /b's are its own, and nothing is dropped
(a crossed sample would arrive with a stamp already seen)."""
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph import Listener, start_node, statuses, stop_cleanly

from pidoc_ros.ros.graph import (
    CONTROL_TASK,
    DIAGNOSTICS,
    DIAGNOSTICS_QOS,
    PLANT_TASK,
    TRAINING_TASK,
    status_name,
)

pytestmark = pytest.mark.graph

WINDOW, WINDOWS = 300, 2
SAMPLES = WINDOW * WINDOWS
PLANTS = {"": 1.0, "/a": 1.0, "/b": 2.0}           # namespace -> mu
# each pidoc holds its windows until its monitor reads the trajectories: then it gets all
PIDOC = dict(layers=1, neurons=8, window=WINDOW, hop=WINDOW, max_iter=30, threads=1,
             wait_for_readers=1)


def name_in(namespace: str, node: str, task: str) -> str:
    return status_name(f"{namespace}/{node}", task)


@pytest.fixture(scope="module")
def graphs():
    listener = Listener()
    listener.subscribe(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
    processes = {}
    for namespace in PLANTS:
        processes[f"{namespace}/pidoc_monitor"] = start_node("pidoc_monitor", namespace)
        processes[f"{namespace}/pidoc"] = start_node("pidoc", namespace, **PIDOC)
    for namespace, mu in PLANTS.items():
        processes[f"{namespace}/vdp_sim"] = start_node(
            "vdp_sim", namespace, mu=mu, real_time_factor=20.0, duration=(SAMPLES - 1) * 0.01,
            wait_for_subscribers=2)

    def all_measured(messages):
        return all(len(statuses(messages, name_in(ns, "pidoc_monitor", CONTROL_TASK)))
                   >= WINDOWS for ns in PLANTS)
    try:
        listener.wait_for(all_measured, 150, f"{WINDOWS} measured windows in every graph")
        yield listener
    finally:
        try:
            stop_cleanly(processes)
        finally:
            listener.close()


def windows(listener, namespace: str) -> dict[str, dict]:
    """The monitor's figures per window start, in one graph."""
    reports = statuses(listener.messages, name_in(namespace, "pidoc_monitor", CONTROL_TASK))
    return {report["window_start_s"]: report for report in reports}


def test_a_namespaced_graph_measures_what_the_lone_graph_measures(graphs):
    lone, twin = windows(graphs, ""), windows(graphs, "/a")
    assert len(lone) == WINDOWS and lone == twin


def test_a_graph_on_another_plant_keeps_its_own_figures(graphs):
    other = windows(graphs, "/b")
    assert len(other) == WINDOWS
    lone = windows(graphs, "")
    assert all(other[start]["rmse_x"] != lone[start]["rmse_x"] for start in lone)


@pytest.mark.parametrize("namespace", list(PLANTS))
def test_each_pidoc_takes_every_sample_of_its_own_sim_and_no_other(graphs, namespace):
    def done(status):
        return status.get("samples_accepted") == str(SAMPLES) and \
            status.get("windows_published") == str(WINDOWS)

    def counted(messages):
        sims = statuses(messages, name_in(namespace, "vdp_sim", PLANT_TASK))
        return any(s.get("samples_published") == str(SAMPLES) for s in sims) and any(
            done(s) for s in statuses(messages, name_in(namespace, "pidoc", TRAINING_TASK)))
    messages = graphs.wait_for(counted, 20, f"{SAMPLES} samples published, accepted, trained")
    pidoc = [s for s in statuses(messages, name_in(namespace, "pidoc", TRAINING_TASK))
             if done(s)][-1]
    assert pidoc["samples_dropped"] == "0"
