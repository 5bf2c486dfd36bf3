"""The closed loop end to end on small configurations, as a user runs it: `pidoc-demo
--closed-loop` (episodes, resets, PIDOC training on each) and `pidoc-compare`."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pidoc_ros.core.files import from_json

ROOT = Path(__file__).resolve().parent.parent
SMALL_PIDOC = ["--layers", "1", "--neurons", "8", "--max-iter", "50"]
SAMPLES = 800                               # 8 s: past the first period, which is not measured
AMPLITUDE = 2.0


def _domain(offset: int) -> str:
    return str(int(os.environ["ROS_DOMAIN_ID"]) + offset)


def _run(command: list[str]) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, "-m", *command], capture_output=True, text=True,
                          timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


@pytest.mark.graph
def test_closed_loop_demo_runs_episodes_that_follow_the_last_trained_trajectory(tmp_path):
    done = _run(["pidoc_ros.cli.demo", "--closed-loop", "--episodes", "2", "--window",
                 str(SAMPLES), "--real-time-factor", "0", *SMALL_PIDOC, "--output-dir",
                 str(tmp_path), "--domain-id", _domain(2)])
    assert "| episode | the plant follows |" in done.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "done"
    assert set(summary["exit_codes"].values()) == {0}
    episodes = summary["episodes"]
    assert [e["episode"] for e in episodes] == [0, 1, 2]
    free, controlled = episodes[0], episodes[1:]
    assert free["effort_max"] == 0 and free["plant_reference_rmse_x"] is None
    assert free["reference_missing"] == SAMPLES                # nothing trained yet
    for episode in episodes:
        assert episode["samples"] == SAMPLES and episode["commands_missed"] == 0
        # no noise: the truth of every sample came, and is what was measured
        assert episode["true_plant_rmse_x"] == episode["plant_rmse_x"]
        assert episode["true_plant_max_abs_error"] == episode["plant_max_abs_error"]
        assert 0 < episode["training"]["iterations"] <= 50     # PIDOC trained on every episode
    for episode in controlled:
        # the plant follows what PIDOC published, whatever that is against Lam sin t
        assert episode["reference_missing"] == 0 and episode["effort_max"] > 0
        assert episode["plant_reference_rmse_x"] <= 0.01 * AMPLITUDE
        assert math.isfinite(episode["plant_rmse_x"])
    # each reset started a new buffer in pidoc, which lost nothing to it
    last = episodes[-1]["training"]
    assert last["buffer_restarts"] == 2 and last["samples_dropped"] == 0
    assert last["samples_accepted"] == 3 * SAMPLES
    # the monitor measured the same plant against the same reference
    monitor = [json.loads((tmp_path / f"window_{n:04d}.json").read_text()) for n in range(3)]
    for report, episode in zip(monitor[1:], controlled):
        assert math.isclose(report["plant"]["plant_reference_rmse_x"],
                            episode["plant_reference_rmse_x"], rel_tol=1e-9)
    assert (tmp_path / "closed_loop.png").stat().st_size > 0
    for log in (tmp_path / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text()


@pytest.mark.graph
def test_compare_runs_its_rows_side_by_side_and_writes_the_table(tmp_path):
    rows = "uncontrolled,feedback_linearization,pidoc_paper"
    done = _run(["pidoc_ros.cli.compare", "--rows", rows, "--episodes", "1", "--samples",
                 str(SAMPLES), *SMALL_PIDOC, "--seeds", "1", "--jobs", "2",
                 "--output-dir", str(tmp_path), "--domain-id", _domain(3)])
    assert "| desired + feedback_linearization | 0 |" in done.stdout
    table = (tmp_path / "table.md").read_text()
    assert sum(line.startswith("| ") for line in table.splitlines()) == 1 + 3   # header, rows
    runs = from_json((tmp_path / "comparison.json").read_text())["rows"]
    assert [run["seed"] for run in runs["pidoc_paper"]] == [0]
    assert all(run["outcome"] == "done" for row in runs.values() for run in row)
    results = {name: row[0] for name, row in runs.items()}
    uncontrolled = results["uncontrolled"]["episodes"][0]
    tracked = results["feedback_linearization"]["episodes"][0]
    pidoc = results["pidoc_paper"]["episodes"]
    assert uncontrolled["effort_max"] == 0 and uncontrolled["plant_rmse_x"] > 0.5
    assert tracked["plant_rmse_x"] <= 0.002 * AMPLITUDE
    assert tracked["plant_reference_rmse_x"] == tracked["plant_rmse_x"]   # its reference: x_D
    assert [e["episode"] for e in pidoc] == [1]
    assert pidoc[0]["plant_reference_rmse_x"] <= 0.01 * AMPLITUDE
    for result in results.values():
        assert all(e["commands_missed"] == 0 and e["samples"] == SAMPLES
                   for e in result["episodes"])
    arrays = np.load(tmp_path / results["feedback_linearization"]["directory"] / "episodes.npz")
    assert arrays["x_true_0"].tolist() == arrays["x_0"].tolist()          # no noise
    assert (tmp_path / "comparison.png").stat().st_size > 0


def test_node_parameters_are_written_as_the_yaml_the_nodes_read():
    from pidoc_ros.cli.processes import ros_args

    assert ros_args(law="off", lockstep=True, x0=float("nan"), lam=float("inf"), window=3,
                    output_dir="it's") == [
        "--ros-args", "-p", "law:='off'", "-p", "lockstep:=true", "-p", "x0:=.nan",
        "-p", "lam:=.inf", "-p", "window:=3", "-p", "output_dir:='it''s'"]
