"""docs/graph.md's table of statuses against the code that builds them: every key a status
carries is listed in its row, and every key the row lists is carried in some state (while
training, after a window, with identify, ...). The values come from the pure modules the
nodes build their statuses with, fed real windows, runs and counts: no ROS process.

A row's keys are its backticked names; `<reason>` and `<topic>` stand for any reason or
topic name, and a topic name (`/vdp/charge`) for any topic's count. Backticked words that
are values, not keys (`c` or `torch`), are named per status below."""
import logging
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.control import Gains
from pidoc_ros.core.identification import ESTIMATORS, IdentifySettings
from pidoc_ros.core.plant import simulate
from pidoc_ros.nodes.controller.answers import Answers
from pidoc_ros.nodes.controller.held_commands import HeldCommands
from pidoc_ros.nodes.controller.model_choice import ModelChoice
from pidoc_ros.nodes.controller.model_waits import HeldAnswers
from pidoc_ros.nodes.controller.status import Latencies, status_values
from pidoc_ros.nodes.monitor.monitor_input import input_values
from pidoc_ros.nodes.monitor.pairing import Pair, WindowPairs
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.nodes.monitor.report_writer import ReportWriter
from pidoc_ros.nodes.monitor.window_reports import WindowReports
from pidoc_ros.nodes.recorder.recordings import Recorded, Recordings
from pidoc_ros.nodes.sim.status import Stop
from pidoc_ros.nodes.sim.status import status_values as sim_status_values
from pidoc_ros.nodes.sim.stepping import Stepping
from pidoc_ros.nodes.trainer import status as training_status
from pidoc_ros.nodes.trainer.latched_outbox import LatchedOutbox
from pidoc_ros.nodes.trainer.model_board import ModelBoard
from pidoc_ros.nodes.trainer.windowing import Window, Windower
from pidoc_ros.nodes.trainer.worker import Ending, Job, TrainingWorker
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.trajectories import Trajectory
from pidoc_ros.ros.flow import PublishFailures
from pidoc_ros.ros.tables import SIM_PARAMETERS

GRAPH_MD = Path(__file__).resolve().parent.parent / "docs" / "graph.md"
PLACEHOLDER = re.compile(r"<(reason|topic)>")


def status_rows() -> dict[str, str]:
    """Status name -> its keys cell, from the table under '## Statuses on `/diagnostics`'."""
    section = GRAPH_MD.read_text().split("\n## Statuses on `/diagnostics`\n", 1)[1]
    section = section.split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines()[2:]:
        if line.startswith("| `"):
            name, _level, keys = (cell.strip() for cell in line.strip()[1:-1].split(" | "))
            rows[re.match(r"`([^`]+)`", name).group(1)] = keys
    return rows


def metric_keys(plant: bool) -> set[str]:
    """The metrics listed under '## The result format' (the plant-only ones for the plant)."""
    listed = GRAPH_MD.read_text().split("\nThe metrics (", 1)[1].split("\n\n")[1]
    common, plant_only = listed.split("\n- plant only:", 1)
    return set(re.findall(r"`([^`]+)`", common + (plant_only if plant else "")))


def documented_keys(status: str, values: set[str] = frozenset(),
                    also: str | None = None) -> set[str]:
    """The backticked names of a status's row (and of the row `also`), but `values`."""
    cells = status_rows()[status] + (status_rows()[also] if also else "")
    keys = set(re.findall(r"`([^`]+)`", cells)) - values
    assert keys, f"no keys listed for {status!r}"
    return keys


def pattern(key: str) -> re.Pattern:
    if key.startswith("/"):
        return re.compile(r"/\S+")
    return re.compile(PLACEHOLDER.sub(lambda m: r"\S+" if m[1] == "topic" else "[a-z_]+",
                                      re.escape(key).replace(r"\<", "<").replace(r"\>", ">")))


def check(status: str, carried: list[dict], listed: set[str]) -> None:
    """Each key carried in any of the states `carried` is in `listed`, and each listed key is
    carried in one of them at least."""
    listed = {key: pattern(key) for key in listed}
    keys = set().union(*carried)
    unlisted = sorted(k for k in keys if not any(p.fullmatch(k) for p in listed.values()))
    never = sorted(d for d, p in listed.items() if not any(p.fullmatch(k) for k in keys))
    assert not unlisted, f"{status}: carried but not in docs/graph.md: {unlisted}"
    assert not never, f"{status}: in docs/graph.md but never carried: {never}"


def window_of(points=120, index=0) -> Window:
    t, x, v = simulate(1.0, 1.0, 0.0, np.linspace(0.0, 3.0, points))
    return Window(index, t, x, v, np.zeros_like(t))


@pytest.fixture(scope="module")
def outcomes():
    """One trained PIDOC window and one identified, from the worker the node runs."""
    worker = TrainingWorker()
    cfg = PidocConfig(layers=1, neurons=6, max_iter=5)
    try:
        worker.submit(Job(window_of(), cfg, 1.0, False, time.monotonic()))
        trained = worker.outcomes.get(timeout=60)
        worker.submit(Job(window_of(index=1), cfg, 1.0, False, time.monotonic(),
                          IdentifySettings(savgol_window=11)))
        identified = worker.outcomes.get(timeout=60)
    finally:
        assert worker.close()
    assert trained.ending is identified.ending is Ending.TRAINED
    return trained, identified


def test_pidoc_training(outcomes):
    windower = Windower(50, 50)
    for k in range(60):
        windower.add(Sample(k * 0.01, 1.0, 0.0, math.nan))
    windower.drop("not_finite")
    counts = training_status.counts(windower, LatchedOutbox(), 0,
                                    {Ending.FAILED: 0, Ending.CANCELLED: 0}, True)
    training, identified = outcomes
    board = ModelBoard()
    board.add(1, identified.estimates, ESTIMATORS)
    check("pidoc: training",
          [counts, training_status.progress(training.job, 3, 1.5),
           training_status.last_window(training), training_status.last_window(identified),
           training_status.identification(board, 0, windower.without_effort)],
          documented_keys("pidoc: training", values={"c", "torch", "identify"}))


def test_pidoc_record_recording():
    recordings = Recordings(["/vdp/charge", "/vdp/truth", "/pidoc/model"])
    for topic, stamps in (("/vdp/charge", (0, 1, 2)), ("/vdp/truth", (2, 3))):
        record = Recorded(topic, None, stream=True)
        for stamp in stamps:
            record.receive(b"\x00\x01\x00\x00" + np.array([0, stamp * 10_000_000],
                                                          "<i4").tobytes())
        recordings.recorded[topic] = record
    recordings.refused["/pidoc/model"] = "no definition"
    check("pidoc_record: recording", [recordings.status_values("bag")],
          documented_keys("pidoc_record: recording"))


def plant_stream(points=700, dt=0.01, t0=0.0) -> PlantHistory:
    history = PlantHistory(kept=10_000)
    for k in range(points):
        t = t0 + k * dt
        history.add_sample(Sample(t, 2.0 * math.sin(t), 2.0 * math.cos(t), 0.1))
    return history


def test_pidoc_monitor_reports():
    t = np.arange(700) * 0.01
    desired = Trajectory(t, 2.0 * np.stack([np.sin(t), np.cos(t), -np.sin(t)]))
    report = WindowReports().report(Pair(0.0, 0, desired, desired), plant_stream(),
                                    plant_stream(), ReferenceHistory(100), 0.1, 0.5)
    (_, _, control), (_, _, plant) = report.statuses
    check("pidoc_monitor: control vs desired", [control],
          documented_keys("pidoc_monitor: control vs desired") | metric_keys(plant=False))
    check("pidoc_monitor: plant vs desired", [plant],
          documented_keys("pidoc_monitor: plant vs desired", values={"vdp/truth"},
                          also="pidoc_monitor: control vs desired")
          | metric_keys(plant=True))


def test_pidoc_monitor_input(tmp_path):
    plant, truth = plant_stream(), plant_stream()
    plant.add_sample("not_finite")
    references = ReferenceHistory(100)
    references.add_reference("no_joint")
    windows = WindowPairs(10, 5.0)
    windows.add_trajectory("control", 0.0, 0, "no_points", plant, 0.0)
    writer = ReportWriter(tmp_path, logging.getLogger("test"))
    try:
        carried = [input_values(plant, truth, references, windows, 0),
                   input_values(plant, truth, references, windows, 0, writer)]
    finally:
        assert writer.close()
    check("pidoc_monitor: input", carried,
          documented_keys("pidoc_monitor: input", values={"output_dir"}))


def test_vdp_controller_control():
    answers = Answers()
    answers.set("pd", "trajectory", 2.0, Gains())
    answers.follow("no_points")
    model = ModelChoice("pinn", 1.0, 10.0)
    held_answers = HeldAnswers(model, limit=10)
    held_answers.set(0, 1.0)
    for t in (0.0, 0.01, 0.01):                          # the last: a duplicate stamp
        sample = answers.admit(Sample(t, 1.0, 0.0, math.nan))
        held_answers.at_once(sample, sample)
    carried = status_values(answers, model, held_answers, HeldCommands(10), Latencies(10),
                            PublishFailures(), [], 0.0)
    check("vdp_controller: control", [carried],
          documented_keys("vdp_controller: control", values={"no sample has come on /vdp/charge"}))


def test_vdp_sim_plant():
    defaults = {setting.name: setting.default for setting in SIM_PARAMETERS}
    stepping = Stepping({**defaults, "real_time_factor": 0.0, "duration": 0.1},
                        lambda stream, values: True, lambda event, detail: None)
    stepping.step_on(1.0)
    carried = sim_status_values(stepping, False, PublishFailures(), Stop(1, ("/vdp/charge",), 3.0))
    check("vdp_sim: plant", [carried], documented_keys("vdp_sim: plant"))
