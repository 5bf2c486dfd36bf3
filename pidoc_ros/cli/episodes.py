"""Closed-loop episodes on the real graph, for `pidoc-demo --closed-loop` and each row of
`pidoc-compare`.

Episode 0 runs the plant from I for one window; each later episode resets vdp_sim, and the
controller follows its reference (with PIDOC: the trajectory trained on the episode before)
while PIDOC trains on the new one. Before each reset the runner waits for everything a reset
would otherwise race: all of the episode's samples, their truth (vdp/truth) and commands
recorded, and with PIDOC its trajectory published, taken by the controller, and measured by
the monitor.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pidoc_ros.core.files import to_json, write_whole
from pidoc_ros.core.metrics import plant_tracking
from pidoc_ros.lifecycle import ExitCode
from pidoc_ros.online.samples import NANO
from pidoc_ros.ros import tables

from .processes import (
    BAG,
    Child,
    graph_environment,
    node_child,
    print_recording,
    reports_out,
    start,
    status_values,
    stop_all,
)
from .progress import TrainingProgress

EPISODE_TIMEOUT_S = 300.0            # one episode, training included, on a busy 2-core machine
SPIN_S = 0.1
MODEL_WAIT_S = 300.0                 # a held lock-step waits this long for a window's model
CHECK_S = 0.25                       # how often a wait looks at the children and the clock
RESEND_S = 2.0                       # a reset unseen this long may be sent again (`_reset_sim`)
TRUE_FIGURES = ("plant_rmse_x", "plant_max_abs_error")      # also on the truth, as true_*


class LoopFailed(RuntimeError):
    """A node died, a training run failed, a handshake timed out, or the user stopped it."""


@dataclass
class LoopSpec:
    """One graph: its nodes' parameters and how many episodes follow episode 0."""
    sim: dict
    controller: dict
    samples: int                          # per episode
    episodes: int = 0                     # controlled episodes after episode 0
    pidoc: dict | None = None             # None: no PIDOC in the graph
    monitor_dir: Path | None = None       # None: no monitor
    recorder: Child | None = None         # pidoc-record, or None: not recorded
    drift: tuple[float, float] | None = None    # (t, mu): the plant's mu set at t, as a user
                                                # would (the sim's parameter service)

    @property
    def identifying(self) -> bool:
        """pidoc identifies the plant (pidoc/model) rather than training PIDOC."""
        return self.pidoc is not None and self.pidoc.get("objective") == "identify"

    def children(self, logs: Path) -> list[Child]:
        """Readers first (the recorder, if any, reads every topic); the simulator holds its
        first step until all of them (and the runner) have matched, and PIDOC holds each
        trajectory until its readers have."""
        sim_time = {"use_sim_time": True}
        monitor = self.monitor_dir is not None
        recorded = self.recorder is not None
        kids = [self.recorder] if recorded else []
        if monitor:
            kids.append(node_child(tables.MONITOR_NODE, logs,
                                   output_dir=str(self.monitor_dir.resolve()), **sim_time))
        if self.pidoc is not None:
            # pidoc/model: the controller, the runner; pidoc/control: the controller, the
            # monitor; and the recorder
            readers = 2 if self.identifying else 1 + monitor
            kids.append(node_child(tables.PIDOC_NODE, logs, **self.pidoc, **sim_time,
                                   wait_for_readers=readers + recorded))
        # vdp/command: the simulator, the runner, the monitor
        kids.append(node_child(tables.CONTROLLER_NODE, logs, **self.controller,
                               wait_for_readers=2 + monitor + recorded))
        # vdp/charge: the controller, the runner, the monitor, pidoc
        samples_readers = 2 + monitor + recorded + (self.pidoc is not None)
        kids.append(node_child(tables.SIM_NODE, logs, **self.sim,
                               duration=(self.samples - 1) * self.sim["dt"],
                               wait_for_subscribers=samples_readers))
        return kids


@dataclass
class Episode:
    index: int
    t: np.ndarray
    x: np.ndarray                         # the published (measured) charge
    x_dot: np.ndarray
    effort: np.ndarray                    # the force applied over the step to each sample
    reference: np.ndarray                 # the controller's r at each sample; NaN: none
    x_true: np.ndarray                    # the noise-free charge (vdp/truth); NaN: none came
    wall_s: float                         # first to last sample
    counts: dict                          # this episode's commands missed, saturations, ...
    training: dict | None = None          # pidoc's figures for the window of this episode
    monitor: dict | None = None           # the monitor's report of that window

    def figures(self, amplitude: float) -> dict:
        steps_per_s = (self.t.size - 1) / self.wall_s if self.wall_s > 0 else math.nan
        return {"episode": self.index, "samples": int(self.t.size),
                **plant_tracking(self.t, self.x, self.effort, amplitude, self.reference),
                **{f"true_{key}": value for key, value in
                   plant_tracking(self.t, self.x_true, self.effort, amplitude).items()
                   if key in TRUE_FIGURES},
                **self.counts, "steps_per_s": steps_per_s}


@dataclass
class LoopRun:
    episodes: list[Episode] = field(default_factory=list)
    outcome: str = "not started"
    kids: list[Child] = field(default_factory=list)
    models: dict[int, dict] = field(default_factory=dict)     # pidoc/model, by window
    # the controller's mu_model once it took each window's estimate (its status says so)
    taken_models: dict[int, float] = field(default_factory=dict)
    drift_applied_at: float | None = None     # the latest sample's t when the sim took mu

    @property
    def ok(self) -> bool:
        return self.outcome == "done" and all(c.exit_code == 0 for c in self.kids)

    def failed_logs(self) -> str:
        return "\n".join(c.log_tail() for c in self.kids
                         if c.exit_code not in (0, None) or self.outcome.startswith(c.name))



def window_figures(episode, window: int, spec: LoopSpec, amplitude: float) -> list[dict]:
    """The plant against Lam sin t over each identification window of an episode (t >= 2 pi,
    as every figure here), on the measured and on the true state, with the plant's mu; and
    over all of it from window 1 on (window "1 on")."""
    def over(span, **labels) -> dict:
        t = episode.t[span]
        return {**labels, "t_start_s": float(t[0]), "t_end_s": float(t[-1]),
                "plant_rmse_x": plant_tracking(t, episode.x[span], episode.effort[span],
                                               amplitude)["plant_rmse_x"],
                "true_plant_rmse_x": plant_tracking(t, episode.x_true[span],
                                                    episode.effort[span],
                                                    amplitude)["plant_rmse_x"]}

    def plant_mu(t0: float) -> float:
        drift = spec.drift
        return spec.sim["mu"] if drift is None or t0 < drift[0] else drift[1]

    windows = [over(slice(first, first + window), window=index,
                    plant_mu=plant_mu(episode.t[first]))
               for index, first in enumerate(range(0, episode.t.size, window))]
    return windows + [over(slice(window, None), window="1 on", plant_mu=math.nan)]


def finish(run: LoopRun, spec: LoopSpec, out: Path, stopped: bool, figures: dict,
           written: str) -> int:
    """What a command that ran a loop does last: out/summary.json (how it ended, the exit
    codes, the peak memory and `figures`), where things are (`written`), the recording, the
    failed nodes' logs; the exit code."""
    write_whole(out / "summary.json", lambda path: path.write_text(to_json({
        "outcome": run.outcome, "exit_codes": {c.name: c.exit_code for c in run.kids},
        "peak_rss_mib": {c.name: c.peak_rss_kb / 1024 for c in run.kids}, **figures})))
    print(f"{written}: {out}")
    print_recording(out / BAG, spec.recorder)
    if not run.ok:
        print(run.failed_logs())
    if stopped:
        return ExitCode.INTERRUPTED
    return ExitCode.OK if run.ok else ExitCode.FAILED


def run_loop(spec: LoopSpec, out: Path, domain: int,
             stop: Callable[[], bool] = lambda: False,
             on_episode: Callable[[Episode], None] = lambda episode: None,
             progress: TrainingProgress | None = None) -> LoopRun:
    """Start the graph, run its episodes, stop it; the episodes recorded and how it ended.
    `progress` is told each pidoc status."""
    run = LoopRun(kids=spec.children(out / "logs"))
    env = graph_environment(domain)
    try:
        for child in run.kids:
            start(child, env)
        EpisodeRunner(spec, run, domain, stop, on_episode, progress).run()
        run.outcome = "done"
    except LoopFailed as failure:
        run.outcome = str(failure)
    finally:
        # the recorder last, once the nodes' final statuses are out
        stop_all([c for c in run.kids if c is not spec.recorder])
        stop_all([spec.recorder] if spec.recorder is not None else [])
    return run


class EpisodeRunner:
    """The episodes, run from a node of this process: it records samples, commands and
    statuses, resets the sim between episodes, and waits for each handshake (pidoc-record,
    a node apart, records the bag). rclpy is imported only here, once
    the nodes are forked (importing it starts threads, and a child forked from a threaded
    process may deadlock before exec)."""

    def __init__(self, spec: LoopSpec, run: LoopRun, domain: int, stop, on_episode,
                 progress: TrainingProgress | None):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        from pidoc_ros.ros import graph
        from pidoc_ros.ros.messages import subscribe_joint_states
        from pidoc_ros.ros.runner import executor, retire

        self._spec, self._run, self._stop, self._on_episode = spec, run, stop, on_episode
        self._rclpy, self._trigger = rclpy, Trigger
        self._retire = retire
        self._progress = progress
        self._sim = graph.status_name(tables.SIM_NODE, graph.PLANT_TASK)
        self._controller = graph.status_name(tables.CONTROLLER_NODE, graph.CONTROLLER_TASK)
        self._pidoc = graph.status_name(tables.PIDOC_NODE, graph.TRAINING_TASK)
        self._monitor = {graph.status_name(tables.MONITOR_NODE, graph.CONTROL_TASK): "control",
                         graph.status_name(tables.MONITOR_NODE, graph.PLANT_TRACKING_TASK):
                         "plant"}
        self._monitor_input = graph.status_name(tables.MONITOR_NODE, graph.MONITOR_INPUT_TASK)
        # per-episode counts, from the cumulative ones in these statuses
        self._counted = {"commands_missed": self._sim, "saturations": self._controller,
                         "reference_missing": self._controller}
        self._statuses: dict[str, tuple[int, dict]] = {}         # name -> (level, values)
        self._training: dict[int, dict] = {}                     # window index -> figures
        self._reports: dict[int, dict] = {}                      # report -> {task: values}
        self._samples: list[tuple] = []                # stamp (ns), x, x', u, wall time
        self._references: dict[int, float] = {}        # stamp (ns) -> the controller's r
        self._truth: dict[int, float] = {}             # stamp (ns) -> the noise-free charge
        self._commands = 0
        self._sim_statuses = 0
        self._drift_sent, self._drift_problem = False, None
        self._parameter = Parameter
        rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self._node = Node("pidoc_episodes", start_parameter_services=False)
        self._node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self._on_diagnostics,
                                       graph.DIAGNOSTICS_QOS)
        # the truth first, so that it is matched no later than the samples (`vdp_sim`)
        subscribe_joint_states(self._node, graph.TRUTH, self._on_truth, graph.SAMPLE_QOS)
        subscribe_joint_states(self._node, graph.CHARGE, self._on_sample, graph.SAMPLE_QOS)
        subscribe_joint_states(self._node, graph.COMMAND, self._on_command, graph.COMMAND_QOS)
        self._node.create_subscription(DiagnosticArray, graph.MODEL, self._on_model,
                                       graph.RESULT_READER_QOS)
        self._reset = self._node.create_client(Trigger, graph.RESET)
        self._sim_parameters = AsyncParameterClient(self._node, tables.SIM_NODE)
        self._executor = executor()
        self._executor.add_node(self._node)

    def run(self) -> None:
        try:
            totals = {name: 0.0 for name in self._counted}
            for index in range(self._spec.episodes + 1):
                if index > 0:
                    self._reset_sim(index)
                episode = self._record(index, totals)
                # the waits look at the children every CHECK_S, and an episode can end
                # within that after a node died: one look more before it counts
                self._check(f"the end of episode {index}", 0.0)
                self._run.episodes.append(episode)
                self._on_episode(episode)
            if self._spec.monitor_dir is not None:        # drawn now, not while it stops
                self._wait(lambda: reports_out(self._values(self._monitor_input),
                                               len(self._reports)),
                           "the monitor's figures", time.monotonic())
        finally:
            self._retire(self._executor, self._node)

    def _values(self, status_name: str) -> dict:
        return self._statuses.get(status_name, (0, {}))[1]

    def _record(self, index: int, totals: dict) -> Episode:
        started = time.monotonic()

        def sim_finished():
            sim = self._values(self._sim)
            return sim.get("episode") == index and sim.get("state") == "finished"
        self._wait(sim_finished, f"episode {index} to finish on the simulator", started)
        published = self._values(self._sim)["samples_published"]
        self._wait(lambda: len(self._samples) >= published and self._commands >= published,
                   lambda: f"the {published:.0f} samples and commands of episode {index} "
                   f"({len(self._samples)} and {self._commands} came)", started)
        self._wait(lambda: len(self._truth) >= published,
                   lambda: f"the truth of the {published:.0f} samples of episode {index} "
                   f"({len(self._truth)} came)", started)
        answered = sum(len(e.t) for e in self._run.episodes) + published
        self._wait(lambda: self._values(self._controller).get("samples_answered", 0) >= answered,
                   f"the controller's count for episode {index}", started)
        training = monitor = None
        if self._spec.identifying:
            training = self._wait_for_models(index, started)
        elif self._spec.pidoc is not None:
            training = self._wait_for_training(index, started)
            if self._spec.monitor_dir is not None:
                self._wait(lambda: len(self._reports.get(index, {})) == len(self._monitor),
                           f"the monitor's report of episode {index}", started)
                monitor = self._reports[index]
        stamps, x, x_dot, u, wall = (np.array(column) for column in zip(*self._samples))
        reference = np.array([self._references.get(stamp, math.nan) for stamp in stamps.tolist()])
        x_true = np.array([self._truth.get(stamp, math.nan) for stamp in stamps.tolist()])
        counts = {}
        for name, status_name in self._counted.items():
            total = self._values(status_name).get(name, 0.0)
            counts[name], totals[name] = int(total - totals[name]), total
        self._samples, self._references, self._truth, self._commands = [], {}, {}, 0
        t = stamps // NANO + (stamps % NANO) * 1e-9           # as messages.seconds() does
        return Episode(index, t, x, x_dot, u, reference, x_true, float(wall[-1] - wall[0]),
                       counts, training, monitor)

    def _wait_for_training(self, index: int, started: float) -> dict:
        """pidoc's figures for this episode's window, once the controller has its trajectory
        (the next episode follows it)."""
        def trained():
            level, values = self._statuses.get(self._pidoc, (0, {}))
            if level >= 2 and values.get("window_index") == index:            # ERROR
                raise LoopFailed(f"{tables.PIDOC_NODE}: window {index} failed to train")
            return index in self._training and \
                self._values(self._controller).get("trajectories_received", 0) >= index + 1
        self._wait(trained, f"PIDOC's trajectory for episode {index}", started)
        return self._training[index]

    def _wait_for_models(self, index: int, started: float) -> dict:
        """Every window of the episodes so far identified (pidoc/model), or the reason not;
        pidoc's figures for the last one."""
        expected = (index + 1) * (self._spec.samples // self._spec.pidoc["hop"])

        def identified():
            failed = self._values(self._pidoc).get("windows_failed", 0)
            if failed:
                raise LoopFailed(f"{tables.PIDOC_NODE}: {failed:.0f} window(s) failed to "
                                 f"identify: {self._statuses[self._pidoc][1].get('stop_reason')}")
            return self._identified() >= expected and expected - 1 in self._training
        self._wait(identified, lambda: f"the models of {expected} windows "
                   f"({self._identified()} came)", started)
        return self._training[expected - 1]

    def _identified(self) -> int:
        """Windows whose every estimator has answered (pidoc sends a window again as each
        finishes; the last message carries them all)."""
        return sum(not values.get("estimators_pending") for values in self._run.models.values())

    def _reset_sim(self, index: int) -> None:
        """Reset the sim and wait for the effect, its status in episode `index`, rather than
        for the reply, which rmw_fastrtps can drop (ros2/rmw_fastrtps#390). A reset is not
        idempotent, so it is sent again only once two of the sim's statuses, RESEND_S apart
        at least, have said the old episode since: the sim takes a request before its next
        status, so the first one never reached it."""
        if not self._reset.wait_for_service(timeout_sec=10.0):
            raise LoopFailed(f"{self._reset.service_name} did not come up")
        sent = None

        def send() -> None:
            nonlocal sent
            self._reset.call_async(self._trigger.Request())
            sent = (self._sim_statuses, time.monotonic())

        def taken() -> bool:
            episode = self._values(self._sim).get("episode", 0)
            if episode > index:
                raise LoopFailed(f"{tables.SIM_NODE} was reset twice before episode {index}")
            if episode < index and self._sim_statuses - sent[0] >= 2 and \
                    time.monotonic() - sent[1] >= RESEND_S:
                send()
            return episode == index
        send()
        self._wait(taken, f"the reset before episode {index}", time.monotonic())

    def _wait(self, condition: Callable[[], bool], what: str | Callable[[], str],
              since: float) -> None:
        """Spin until `condition`; between messages (thousands a second at full speed) only
        the condition is checked, the children and the clock every CHECK_S."""
        checked = -math.inf
        while not condition():
            now = time.monotonic()
            if now - checked >= CHECK_S:
                checked = now
                self._check(what() if callable(what) else what, now - since)
            self._executor.spin_once(timeout_sec=SPIN_S)

    def _check(self, what: str, waited_s: float) -> None:
        if self._stop():
            raise LoopFailed("interrupted")
        dead = next((c for c in self._run.kids if c.exited()), None)
        if dead is not None:
            raise LoopFailed(f"{dead.name} exited early with code {dead.process.returncode} "
                             f"(waiting for {what})")
        if self._drift_problem is not None:
            raise LoopFailed(self._drift_problem)
        if waited_s > EPISODE_TIMEOUT_S:
            raise LoopFailed(f"timed out after {EPISODE_TIMEOUT_S:g} s waiting for {what}")
        for child in self._run.kids:
            child.sample_memory()

    def _on_sample(self, msg) -> None:
        u = msg.effort[0] if len(msg.effort) else 0.0
        stamp = msg.stamp_nanoseconds
        self._samples.append((stamp, msg.position[0], msg.velocity[0], u, time.monotonic()))
        drift = self._spec.drift
        if drift is not None and not self._drift_sent and \
                stamp >= (drift[0] - 0.5 * self._spec.sim["dt"]) * NANO:
            self._drift_sent = True
            self._sim_parameters.set_parameters(
                [self._parameter("mu", value=drift[1])]).add_done_callback(self._drift_taken)

    def _drift_taken(self, future) -> None:
        """The sim took the new mu after the latest sample recorded (in a held lock-step, the
        one that asked for it); or it refused it, which ends the run."""
        result = future.result().results[0] if future.result() is not None else None
        if result is None or not result.successful:
            self._drift_problem = (f"{tables.SIM_NODE} refused mu = {self._spec.drift[1]}: "
                                   f"{result.reason if result is not None else 'no reply'}")
            return
        self._run.drift_applied_at = self._samples[-1][0] / NANO

    def _on_model(self, msg) -> None:
        for status in msg.status:
            values = status_values(status)
            self._run.models[int(values["window"])] = values

    def _on_truth(self, msg) -> None:
        self._truth[msg.stamp_nanoseconds] = msg.position[0]

    def _on_command(self, msg) -> None:
        self._commands += 1
        if len(msg.position) == 1:
            self._references[msg.stamp_nanoseconds] = msg.position[0]

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            values = status_values(status)
            self._statuses[status.name] = (status.level[0], values)      # level: one byte
            self._sim_statuses += status.name == self._sim
            if status.name == self._pidoc and self._progress is not None:
                self._progress.update(values)
            if status.name == self._pidoc and "iterations" in values:
                self._training[int(values["window_index"])] = values
            elif status.name == self._controller and values.get("model_window", -1) >= 0:
                self._run.taken_models[int(values["model_window"])] = values["mu_model"]
            elif status.name in self._monitor and "report" in values:
                self._reports.setdefault(int(values["report"]), {})[
                    self._monitor[status.name]] = values
