"""pidoc-compare's tables from runs' results: medians over seeds with the min-max, one line
per failed row, the three tables apart."""
from pidoc_ros.cli import compare
from pidoc_ros.cli.compare_tables import tables_text


def run(row, seed, rmse, **more):
    episode = {"episode": 1, "plant_rmse_x": rmse, "true_plant_rmse_x": rmse / 2,
               "plant_max_abs_error": 0.1, "plant_reference_rmse_x": 0.001, "effort_rms": 1.0,
               "effort_max": 2.0, "saturations": 0, "reference_missing": 0,
               "commands_missed": 0, "steps_per_s": 1000.0}
    return {"row": row, "label": compare.ROWS[row].label, "seed": seed, "outcome": "done",
            "episodes": [episode], "windows": [], "models": {}, **more}


def test_a_seeded_row_gives_the_median_and_the_min_max():
    results = {"pidoc_paper": [run("pidoc_paper", seed, rmse) for seed, rmse in
                               enumerate((0.02, 0.06, 0.04))]}
    text = tables_text(list(compare.ROWS.values()), results)
    line = next(line for line in text.splitlines() if "(3 seeds)" in line)
    # RMSE / Lam (Lam = 2) and on the true state: median (min-max)
    assert "| 2% (1-3) | 1% (0.5-1.5) |" in line


def test_a_failed_seed_fails_its_row_with_the_reason():
    runs = [run("pidoc_paper", 0, 0.02), {**run("pidoc_paper", 1, 0.02), "outcome": "timed out"}]
    text = tables_text(list(compare.ROWS.values()), {"pidoc_paper": runs})
    assert "| failed: seed 1: timed out |" in text


def test_a_run_stopped_by_ctrl_c_is_said_interrupted_not_failed(tmp_path):
    """Its progress line, on this machine or on a cluster (both say it with one function)."""
    log = tmp_path / "run.log"
    assert compare._ended(0, log) == "done"
    assert compare._ended(130, log) == "interrupted"
    assert compare._ended(1, log) == f"failed (exit 1, see {log})"
