"""Faults on real processes: each node killed (-9) mid-run and started again, SIGTERM while
pidoc trains, a reset in the middle of a window. The rest of the graph goes on through each,
and what comes back resumes its job.

A reader killed with -9 stays matched until DDS notices its participant is gone (the
package profile's lease, 2 s): its reliable KEEP_ALL writers keep its unacknowledged samples
meanwhile, and at full speed (real_time_factor 0) that holds the simulator back (lock-step at
full speed: `test_dead_readers.py`). At 2x real time (200 samples/s) the writers' histories
take that long without blocking, so the kills here are made on a paced closed loop. pidoc
waits for a dead reader of its windows up to its own acknowledgement limit (10 s), so some
waits below are long: they bound hangs, they are not speed checks.
"""
import math
import os
import signal

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph import (
    Listener,
    assert_alive,
    count,
    latest_status,
    start_node,
    statuses,
    stop,
    stop_cleanly_together,
)
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.cli.processes import STOP_GRACE_S
from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, LATCHED_QOS, SAMPLE_QOS
from pidoc_ros.ros.messages import seconds, to_time

pytestmark = pytest.mark.graph

WAIT_S = 90.0
# what each node must keep doing, as its status counts it
PROGRESS = {"vdp_sim": ("vdp_sim: plant", "samples_published"),
            "pidoc": ("pidoc: training", "samples_accepted"),
            "pidoc_monitor": ("pidoc_monitor: input", "samples_received"),
            "vdp_controller": ("vdp_controller: control", "samples_answered")}
CLOSED_LOOP = {"vdp_sim": {"real_time_factor": 2.0, "wait_for_subscribers": 3},
               "pidoc": {"layers": 1, "neurons": 4, "window": 200, "hop": 200, "max_iter": 5},
               "pidoc_monitor": {},
               "vdp_controller": {"law": "feedback_linearization", "reference": "desired"}}


def since(messages, mark: int, task: str) -> list[dict]:
    """The statuses of `task` that came after the first `mark` diagnostic arrays."""
    return statuses({"/diagnostics": messages["/diagnostics"][mark:]}, task)


class Graph:
    """The closed loop, each node a process that can be killed and started again; statuses
    read from a mark on, so that only a restarted process's own count."""

    def __init__(self, listener):
        self.listener = listener
        self.processes = {}
        for name in CLOSED_LOOP:
            self.start(name)

    def start(self, name: str) -> None:
        self.processes[name] = start_node(name, **CLOSED_LOOP[name])

    def kill(self, name: str) -> None:
        process = self.processes.pop(name)
        os.killpg(process.pid, signal.SIGKILL)
        assert process.wait() == -signal.SIGKILL
        process.stdout.close()

    def mark(self) -> dict[str, int]:
        return {key: len(self.listener.messages[key]) for key in ("/diagnostics",
                                                                   "/pidoc/control")}

    def wait(self, mark, name: str, predicate, what: str) -> dict:
        """The first status of `name` after `mark` that `predicate` holds for."""
        def found(messages):
            return next((s for s in since(messages, mark["/diagnostics"], PROGRESS[name][0])
                         if predicate(s)), None)
        return found(self.listener.wait_for(found, WAIT_S, what))

    def rises(self, mark, name: str, key: str, above: int, what: str) -> dict:
        return self.wait(mark, name, lambda s: count(s, key) > above, what)

    def latest(self) -> dict[str, dict]:
        return {name: latest_status(self.listener.messages, task)
                for name, (task, _) in PROGRESS.items()}

    def wait_working(self, names) -> None:
        """Each of `names` counts more than it had at the mark."""
        mark, before = self.mark(), self.latest()
        for name in names:
            key = PROGRESS[name][1]
            self.rises(mark, name, key, count(before[name], key), f"{name} to go on with its job")


@pytest.fixture(scope="class")
def graph():
    listener = Listener("test_faults")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    listener.subscribe(JointTrajectory, "/pidoc/control", LATCHED_QOS)
    loop = Graph(listener)
    try:
        yield loop
    finally:
        stop_cleanly_together(loop.processes)
        listener.close()


def sim_resumed(graph, mark, before):
    """A new episode from t = 0: both readers of the samples see time start over, and
    pidoc's next window starts at t = 0."""
    graph.wait(mark, "vdp_sim", lambda s: count(s, "samples_published") > 0, "the new sim")
    for reader in ("pidoc", "pidoc_monitor"):
        restarts = count(before[reader], "buffer_restarts") + 1
        graph.wait(mark, reader, lambda s, n=restarts: count(s, "buffer_restarts") == n,
                   f"{reader} to see the new episode")
    answered = count(before["vdp_controller"], "samples_answered")
    graph.wait(mark, "vdp_controller", lambda s: count(s, "samples_answered") > answered,
               "the controller to answer the new sim")
    graph.listener.wait_for(
        lambda m: any(seconds(c.header.stamp) == 0.0
                      for c in m["/pidoc/control"][mark["/pidoc/control"]:]),
        WAIT_S, "a window of the new episode")


def pidoc_resumed(graph, mark, before):
    """The new pidoc trains windows from new samples, and the monitor measures them."""
    graph.wait(mark, "pidoc", lambda s: count(s, "windows_published") >= 1,
               "the new pidoc's first window")
    reports = count(before["pidoc_monitor"], "reports")
    graph.wait(mark, "pidoc_monitor", lambda s: count(s, "reports") > reports,
               "a report of the new pidoc's window")


def monitor_resumed(graph, mark, before):
    graph.wait(mark, "pidoc_monitor", lambda s: count(s, "reports") >= 1
               and count(s, "samples_accepted") > 0, "the new monitor's first report")


def controller_resumed(graph, mark, before):
    graph.wait(mark, "vdp_controller", lambda s: count(s, "samples_answered") > 0,
               "the new controller's answers")
    received = count(before["vdp_sim"], "commands_received")
    graph.wait(mark, "vdp_sim", lambda s: count(s, "commands_received") > received,
               "the sim to take the new controller's commands")


RESUMED = {"vdp_sim": sim_resumed, "pidoc": pidoc_resumed, "pidoc_monitor": monitor_resumed,
           "vdp_controller": controller_resumed}


class TestKilledMidRun:
    """kill -9 of each node of a running closed loop, one after the other, and its restart."""

    @pytest.mark.parametrize("victim", list(CLOSED_LOOP))
    def test_a_killed_node_comes_back_and_the_rest_goes_on(self, graph, victim):
        """Mid-run: every node at work; the survivors go on (the readers only stay up while
        the sim is gone); the victim started again does its job."""
        graph.wait_working(graph.processes)
        before = graph.latest()
        graph.kill(victim)
        mark = graph.mark()
        for name in graph.processes:
            # without samples the readers only stay up, with what they had counted (above
            # the count before, less one: at least as much)
            key = PROGRESS[name][1]
            graph.rises(mark, name, key, count(before[name], key) - (victim == "vdp_sim"),
                        f"{name} to go on without {victim}")
        assert_alive(graph.processes)
        graph.start(victim)
        RESUMED[victim](graph, graph.mark(), before)
        assert_alive(graph.processes)

    def test_after_every_kill_the_loop_still_trains_and_measures(self, graph):
        """Whatever the dead readers' leases still hold, windows are trained and reported."""
        before, mark = graph.latest(), graph.mark()
        for name, key in (("pidoc", "windows_published"), ("pidoc_monitor", "reports")):
            graph.rises(mark, name, key, count(before[name], key), f"{name}'s {key} to rise")
        graph.wait_working(graph.processes)
        assert_alive(graph.processes)


def sample(t: float) -> JointState:
    msg = JointState(name=["vdp"], position=[2.0 * math.sin(t)], velocity=[2.0 * math.cos(t)])
    msg.header.stamp = to_time(t)
    return msg


def test_sigterm_while_training_exits_0_after_a_last_status_with_the_counts():
    listener = Listener("test_sigterm")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    pidoc = start_node("pidoc", layers=4, neurons=30, window=2000, hop=2000)
    try:
        publisher = listener.node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
        listener.wait_for(lambda _m: publisher.get_subscription_count() >= 1, WAIT_S,
                          "pidoc to subscribe")
        for k in range(2000):
            publisher.publish(sample(0.01 * k))
        listener.wait_for(lambda m: latest_status(m, "pidoc: training").get("state")
                          == "training", WAIT_S, "pidoc to train")
        mark = len(listener.messages["/diagnostics"])
        # the grace a stopper gives a node's first signal (pidoc-demo: 5 s, then SIGTERM)
        code, output = stop(pidoc, signal.SIGTERM, timeout=STOP_GRACE_S[0])
        assert code == 0, f"pidoc on SIGTERM: exit {code}\n{output}"
        assert "Traceback" not in output, output
        # training until the signal: a status that says otherwise is the one close() sent,
        # after it had stopped and joined the training thread
        messages = listener.wait_for(
            lambda m: any(s["state"] == "buffering" for s in since(m, mark, "pidoc: training")),
            WAIT_S, "pidoc's last status")
        after = since(messages, mark, "pidoc: training")
        final = next(s for s in after if s["state"] == "buffering")
        assert final is after[-1], "a status after the last one"
        assert (final["samples_accepted"], final["windows_filled"],
                final["windows_published"], final["samples_dropped"]) == ("2000", "1", "0", "0")
    finally:
        if pidoc.poll() is None:
            stop(pidoc)
        listener.close()


def test_a_reset_mid_window_discards_the_partial_buffer_and_the_next_window_starts_at_0():
    """A reset starts time over: what pidoc had of its window is dropped, counted, and the
    new episode's first sample starts the next window."""
    window = 500
    listener = Listener("test_reset")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    listener.subscribe(JointTrajectory, "/pidoc/control", LATCHED_QOS)
    processes = {"pidoc": start_node("pidoc", layers=1, neurons=4, window=window, hop=window,
                                     max_iter=5),
                 "vdp_sim": start_node("vdp_sim", real_time_factor=1.0, wait_for_subscribers=2)}
    try:
        listener.wait_for(lambda m: len(m["/vdp/charge"]) >= 20, WAIT_S, "the first episode")
        client = listener.node.create_client(Trigger, "/vdp_sim/reset")
        assert client.wait_for_service(timeout_sec=WAIT_S)
        # what is waited for is its effect, time at 0 again: a reset is not idempotent, so
        # it is not sent twice, and its reply can be lost (rosgraph.RESEND_S)
        client.call_async(Trigger.Request())

        def episode_0(m):
            """The samples before the first t = 0 after the start."""
            return next((k for k, s in enumerate(m["/vdp/charge"]) if k and
                         seconds(s.header.stamp) == 0.0), None)
        discarded = episode_0(listener.wait_for(episode_0, WAIT_S, "the reset's t = 0"))
        assert discarded < window, "the reset came after the window had filled"
        # the status and the trajectory come on two topics, in either order
        status = listener.wait_for(
            lambda m: count(latest_status(m, "pidoc: training"), "windows_published") >= 1
            and m["/pidoc/control"], WAIT_S, "the first window of the new episode")
        final = latest_status(status, "pidoc: training")
        assert final["buffer_restarts"] == "1"
        assert count(final, "dropped_discarded_on_restart") == discarded
        assert final["window_start_s"] == "0" and final["samples_missing"] == "0"
        (control,) = status["/pidoc/control"]
        assert seconds(control.header.stamp) == 0.0 and len(control.points) == window
        assert_alive(processes)
    finally:
        stop_cleanly_together(processes)
        listener.close()
