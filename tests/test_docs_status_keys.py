"""docs/graph.md's table of statuses against the code that builds them: every key a status
carries is listed in its row, and every key the row lists is carried in some state (while
training, after a window, with identify, ...). The values come from the pure modules the
nodes build their statuses with, fed real windows, runs and counts: no ROS process.

A row's keys are its backticked names; `<reason>` and `<topic>` stand for any reason or
topic name, and a topic name (`/vdp/charge`) for any topic's count. Backticked words that
are values, not keys (`c` or `torch`), are named per status below."""
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import IdentifySettings
from pidoc_ros.core.plant import simulate
from pidoc_ros.online import training_status
from pidoc_ros.online.outbox import Outbox
from pidoc_ros.online.recordings import Recorded, Recordings
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.windowing import Window, Windower
from pidoc_ros.online.worker import Ending, Job, TrainingWorker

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


def documented_keys(status: str, values: set[str] = frozenset()) -> set[str]:
    keys = set(re.findall(r"`([^`]+)`", status_rows()[status])) - values
    assert keys, f"no keys listed for {status!r}"
    return keys


def pattern(key: str) -> re.Pattern:
    if key.startswith("/"):
        return re.compile(r"/\S+")
    return re.compile(PLACEHOLDER.sub(lambda m: r"\S+" if m[1] == "topic" else "[a-z_]+",
                                      re.escape(key).replace(r"\<", "<").replace(r"\>", ">")))


def check(status: str, carried: list[dict], values: set[str] = frozenset()) -> None:
    """Each key carried in any of the states `carried` is listed, and each listed key is
    carried in one of them at least."""
    listed = {key: pattern(key) for key in documented_keys(status, values)}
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
    counts = training_status.counts(windower, Outbox(), 0,
                                    {Ending.FAILED: 0, Ending.CANCELLED: 0}, True)
    training, identified = outcomes
    check("pidoc: training",
          [counts, training_status.progress(training.job, 3, 1.5),
           training_status.last_window(training), training_status.last_window(identified)],
          values={"c", "torch", "identify"})


def test_pidoc_record_recording():
    recordings = Recordings(["/vdp/charge", "/vdp/truth", "/pidoc/model"])
    for topic, stamps in (("/vdp/charge", (0, 1, 2)), ("/vdp/truth", (2, 3))):
        record = Recorded(topic, None, stream=True)
        for stamp in stamps:
            record.receive(b"\x00\x01\x00\x00" + np.array([0, stamp * 10_000_000],
                                                          "<i4").tobytes())
        recordings.recorded[topic] = record
    recordings.refused["/pidoc/model"] = "no definition"
    check("pidoc_record: recording", [recordings.status_values("bag")])
